//! Point-cloud file stages: [`read::ReadCloud`] and [`write::WriteCloud`], thin wrappers over
//! [`seamflow_core::io`].

pub mod read;
pub mod write;
