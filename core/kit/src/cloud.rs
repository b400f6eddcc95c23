//! The point cloud that flows between stages.
//!
//! Storage is `f32` (positions, normals, scalars): scanner coordinates within ±10 m keep
//! sub-micrometre resolution in f32 and half the memory of f64. Anything that *accumulates*
//! (centroids, covariances, fits) works in `f64` and converts on the way out.
//!
//! Every array sits behind an `Arc`, so a stage that only adds a scalar (say `beta`) clones the
//! cloud in O(attributes), not O(points); fan-out to several branches never deep-copies. The
//! kd-tree is built lazily once per set of positions and shared by every stage that sees them.

use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};

use nalgebra::{Point3, Vector3};

use crate::spatial::KdIndex;

/// Errors a cloud constructor reports.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CloudError {
    #[error("attribute `{name}` has {found} values but the cloud has {expected} points")]
    LengthMismatch {
        name: String,
        expected: usize,
        found: usize,
    },
    #[error("the cloud is empty")]
    Empty,
    #[error("point {index} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        index: usize,
        x: f32,
        y: f32,
        z: f32,
    },
}

/// A point cloud: positions plus optional normals, colours and named per-point scalars.
#[derive(Clone, Default)]
pub struct PointCloud {
    points: Arc<[Point3<f32>]>,
    normals: Option<Arc<[Vector3<f32>]>>,
    colors: Option<Arc<[[u8; 3]]>>,
    scalars: BTreeMap<String, Arc<[f32]>>,
    index: Arc<OnceLock<Arc<KdIndex>>>,
}

impl std::fmt::Debug for PointCloud {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointCloud")
            .field("len", &self.len())
            .field("normals", &self.normals.is_some())
            .field("colors", &self.colors.is_some())
            .field("scalars", &self.scalars.keys().collect::<Vec<_>>())
            .finish()
    }
}

impl PointCloud {
    /// A cloud of positions only.
    pub fn from_points(points: Vec<Point3<f32>>) -> Self {
        Self {
            points: points.into(),
            ..Self::default()
        }
    }

    /// A cloud of positions already in an `Arc` (no copy; `from_points` moves the `Vec`'s
    /// contents into a new allocation, 12 MB for a million points).
    pub fn from_shared_points(points: Arc<[Point3<f32>]>) -> Self {
        Self {
            points,
            ..Self::default()
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn points(&self) -> &[Point3<f32>] {
        &self.points
    }

    pub fn normals(&self) -> Option<&[Vector3<f32>]> {
        self.normals.as_deref()
    }

    pub fn colors(&self) -> Option<&[[u8; 3]]> {
        self.colors.as_deref()
    }

    pub fn scalar(&self, name: &str) -> Option<&[f32]> {
        self.scalars.get(name).map(|s| &s[..])
    }

    /// Names of the per-point scalar attributes, sorted.
    pub fn scalar_names(&self) -> impl Iterator<Item = &str> {
        self.scalars.keys().map(String::as_str)
    }

    pub fn scalars(&self) -> &BTreeMap<String, Arc<[f32]>> {
        &self.scalars
    }

    /// This cloud with normals set (positions and kd-tree shared).
    pub fn with_normals(&self, normals: Vec<Vector3<f32>>) -> Result<Self, CloudError> {
        self.check_len("normals", normals.len())?;
        let mut c = self.clone();
        c.normals = Some(normals.into());
        Ok(c)
    }

    /// This cloud without normals.
    pub fn without_normals(&self) -> Self {
        let mut c = self.clone();
        c.normals = None;
        c
    }

    pub fn with_colors(&self, colors: Vec<[u8; 3]>) -> Result<Self, CloudError> {
        self.check_len("colors", colors.len())?;
        let mut c = self.clone();
        c.colors = Some(colors.into());
        Ok(c)
    }

    /// This cloud with a scalar attribute added or replaced (positions and kd-tree shared).
    pub fn with_scalar(&self, name: &str, values: Vec<f32>) -> Result<Self, CloudError> {
        self.check_len(name, values.len())?;
        let mut c = self.clone();
        c.scalars.insert(name.to_string(), values.into());
        Ok(c)
    }

    /// [`Self::with_scalar`] consuming `self`: no copy of the attribute map, so adding k
    /// scalars one by one costs O(k log k), not O(k²) (a PLY with 12,500 properties).
    pub fn add_scalar(mut self, name: &str, values: Vec<f32>) -> Result<Self, CloudError> {
        self.check_len(name, values.len())?;
        self.scalars.insert(name.to_string(), values.into());
        Ok(self)
    }

    /// New positions, keeping nothing else (the kd-tree is rebuilt on demand).
    pub fn with_points(&self, points: Vec<Point3<f32>>) -> Self {
        Self::from_points(points)
    }

    /// Positions multiplied by `k` (a unit change), every attribute kept (normals, colours and
    /// scalars are unit-free); the kd-tree is rebuilt on demand.
    pub fn scaled(&self, k: f32) -> Self {
        Self {
            points: self.points.iter().map(|p| p * k).collect(),
            normals: self.normals.clone(),
            colors: self.colors.clone(),
            scalars: self.scalars.clone(),
            index: Arc::default(),
        }
    }

    /// The sub-cloud of the given indices, all attributes carried along, in index order.
    pub fn select(&self, indices: &[u32]) -> Self {
        let pick = |i: &u32| *i as usize;
        Self {
            points: indices.iter().map(|i| self.points[pick(i)]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|n| indices.iter().map(|i| n[pick(i)]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|n| indices.iter().map(|i| n[pick(i)]).collect()),
            scalars: self
                .scalars
                .iter()
                .map(|(k, v)| (k.clone(), indices.iter().map(|i| v[pick(i)]).collect()))
                .collect(),
            index: Default::default(),
        }
    }

    /// The sub-cloud of points for which `keep` is true.
    pub fn filter(&self, keep: impl Fn(usize) -> bool) -> Self {
        let idx: Vec<u32> = (0..self.len() as u32)
            .filter(|&i| keep(i as usize))
            .collect();
        if idx.len() == self.len() {
            return self.clone();
        }
        self.select(&idx)
    }

    /// Concatenate clouds. Attributes present in every input are kept; others are dropped.
    pub fn concat(clouds: &[&PointCloud]) -> Self {
        let Some(first) = clouds.first() else {
            return Self::default();
        };
        let points: Vec<Point3<f32>> = clouds
            .iter()
            .flat_map(|c| c.points.iter().copied())
            .collect();
        let normals = clouds.iter().all(|c| c.normals.is_some()).then(|| {
            clouds
                .iter()
                .flat_map(|c| c.normals.as_ref().unwrap().iter().copied())
                .collect()
        });
        let colors = clouds.iter().all(|c| c.colors.is_some()).then(|| {
            clouds
                .iter()
                .flat_map(|c| c.colors.as_ref().unwrap().iter().copied())
                .collect()
        });
        let scalars = first
            .scalars
            .keys()
            .filter(|k| clouds.iter().all(|c| c.scalars.contains_key(*k)))
            .map(|k| {
                let v: Arc<[f32]> = clouds
                    .iter()
                    .flat_map(|c| c.scalars[k].iter().copied())
                    .collect();
                (k.clone(), v)
            })
            .collect();
        Self {
            points: points.into(),
            normals,
            colors,
            scalars,
            index: Default::default(),
        }
    }

    /// Drop points with a NaN or infinite coordinate; returns the cleaned cloud and how many went.
    pub fn drop_non_finite(&self) -> (Self, usize) {
        use rayon::prelude::*;
        let bad = if self.points.len() > 1 << 16 {
            self.points.par_iter().filter(|p| !is_finite(p)).count()
        } else {
            self.points.iter().filter(|p| !is_finite(p)).count()
        };
        if bad == 0 {
            return (self.clone(), 0);
        }
        (self.filter(|i| is_finite(&self.points[i])), bad)
    }

    /// The first non-finite point, if any, as an error.
    pub fn check_finite(&self) -> Result<(), CloudError> {
        match self.points.iter().position(|p| !is_finite(p)) {
            None => Ok(()),
            Some(index) => {
                let p = self.points[index];
                Err(CloudError::NonFinite {
                    index,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                })
            }
        }
    }

    /// The kd-tree over the positions, built on first use and shared by clones of this cloud.
    pub fn kdtree(&self) -> Arc<KdIndex> {
        self.index
            .get_or_init(|| Arc::new(KdIndex::build(&self.points)))
            .clone()
    }

    /// Axis-aligned bounds (min, max); `None` for an empty cloud.
    pub fn bounds(&self) -> Option<(Point3<f32>, Point3<f32>)> {
        let first = *self.points.first()?;
        Some(
            self.points
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))),
        )
    }

    fn check_len(&self, name: &str, found: usize) -> Result<(), CloudError> {
        if found != self.len() {
            return Err(CloudError::LengthMismatch {
                name: name.to_string(),
                expected: self.len(),
                found,
            });
        }
        Ok(())
    }
}

fn is_finite(p: &Point3<f32>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> PointCloud {
        PointCloud::from_points(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
        ])
    }

    #[test]
    fn scalar_length_is_checked() {
        let err = cloud().with_scalar("beta", vec![1.0]).unwrap_err();
        assert_eq!(
            err,
            CloudError::LengthMismatch {
                name: "beta".into(),
                expected: 4,
                found: 1
            }
        );
    }

    #[test]
    fn select_carries_attributes() {
        let c = cloud().with_scalar("s", vec![0.0, 1.0, 2.0, 3.0]).unwrap();
        let s = c.select(&[3, 1]);
        assert_eq!(s.points()[0], Point3::new(0.0, 2.0, 0.0));
        assert_eq!(s.scalar("s").unwrap(), &[3.0, 1.0]);
    }

    #[test]
    fn non_finite_points_are_dropped_and_counted() {
        let (c, n) = cloud().drop_non_finite();
        assert_eq!(n, 1);
        assert_eq!(c.len(), 3);
        assert!(matches!(
            cloud().check_finite(),
            Err(CloudError::NonFinite { index: 2, .. })
        ));
    }

    #[test]
    fn adding_a_scalar_shares_positions_and_tree() {
        let c =
            PointCloud::from_points(vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)]);
        let t = c.kdtree();
        let d = c.with_scalar("x", vec![0.0, 0.0]).unwrap();
        assert!(Arc::ptr_eq(&t, &d.kdtree()));
        assert!(std::ptr::eq(c.points().as_ptr(), d.points().as_ptr()));
    }

    #[test]
    fn concat_keeps_common_attributes() {
        let a = PointCloud::from_points(vec![Point3::origin()])
            .with_scalar("s", vec![1.0])
            .unwrap();
        let b = PointCloud::from_points(vec![Point3::new(1.0, 1.0, 1.0)]);
        let c = PointCloud::concat(&[&a, &b]);
        assert_eq!(c.len(), 2);
        assert!(c.scalar("s").is_none());
    }
}
