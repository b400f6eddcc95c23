//! `PcaNormals`: covariance (PCA) normals and surface variation, optionally oriented.
//!
//! The normal of point p is the eigenvector of the smallest eigenvalue of the covariance of
//! its neighbourhood (all points within `radius`, or its `k` nearest, p itself included) —
//! PCL's `NormalEstimation` and Open3D's `estimate_normals`. The surface variation
//! λ0 / (λ0 + λ1 + λ2) (Pauly, Gross, Kobbelt 2002; PCL calls it "curvature") is stored as
//! the scalar `surface_variation`.
//!
//! Speed: with a radius every point is a query with the same radius, so the work is done
//! per cell of the one neighbour grid ([`seamflow_core::grid`], queries of
//! [`seamflow_core::radius`]): the candidates of a cell are copied once into
//! structure-of-arrays buffers and every query point of the cell scans them with vectorised,
//! branch-free arithmetic, accumulating first and second moments relative to the query point
//! (products in f32 lanes, sums in f64 per block: no `E[xx'] − mm'` cancellation), then a
//! closed-form smallest eigenpair. On 1M points with ~710 neighbours each this takes about
//! 2 CPU-seconds (`examples/bench_normals.rs`); PCL takes 33.6 s and Open3D 22.3 s wall.
//! With `k`, the neighbourhoods of all points come at once from a [`KnnGrid`].

pub mod orient;
#[cfg(test)]
pub(crate) mod synth;
#[cfg(test)]
mod tests;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use seamflow_core::PointCloud;
use seamflow_core::geom::{Covariance, Pca};
use seamflow_core::knn::KnnGrid;
use seamflow_core::params::{InRange, Range};
use seamflow_core::radius::{self, RadiusGrid};
use seamflow_core::spacing::{Length, median_spacing};
use seamflow_core::spatial::KdIndex;
use seamflow_core::stage::{Inputs, Outputs, PortSpec, Stage, StageContext, StageError};
use seamflow_core::stage_params;

/// Which points make up a neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Neighborhood {
    /// Every point within this distance (inclusive), PCL `setRadiusSearch`.
    Radius(f64),
    /// The k nearest points, the query included, PCL `setKSearch`.
    Knn(usize),
}

/// Per-point result of [`estimate`].
#[derive(Debug, Clone, Default)]
pub struct PcaEstimate {
    /// Unit normals, unoriented (sign as the eigen-solver left it).
    pub normals: Vec<Vector3<f32>>,
    /// λ0 / (λ0 + λ1 + λ2); 0 on a plane, 1/3 for isotropic scatter.
    pub surface_variation: Vec<f32>,
    /// Neighbourhood size, the point itself included.
    pub neighbors: Vec<u32>,
}

/// PCA normals of every point of `cloud` (its points must be finite).
///
/// A point whose neighbourhood is degenerate (a single point, or collinear points) still gets
/// a unit vector, but it is arbitrary; callers check `neighbors`.
///
/// Radius neighbourhoods of the whole cloud are computed on a [`RadiusGrid`] (all points
/// are queries with one radius: a batch problem, several times faster than per-point kd-tree
/// queries, and no kd-tree is built); k-NN neighbourhoods come from a [`KnnGrid`] likewise.
pub fn estimate(cloud: &PointCloud, hood: Neighborhood) -> PcaEstimate {
    match hood {
        Neighborhood::Radius(r) => estimate_radius_grid(cloud.points(), r as f32),
        Neighborhood::Knn(k) => estimate_knn_grid(cloud.points(), k),
    }
}

/// k-NN neighbourhoods of every point at once on a [`KnnGrid`] (about 10× faster than one
/// kd-tree query per point); the covariance is accumulated in f64 relative to the query.
fn estimate_knn_grid(points: &[Point3<f32>], k: usize) -> PcaEstimate {
    let grid = KnnGrid::new(points, k);
    let (normals, (surface_variation, neighbors)) = grid
        .map(
            || (),
            |_, i, nb| {
                let q = points[i].cast::<f64>();
                let mut c = Covariance::default();
                for n in nb {
                    c.add_f64(&Point3::from(points[n.index as usize].cast::<f64>() - q));
                }
                let pca = Pca::from_covariance(q + c.mean().coords, &c.matrix());
                (
                    pca.normal().into_inner().cast::<f32>(),
                    (pca.surface_variation() as f32, c.len() as u32),
                )
            },
        )
        .into_iter()
        .unzip();
    PcaEstimate {
        normals,
        surface_variation,
        neighbors,
    }
}

fn estimate_radius_grid(points: &[Point3<f32>], r: f32) -> PcaEstimate {
    let grid = RadiusGrid::new(points, r);
    let r2 = r * r;
    let (normals, (surface_variation, neighbors)) = grid
        .map(
            || (),
            |_, cands, q| {
                let m = radius::moments(cands, cands.relative(q), r2);
                let plane = m.plane();
                (
                    plane.normal.cast::<f32>(),
                    (plane.variation as f32, m.n as u32),
                )
            },
        )
        .into_iter()
        .unzip();
    PcaEstimate {
        normals,
        surface_variation,
        neighbors,
    }
}

/// Like [`estimate`], for the points `subset` only (results in `subset` order).
pub fn estimate_subset(
    points: &[Point3<f32>],
    index: &KdIndex,
    hood: Neighborhood,
    subset: Option<&[u32]>,
) -> PcaEstimate {
    let one = |buf: &mut Vec<(u32, f32)>, i: usize| -> (Vector3<f32>, (f32, u32)) {
        let q = &points[i];
        let cov = match hood {
            Neighborhood::Radius(r) => radius_moments(index, q, r as f32),
            Neighborhood::Knn(k) => {
                index.knn(q, k, buf);
                let origin = q.cast::<f64>();
                let mut c = Covariance::default();
                for &(j, _) in buf.iter() {
                    c.add_f64(&Point3::from(points[j as usize].cast::<f64>() - origin));
                }
                c
            }
        };
        // The moments are relative to q.
        let pca = Pca::from_covariance(q.cast::<f64>() + cov.mean().coords, &cov.matrix());
        (
            pca.normal().into_inner().cast::<f32>(),
            (pca.surface_variation() as f32, cov.len() as u32),
        )
    };
    let mut out = PcaEstimate::default();
    let (normals, (variation, neighbors)): (Vec<_>, (Vec<_>, Vec<_>)) = match subset {
        None => (0..points.len())
            .into_par_iter()
            .map_init(Vec::new, one)
            .unzip(),
        Some(s) => s
            .par_iter()
            .map_init(Vec::new, |buf, &i| one(buf, i as usize))
            .unzip(),
    };
    out.normals = normals;
    out.surface_variation = variation;
    out.neighbors = neighbors;
    out
}

/// Moments of the neighbours within `r` of `q`, relative to `q`, accumulated while the tree
/// is walked.
#[inline]
fn radius_moments(index: &KdIndex, q: &Point3<f32>, r: f32) -> Covariance {
    let (qx, qy, qz) = (q.x as f64, q.y as f64, q.z as f64);
    let mut c = Covariance::default();
    index.visit_within(q, r, |_, p, _| {
        c.add_f64(&Point3::new(
            p[0] as f64 - qx,
            p[1] as f64 - qy,
            p[2] as f64 - qz,
        ));
    });
    c
}

const ORIENT_MODES: [&str; 5] = ["viewpoint", "input", "none", "mst", "outward"];
const SPARSE_MODES: [&str; 3] = ["knn", "drop", "fail"];

stage_params! {
    /// Covariance (PCA) normals with surface variation (PCL `NormalEstimation`, Open3D
    /// `estimate_normals`), optionally oriented toward a viewpoint, outward, or consistently
    /// along a minimum spanning tree (Hoppe et al. 1992). Adds normals and the scalar
    /// `surface_variation` = λ0/(λ0+λ1+λ2).
    pub struct PcaNormals {
        /// Neighbourhood radius, used when `k` = 0: mm, or "auto" (4 × the input's median
        /// point spacing, about 50 neighbours on a regular grid) or "<k>x" (k spacings);
        /// the radius used is reported as the metric `radius`; > 0 (checked only when used,
        /// `k` = 0).
        radius: Length = 3.0, unit "mm",
        /// Use the k nearest neighbours (the point itself included) instead of a radius;
        /// 0 = use `radius`. At least 3 otherwise (a plane needs 3 points).
        k: usize = 0, unit "" range >= 3 or 0,
        /// Fewest points (the query included) a radius neighbourhood needs; at least 3.
        min_neighbors: usize = 3, unit "" range >= 3,
        /// Points with fewer than `min_neighbors` within `radius`: "knn" = keep them, with the
        /// normal of their `min_neighbors` nearest points; "drop" = remove them;
        /// "fail" = stop with an error. Their number is reported as `sparse_points`.
        sparse: String = "knn", unit "",
        /// Orientation: "viewpoint" (toward `viewpoint`, PCL flipNormalTowardsViewpoint),
        /// "mst" (consistent propagation along a minimum spanning tree of the k-NN graph,
        /// Hoppe et al. 1992; one sign per connected part, outward by Σ (p − c)·n > 0),
        /// "outward" (away from the centroid; closed convex parts only), "input" (the side of
        /// the input's own normals: a fused multi-view scan whose views were each oriented to
        /// their sensor), or "none" (sign as computed).
        orient: String = "viewpoint", unit "",
        /// The sensor position for `orient = "viewpoint"`, [x, y, z].
        viewpoint: Vec<f64> = vec![0.0, 0.0, 0.0], unit "mm",
        /// Neighbours per point in the graph of `orient = "mst"`.
        orient_k: usize = 10, unit "" range >= 1,
    }
}

/// Spacings in `radius: "auto"`.
pub const AUTO_RADIUS_SPACINGS: f64 = 4.0;

impl PcaNormals {
    /// The neighbourhood; a spacing-relative radius is measured on `cloud` (and logged).
    fn neighborhood(
        &self,
        cloud: &PointCloud,
        ctx: &mut StageContext,
    ) -> Result<Neighborhood, StageError> {
        if self.k != 0 {
            return Ok(Neighborhood::Knn(self.k));
        }
        let mut spacing = None;
        let r = self
            .radius
            .resolve(AUTO_RADIUS_SPACINGS, || {
                spacing = median_spacing(cloud.points());
                spacing
            })
            .ok_or_else(|| {
                StageError::failed(format!(
                    "`radius` = {}: the point spacing cannot be measured (fewer than two \
                     distinct points)",
                    self.radius
                ))
            })?;
        if let Some(s) = spacing {
            ctx.metric("point_spacing", s, "mm");
            tracing::info!(
                radius = r,
                spacing = s,
                "radius {} → {r:.3} mm",
                self.radius
            );
        }
        ctx.metric("radius", r, "mm");
        Ok(Neighborhood::Radius(r))
    }

    /// Normals for `cloud` with this stage's parameters, logging counts into `ctx`.
    pub fn apply(
        &self,
        cloud: &PointCloud,
        ctx: &mut StageContext,
    ) -> Result<PointCloud, StageError> {
        let (cloud, bad) = cloud.drop_non_finite();
        if bad > 0 {
            ctx.count("non_finite_dropped", bad as u64);
            ctx.warn(format!("dropped {bad} points with non-finite coordinates"));
        }
        if cloud.len() < 3 {
            return Err(StageError::failed(format!(
                "PCA normals need at least 3 points, the cloud has {}",
                cloud.len()
            )));
        }
        let hood = self.neighborhood(&cloud, ctx)?;
        let radius = match hood {
            Neighborhood::Radius(r) => r,
            Neighborhood::Knn(_) => 0.0,
        };
        let mut est = estimate(&cloud, hood);

        let sparse: Vec<u32> = match hood {
            Neighborhood::Radius(_) => (0..cloud.len() as u32)
                .filter(|&i| (est.neighbors[i as usize] as usize) < self.min_neighbors)
                .collect(),
            Neighborhood::Knn(_) => Vec::new(),
        };
        let mut cloud = cloud;
        if !sparse.is_empty() {
            if sparse.len() == cloud.len() {
                let max = est.neighbors.iter().max().copied().unwrap_or(0);
                return Err(StageError::failed(format!(
                    "`radius` = {} mm is too small: no point has {} neighbours within it \
                     (the most any point has is {max}); increase `radius` or lower `min_neighbors`",
                    radius, self.min_neighbors
                )));
            }
            ctx.count("sparse_points", sparse.len() as u64);
            let share = 100.0 * sparse.len() as f64 / cloud.len() as f64;
            match self.sparse.as_str() {
                "fail" => {
                    return Err(StageError::failed(format!(
                        "{} points ({share:.2}%) have fewer than {} neighbours within {} mm \
                         (sparse = \"fail\")",
                        sparse.len(),
                        self.min_neighbors,
                        radius
                    )));
                }
                "drop" => {
                    ctx.warn(format!(
                        "dropped {} points ({share:.2}%) with fewer than {} neighbours within {} mm",
                        sparse.len(),
                        self.min_neighbors,
                        radius
                    ));
                    let mut keep = vec![true; cloud.len()];
                    for &i in &sparse {
                        keep[i as usize] = false;
                    }
                    let kept: Vec<u32> = (0..cloud.len() as u32)
                        .filter(|&i| keep[i as usize])
                        .collect();
                    est = PcaEstimate {
                        normals: kept.iter().map(|&i| est.normals[i as usize]).collect(),
                        surface_variation: kept
                            .iter()
                            .map(|&i| est.surface_variation[i as usize])
                            .collect(),
                        neighbors: kept.iter().map(|&i| est.neighbors[i as usize]).collect(),
                    };
                    cloud = cloud.select(&kept);
                }
                _ => {
                    ctx.warn(format!(
                        "{} points ({share:.2}%) have fewer than {} neighbours within {} mm; \
                         their normals come from their {} nearest points",
                        sparse.len(),
                        self.min_neighbors,
                        radius,
                        self.min_neighbors
                    ));
                    let fix = estimate_subset(
                        cloud.points(),
                        &cloud.kdtree(),
                        Neighborhood::Knn(self.min_neighbors),
                        Some(&sparse),
                    );
                    for (t, &i) in sparse.iter().enumerate() {
                        est.normals[i as usize] = fix.normals[t];
                        est.surface_variation[i as usize] = fix.surface_variation[t];
                        est.neighbors[i as usize] = fix.neighbors[t];
                    }
                }
            }
        }
        let mean_nbrs =
            est.neighbors.iter().map(|&c| c as f64).sum::<f64>() / est.neighbors.len() as f64;
        ctx.metric("mean_neighbors", mean_nbrs, "");

        let mut normals = est.normals;
        let flipped = match self.orient.as_str() {
            "viewpoint" => {
                let v = Point3::new(self.viewpoint[0], self.viewpoint[1], self.viewpoint[2]);
                orient::toward_viewpoint(cloud.points(), &mut normals, &v)
            }
            "outward" => orient::outward(cloud.points(), &mut normals),
            "input" => {
                let given = cloud.normals().ok_or_else(|| {
                    StageError::failed(
                        "orient = \"input\" needs normals in the input cloud (the scan has none: \
                         orient toward the sensor with orient = \"viewpoint\" instead)",
                    )
                })?;
                orient::like(&mut normals, given)
            }
            "mst" => {
                let r = orient::minimum_spanning_tree(
                    cloud.points(),
                    &mut normals,
                    &cloud.kdtree(),
                    self.orient_k,
                );
                ctx.count("mst_components", r.components as u64);
                r.flipped
            }
            _ => 0,
        };
        ctx.count("normals_flipped", flipped as u64);
        Ok(cloud
            .with_normals(normals)?
            .with_scalar("surface_variation", est.surface_variation)?)
    }
}

impl Stage for PcaNormals {
    fn inputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "points (non-finite ones are dropped and counted)",
        )]
    }
    fn outputs(&self) -> Vec<PortSpec> {
        vec![PortSpec::cloud(
            "cloud",
            "the points with normals and the scalar `surface_variation`",
        )]
    }
    /// Beyond the declared ranges: `radius` > 0 when it is used (`k` = 0), the choices of the
    /// string parameters and the shape of `viewpoint` (no range can say these).
    fn validate(&self) -> Result<(), String> {
        if self.k == 0 {
            self.radius.check_range("radius", "mm", Range::gt(0.0))?;
        }
        if !SPARSE_MODES.contains(&self.sparse.as_str()) {
            return Err(format!(
                "`sparse` must be one of {}, got \"{}\"",
                quoted(&SPARSE_MODES),
                self.sparse
            ));
        }
        if !ORIENT_MODES.contains(&self.orient.as_str()) {
            return Err(format!(
                "`orient` must be one of {}, got \"{}\"",
                quoted(&ORIENT_MODES),
                self.orient
            ));
        }
        if self.viewpoint.len() != 3 || self.viewpoint.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "`viewpoint` must be three finite coordinates [x, y, z] in mm, got {:?}",
                self.viewpoint
            ));
        }
        Ok(())
    }
    fn run(&self, inputs: &Inputs, ctx: &mut StageContext) -> Result<Outputs, StageError> {
        let cloud = inputs.nonempty_cloud("cloud")?;
        Ok(Outputs::cloud(self.apply(cloud, ctx)?))
    }
}

fn quoted(modes: &[&str]) -> String {
    modes
        .iter()
        .map(|m| format!("\"{m}\""))
        .collect::<Vec<_>>()
        .join(", ")
}
