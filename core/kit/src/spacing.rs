//! Measured point spacing, and lengths given as a multiple of it (issue 11, item 6).
//!
//! Real scanners deliver 0.3–3 mm between points; a radius tuned for one density is too small
//! (sparse neighbourhoods) or too big (smeared edges) for another. [`median_spacing`] measures
//! the spacing as the median distance from a point to its nearest other point (a median, so
//! outliers and denser overlap regions of a multi-view scan move it little); [`Length`] lets a
//! stage parameter say "k spacings" instead of a fixed number of mm, resolved against the
//! stage's own input cloud (after a voxel grid, that is the voxel pitch, as it should be).
//!
//! Duplicates (distance 0) are skipped when a point has a farther neighbour among its three
//! nearest: a scan with every point doubled has the spacing of the undoubled scan.

use std::fmt;

use nalgebra::Point3;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::cloud::PointCloud;
use crate::knn::KnnGrid;

/// Median nearest-neighbour distance of `points` (in their unit), skipping exact duplicates;
/// `None` with fewer than two finite, distinct points.
pub fn median_spacing(points: &[Point3<f32>]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let grid = KnnGrid::new(points, 4);
    let mut d: Vec<f32> = grid
        .map(
            || (),
            |_, _, nb| {
                nb.iter()
                    .skip(1)
                    .find(|n| n.d2 > 0.0)
                    .map_or(f32::NAN, |n| n.d2.sqrt())
            },
        )
        .into_iter()
        .filter(|v| v.is_finite())
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
    Some(f64::from(*m))
}

/// Median distance from a point to its nearest other point over an evenly spaced sample of
/// at most `samples` points of `cloud` (every `⌈n / samples⌉`-th), by its kd-tree: a cheap
/// scale hint (message wording, default tolerances) where [`median_spacing`]'s pass over
/// every point is not needed. Duplicates count (distance 0). `None` with fewer than two points.
pub fn sampled_spacing(cloud: &PointCloud, samples: usize) -> Option<f64> {
    if cloud.len() < 2 {
        return None;
    }
    let tree = cloud.kdtree();
    let step = cloud.len().div_ceil(samples.max(1));
    let mut buf = Vec::with_capacity(2);
    let mut d: Vec<f64> = cloud
        .points()
        .iter()
        .step_by(step)
        .filter_map(|p| {
            tree.knn(p, 2, &mut buf);
            buf.get(1).map(|&(_, d2)| f64::from(d2).sqrt())
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

/// A length parameter: a fixed number of mm, or a multiple of the input's measured spacing.
///
/// In graph files: a number (`radius: 2.5`, mm), `"auto"` (the stage's own multiple, see its
/// documentation), or `"<k>x"` (`radius: "5x"`, k times the median spacing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Length {
    Mm(f64),
    /// The stage's documented default multiple of the spacing.
    Auto,
    /// This many spacings.
    Spacings(f64),
}

impl Length {
    /// Whether resolving needs the measured spacing.
    pub fn needs_spacing(&self) -> bool {
        !matches!(self, Length::Mm(_))
    }

    /// The length in mm: `auto_k` spacings for [`Length::Auto`]; `spacing` is called only when
    /// needed (it measures the cloud).
    pub fn resolve(&self, auto_k: f64, spacing: impl FnOnce() -> Option<f64>) -> Option<f64> {
        match *self {
            Length::Mm(v) => Some(v),
            Length::Auto => spacing().map(|s| auto_k * s),
            Length::Spacings(k) => spacing().map(|s| k * s),
        }
    }

    /// [`Length::resolve`] with [`Length::Auto`] at least `floor` mm (a sparse scan's
    /// neighbourhoods need a minimum size as well as a multiple of the spacing).
    pub fn resolve_at_least(
        &self,
        auto_k: f64,
        floor: f64,
        spacing: impl FnOnce() -> Option<f64>,
    ) -> Option<f64> {
        match self {
            Length::Auto => spacing().map(|s| (auto_k * s).max(floor)),
            other => other.resolve(auto_k, spacing),
        }
    }

    /// A positive, finite length or multiple.
    pub fn check(&self) -> Result<(), String> {
        let v = match *self {
            Length::Mm(v) | Length::Spacings(v) => v,
            Length::Auto => return Ok(()),
        };
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(format!("must be a positive length, got {self}"))
        }
    }
}

impl fmt::Display for Length {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Length::Mm(v) => write!(f, "{v} mm"),
            Length::Auto => write!(f, "\"auto\""),
            Length::Spacings(k) => write!(f, "\"{k}x\" (spacings)"),
        }
    }
}

/// Parse a length as graph files write it: `"auto"`, `"<k>x"` or a number of mm.
pub fn parse(s: &str) -> Result<Length, String> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("auto") {
        return Ok(Length::Auto);
    }
    if let Some(Ok(k)) = t.strip_suffix(['x', 'X']).map(|k| k.trim().parse::<f64>()) {
        return Ok(Length::Spacings(k));
    }
    Err(format!(
        "expected a length in mm (a number), \"auto\" or \"<k>x\" (k spacings), got {s:?}"
    ))
}

impl Serialize for Length {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Length::Mm(v) => s.serialize_f64(v),
            Length::Auto => s.serialize_str("auto"),
            Length::Spacings(k) => s.serialize_str(&format!("{k}x")),
        }
    }
}

impl<'de> Deserialize<'de> for Length {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Length;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a length in mm, \"auto\" or \"<k>x\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Length, E> {
                Ok(Length::Mm(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Length, E> {
                Ok(Length::Mm(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Length, E> {
                Ok(Length::Mm(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Length, E> {
                parse(v).map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_of_a_grid_is_its_pitch_and_ignores_duplicates() {
        let mut pts = Vec::new();
        for i in 0..50 {
            for j in 0..40 {
                pts.push(Point3::new(i as f32 * 1.5, j as f32 * 1.5, 0.0));
            }
        }
        let s = median_spacing(&pts).unwrap();
        assert!((s - 1.5).abs() < 1e-5, "{s}");
        let doubled: Vec<_> = pts.iter().chain(pts.iter()).copied().collect();
        let s2 = median_spacing(&doubled).unwrap();
        assert!((s2 - 1.5).abs() < 1e-5, "{s2}");
        assert_eq!(median_spacing(&pts[..1]), None);
        assert_eq!(median_spacing(&[Point3::origin(); 5]), None);
    }

    #[test]
    fn sampled_spacing_of_a_line_is_its_pitch() {
        // 5000 points 1.5 mm apart on a line: every sampled point's nearest other is 1.5 mm away
        let pts: Vec<Point3<f32>> = (0..5000)
            .map(|i| Point3::new(i as f32 * 1.5, 0.0, 0.0))
            .collect();
        let c = PointCloud::from_points(pts);
        assert_eq!(sampled_spacing(&c, 1000), Some(1.5));
        assert_eq!(sampled_spacing(&c, 0), Some(1.5));
        let one = PointCloud::from_points(vec![Point3::origin()]);
        assert_eq!(sampled_spacing(&one, 1000), None);
    }

    #[test]
    fn lengths_parse_resolve_and_round_trip() {
        let l: Length = serde_json::from_str("2.5").unwrap();
        assert_eq!(l, Length::Mm(2.5));
        assert_eq!(
            serde_json::from_str::<Length>("3").unwrap(),
            Length::Mm(3.0)
        );
        assert_eq!(
            serde_json::from_str::<Length>("\"auto\"").unwrap(),
            Length::Auto
        );
        let k: Length = serde_json::from_str("\"5x\"").unwrap();
        assert_eq!(k, Length::Spacings(5.0));
        assert_eq!(k.resolve(4.0, || Some(0.5)), Some(2.5));
        assert_eq!(Length::Auto.resolve(4.0, || Some(0.5)), Some(2.0));
        assert_eq!(
            Length::Mm(1.0).resolve(4.0, || panic!("not needed")),
            Some(1.0)
        );
        assert_eq!(Length::Auto.resolve(4.0, || None), None);
        let e = serde_json::from_str::<Length>("\"big\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"auto\"") && e.contains("big"), "{e}");
        assert!(Length::Mm(-1.0).check().is_err() && Length::Spacings(0.0).check().is_err());
        for l in [Length::Mm(2.5), Length::Auto, Length::Spacings(3.5)] {
            let s = serde_json::to_string(&l).unwrap();
            assert_eq!(serde_json::from_str::<Length>(&s).unwrap(), l);
        }
    }
}
