//! Small numeric building blocks shared by stages: f64 covariance accumulation and the
//! eigen-decomposition of 3×3 symmetric matrices (PCA of a neighbourhood).

use nalgebra::{Matrix3, Point3, SymmetricEigen, Unit, Vector3};

/// Running mean and scatter of 3-D points, accumulated in f64 (f32 sums lose digits fast).
#[derive(Debug, Clone, Copy, Default)]
pub struct Covariance {
    n: usize,
    sum: Vector3<f64>,
    sum_sq: Matrix3<f64>,
}

impl Covariance {
    pub fn add(&mut self, p: &Point3<f32>) {
        self.add_f64(&p.cast::<f64>());
    }

    pub fn add_f64(&mut self, p: &Point3<f64>) {
        let v = p.coords;
        self.n += 1;
        self.sum += v;
        self.sum_sq += v * v.transpose();
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn mean(&self) -> Point3<f64> {
        Point3::from(self.sum / self.n.max(1) as f64)
    }

    /// The (biased, 1/n) covariance matrix, as PCL's `computeMeanAndCovarianceMatrix`.
    pub fn matrix(&self) -> Matrix3<f64> {
        let n = self.n.max(1) as f64;
        let m = self.sum / n;
        self.sum_sq / n - m * m.transpose()
    }

    /// Covariance of points given relative to an anchor near them: subtracting an anchor
    /// first avoids the cancellation of `E[xx'] - mm'` far from the origin.
    pub fn of_points(
        points: impl IntoIterator<Item = Point3<f64>>,
        anchor: &Point3<f64>,
    ) -> (Point3<f64>, Matrix3<f64>, usize) {
        let mut c = Covariance::default();
        for p in points {
            c.add_f64(&Point3::from(p - anchor));
        }
        (anchor + c.mean().coords, c.matrix(), c.len())
    }
}

/// Principal axes of a point set: eigenvalues ascending with their unit eigenvectors.
#[derive(Debug, Clone, Copy)]
pub struct Pca {
    pub centroid: Point3<f64>,
    /// λ0 ≤ λ1 ≤ λ2.
    pub values: [f64; 3],
    /// Eigenvectors matching `values`; `axes[0]` is the surface normal of a planar patch.
    pub axes: [Unit<Vector3<f64>>; 3],
}

impl Pca {
    /// PCA of `cov` (symmetric) around `centroid`.
    pub fn from_covariance(centroid: Point3<f64>, cov: &Matrix3<f64>) -> Self {
        let e = SymmetricEigen::new(*cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        let values = order.map(|i| e.eigenvalues[i].max(0.0));
        let axes = order.map(|i| Unit::new_normalize(e.eigenvectors.column(i).into_owned()));
        Self {
            centroid,
            values,
            axes,
        }
    }

    /// PCA of a set of points (anchored at the first for accuracy far from the origin).
    pub fn of_points(points: &[Point3<f64>]) -> Option<Self> {
        let anchor = *points.first()?;
        let (c, m, _) = Covariance::of_points(points.iter().copied(), &anchor);
        Some(Self::from_covariance(c, &m))
    }

    /// Surface variation λ0 / (λ0 + λ1 + λ2) (Pauly et al. 2002): 0 on a plane, 1/3 for
    /// isotropic scatter.
    pub fn surface_variation(&self) -> f64 {
        let s = self.values.iter().sum::<f64>();
        if s > 0.0 { self.values[0] / s } else { 0.0 }
    }

    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.axes[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_of_a_tilted_plane_recovers_its_normal() {
        let n = Vector3::new(1.0, 2.0, 2.0).normalize();
        let u = n.cross(&Vector3::x()).normalize();
        let v = n.cross(&u);
        let origin = Point3::new(1000.0, -2000.0, 500.0);
        let pts: Vec<_> = (0..100)
            .map(|i| origin + u * ((i % 10) as f64) + v * ((i / 10) as f64))
            .collect();
        let pca = Pca::of_points(&pts).unwrap();
        assert!(pca.normal().dot(&n).abs() > 1.0 - 1e-12);
        assert!(pca.values[0] < 1e-9);
        assert!(pca.surface_variation() < 1e-9);
        assert!((pca.centroid - (origin + u * 4.5 + v * 4.5)).norm() < 1e-9);
    }

    #[test]
    fn covariance_matches_definition() {
        let mut c = Covariance::default();
        for p in [Point3::new(0.0f32, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)] {
            c.add(&p);
        }
        assert_eq!(c.mean(), Point3::new(1.0, 0.0, 0.0));
        assert!((c.matrix()[(0, 0)] - 1.0).abs() < 1e-12);
    }
}
