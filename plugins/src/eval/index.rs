//! Exact nearest point on a polyline, through a kd-tree.
//!
//! The polyline's segments are subdivided into pieces no longer than `h` and the piece ends go
//! into a kd-tree (f64: evaluation must not lose precision to f32). For a query `q` with
//! nearest piece end at distance `d`, the true nearest curve point `c*` is at most `d` away and
//! lies on a piece one of whose ends is within `h/2` of it, so that end is within `d + h/2` of
//! `q`: projecting `q` onto every segment owning a piece end inside that radius finds `c*`
//! exactly (point-to-segment projection, closed polylines wrap).
//!
//! A curve with a `segment` attribute (an "observed only" seam: the stretches measured on
//! both surfaces, [`seamflow_core::value::attributes::SEGMENT`]) is several open polylines:
//! the step from one segment's last point to the next one's first is a gap, not part of the
//! curve — it has no length, holds no samples and is never the nearest point. Such a curve is
//! a closed loop only when it is one segment.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;
use seamflow_core::value::Polyline;
use seamflow_core::value::attributes::{SEGMENT, segment_ranges};

/// The nearest curve point to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub point: Point3<f64>,
    pub distance: f64,
    /// Segment index and position along it (`0..=1`).
    pub segment: usize,
    pub t: f64,
}

/// A polyline prepared for nearest-point queries and arc-length sampling.
pub struct CurveIndex {
    pts: Vec<Point3<f64>>,
    /// The input polyline's index of each kept point.
    orig: Vec<usize>,
    /// `gap[i]`: segment `i` (from point `i` to the next) joins two curve segments, so it
    /// is not part of the curve.
    gap: Vec<bool>,
    /// The curve segments (runs of points) as half-open ranges of kept points.
    runs: Vec<std::ops::Range<usize>>,
    closed: bool,
    /// Arc length at the start of each segment, and the total at the end.
    cum: Vec<f64>,
    tree: ImmutableKdTree<f64, 3>,
    /// For each piece end: the segment it lies in, or (`vertex`) the vertex it is.
    owner: Vec<u32>,
    vertex: Vec<bool>,
    half: f64,
}

impl std::fmt::Debug for CurveIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CurveIndex")
            .field("points", &self.pts.len())
            .field("closed", &self.closed)
            .field("length", &self.length())
            .field("pieces", &self.owner.len())
            .finish()
    }
}

/// Dense samples of a curve ([`CurveIndex::dense`]).
#[derive(Debug, Clone)]
pub struct Dense {
    /// Piece ends (every vertex included) with their arc-length positions.
    pub ends: Vec<(f64, Point3<f64>)>,
    /// Piece midpoints with the pieces' lengths.
    pub mids: Vec<(Point3<f64>, f64)>,
}

/// Most piece ends in one index (memory bound: ~60 bytes each).
const MAX_PIECES: f64 = 4.0e6;

/// The points of `poly` without consecutive duplicates inside a curve segment, with their
/// input indices, and the curve segments as ranges of them.
type Kept = (Vec<Point3<f64>>, Vec<usize>, Vec<std::ops::Range<usize>>);

fn kept_points(poly: &Polyline) -> Result<Kept, String> {
    let ranges = match poly.attrs.scalars(SEGMENT) {
        Some(v) if v.len() != poly.points.len() => {
            return Err(format!(
                "{} points but {} `{SEGMENT}` values",
                poly.points.len(),
                v.len()
            ));
        }
        Some(v) if !v.is_empty() => segment_ranges(v)?,
        // one segment: the whole polyline (a Vec of one range, not the range's indices)
        _ => std::iter::once(0..poly.points.len()).collect(),
    };
    let mut pts: Vec<Point3<f64>> = Vec::with_capacity(poly.points.len());
    let mut orig = Vec::with_capacity(poly.points.len());
    let mut runs = Vec::with_capacity(ranges.len());
    for (k, r) in ranges.iter().enumerate() {
        let start = pts.len();
        for i in r.clone() {
            if pts.len() == start || pts.last() != Some(&poly.points[i]) {
                pts.push(poly.points[i]);
                orig.push(i);
            }
        }
        if pts.len() - start < 2 && ranges.len() > 1 {
            return Err(format!(
                "{SEGMENT} {k} (points {}..{}) needs at least 2 distinct points, has {}",
                r.start,
                r.end,
                pts.len() - start
            ));
        }
        runs.push(start..pts.len());
    }
    Ok((pts, orig, runs))
}

impl CurveIndex {
    /// Index `poly`. Consecutive duplicate points (and a closed polyline's repeated first
    /// point) are dropped; needs two distinct finite points, and as many in each segment
    /// of a curve with a `segment` attribute (module doc).
    pub fn new(poly: &Polyline) -> Result<Self, String> {
        if let Some(i) = poly
            .points
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(format!("point {i} is not finite ({:?})", poly.points[i]));
        }
        let (mut pts, mut orig, mut runs) = kept_points(poly)?;
        if poly.closed && runs.len() > 1 {
            return Err(format!(
                "a closed curve is one piece, but this one has {} segments (attribute \
                 `{SEGMENT}`)",
                runs.len()
            ));
        }
        while poly.closed && pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
            orig.pop();
            runs[0].end -= 1;
        }
        if pts.len() < 2 {
            return Err(format!(
                "needs at least 2 distinct points, has {}",
                pts.len()
            ));
        }
        let closed = poly.closed && pts.len() > 2;
        let n = pts.len();
        let nseg = if closed { n } else { n - 1 };
        let mut gap = vec![false; nseg];
        for r in &runs[..runs.len() - 1] {
            gap[r.end - 1] = true;
        }
        let seg_len = |i: usize| {
            if gap[i] {
                0.0
            } else {
                (pts[(i + 1) % n] - pts[i]).norm()
            }
        };
        let mut cum = Vec::with_capacity(nseg + 1);
        let mut acc = 0.0;
        let mut lens: Vec<f64> = Vec::with_capacity(nseg);
        for i in 0..nseg {
            cum.push(acc);
            let l = seg_len(i);
            lens.push(l);
            acc += l;
        }
        cum.push(acc);
        let mut sorted: Vec<f64> = (0..nseg).filter(|&i| !gap[i]).map(|i| lens[i]).collect();
        sorted.sort_by(f64::total_cmp);
        let h = sorted[sorted.len() / 2].max(acc / MAX_PIECES);

        let mut coords: Vec<[f64; 3]> = Vec::new();
        let mut owner = Vec::new();
        let mut vertex = Vec::new();
        let mut half: f64 = 0.0;
        for (i, &l) in lens.iter().enumerate() {
            if gap[i] {
                // the last point of a curve segment, which the gap would have started with
                coords.push([pts[i].x, pts[i].y, pts[i].z]);
                owner.push(i as u32);
                vertex.push(true);
                continue;
            }
            let k = (l / h).ceil().max(1.0) as usize;
            half = half.max(0.5 * l / k as f64);
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            for j in 0..k {
                let p = a + (b - a) * (j as f64 / k as f64);
                coords.push([p.x, p.y, p.z]);
                owner.push(i as u32);
                vertex.push(j == 0);
            }
        }
        if !closed {
            let p = pts[n - 1];
            coords.push([p.x, p.y, p.z]);
            owner.push((n - 1) as u32);
            vertex.push(true);
        }
        let tree = ImmutableKdTree::new_from_slice(&coords)
            .map_err(|e| format!("cannot build the kd-tree: {e:?}"))?;
        Ok(Self {
            pts,
            orig,
            gap,
            runs,
            closed,
            cum,
            tree,
            owner,
            vertex,
            half,
        })
    }

    pub fn closed(&self) -> bool {
        self.closed
    }

    pub fn length(&self) -> f64 {
        self.cum[self.cum.len() - 1]
    }

    pub fn segments(&self) -> usize {
        self.cum.len() - 1
    }

    fn seg(&self, i: usize) -> (Point3<f64>, Point3<f64>) {
        let n = self.pts.len();
        (self.pts[i], self.pts[(i + 1) % n])
    }

    /// Segment `i`'s point nearest to `q`.
    fn project(&self, i: usize, q: &Point3<f64>) -> Hit {
        let (a, b) = self.seg(i);
        let ab = b - a;
        let l2 = ab.norm_squared();
        let t = if l2 > 0.0 {
            ((q - a).dot(&ab) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let point = a + ab * t;
        Hit {
            point,
            distance: (q - point).norm(),
            segment: i,
            t,
        }
    }

    /// The exact nearest point of the polyline to `q`; `scratch` is reused between calls.
    pub fn nearest(&self, q: &Point3<f64>, scratch: &mut Vec<u32>) -> Hit {
        let qa = [q.x, q.y, q.z];
        let first = self
            .tree
            .query(&qa)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let d = first.distance.sqrt();
        let r = (d + self.half) * (1.0 + 1e-12) + 1e-12;
        let nseg = self.segments();
        scratch.clear();
        self.tree
            .query(&qa)
            .within::<SquaredEuclidean<f64>>(r * r)
            .unsorted()
            .visit(|hit| {
                let k = hit.item as usize;
                let o = self.owner[k] as usize;
                if self.vertex[k] {
                    // the curve segments meeting at this vertex (not a gap)
                    let before = if o > 0 {
                        Some(o - 1)
                    } else {
                        self.closed.then_some(nseg - 1)
                    };
                    for s in [(o < nseg).then_some(o), before].into_iter().flatten() {
                        if !self.gap[s] {
                            scratch.push(s as u32);
                        }
                    }
                } else {
                    scratch.push(o as u32);
                }
            });
        scratch.sort_unstable();
        scratch.dedup();
        // the nearest piece end is inside the radius, so the candidates are never empty
        let mut best = Hit {
            point: *q,
            distance: f64::INFINITY,
            segment: 0,
            t: 0.0,
        };
        for &s in scratch.iter() {
            let h = self.project(s as usize, q);
            if h.distance < best.distance {
                best = h;
            }
        }
        best
    }

    /// The input polyline's indices of the two ends of segment `i`.
    pub fn segment_ends(&self, i: usize) -> (usize, usize) {
        (self.orig[i], self.orig[(i + 1) % self.pts.len()])
    }

    /// The curve segments (module doc): one for a curve without a `segment` attribute.
    pub fn runs(&self) -> usize {
        self.runs.len()
    }

    /// The curve segment that segment `i` belongs to (a gap: the one it leaves).
    pub fn run_of(&self, i: usize) -> usize {
        self.runs
            .partition_point(|r| r.end <= i)
            .min(self.runs.len() - 1)
    }

    /// Curve segment `k`'s points (duplicates dropped) and length.
    pub fn run_points(&self, k: usize) -> usize {
        self.runs[k].len()
    }

    pub fn run_length(&self, k: usize) -> f64 {
        let r = &self.runs[k];
        let last = if self.closed { r.end } else { r.end - 1 };
        self.cum[last] - self.cum[r.start]
    }

    /// The segment holding arc length `s` (clamped; wrapped when closed).
    pub fn segment_at(&self, s: f64) -> usize {
        let total = self.length();
        let s = if self.closed {
            s.rem_euclid(total)
        } else {
            s.clamp(0.0, total)
        };
        self.cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.segments())
            - 1
    }

    /// The point at arc length `s` from the start (clamped; wrapped when closed).
    pub fn point_at(&self, s: f64) -> Point3<f64> {
        let total = self.length();
        let s = if self.closed {
            s.rem_euclid(total)
        } else {
            s.clamp(0.0, total)
        };
        let i = self
            .cum
            .partition_point(|&c| c <= s)
            .clamp(1, self.segments())
            - 1;
        let (a, b) = self.seg(i);
        let l = self.cum[i + 1] - self.cum[i];
        let t = if l > 0.0 {
            ((s - self.cum[i]) / l).clamp(0.0, 1.0)
        } else {
            0.0
        };
        a + (b - a) * t
    }

    /// Dense samples every `step` or less: each segment cut into `ceil(len / step)` equal
    /// pieces. Returns the piece ends (every vertex included) with their arc-length positions,
    /// and the piece midpoints with their lengths (weights summing to the length).
    pub fn dense(&self, step: f64) -> Dense {
        let mut ends = Vec::new();
        let mut mids = Vec::new();
        for i in 0..self.segments() {
            let (a, b) = self.seg(i);
            if self.gap[i] {
                ends.push((self.cum[i], a)); // the last point of a curve segment
                continue;
            }
            let l = self.cum[i + 1] - self.cum[i];
            let k = (l / step).ceil().max(1.0) as usize;
            let w = l / k as f64;
            for j in 0..k {
                let t = j as f64 / k as f64;
                ends.push((self.cum[i] + l * t, a + (b - a) * t));
                mids.push((a + (b - a) * ((j as f64 + 0.5) / k as f64), w));
            }
        }
        if !self.closed {
            ends.push((self.length(), self.pts[self.pts.len() - 1]));
        }
        Dense { ends, mids }
    }
}

#[cfg(test)]
mod tests {
    use seamflow_core::rng::{Random, SplitMix64};

    use super::*;

    /// Brute force over every segment.
    fn brute(idx: &CurveIndex, q: &Point3<f64>) -> f64 {
        (0..idx.segments())
            .map(|i| idx.project(i, q).distance)
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn nearest_is_exact_not_vertex_nearest() {
        // long segments between sparse vertices: vertex-nearest would be far off
        let poly = Polyline::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(100.0, 0.0, 0.0),
                Point3::new(100.0, 0.5, 0.0),
                Point3::new(101.0, 50.0, 3.0),
                Point3::new(0.0, 60.0, 0.0),
            ],
            true,
        );
        let idx = CurveIndex::new(&poly).unwrap();
        let mut buf = Vec::new();
        let h = idx.nearest(&Point3::new(50.0, 0.3, 0.0), &mut buf);
        assert!((h.distance - 0.3).abs() < 1e-12);
        assert_eq!(h.segment, 0);
        // closing segment (4 -> 0) found
        let h = idx.nearest(&Point3::new(-0.2, 30.0, 0.0), &mut buf);
        assert_eq!(h.segment, 4);
        let mut g = SplitMix64(12345);
        for _ in 0..2000 {
            let mut r = || g.uniform();
            let q = Point3::new(r() * 140.0 - 20.0, r() * 90.0 - 15.0, r() * 20.0 - 10.0);
            let h = idx.nearest(&q, &mut buf);
            assert!((h.distance - brute(&idx, &q)).abs() < 1e-12, "{q}");
            assert!(((h.point - q).norm() - h.distance).abs() < 1e-12);
        }
    }

    #[test]
    fn open_polyline_does_not_wrap_and_samples_cover_it() {
        let poly = Polyline::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(10.0, 0.0, 0.0),
                Point3::new(10.0, 10.0, 0.0),
            ],
            false,
        );
        let idx = CurveIndex::new(&poly).unwrap();
        let mut buf = Vec::new();
        // near the would-be closing segment, but it does not exist
        let h = idx.nearest(&Point3::new(4.0, 5.0, 0.0), &mut buf);
        assert!((h.distance - 5.0).abs() < 1e-12);
        assert_eq!(idx.length(), 20.0);
        assert_eq!(idx.point_at(15.0), Point3::new(10.0, 5.0, 0.0));
        let Dense { ends, mids } = idx.dense(0.3);
        assert_eq!(ends.len(), 2 * 34 + 1);
        assert!((mids.iter().map(|m| m.1).sum::<f64>() - 20.0).abs() < 1e-12);
        assert_eq!(ends.last().unwrap().1, Point3::new(10.0, 10.0, 0.0));
    }

    #[test]
    fn degenerate_polylines_are_refused() {
        let one = Polyline::new(vec![Point3::origin(), Point3::origin()], false);
        assert!(CurveIndex::new(&one).is_err());
        let nan = Polyline::new(
            vec![Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0)],
            false,
        );
        assert!(CurveIndex::new(&nan).unwrap_err().contains("point 1"));
    }
}
