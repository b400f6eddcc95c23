//! `PlatePairFit`: the plates of a fillet (T), corner or lap joint and the line where they
//! meet (issue 11, item 2).
//!
//! 1. Planes: up to `max_planes` normal-consistent RANSAC planes ([`super::planes`]), largest
//!    first: the plates' faces, a table, clamp faces.
//! 2. Sides: each plane's outward normal is the side its inliers' normals point to. The
//!    normals must be oriented (toward the sensor: `PcaNormals(orient: "viewpoint")` with the
//!    sensor position, or the scanner's own normals with `orient: "input"`); a plane whose
//!    inliers split (unoriented normals) takes no part.
//! 3. Pairs: two planes at `min_angle`–`max_angle` (between their normals) whose data come to
//!    their intersection line from the outward side of the other — the inside of a joint, a
//!    **concave** corner, where a fillet is welded. A convex edge (the top of a web, the end of
//!    a plate) has each plane's data on the inward side of the other and is not a seam. Each
//!    plane must reach the line (its nearest points within `max_gap`) and stand `min_leg` off
//!    it, over at least `min_length` of line where both have data.
//! 4. The seams found, ranked by (common length × shorter leg); `seam` picks one (0 = the
//!    best). A corner on a support plane (a table or fixture plate with all the data on its
//!    outward side: the part rests on it, e.g. a plate's end on the table) is no weld and is
//!    left out unless `support` is set (then ranked last) — so that a view that misses the
//!    joint fails instead of returning the table's corner. Its planes are the `main` (the one with more points: the base) and the `branch`
//!    surfaces, and the model seam is the line over the common length — open, its ends where
//!    the data of either plate end, every point unobserved until `SeamRefine` measures it.

use std::sync::Arc;

use nalgebra::{Matrix3, Point3, Unit, Vector3};
use seamflow_core::spacing::{Length, median_spacing};
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::value::attributes::OBSERVED;
use seamflow_core::value::{Metrics, Plane, Polyline, PortType, Primitive, Value};
use seamflow_core::{PointCloud, stage_params};

use super::pipes::SurfacePair;
use super::planes::{PlaneCandidate, PlaneSearch, find_planes};

/// A plane's inliers must agree on a side this clearly (fraction of their normals).
const ORIENTED: f64 = 0.8;
/// Of a plane's points nearest the line, at least this fraction lie on the other plane's
/// outward side (a concave corner; a convex edge has none there). Not more: the far side of
/// a thin web or the inside of an open tube is often in view as well.
const CONCAVE: f64 = 0.3;
/// RANSAC draws short of a plane before the search stops: a scene's small faces (a web
/// seen at a grazing angle) come after the clutter.
const PLANE_MISSES: usize = 6;
/// A plane takes its bowed margin up to this many `plane_distance`s (real plates are not
/// flat to 2 mm over 300 mm and came back as parallel fragments).
const PLANE_ABSORB: f64 = 2.0;
/// A plane with fewer than this fraction of the points on its inward side is a support.
const SUPPORT_BELOW: f64 = 0.01;
/// `max_gap = auto`: this many point spacings, and at least [`AUTO_GAP_FLOOR`] mm.
const AUTO_GAP_SPACINGS: f64 = 6.0;
const AUTO_GAP_FLOOR: f64 = 10.0;
/// A plate bends over at least this many of its widths ([`curved`]): a strip of a pipe of
/// radius R inside a 2 mm band bends over 1.9 (R 57 mm) to 7.9 (R 1 m) widths; a plate
/// bowed 2 mm over 300 mm over 19.
const FLAT_RADII: f64 = 5.0;
/// ... unless its sagitta is within this many RMSE of the plane (noise, not bending).
const FLAT_SAG_RMSE: f64 = 1.5;

/// One concave pair of planes: a seam candidate.
#[derive(Debug, Clone)]
pub struct PlateSeam {
    /// Indices into the planes found (main first).
    pub planes: [usize; 2],
    pub surfaces: SurfacePair,
    /// A point of the line and its unit direction (n_main × n_branch).
    pub origin: Point3<f64>,
    pub direction: Vector3<f64>,
    /// The common length: line parameters where both plates have data (mm from `origin`).
    pub span: [f64; 2],
    /// How far each plate stands off the line (mm, 95th percentile).
    pub legs: [f64; 2],
    /// Median distance of each plate's nearest points from the line (mm).
    pub reach: [f64; 2],
    /// Angle between the outward normals (deg): 90 for a square tee.
    pub angle_deg: f64,
    /// The outward normals of the main and the branch plate.
    pub normals: [Vector3<f64>; 2],
    /// One of the planes is the support (everything lies on its outward side: a table, or
    /// a fixture plate): a part resting on it, not a weld, unless nothing else is found.
    pub on_support: bool,
}

impl PlateSeam {
    pub fn length(&self) -> f64 {
        self.span[1] - self.span[0]
    }
    fn score(&self) -> f64 {
        self.length() * self.legs[0].min(self.legs[1])
    }
    /// Ranking: seams off the support first, then by score.
    fn rank(&self, other: &Self) -> std::cmp::Ordering {
        self.on_support
            .cmp(&other.on_support)
            .then(other.score().total_cmp(&self.score()))
    }
}

/// The result of [`fit_plate_pair`].
#[derive(Debug, Clone)]
pub struct PlatePairResult {
    /// Every seam found, best first.
    pub seams: Vec<PlateSeam>,
    pub planes: Vec<PlaneCandidate>,
    /// Planes left out because their normals did not agree on a side.
    pub unoriented: usize,
    /// Why each rejected pair was rejected (for the error when none is left).
    pub rejected: Vec<String>,
}

/// Why no plate joint was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlatePairError {
    #[error("the cloud has no normals: PlatePairFit needs them (add a normals stage before it)")]
    NoNormals,
    #[error("{found} plane(s) of {need} or more points found: a plate joint needs two")]
    TooFewPlanes { found: usize, need: usize },
    #[error(
        "the normals are not oriented: on {unoriented} of {planes} planes they point both ways \
         (orient them toward the sensor: PcaNormals(orient: \"viewpoint\", viewpoint: [x, y, \
         z]) with the sensor position in the scan's frame, or orient: \"input\" to keep the \
         scanner's normals)"
    )]
    Unoriented { unoriented: usize, planes: usize },
    #[error(
        "no two of the {planes} planes meet in a concave corner (a fillet, corner or lap \
         joint): {why}"
    )]
    NoJoint { planes: usize, why: String },
    #[error("`seam` = {asked}, but {found} seam(s) were found (0 is the first)")]
    NoSuchSeam { asked: usize, found: usize },
}

/// Options of [`fit_plate_pair`] (lengths in mm).
#[derive(Debug, Clone, PartialEq)]
pub struct PlatePairOptions {
    pub search: PlaneSearch,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub max_gap: f64,
    pub min_leg: f64,
    pub min_length: f64,
    /// Keep the corners on a support plane (module doc, step 4).
    pub allow_support: bool,
}

/// A plane with its outward sign applied.
struct Side<'a> {
    normal: Vector3<f64>,
    offset: f64,
    plane: &'a PlaneCandidate,
}

impl Side<'_> {
    fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

/// Step 2: the outward sign of `pl` from its inliers' normals, `None` when they split.
fn orient<'a>(pl: &'a PlaneCandidate, normals: &[Vector3<f32>]) -> Option<Side<'a>> {
    let pos = pl
        .inliers
        .iter()
        .filter(|&&i| normals[i as usize].cast::<f64>().dot(&pl.normal) > 0.0)
        .count() as f64
        / pl.inliers.len().max(1) as f64;
    let sign = if pos >= ORIENTED {
        1.0
    } else if pos <= 1.0 - ORIENTED {
        -1.0
    } else {
        return None;
    };
    Some(Side {
        normal: pl.normal * sign,
        offset: pl.offset * sign,
        plane: pl,
    })
}

/// Per-plane measures along a candidate line.
struct Leg {
    reach: f64,
    concave: f64,
    /// Line parameters of the data near the line, the connected run around their median.
    span: [f64; 2],
}

/// How plane `a`'s data sit relative to the line (`o`, `d`) and the other plane `b`.
fn leg(
    a: &Side,
    b: &Side,
    pts: &[Point3<f32>],
    o: &Point3<f64>,
    d: &Vector3<f64>,
    band: f64,
) -> Leg {
    let mut near: Vec<(f64, f64, f64)> = a
        .plane
        .inliers
        .iter()
        .map(|&i| {
            let q = pts[i as usize].cast::<f64>();
            let w = q - o;
            let t = w.dot(d);
            ((w - d * t).norm(), t, b.distance(&q))
        })
        .collect();
    let k = (near.len() / 50).max(20).min(near.len());
    near.select_nth_unstable_by(k - 1, |x, y| x.0.total_cmp(&y.0));
    let concave = near[..k].iter().filter(|x| x.2 > 0.0).count() as f64 / k as f64;
    // how close the data on the joint's side come (the far side of a thin web, or the
    // inside of an open tube, may be in view too)
    let mut open: Vec<f64> = near.iter().filter(|x| x.2 > 0.0).map(|x| x.0).collect();
    let reach = if open.is_empty() {
        f64::INFINITY
    } else {
        let m = (open.len() / 50).max(20).min(open.len());
        open.select_nth_unstable_by(m - 1, f64::total_cmp);
        crate::stats::median(&mut open[..m]).unwrap_or(f64::INFINITY)
    };
    let mut ts: Vec<f64> = near
        .iter()
        .filter(|x| x.0 <= reach + band && x.2 > 0.0)
        .map(|x| x.1)
        .collect();
    ts.sort_unstable_by(f64::total_cmp);
    Leg {
        reach,
        concave,
        span: connected_span(&ts, band),
    }
}

/// The extent of the sorted line parameters `ts` around their median, cut at the first gap
/// wider than `gap`: where the plate's data end (a far-away coplanar patch stays out).
fn connected_span(ts: &[f64], gap: f64) -> [f64; 2] {
    if ts.is_empty() {
        return [0.0, 0.0];
    }
    let mid = ts.len() / 2;
    let mut lo = mid;
    while lo > 0 && ts[lo] - ts[lo - 1] <= gap {
        lo -= 1;
    }
    let mut hi = mid;
    while hi + 1 < ts.len() && ts[hi + 1] - ts[hi] <= gap {
        hi += 1;
    }
    [ts[lo], ts[hi]]
}

/// How far plane `a`'s data stand off the line within the common span (95th percentile of
/// the in-plane distance on the joint's side).
fn leg_length(
    a: &Side,
    b: &Side,
    pts: &[Point3<f32>],
    o: &Point3<f64>,
    d: &Vector3<f64>,
    span: [f64; 2],
) -> f64 {
    // the in-plane direction away from the line, toward b's outward side
    let u = b.normal - a.normal * b.normal.dot(&a.normal);
    let Some(u) = u.try_normalize(1e-9) else {
        return 0.0;
    };
    let mut s: Vec<f64> = a
        .plane
        .inliers
        .iter()
        .filter_map(|&i| {
            let w = pts[i as usize].cast::<f64>() - o;
            let t = w.dot(d);
            let s = w.dot(&u);
            (t >= span[0] && t <= span[1] && s > 0.0).then_some(s)
        })
        .collect();
    if s.is_empty() {
        return 0.0;
    }
    let k = ((s.len() - 1) as f64 * 0.95).round() as usize;
    *s.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The line where two (non-parallel) planes meet: its point nearest `near`, and direction.
fn line(a: &Side, b: &Side, near: &Point3<f64>) -> Option<(Point3<f64>, Vector3<f64>)> {
    let d = a.normal.cross(&b.normal).try_normalize(1e-9)?;
    let m = Matrix3::from_rows(&[a.normal.transpose(), b.normal.transpose(), d.transpose()]);
    let rhs = Vector3::new(-a.offset, -b.offset, d.dot(&near.coords));
    let x = m.lu().solve(&rhs)?;
    Some((Point3::from(x), d))
}

/// Least-squares plane through the normal-consistent inliers alone: RANSAC's own fit also
/// took the points of the other plate within its band, which tilts it toward the corner.
fn refit(pl: &mut PlaneCandidate, pts: &[Point3<f32>]) {
    let c = centroid(pts, &pl.inliers);
    let mut cov = Matrix3::zeros();
    for &i in &pl.inliers {
        let d = pts[i as usize].cast::<f64>() - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut n: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    if !n.iter().all(|x| x.is_finite()) || n.norm() < 0.5 {
        return;
    }
    if n.dot(&pl.normal) < 0.0 {
        n = -n;
    }
    pl.normal = n.normalize();
    pl.offset = -pl.normal.dot(&c.coords);
    let ss: f64 = pl
        .inliers
        .iter()
        .map(|&i| pl.distance(&pts[i as usize].cast::<f64>()).powi(2))
        .sum();
    pl.rmse = (ss / pl.inliers.len().max(1) as f64).sqrt();
}

/// How a fitted plane's data bend: the radius of curvature across the plane (mm) in its most
/// curved direction, the data's width in that direction (mm), and the sagitta that curvature
/// makes over that width (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bend {
    pub(crate) radius: f64,
    pub(crate) width: f64,
    pub(crate) sag: f64,
}

/// The [`Bend`] of a plane's inliers: their heights over the plane fitted by a quadric
/// `w = a + b u + c v + d u² + e u v + f v²` in plane coordinates; the largest principal
/// curvature is that of the Hessian `[[2d, e], [e, 2f]]`. A flat strip of a pipe passes
/// RANSAC's band as a plane and bends like the pipe (radius R over a width 2√(2 R band)); a
/// plate, even a bowed one, bends over many times its width.
fn bend(pl: &PlaneCandidate, pts: &[Point3<f32>]) -> Option<Bend> {
    if pl.inliers.len() < 12 {
        return None;
    }
    let c = centroid(pts, &pl.inliers);
    let n = pl.normal;
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u_ax = n.cross(&helper).normalize();
    let v_ax = n.cross(&u_ax);
    let mut ata = nalgebra::Matrix6::<f64>::zeros();
    let mut atb = nalgebra::Vector6::<f64>::zeros();
    let mut uv = Vec::with_capacity(pl.inliers.len());
    for &i in &pl.inliers {
        let d = pts[i as usize].cast::<f64>() - c;
        let (u, v, w) = (d.dot(&u_ax), d.dot(&v_ax), d.dot(&n));
        let row = nalgebra::Vector6::new(1.0, u, v, u * u, u * v, v * v);
        ata += row * row.transpose();
        atb += row * w;
        uv.push((u, v));
    }
    let q = ata.cholesky()?.solve(&atb);
    let h = nalgebra::Matrix2::new(2.0 * q[3], q[4], q[4], 2.0 * q[5]);
    let e = h.symmetric_eigen();
    let k = if e.eigenvalues[0].abs() >= e.eigenvalues[1].abs() {
        0
    } else {
        1
    };
    let kappa = e.eigenvalues[k].abs();
    let dir = e.eigenvectors.column(k).into_owned();
    let mut t: Vec<f64> = uv.iter().map(|&(u, v)| u * dir[0] + v * dir[1]).collect();
    t.sort_by(f64::total_cmp);
    let at = |f: f64| t[((t.len() - 1) as f64 * f).round() as usize];
    let width = at(0.98) - at(0.02);
    (kappa.is_finite() && width.is_finite()).then(|| Bend {
        radius: if kappa > 0.0 {
            1.0 / kappa
        } else {
            f64::INFINITY
        },
        width,
        sag: kappa * width * width / 8.0,
    })
}

/// A plane is a pipe's side, not a plate, when it bends over less than [`FLAT_RADII`] of its
/// width and its sagitta stands out of the noise ([`FLAT_SAG_RMSE`] × its RMSE).
pub(crate) fn curved(pl: &PlaneCandidate, pts: &[Point3<f32>]) -> Option<Bend> {
    bend(pl, pts).filter(|b| b.radius < FLAT_RADII * b.width && b.sag > FLAT_SAG_RMSE * pl.rmse)
}

fn centroid(pts: &[Point3<f32>], idx: &[u32]) -> Point3<f64> {
    let s: Vector3<f64> = idx
        .iter()
        .map(|&i| pts[i as usize].cast::<f64>().coords)
        .sum();
    Point3::from(s / idx.len().max(1) as f64)
}

/// Find the plate joints of `cloud` (module doc for the method).
pub fn fit_plate_pair(
    cloud: &PointCloud,
    opts: &PlatePairOptions,
) -> Result<PlatePairResult, PlatePairError> {
    let nrm = cloud.normals().ok_or(PlatePairError::NoNormals)?;
    let pts = cloud.points();
    let (mut planes, _) = find_planes(cloud, nrm, &opts.search);
    for pl in &mut planes {
        refit(pl, pts);
    }
    if planes.len() < 2 {
        return Err(PlatePairError::TooFewPlanes {
            found: planes.len(),
            need: opts.search.min_inliers,
        });
    }
    let sides: Vec<Option<Side>> = planes.iter().map(|p| orient(p, nrm)).collect();
    let unoriented = sides.iter().filter(|s| s.is_none()).count();
    if sides.iter().filter(|s| s.is_some()).count() < 2 {
        return Err(PlatePairError::Unoriented {
            unoriented,
            planes: planes.len(),
        });
    }
    // a support plane: all but 1 % of the finite points on its outward side
    let finite: Vec<Point3<f64>> = pts
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| p.cast::<f64>())
        .collect();
    let support: Vec<bool> = sides
        .iter()
        .map(|s| {
            s.as_ref().is_some_and(|s| {
                let below = finite
                    .iter()
                    .filter(|p| s.distance(p) < -2.0 * opts.search.distance)
                    .count();
                (below as f64) < SUPPORT_BELOW * finite.len() as f64
            })
        })
        .collect();
    let bent: Vec<Option<Bend>> = planes.iter().map(|p| curved(p, pts)).collect();
    let band = opts.max_gap;
    let mut seams = Vec::new();
    let mut misses: Vec<Miss> = bent
        .iter()
        .enumerate()
        .filter_map(|(k, b)| {
            b.map(|b| {
                Miss::new(
                    Step::Curved,
                    format!(
                        "plane {} is curved (radius {:.0} mm across its {:.0} mm, a {:.1} mm \
                         sag): a pipe's side, not a plate",
                        k + 1,
                        b.radius,
                        b.width,
                        b.sag
                    ),
                )
            })
        })
        .collect();
    for i in 0..planes.len() {
        for j in i + 1..planes.len() {
            let (Some(a), Some(b)) = (&sides[i], &sides[j]) else {
                continue;
            };
            let name = format!("planes {}+{}", i + 1, j + 1);
            if bent[i].is_some() || bent[j].is_some() {
                continue;
            }
            let angle = a.normal.dot(&b.normal).clamp(-1.0, 1.0).acos().to_degrees();
            if angle < opts.min_angle_deg || angle > opts.max_angle_deg {
                misses.push(Miss::angle(&name, angle, opts));
                continue;
            }
            let mid = Point3::from(
                (centroid(pts, &a.plane.inliers).coords + centroid(pts, &b.plane.inliers).coords)
                    / 2.0,
            );
            let Some((o, d)) = line(a, b, &mid) else {
                continue;
            };
            let (la, lb) = (leg(a, b, pts, &o, &d, band), leg(b, a, pts, &o, &d, band));
            if la.concave < CONCAVE || lb.concave < CONCAVE {
                misses.push(Miss::new(
                    Step::Convex,
                    format!(
                        "{name}: a convex edge, not a joint ({:.0} % / {:.0} % of the nearest \
                         points on the other plate's open side)",
                        100.0 * la.concave,
                        100.0 * lb.concave
                    ),
                ));
                continue;
            }
            if la.reach > opts.max_gap || lb.reach > opts.max_gap {
                misses.push(
                    Miss::new(
                        Step::Gap,
                        format!(
                            "{name} ({angle:.0}° apart): the plates stop {:.1} / {:.1} mm short \
                             of their common line (max_gap {:.1} mm)",
                            la.reach, lb.reach, opts.max_gap
                        ),
                    )
                    .off_by(la.reach.max(lb.reach)),
                );
                continue;
            }
            let span = [la.span[0].max(lb.span[0]), la.span[1].min(lb.span[1])];
            if span[1] - span[0] < opts.min_length {
                let shared = span[1] - span[0];
                let step = if shared > 0.0 {
                    Step::Length
                } else {
                    Step::Apart
                };
                misses.push(Miss::new(
                    step,
                    format!(
                        "{name}: they share {:.1} mm of line (min_length {:.1} mm)",
                        (span[1] - span[0]).max(0.0),
                        opts.min_length
                    ),
                ));
                continue;
            }
            let legs = [
                leg_length(a, b, pts, &o, &d, span),
                leg_length(b, a, pts, &o, &d, span),
            ];
            if legs[0].min(legs[1]) < opts.min_leg {
                misses.push(Miss::new(
                    Step::Leg,
                    format!(
                        "{name}: legs of {:.1} and {:.1} mm (min_leg {:.1} mm)",
                        legs[0], legs[1], opts.min_leg
                    ),
                ));
                continue;
            }
            // main = the plate with more points (the base); the line keeps n_main × n_branch
            let swap = b.plane.inliers.len() > a.plane.inliers.len();
            let (m, br, lm, lbr) = if swap { (b, a, lb, la) } else { (a, b, la, lb) };
            let plane = |s: &Side, at: Point3<f64>| {
                Primitive::Plane(Plane {
                    point: at - s.normal * s.distance(&at),
                    normal: Unit::new_normalize(s.normal),
                    rmse: s.plane.rmse,
                    inliers: s.plane.inliers.len(),
                })
            };
            let (o, d, span) = if swap {
                (o, -d, [-span[1], -span[0]])
            } else {
                (o, d, span)
            };
            let legs = if swap { [legs[1], legs[0]] } else { legs };
            let on_support = support[i] || support[j];
            if on_support && !opts.allow_support {
                misses.push(Miss::new(
                    Step::Support,
                    format!(
                        "{name}: a corner on the support plane (everything else lies above it: \
                         a part resting on a table or fixture; set `support: true` if it is the \
                         weld)"
                    ),
                ));
                continue;
            }
            seams.push(PlateSeam {
                planes: if swap { [j, i] } else { [i, j] },
                surfaces: SurfacePair {
                    main: plane(m, o),
                    branch: plane(br, o),
                },
                origin: o,
                direction: d,
                span,
                legs,
                reach: [lm.reach, lbr.reach],
                angle_deg: angle,
                normals: [m.normal, br.normal],
                on_support,
            });
        }
    }
    if seams.is_empty() {
        return Err(PlatePairError::NoJoint {
            planes: planes.len(),
            why: explain(&misses, opts),
        });
    }
    seams.sort_by(|x, y| x.rank(y));
    Ok(PlatePairResult {
        seams,
        planes,
        unoriented,
        rejected: misses.into_iter().map(|m| m.text).collect(),
    })
}

/// How far a pair of planes got through the checks of step 3 before it was refused: a later
/// step is nearer a joint. Its order is the order of the checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Step {
    /// A plane of the pair is curved (checked per plane, before any pair).
    Curved,
    /// Parallel faces (under [`PARALLEL_DEG`]): a plate's two sides, a table and the plate on
    /// it, fragments of one bowed plate. Listed together, never "nearest".
    Parallel,
    Angle,
    Convex,
    /// The plates' data share no stretch of the line at all.
    Apart,
    Gap,
    Length,
    Leg,
    Support,
}

/// Pairs under this angle are parallel faces, not a joint seen at a bad angle.
const PARALLEL_DEG: f64 = 20.0;
/// A pair this near the angle range may be a joint whose plate fitted off its plane.
const NEAR_ANGLE_DEG: f64 = 15.0;

/// Why a plane or a pair is no seam.
#[derive(Debug, Clone)]
struct Miss {
    step: Step,
    /// Within a step, how far from passing (deg or mm; smaller is nearer).
    off: f64,
    text: String,
}

impl Miss {
    fn new(step: Step, text: String) -> Self {
        Miss {
            step,
            off: 0.0,
            text,
        }
    }

    fn off_by(mut self, off: f64) -> Self {
        self.off = off;
        self
    }

    fn angle(name: &str, angle: f64, opts: &PlatePairOptions) -> Self {
        if angle < PARALLEL_DEG {
            return Miss::new(Step::Parallel, format!("{name}: {angle:.0}°"));
        }
        let (bound, off) = if angle < opts.min_angle_deg {
            (
                format!("under min_angle {:.0}°", opts.min_angle_deg),
                opts.min_angle_deg - angle,
            )
        } else {
            (
                format!("over max_angle {:.0}°", opts.max_angle_deg),
                angle - opts.max_angle_deg,
            )
        };
        Miss::new(Step::Angle, format!("{name}: {angle:.0}° apart ({bound})")).off_by(off)
    }
}

/// The reason of [`PlatePairError::NoJoint`]: the pair that came nearest a joint first, with
/// what its refusal means for the scan, then the other refusals, the parallel pairs last in
/// one clause — a user reads the cause and what to change before the list.
fn explain(misses: &[Miss], opts: &PlatePairOptions) -> String {
    if misses.is_empty() {
        return "no two of them are oriented and intersect".to_string();
    }
    // the latest step reached; the first such (largest planes first) on a tie
    let nearest = misses
        .iter()
        .enumerate()
        .filter(|(_, m)| m.step != Step::Parallel)
        .max_by(|(i, a), (j, b)| {
            a.step
                .cmp(&b.step)
                .then(b.off.total_cmp(&a.off))
                .then(j.cmp(i))
        })
        .map(|(k, _)| k);
    let mut parts = Vec::new();
    if let Some(m) = nearest.map(|k| &misses[k]) {
        let what = match m.step {
            Step::Gap => format!(
                ": the corner itself is not in the scan (a shadow, the view's edge, or a plate \
                 seen at a grazing angle whose points stop short of it) — scan with the corner \
                 in view; `max_gap` ({:.1} mm) is how far a plate's data may stop short of the \
                 line",
                opts.max_gap
            ),
            Step::Convex => ". Convex edges where a joint was expected mean normals facing away \
                 from the sensor: orient them toward it (PcaNormals(orient: \"viewpoint\", \
                 viewpoint: [x, y, z]) with the sensor position in the scan's frame, mm)"
                .to_string(),
            Step::Angle if m.off <= NEAR_ANGLE_DEG => ": no pair of plates at a joint's angle — \
                 a plate seen at a grazing angle fits a few degrees off its true plane; \
                 `min_angle` / `max_angle` bound the angle between the plates' normals"
                .to_string(),
            Step::Angle => {
                ": no two plates at a joint's angle (is the joint in the view?)".to_string()
            }
            Step::Curved => ": no flat plate beside the curved faces — a pipe or a rolled part \
                 (graph `pipe_on_plate.ron` or `saddle.ron`), or a bowed plate"
                .to_string(),
            _ => String::new(),
        };
        parts.push(format!("nearest: {}{what}", m.text));
    }
    for (k, m) in misses.iter().enumerate() {
        if Some(k) != nearest && m.step != Step::Parallel {
            parts.push(m.text.clone());
        }
    }
    // a convex edge anywhere, where a joint was expected, most often means normals facing away
    // from the sensor (their eigen-solver signs agree plane by plane): say what to set
    if nearest.is_some_and(|k| misses[k].step != Step::Convex)
        && misses.iter().any(|m| m.step == Step::Convex)
    {
        parts.push(
            "convex edges where a joint was expected mean normals facing away from the sensor: \
             orient them toward it (PcaNormals(orient: \"viewpoint\", viewpoint: [x, y, z]) \
             with the sensor position in the scan's frame, mm)"
                .to_string(),
        );
    }
    let parallel: Vec<&str> = misses
        .iter()
        .filter(|m| m.step == Step::Parallel)
        .map(|m| m.text.as_str())
        .collect();
    if !parallel.is_empty() {
        parts.push(format!(
            "parallel faces (under {PARALLEL_DEG:.0}° apart: a plate's sides, a plate on a \
             table, one bowed plate in pieces): {}",
            parallel.join(", ")
        ));
    }
    parts.join("; ")
}

/// The model seam of `s`: its line over the common span every `step` mm, open, with both
/// outward normals, unobserved.
pub fn plate_seam_line(s: &PlateSeam, step: f64) -> Polyline {
    let n = ((s.length() / step).ceil() as usize).max(1) + 1;
    let points: Vec<Point3<f64>> = (0..n)
        .map(|k| {
            let t = s.span[0] + s.length() * k as f64 / (n - 1) as f64;
            s.origin + s.direction * t
        })
        .collect();
    let [n1, n2] = s.normals;
    let mut line = Polyline::new(points, false).with_normals(vec![n1; n], vec![n2; n]);
    line.attrs.set_scalars(OBSERVED, vec![0.0; n]);
    line
}

stage_params! {
    /// Plate joints (fillet / T, corner, lap): planes by RANSAC, oriented by the normals;
    /// the concave pairs are the seams; `seam` picks one. Outputs its plates as the `main`
    /// (base) and `branch` planes and their line, open where either plate's data end.
    pub struct PlatePairFit {
        /// RANSAC inlier band of the planes.
        plane_distance: f64 = 2.0, unit "mm" range > 0.0,
        /// Largest angle between a point's normal and its plane's.
        normal_tolerance: f64 = 20.0, unit "deg" range > 0.0 and < 90.0,
        /// Most planes looked for (plates, table, clamp faces); at least 2 (a joint has two
        /// plates).
        max_planes: usize = 8, unit "" range >= 2,
        /// Smallest plane, as a fraction of the points.
        min_plane_fraction: f64 = 0.005, unit "" range > 0.0 and < 0.5,
        /// Smallest plane, in points.
        min_plane_points: usize = 100, unit "",
        /// Smallest angle between the plates' normals: 60° is a 120° opening, the widest
        /// usual fillet; flatter creases are plate bends or noise, and their line is
        /// ill-conditioned.
        min_angle: f64 = 60.0, unit "deg" range >= 0.0,
        /// Largest angle between the plates' normals.
        max_angle: f64 = 150.0, unit "deg" range <= 180.0,
        /// Largest distance from the line to each plate's nearest data (the corner the
        /// normals blur, a weld bead, a fit-up gap): mm, or "auto" (6 point spacings, at
        /// least 10 mm).
        max_gap: Length = Length::Auto, unit "mm" range > 0.0,
        /// Each plate stands at least this far off the line.
        min_leg: f64 = 3.0, unit "mm" range > 0.0,
        /// The plates share at least this much line.
        min_length: f64 = 10.0, unit "mm" range > 0.0,
        /// Also weld corners on a support plane (one with all the data on its outward
        /// side): off, a plate's end on the table is not a weld; on for a lone L or T with
        /// nothing below its base in view.
        support: bool = false, unit "",
        /// Which seam (0 = the longest, best supported; the metrics list them all).
        seam: usize = 0, unit "",
        /// Spacing of the model seam's points.
        step: f64 = 0.5, unit "mm" range > 0.0,
        /// PRNG seed (the same seed gives the same fit).
        seed: u64 = 1, unit "",
    }
}

impl PlatePairFit {
    fn options(&self, max_gap: f64, points: usize) -> PlatePairOptions {
        PlatePairOptions {
            search: PlaneSearch {
                distance: self.plane_distance,
                normal_tolerance_deg: self.normal_tolerance,
                max_planes: self.max_planes,
                min_inliers: ((self.min_plane_fraction * points as f64).ceil() as usize)
                    .max(self.min_plane_points),
                seed: self.seed,
                misses: PLANE_MISSES,
                absorb: PLANE_ABSORB,
            },
            min_angle_deg: self.min_angle,
            max_angle_deg: self.max_angle,
            max_gap,
            min_leg: self.min_leg,
            min_length: self.min_length,
            allow_support: self.support,
        }
    }
}

impl Stage for PlatePairFit {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "the plates, with normals oriented toward the sensor",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "surfaces",
                PortType::Surfaces,
                "the two plates of the seam: main (base) and branch planes",
            ),
            PortSpec::new(
                "seam",
                PortType::Polyline,
                "the planes' line where both plates have data (open, unobserved)",
            ),
            PortSpec::cloud("main", "inliers of the main plate"),
            PortSpec::cloud("branch", "inliers of the branch plate"),
            PortSpec::new(
                "metrics",
                PortType::Metrics,
                "seams found, angle, legs, gap, length, plane RMSE",
            ),
        ]
    }
    fn validate(&self) -> Result<(), String> {
        // Beyond the declared ranges: the angle window must not be empty (two parameters).
        if self.min_angle >= self.max_angle {
            return Err(format!(
                "parameter `max_angle`: must be > `min_angle` = {} deg, got {}",
                self.min_angle, self.max_angle
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        let (clean, bad) = cloud.drop_non_finite();
        if bad > 0 {
            ctx.warn(format!("ignored {bad} points with non-finite coordinates"));
        }
        let max_gap = match self.max_gap {
            Length::Mm(v) => v,
            other => {
                let s = median_spacing(clean.points()).ok_or_else(|| StageError::Input {
                    port: "cloud".into(),
                    msg: "`max_gap` = auto: the point spacing cannot be measured".into(),
                })?;
                other
                    .resolve_at_least(AUTO_GAP_SPACINGS, AUTO_GAP_FLOOR, || Some(s))
                    .unwrap_or(s)
            }
        };
        let fit =
            fit_plate_pair(&clean, &self.options(max_gap, clean.len())).map_err(|e| match e {
                PlatePairError::NoNormals | PlatePairError::Unoriented { .. } => {
                    StageError::Input {
                        port: "cloud".into(),
                        msg: e.to_string(),
                    }
                }
                other => StageError::failed(other.to_string()),
            })?;
        let Some(s) = fit.seams.get(self.seam) else {
            return Err(StageError::failed(
                PlatePairError::NoSuchSeam {
                    asked: self.seam,
                    found: fit.seams.len(),
                }
                .to_string(),
            ));
        };
        if fit.seams.len() > 1 {
            let list: Vec<String> = fit
                .seams
                .iter()
                .enumerate()
                .map(|(k, x)| {
                    let on = if x.on_support { ", on the support" } else { "" };
                    format!("{k}: {:.1} mm at {:.0}°{on}", x.length(), x.angle_deg)
                })
                .collect();
            ctx.warn(format!(
                "{} plate seams found ({}); this run follows seam {} (set `seam` for another)",
                fit.seams.len(),
                list.join(", "),
                self.seam
            ));
        }
        if fit.unoriented > 0 {
            ctx.warn(format!(
                "{} plane(s) left out: their normals point both ways",
                fit.unoriented
            ));
        }
        let line = plate_seam_line(s, self.step);
        let mut metrics = Metrics::default();
        for (k, v, u) in [
            ("seams_found", fit.seams.len() as f64, ""),
            ("planes", fit.planes.len() as f64, ""),
            ("angle", s.angle_deg, "deg"),
            ("length", s.length(), "mm"),
            ("main_leg", s.legs[0], "mm"),
            ("branch_leg", s.legs[1], "mm"),
            ("main_gap", s.reach[0], "mm"),
            ("branch_gap", s.reach[1], "mm"),
            ("main_rmse", s.surfaces.main_rmse(), "mm"),
            ("branch_rmse", s.surfaces.branch_rmse(), "mm"),
            ("max_gap", max_gap, "mm"),
        ] {
            metrics.insert(k, v, u);
            ctx.metric(k, v, u);
        }
        let inliers = |k: usize| Value::Cloud(Arc::new(clean.select(&fit.planes[k].inliers)));
        Ok(Outputs::new()
            .with("surfaces", s.surfaces.to_value())
            .with("seam", Value::Polyline(Arc::new(line)))
            .with("main", inliers(s.planes[0]))
            .with("branch", inliers(s.planes[1]))
            .with("metrics", Value::Metrics(Arc::new(metrics))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A base plate (z = 0, x < 0) and a web (x = 0, z > 0) on a 1 mm grid, `len` mm long in
    /// y, normals `sign` × the concave joint's outward ones.
    fn l_joint(len: usize, sign: f32) -> PointCloud {
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for y in 0..=len {
            for x in 1..=60 {
                pts.push(Point3::new(-(x as f32), y as f32, 0.0));
                nrm.push(Vector3::new(0.0, 0.0, sign));
            }
            for z in 1..=40 {
                pts.push(Point3::new(0.0, y as f32, z as f32));
                nrm.push(Vector3::new(-sign, 0.0, 0.0));
            }
        }
        PointCloud::from_points(pts).with_normals(nrm).unwrap()
    }

    fn opts() -> PlatePairOptions {
        // a lone L: its base carries everything, so it is a support plane
        PlatePairOptions {
            allow_support: true,
            ..PlatePairFit::default().options(10.0, 10_000)
        }
    }

    #[test]
    fn a_concave_l_gives_its_line_over_the_common_length() {
        let fit = fit_plate_pair(&l_joint(100, 1.0), &opts()).unwrap();
        assert_eq!(fit.seams.len(), 1);
        let s = &fit.seams[0];
        // the line x = 0, z = 0 along y, from 0 to 100 mm
        let line = plate_seam_line(s, 0.5);
        for p in &line.points {
            assert!(p.x.abs() < 1e-3 && p.z.abs() < 1e-3, "{p}");
        }
        let ys: Vec<f64> = line.points.iter().map(|p| p.y).collect();
        let (lo, hi) = (ys[0].min(ys[ys.len() - 1]), ys[0].max(ys[ys.len() - 1]));
        assert!(lo.abs() < 1e-6 && (hi - 100.0).abs() < 1e-6, "{lo} {hi}");
        assert!((s.angle_deg - 90.0).abs() < 1e-6);
        // main = the base (more points), its outward normal up; legs 60 and 40 mm less 5 %
        assert!(
            (s.normals[0] - Vector3::z()).norm() < 1e-6,
            "{}",
            s.normals[0]
        );
        assert!((s.normals[1] + Vector3::x()).norm() < 1e-6);
        assert!((s.legs[0] - 57.0).abs() <= 1.0 && (s.legs[1] - 38.0).abs() <= 1.0);
        // the base carries everything else: a support plane, refused by default
        assert!(s.on_support);
        let strict = PlatePairFit::default().options(10.0, 10_000);
        let e = fit_plate_pair(&l_joint(100, 1.0), &strict).unwrap_err();
        assert!(e.to_string().contains("support: true"), "{e}");
        assert!(
            line.attrs
                .scalars(OBSERVED)
                .unwrap()
                .iter()
                .all(|&o| o == 0.0)
        );
    }

    #[test]
    fn a_convex_edge_unoriented_normals_and_one_plane_are_refused() {
        // the same points seen from the other side: the outside of a bent plate's edge
        let e = fit_plate_pair(&l_joint(100, -1.0), &opts()).unwrap_err();
        assert!(
            matches!(&e, PlatePairError::NoJoint { why, .. } if why.contains("convex")),
            "{e}"
        );
        // normals of alternating sign: no side can be told
        let c = l_joint(100, 1.0);
        let flipped: Vec<Vector3<f32>> = c
            .normals()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, n)| if i % 2 == 0 { *n } else { -*n })
            .collect();
        let c = PointCloud::from_points(c.points().to_vec())
            .with_normals(flipped)
            .unwrap();
        let e = fit_plate_pair(&c, &opts()).unwrap_err();
        assert!(matches!(e, PlatePairError::Unoriented { .. }), "{e}");
        assert!(e.to_string().contains("viewpoint"));
        // the base alone
        let base: Vec<u32> = (0..c.len() as u32)
            .filter(|&i| c.points()[i as usize].z == 0.0)
            .collect();
        let one = l_joint(100, 1.0).select(&base);
        let e = fit_plate_pair(&one, &opts()).unwrap_err();
        assert!(
            matches!(e, PlatePairError::TooFewPlanes { found: 1, .. }),
            "{e}"
        );
        // no normals
        let bare = PointCloud::from_points(one.points().to_vec());
        assert_eq!(
            fit_plate_pair(&bare, &opts()).unwrap_err(),
            PlatePairError::NoNormals
        );
    }

    #[test]
    fn the_pair_nearest_a_joint_leads_the_reason_and_parallel_faces_come_last() {
        let o = opts();
        let misses = vec![
            Miss::angle("planes 1+2", 1.0, &o),
            Miss::angle("planes 1+3", 48.0, &o),
            Miss::new(Step::Gap, "planes 1+4 (88° apart): the plates stop".into()),
            Miss::new(Step::Gap, "planes 2+4 (87° apart): the plates stop".into()),
            Miss::angle("planes 2+3", 3.0, &o),
        ];
        let why = explain(&misses, &o);
        assert!(
            why.starts_with("nearest: planes 1+4 (88° apart): the plates stop: the corner itself"),
            "{why}"
        );
        let angle = why
            .find("planes 1+3: 48° apart (under min_angle 60°)")
            .expect(&why);
        let other_gap = why.find("planes 2+4").expect(&why);
        let parallel = why.find("parallel faces").expect(&why);
        assert!(angle < other_gap && other_gap < parallel, "{why}");
        assert!(why.ends_with("planes 1+2: 1°, planes 2+3: 3°"), "{why}");
        // among pairs at a wrong angle, the one nearest the range; a grazing-angle hint only
        // when it is near
        let angles = [
            Miss::angle("planes 1+2", 21.0, &o),
            Miss::angle("planes 1+3", 52.0, &o),
        ];
        let why = explain(&angles, &o);
        assert!(why.starts_with("nearest: planes 1+3: 52°"), "{why}");
        assert!(why.contains("grazing angle"), "{why}");
        let why = explain(&angles[..1], &o);
        assert!(why.contains("is the joint in the view?"), "{why}");
        // a convex edge beside a nearer miss still brings the orientation fix
        let convex = [
            Miss::new(Step::Convex, "planes 2+3: a convex edge".into()),
            Miss::new(Step::Gap, "planes 1+3 (90° apart): the plates stop".into()),
        ];
        let why = explain(&convex, &o);
        assert!(why.starts_with("nearest: planes 1+3"), "{why}");
        assert!(why.contains("viewpoint"), "{why}");
        // nothing but parallel faces: no "nearest"
        let why = explain(&misses[..1], &o);
        assert!(!why.contains("nearest"), "{why}");
        assert_eq!(
            explain(&[], &o),
            "no two of them are oriented and intersect"
        );
    }

    #[test]
    fn plates_apart_do_not_make_a_seam() {
        // the web moved 30 mm off the base's end: the planes still meet, the plates do not
        let c = l_joint(100, 1.0);
        let moved: Vec<Point3<f32>> = c
            .points()
            .iter()
            .map(|p| {
                if p.z > 0.0 {
                    p + Vector3::new(0.0, 0.0, 30.0)
                } else {
                    *p
                }
            })
            .collect();
        let c = PointCloud::from_points(moved)
            .with_normals(c.normals().unwrap().to_vec())
            .unwrap();
        let e = fit_plate_pair(&c, &opts()).unwrap_err();
        assert!(e.to_string().contains("short of their common line"), "{e}");
        assert!(e.to_string().contains("nearest: planes 1+2"), "{e}");
        assert!(
            e.to_string()
                .contains("the corner itself is not in the scan"),
            "{e}"
        );
    }

    /// A plane candidate refit on `pts` (all its inliers).
    fn plane_of(pts: &[Point3<f32>]) -> PlaneCandidate {
        let mut pl = PlaneCandidate {
            normal: Vector3::z(),
            offset: 0.0,
            rmse: 0.0,
            inliers: (0..pts.len() as u32).collect(),
        };
        refit(&mut pl, pts);
        pl
    }

    #[test]
    fn a_pipes_flat_strip_is_curved_and_a_bowed_plate_is_not() {
        // a ±15° strip of a pipe of radius 57 mm along y: what a 2 mm RANSAC band takes
        let mut strip = Vec::new();
        for k in -30..=30 {
            let a = (k as f64 * 0.5).to_radians();
            for y in 0..100 {
                strip.push(Point3::new(57.0 * a.sin(), y as f64, 57.0 * a.cos()).cast::<f32>());
            }
        }
        let pl = plane_of(&strip);
        let b = curved(&pl, &strip).expect("a pipe's strip is curved");
        assert!((b.radius - 57.0).abs() < 3.0, "{b:?}");
        assert!((b.width - 29.5).abs() < 2.0, "{b:?}");
        // a plate bowed 2.25 mm over 300 mm (radius 5 m), and a flat one with noise
        let mut bowed = Vec::new();
        let mut noisy = Vec::new();
        for x in -150..=150 {
            for y in (0..100).step_by(2) {
                let (x, y) = (x as f64, y as f64);
                bowed.push(Point3::new(x, y, x * x / 10_000.0).cast::<f32>());
                let n = 0.5 * (((x * 7.0 + y * 13.0) % 11.0) / 5.0 - 1.0);
                noisy.push(Point3::new(x, y, n).cast::<f32>());
            }
        }
        for (name, pts) in [("bowed", &bowed), ("noisy", &noisy)] {
            let pl = plane_of(pts);
            assert!(curved(&pl, pts).is_none(), "{name}: {:?}", bend(&pl, pts));
        }
    }
}
