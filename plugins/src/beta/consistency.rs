//! Leave-one-out consistency of key points along the closed loop (METHOD.md §11, tack welds).
//!
//! A tack weld lies in the feature band, so the D_T test cannot see it, but a sector that
//! locks onto it puts its key point 1–3.5 mm off a seam that is smooth at the scale of a few
//! sectors. For each key point, a quadratic in the angle φ around the branch axis is fitted
//! (least squares, per coordinate) to up to `neighbors` surviving key points on each side
//! within `span` of it, leaving the point itself out; its deviation is its distance from that
//! curve at its own φ. The worst point beyond `tolerance` is dropped and the deviations are
//! recomputed, until none exceeds it, so one bad point cannot condemn its good neighbours
//! (and two adjacent bad ones are removed one after the other). A point without at least one
//! neighbour on each side within `span` cannot be judged by the curve (interpolation only,
//! never extrapolation across a gap) and is kept — unless `one_sided` is set: then it is
//! judged against the component-wise median of its (at least two) neighbours on the one side.
//! That is only meaningful when the values vary slowly along the loop, as a key point's offset
//! from the cylinder model does (`SliceKeypoints` judges those): the points at the edge of a
//! data gap are the ones most often wrong (the band thins out, one surface is occluded), and
//! a curve through them has nothing on the far side to hold it. In that mode a point with
//! fewer than two neighbours within `span` (a lone fit, or a pair, inside a gap) is judged
//! against the median of all points.

use std::f64::consts::TAU;

use nalgebra::{Matrix3, Point3, Vector3};

/// Settings of [`leave_one_out`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LooSettings {
    /// Neighbours used on each side.
    pub neighbors: usize,
    /// Largest deviation kept (mm).
    pub tolerance: f64,
    /// Neighbours farther than this in φ are not used (radians).
    pub span: f64,
    /// Judge points with neighbours on one side only against those neighbours' median.
    pub one_sided: bool,
    /// The tolerance used is max(`tolerance`, `median_factor` × the median of all points'
    /// first deviations): a noisier scan scatters its key points more, and a fixed tolerance
    /// would then drop good ones. 0 = `tolerance` as is.
    pub median_factor: f64,
}

/// The outcome of [`leave_one_out`].
#[derive(Debug, Clone, PartialEq)]
pub struct LooResult {
    /// Whether each key point survived.
    pub kept: Vec<bool>,
    /// Each point's deviation when it was last judged (mm); `None` if it never could be.
    pub deviation: Vec<Option<f64>>,
    /// The tolerance applied (see [`LooSettings::median_factor`]).
    pub tolerance: f64,
}

/// Judge key points `points` at angles `phis` (radians, any order, a closed loop).
pub fn leave_one_out(phis: &[f64], points: &[Point3<f64>], s: &LooSettings) -> LooResult {
    let n = points.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| phis[a].total_cmp(&phis[b]));
    let mut alive = vec![true; n];
    let mut deviation = vec![None; n];
    let mut s = *s;
    if s.median_factor > 0.0 {
        // the scale from plain fits (no trimming, which itself depends on the tolerance)
        let plain = LooSettings {
            tolerance: f64::INFINITY,
            ..s
        };
        let mut first: Vec<f64> = (0..n)
            .filter_map(|pos| judge(pos, &order, phis, points, &plain))
            .filter(|d| d.is_finite())
            .collect();
        if let Some(m) = crate::stats::median(&mut first) {
            s.tolerance = s.tolerance.max(s.median_factor * m);
        }
    }
    let s = &s;
    loop {
        let live: Vec<usize> = order.iter().copied().filter(|&i| alive[i]).collect();
        let mut worst: Option<(usize, f64)> = None;
        for (pos, &i) in live.iter().enumerate() {
            let dev = judge(pos, &live, phis, points, s);
            deviation[i] = dev;
            if let Some(d) = dev
                && worst.is_none_or(|(_, w)| d > w)
            {
                worst = Some((i, d));
            }
        }
        match worst {
            Some((i, d)) if d > s.tolerance => alive[i] = false,
            _ => break,
        }
    }
    LooResult {
        kept: alive,
        deviation,
        tolerance: s.tolerance,
    }
}

/// Deviation of `live[pos]` from the quadratic through its neighbours, if it can be judged.
fn judge(
    pos: usize,
    live: &[usize],
    phis: &[f64],
    points: &[Point3<f64>],
    s: &LooSettings,
) -> Option<f64> {
    let m = live.len();
    let i = live[pos];
    if m < 3 {
        return s.one_sided.then_some(f64::INFINITY);
    }
    // the points' median, relative to this one: the reference of a point without neighbours
    let centre = || {
        let rows: Vec<(f64, Vector3<f64>)> =
            live.iter().map(|&j| (0.0, points[j] - points[i])).collect();
        median_vector(&rows)
    };
    let k = s.neighbors.min((m - 1) / 2);
    let mut rows: Vec<(f64, Vector3<f64>)> = Vec::with_capacity(2 * k);
    let (mut before, mut after) = (0, 0);
    for step in 1..=k {
        for (dir, count) in [(-1isize, &mut before), (1, &mut after)] {
            let j = live[(pos as isize + dir * step as isize).rem_euclid(m as isize) as usize];
            let mut dphi = (phis[j] - phis[i]).rem_euclid(TAU);
            if dphi > std::f64::consts::PI {
                dphi -= TAU;
            }
            if dphi.abs() <= s.span && dphi.signum() == dir as f64 {
                rows.push((dphi, points[j] - points[i]));
                *count += 1;
            }
        }
    }
    if before == 0 || after == 0 {
        return one_sided(&rows, s, centre);
    }
    // Trim: a neighbour that is itself off the curve through the others (another tack
    // sector, an unjudged end point) is left out and the fit repeated, as long as both sides
    // keep a neighbour. Each neighbour is judged against a fit without it, so that one outlier
    // cannot hide by pulling the fit (masking).
    while rows.len() > 2 {
        let mut worst: Option<(usize, f64)> = None;
        for j in 0..rows.len() {
            let others: Vec<(f64, Vector3<f64>)> = rows
                .iter()
                .enumerate()
                .filter_map(|(k, r)| (k != j).then_some(*r))
                .collect();
            if let Some(fit) = predict(&others) {
                let res = (rows[j].1 - fit.at(rows[j].0)).norm();
                if worst.is_none_or(|(_, w)| res > w) {
                    worst = Some((j, res));
                }
            }
        }
        let Some((j, res)) = worst else { break };
        if res <= s.tolerance {
            break;
        }
        let side = rows[j].0.signum();
        if rows.iter().filter(|r| r.0.signum() == side).count() == 1 {
            // the only neighbour on that side is itself suspect: judge by the other side
            rows.retain(|r| r.0.signum() != side);
            return one_sided(&rows, s, centre);
        }
        rows.swap_remove(j);
    }
    predict(&rows).map(|fit| fit.at(0.0).norm())
}

/// The one-sided judgement: the larger of the deviations from the median of the (one side's)
/// rows and from `centre`, the median of all points — or from `centre` alone for a point with
/// fewer than two neighbours within `span` (a lone fit, or a pair, inside a gap of a thin band
/// or an occluded crotch). The values vary slowly along the loop, so the median of all is still
/// a fair reference; the side's median alone is not when the edge's key points are bad
/// together (three adjacent fits 2.5 mm off at the edge of a 95° gap were measured on a
/// 3-view R 110 mm scan, each vouching for the others). Dropping a good edge point costs one
/// more bridged sector; keeping a bad one carries its error into the bridge. Without
/// `one_sided`, `None` (not judged, kept).
fn one_sided(
    rows: &[(f64, Vector3<f64>)],
    s: &LooSettings,
    centre: impl FnOnce() -> Vector3<f64>,
) -> Option<f64> {
    if !s.one_sided {
        return None;
    }
    let whole = centre().norm();
    Some(if rows.len() >= 2 {
        median_vector(rows).norm().max(whole)
    } else {
        whole
    })
}

/// Component-wise median of the rows' values.
fn median_vector(rows: &[(f64, Vector3<f64>)]) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    let mut v: Vec<f64> = Vec::with_capacity(rows.len());
    for c in 0..3 {
        v.clear();
        v.extend(rows.iter().map(|r| r.1[c]));
        v.sort_by(f64::total_cmp);
        let m = v.len() / 2;
        out[c] = if v.len() % 2 == 1 {
            v[m]
        } else {
            0.5 * (v[m - 1] + v[m])
        };
    }
    out
}

/// y(φ) = a + bφ + cφ² by least squares from four or more rows; a + bφ from two or three.
struct Fit {
    coef: [Vector3<f64>; 3],
}

impl Fit {
    fn at(&self, x: f64) -> Vector3<f64> {
        self.coef[0] + self.coef[1] * x + self.coef[2] * (x * x)
    }
}

fn predict(rows: &[(f64, Vector3<f64>)]) -> Option<Fit> {
    let terms = if rows.len() >= 4 { 3 } else { 2 };
    if rows.len() < 2 {
        return None;
    }
    let mut ata = Matrix3::<f64>::identity();
    let mut aty = [Vector3::zeros(); 3];
    for r in 0..terms {
        ata[(r, r)] = 0.0;
    }
    for (x, y) in rows {
        let basis = [1.0, *x, x * x];
        for r in 0..terms {
            for c in 0..terms {
                ata[(r, c)] += basis[r] * basis[c];
            }
            aty[r] += y * basis[r];
        }
    }
    let inv = ata.try_inverse()?;
    let coef =
        [0, 1, 2].map(|r| aty[0] * inv[(r, 0)] + aty[1] * inv[(r, 1)] + aty[2] * inv[(r, 2)]);
    Some(Fit { coef })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three neighbours a side within 30°: the settings every test starts from.
    fn loo(tolerance: f64, one_sided: bool, median_factor: f64) -> LooSettings {
        LooSettings {
            neighbors: 3,
            tolerance,
            span: 30f64.to_radians(),
            one_sided,
            median_factor,
        }
    }

    /// The indices `leave_one_out` dropped.
    fn dropped(r: &LooResult) -> Vec<usize> {
        (0..r.kept.len()).filter(|&i| !r.kept[i]).collect()
    }

    fn saddle(phi: f64) -> Point3<f64> {
        Point3::new(
            30.0 * phi.cos(),
            30.0 * phi.sin(),
            50.0 - 4.0 * (2.0 * phi).cos(),
        )
    }

    #[test]
    fn a_smooth_loop_keeps_every_point_and_bumps_are_dropped_one_by_one() {
        let n = 72;
        let phis: Vec<f64> = (0..n).map(|i| TAU * (i as f64 + 0.5) / n as f64).collect();
        let mut pts: Vec<Point3<f64>> = phis.iter().map(|&p| saddle(p)).collect();
        let s = loo(0.3, false, 0.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert!(r.kept.iter().all(|&k| k));
        let worst = r.deviation.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
        assert!(worst < 0.01, "smooth deviation {worst}");
        // a tack weld: two adjacent key points 2 mm and 1.5 mm off, one 1 mm off elsewhere
        pts[10].z += 2.0;
        pts[11].z += 1.5;
        pts[40].x += 1.0;
        let r = leave_one_out(&phis, &pts, &s);
        assert_eq!(dropped(&r), vec![10, 11, 40]);
    }

    #[test]
    fn points_next_to_a_gap_are_not_judged_by_extrapolation() {
        // key points only on half the loop: the two ends have a neighbour on one side only
        let phis: Vec<f64> = (0..36).map(|i| TAU * (i as f64 + 0.5) / 72.0).collect();
        let mut pts: Vec<Point3<f64>> = phis.iter().map(|&p| saddle(p)).collect();
        pts[0].z += 5.0;
        let s = loo(0.3, false, 0.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert!(r.kept[0] && r.deviation[0].is_none());
        assert!(r.kept.iter().all(|&k| k));
    }

    #[test]
    fn one_sided_judging_drops_bad_points_at_the_edge_of_a_gap() {
        // offsets from a model (slowly varying) on half the loop; the three key points at one
        // edge of the gap are 2.5, 1.0 and 0.2 mm off, one at the other edge 0.8 mm
        let phis: Vec<f64> = (0..36).map(|i| TAU * (i as f64 + 0.5) / 72.0).collect();
        let mut pts: Vec<Point3<f64>> = phis
            .iter()
            .map(|&p| Point3::new(0.05 * p.cos(), 0.03 * p.sin(), 0.0))
            .collect();
        pts[0].x += 2.5;
        pts[1].y -= 1.0;
        pts[2].x += 0.2;
        pts[35].y += 0.8;
        let mut s = loo(0.3, true, 0.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert_eq!(dropped(&r), vec![0, 1, 35]);
        assert!(r.deviation[2].is_some_and(|d| d < 0.3));
        // without it the gap's edges cannot be judged and the worst survive
        s.one_sided = false;
        let r = leave_one_out(&phis, &pts, &s);
        assert!(r.kept[0] && r.kept[35]);
    }

    #[test]
    fn a_run_of_bad_points_at_a_gap_edge_cannot_vouch_for_itself() {
        // offsets near (0.05, 0.02) on half the loop; the last three before the gap agree with
        // each other but sit 2.4–2.6 mm off the rest
        let phis: Vec<f64> = (0..36).map(|i| TAU * (i as f64 + 0.5) / 72.0).collect();
        let mut pts: Vec<Point3<f64>> = phis
            .iter()
            .map(|&p| Point3::new(0.05 + 0.01 * p.cos(), 0.02, 0.0))
            .collect();
        for (k, off) in [(33, 2.4), (34, 2.5), (35, 2.6)] {
            pts[k].x += off;
        }
        let s = loo(0.3, true, 4.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert_eq!(dropped(&r), vec![33, 34, 35]);
    }

    #[test]
    fn lone_points_and_pairs_inside_a_gap_are_judged_against_the_median() {
        // half the loop of offsets near (0.05, 0.02); inside the gap two pairs 5° apart, each
        // pair self-consistent: one 0.5 mm off the others, one on them
        let mut phis: Vec<f64> = (0..36).map(|i| TAU * (i as f64 + 0.5) / 72.0).collect();
        let mut pts: Vec<Point3<f64>> = phis
            .iter()
            .map(|&p| Point3::new(0.05 + 0.01 * p.cos(), 0.02, 0.0))
            .collect();
        for (deg, off) in [(240.0, 0.5), (245.0, 0.5), (300.0, 0.0), (305.0, 0.0)] {
            phis.push(f64::to_radians(deg));
            pts.push(Point3::new(0.05 + off, 0.02 + 0.3 * off, 0.0));
        }
        let s = loo(0.3, true, 4.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert_eq!(dropped(&r), vec![36, 37]);
        assert!(r.deviation[38].is_some_and(|d| d < 0.05));
        // the scatter is tiny: the tolerance stays at its floor
        assert_eq!(r.tolerance, 0.3);
    }

    #[test]
    fn the_tolerance_rises_with_the_scatter_of_a_noisy_loop() {
        // a full loop of offsets with ±0.25 mm uniform noise per component (σ ≈ 0.14 mm), one
        // key point 1.5 mm off
        use seamflow_core::rng::Random;
        let mut g = seamflow_core::rng::SplitMix64(5);
        let mut noise = || (g.uniform() - 0.5) * 0.5;
        let phis: Vec<f64> = (0..72).map(|i| TAU * (i as f64 + 0.5) / 72.0).collect();
        let mut pts: Vec<Point3<f64>> = (0..72)
            .map(|_| Point3::new(noise(), noise(), 0.0))
            .collect();
        pts[20].x += 1.5;
        let mut s = loo(0.2, true, 4.0);
        let r = leave_one_out(&phis, &pts, &s);
        assert!(r.tolerance > 0.5, "{}", r.tolerance);
        assert_eq!(dropped(&r), vec![20]);
        // a fixed 0.2 mm would throw away a good part of the noisy loop
        s.median_factor = 0.0;
        let r = leave_one_out(&phis, &pts, &s);
        assert!(r.kept.iter().filter(|&&k| !k).count() > 10);
    }
}
