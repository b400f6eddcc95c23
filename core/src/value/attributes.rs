//! Named per-element attributes of a polyline or a trajectory: one value per point (or pose).
//!
//! The names are data, so a new kind of per-point information (a flag, a confidence, the
//! normals of a third surface) needs no change here. The ones the built-in stages agree on:
//! - [`N1`], [`N2`]: the outward unit normals of the joint's two surfaces at each point
//!   (main pipe / branch, plate / tube, base / web): the torch frame's bisector (METHOD §7).
//! - [`OBSERVED`]: 1 where the data supports the point on both surfaces, 0 where a model
//!   bridged what the scan did not see.
//! - [`SEGMENT`]: 0, 1, 2 ... in path order where only the observed stretches are kept
//!   (`ResampleArcLength(unobserved: "omit")`): each segment is welded as its own pass, the
//!   gaps between them not at all. Absent on a path that is one piece.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Outward normal of the first surface (main pipe, plate, base plate).
pub const N1: &str = "n1";
/// Outward normal of the second surface (branch pipe, tube, web).
pub const N2: &str = "n2";
/// 1 = measured on both surfaces, 0 = bridged on a model.
pub const OBSERVED: &str = "observed";
/// Which separate stretch (pass) of an interrupted path a point belongs to: 0, 1, 2 ...,
/// non-decreasing along the path.
pub const SEGMENT: &str = "segment";

/// The stretches of a path by its [`SEGMENT`] values: half-open index ranges of equal
/// values, in order. The values must be whole numbers ≥ 0 that never decrease (what the
/// writers write and the readers accept); the message names the first that is not.
pub fn segment_ranges(values: &[f64]) -> Result<Vec<std::ops::Range<usize>>, String> {
    let mut out: Vec<std::ops::Range<usize>> = Vec::new();
    for (i, &v) in values.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0) {
            return Err(format!("{SEGMENT}[{i}] = {v} is not a whole number >= 0"));
        }
        match out.last_mut() {
            Some(r) if values[r.start] == v => r.end = i + 1,
            Some(r) if values[r.start] > v => {
                return Err(format!(
                    "{SEGMENT}[{i}] = {v} after {}: segments must not decrease along the path",
                    values[r.start]
                ));
            }
            _ => out.push(i..i + 1),
        }
    }
    Ok(out)
}

/// One attribute column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Attribute {
    Scalar(Vec<f64>),
    Vector(Vec<Vector3<f64>>),
}

impl Attribute {
    pub fn len(&self) -> usize {
        match self {
            Attribute::Scalar(v) => v.len(),
            Attribute::Vector(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The index of the first non-finite value, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        match self {
            Attribute::Scalar(v) => v.iter().position(|x| !x.is_finite()),
            Attribute::Vector(v) => v.iter().position(|x| !x.iter().all(|c| c.is_finite())),
        }
    }

    /// The kind's name, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Attribute::Scalar(_) => "scalar",
            Attribute::Vector(_) => "vector",
        }
    }
}

/// Attributes by name, in sorted order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Attributes {
    map: BTreeMap<String, Attribute>,
}

impl Attributes {
    pub fn get(&self, name: &str) -> Option<&Attribute> {
        self.map.get(name)
    }

    /// The vector attribute `name`, if present and of that kind.
    pub fn vectors(&self, name: &str) -> Option<&[Vector3<f64>]> {
        match self.map.get(name) {
            Some(Attribute::Vector(v)) => Some(v),
            _ => None,
        }
    }

    /// The scalar attribute `name`, if present and of that kind.
    pub fn scalars(&self, name: &str) -> Option<&[f64]> {
        match self.map.get(name) {
            Some(Attribute::Scalar(v)) => Some(v),
            _ => None,
        }
    }

    /// The vector attribute `name` for editing in place (its length must stay the same).
    pub fn vectors_mut(&mut self, name: &str) -> Option<&mut Vec<Vector3<f64>>> {
        match self.map.get_mut(name) {
            Some(Attribute::Vector(v)) => Some(v),
            _ => None,
        }
    }

    pub fn set(&mut self, name: &str, a: Attribute) {
        self.map.insert(name.to_string(), a);
    }

    pub fn set_vectors(&mut self, name: &str, v: Vec<Vector3<f64>>) {
        self.set(name, Attribute::Vector(v));
    }

    pub fn set_scalars(&mut self, name: &str, v: Vec<f64>) {
        self.set(name, Attribute::Scalar(v));
    }

    /// Set `name` to `v`, or remove it when `v` is `None`.
    pub fn set_vectors_opt(&mut self, name: &str, v: Option<Vec<Vector3<f64>>>) {
        match v {
            Some(v) => self.set_vectors(name, v),
            None => {
                self.map.remove(name);
            }
        }
    }

    pub fn remove(&mut self, name: &str) -> Option<Attribute> {
        self.map.remove(name)
    }

    pub fn contains(&self, name: &str) -> bool {
        self.map.contains_key(name)
    }

    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = (&str, &Attribute)> {
        self.map.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// Every attribute has one value per element (`n` of them, called `what`s in messages).
    pub fn check(&self, n: usize, what: &str) -> Result<(), String> {
        for (name, a) in &self.map {
            if a.len() != n {
                return Err(format!(
                    "attribute `{name}` has {} values for {n} {what}s",
                    a.len()
                ));
            }
        }
        Ok(())
    }

    /// A copy with each attribute reduced to the elements at `idx` (in that order).
    pub fn select(&self, idx: &[usize]) -> Self {
        let map = self
            .map
            .iter()
            .map(|(k, a)| {
                let a = match a {
                    Attribute::Scalar(v) => Attribute::Scalar(idx.iter().map(|&i| v[i]).collect()),
                    Attribute::Vector(v) => Attribute::Vector(idx.iter().map(|&i| v[i]).collect()),
                };
                (k.clone(), a)
            })
            .collect();
        Self { map }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_lengths_and_selection() {
        let mut a = Attributes::default();
        a.set_vectors(N1, vec![Vector3::x(), Vector3::y(), Vector3::z()]);
        a.set_scalars(OBSERVED, vec![1.0, 0.0, 1.0]);
        assert_eq!(a.vectors(N1).unwrap().len(), 3);
        assert!(
            a.scalars(N1).is_none(),
            "a vector attribute is not a scalar one"
        );
        assert!(a.check(3, "point").is_ok());
        let e = a.check(4, "point").unwrap_err();
        assert!(e.contains("`n1` has 3 values for 4 points"), "{e}");
        let s = a.select(&[2, 0]);
        assert_eq!(s.scalars(OBSERVED).unwrap(), &[1.0, 1.0]);
        assert_eq!(s.vectors(N1).unwrap(), &[Vector3::z(), Vector3::x()]);
        a.set_vectors_opt(N1, None);
        assert!(!a.contains(N1));
    }

    #[test]
    fn segment_ranges_group_equal_ids_and_refuse_bad_ones() {
        assert_eq!(
            segment_ranges(&[0.0, 0.0, 1.0, 3.0, 3.0]).unwrap(),
            [0..2, 2..3, 3..5]
        );
        assert!(segment_ranges(&[]).unwrap().is_empty());
        let e = segment_ranges(&[0.0, 1.0, 0.0]).unwrap_err();
        assert!(e.contains("segment[2] = 0 after 1"), "{e}");
        for bad in [-1.0, 0.5, f64::NAN] {
            let e = segment_ranges(&[0.0, bad]).unwrap_err();
            assert!(
                e.contains("segment[1]") && e.contains("whole number"),
                "{e}"
            );
        }
    }

    #[test]
    fn non_finite_is_found() {
        let a = Attribute::Vector(vec![Vector3::x(), Vector3::new(0.0, f64::NAN, 0.0)]);
        assert_eq!(a.first_non_finite(), Some(1));
        assert_eq!(Attribute::Scalar(vec![1.0]).first_non_finite(), None);
    }
}
