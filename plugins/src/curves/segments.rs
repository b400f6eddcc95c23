//! "Observed only": a resampled path cut down to its stretches measured on both surfaces
//! (`ResampleArcLength(unobserved: "omit")`, issue 11 item 4).
//!
//! A single view sees part of a loop. "bridge" keeps the whole path and marks the model's
//! bridge `observed = 0`; "omit" keeps only the observed points, as the maximal runs of
//! consecutive observed points in path order. Each run becomes a segment (attribute
//! [`SEGMENT`] = 0, 1, 2 ...) that the torch poses and the robot programs treat as a path of
//! its own: a welder never strikes an arc along a stretch nobody measured.
//!
//! - On a closed path the run that wraps across the start is one run, and it is segment 0
//!   (it holds the path's first point); it starts where it starts, before the wrap.
//! - The result is open unless every point of a closed path is observed (then it is the
//!   path itself, one closed segment).
//! - A run of one point cannot be welded (no travel direction): it is dropped and counted.

use seamflow_core::value::Polyline;
use seamflow_core::value::attributes::{OBSERVED, SEGMENT};

use super::CurveError;

/// What `ResampleArcLength` does with path points bridged on the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unobserved {
    /// Keep them, marked `observed = 0` (the whole seam, one path).
    Bridge,
    /// Leave them out: only the observed stretches, as separate segments.
    Omit,
}

impl Unobserved {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "bridge" => Ok(Unobserved::Bridge),
            "omit" => Ok(Unobserved::Omit),
            other => Err(format!(
                "unobserved must be \"bridge\" (keep the model's bridge, marked observed = 0) \
                 or \"omit\" (only the measured stretches) (got {other:?})"
            )),
        }
    }
}

/// The observed stretches of a path.
#[derive(Debug, Clone, PartialEq)]
pub struct Cut {
    /// The kept points with every attribute of theirs, plus [`SEGMENT`].
    pub polyline: Polyline,
    pub segments: usize,
    /// Runs of a single observed point, too short to weld, left out.
    pub dropped_runs: usize,
    /// Points of the input not in the output (bridged or in a dropped run).
    pub omitted_points: usize,
}

/// Cut `path` to its observed runs (module doc). Fails when the path has no `observed`
/// attribute, or when nothing weldable of it is observed.
pub fn observed_only(path: &Polyline) -> Result<Cut, CurveError> {
    let Some(obs) = path.attrs.scalars(OBSERVED) else {
        return Err(CurveError::Unobserved(
            "unobserved: \"omit\" keeps only the observed stretches, but the key points carry \
             no `observed` attribute to tell them: connect `keypoints` from a stage that marks \
             it (SeamRefine, SliceKeypoints), or use unobserved: \"bridge\""
                .into(),
        ));
    };
    let n = path.points.len();
    if obs.len() != n {
        return Err(CurveError::Unobserved(format!(
            "{n} path points but {} observed flags",
            obs.len()
        )));
    }
    let seen: Vec<bool> = obs.iter().map(|&o| o >= 1.0).collect();
    if n > 0 && seen.iter().all(|&s| s) {
        let mut polyline = path.clone();
        polyline.attrs.set_scalars(SEGMENT, vec![0.0; n]);
        return Ok(Cut {
            polyline,
            segments: 1,
            dropped_runs: 0,
            omitted_points: 0,
        });
    }
    // start at the beginning of the run that holds point 0 (on a loop it may begin before the
    // wrap), so that run is whole and comes first
    let mut start = 0;
    if path.closed && n > 0 && seen[0] {
        while seen[(start + n - 1) % n] {
            start = (start + n - 1) % n;
        }
    }
    let mut runs: Vec<Vec<usize>> = Vec::new();
    let mut current: Vec<usize> = Vec::new();
    for k in 0..n {
        let i = (start + k) % n;
        if seen[i] {
            current.push(i);
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    let before = runs.len();
    runs.retain(|r| r.len() >= 2);
    let dropped_runs = before - runs.len();
    if runs.is_empty() {
        let why = if before == 0 {
            "no path point is marked observed".to_string()
        } else {
            format!("the {before} observed stretch(es) are single points, too short to weld")
        };
        return Err(CurveError::Unobserved(format!(
            "observed only: no stretch of the seam was measured on both surfaces ({why}); \
             there is nothing to weld without the model's bridge (unobserved: \"bridge\" \
             outputs it, marked observed = 0)"
        )));
    }
    let idx: Vec<usize> = runs.iter().flatten().copied().collect();
    let segment: Vec<f64> = runs
        .iter()
        .enumerate()
        .flat_map(|(k, r)| std::iter::repeat_n(k as f64, r.len()))
        .collect();
    let mut polyline = Polyline::new(idx.iter().map(|&i| path.points[i]).collect(), false);
    polyline.attrs = path.attrs.select(&idx);
    polyline.attrs.set_scalars(SEGMENT, segment);
    Ok(Cut {
        segments: runs.len(),
        dropped_runs,
        omitted_points: n - idx.len(),
        polyline,
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use super::*;

    /// Points 0..n on a line, with these flags and a scalar equal to the index.
    fn path(flags: &[f64], closed: bool) -> Polyline {
        let n = flags.len();
        let mut p = Polyline::new(
            (0..n).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect(),
            closed,
        );
        p.attrs.set_scalars(OBSERVED, flags.to_vec());
        p.attrs
            .set_scalars("index", (0..n).map(|i| i as f64).collect());
        p
    }

    fn kept(c: &Cut) -> (Vec<f64>, Vec<f64>) {
        (
            c.polyline.attrs.scalars("index").unwrap().to_vec(),
            c.polyline.attrs.scalars(SEGMENT).unwrap().to_vec(),
        )
    }

    #[test]
    fn a_run_across_the_start_of_a_loop_is_one_segment_and_the_first() {
        let c = observed_only(&path(&[1., 1., 0., 0., 1., 1., 0., 1., 1.], true)).unwrap();
        let (idx, seg) = kept(&c);
        assert_eq!(idx, [7., 8., 0., 1., 4., 5.]);
        assert_eq!(seg, [0., 0., 0., 0., 1., 1.]);
        assert_eq!((c.segments, c.dropped_runs, c.omitted_points), (2, 0, 3));
        assert!(!c.polyline.closed);
        assert!(
            c.polyline
                .attrs
                .scalars(OBSERVED)
                .unwrap()
                .iter()
                .all(|&o| o == 1.0)
        );
        assert_eq!(c.polyline.points[0].x, 7.0);
        // the same flags on an open path: the wrap is no join
        let c = observed_only(&path(&[1., 1., 0., 0., 1., 1., 0., 1., 1.], false)).unwrap();
        let (idx, seg) = kept(&c);
        assert_eq!(idx, [0., 1., 4., 5., 7., 8.]);
        assert_eq!(seg, [0., 0., 1., 1., 2., 2.]);
    }

    #[test]
    fn all_observed_keeps_the_path_none_observed_is_an_error() {
        let p = path(&[1.0; 5], true);
        let c = observed_only(&p).unwrap();
        assert!(c.polyline.closed);
        assert_eq!(c.polyline.points, p.points);
        assert_eq!(kept(&c).1, [0.0; 5]);
        assert_eq!((c.segments, c.omitted_points), (1, 0));
        let e = observed_only(&path(&[0.0; 5], true))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no stretch of the seam was measured on both surfaces")
                && e.contains("no path point is marked observed"),
            "{e}"
        );
        let mut bare = path(&[1.0; 3], false);
        bare.attrs.remove(OBSERVED);
        let e = observed_only(&bare).unwrap_err().to_string();
        assert!(
            e.contains("no `observed` attribute") && e.contains("SeamRefine"),
            "{e}"
        );
    }

    #[test]
    fn single_point_runs_are_dropped_and_counted() {
        let c = observed_only(&path(&[1., 0., 1., 1., 1., 0., 1., 0.], false)).unwrap();
        let (idx, seg) = kept(&c);
        assert_eq!(idx, [2., 3., 4.]);
        assert_eq!(seg, [0., 0., 0.]);
        assert_eq!((c.segments, c.dropped_runs, c.omitted_points), (1, 2, 5));
        let e = observed_only(&path(&[1., 0., 1., 0.], true))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the 2 observed stretch(es) are single points"),
            "{e}"
        );
    }
}
