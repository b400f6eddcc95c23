//! The small linear solvers the curve fitters need, with 3-D right-hand sides (one column per
//! coordinate). All are O(n · bandwidth²); none allocates more than the matrix.
//!
//! - [`Band`]: banded Gaussian elimination without pivoting, for B-spline collocation
//!   matrices, which are totally positive, so elimination without pivoting is stable
//!   (de Boor, *A Practical Guide to Splines*, ch. XIII).
//! - [`solve_cyclic_tridiagonal`]: the periodic collocation system (Sherman–Morrison).
//! - [`Envelope`]: Cholesky of a symmetric positive definite matrix in envelope (skyline)
//!   storage, for least-squares normal equations; fill stays inside each row's envelope, so a
//!   cyclic band costs O(n · b²) too.

#![allow(clippy::needless_range_loop)] // index-heavy numeric kernels read best as loops

use nalgebra::{DMatrix, Vector3};

/// A square matrix with `kl` sub- and `ku` super-diagonals.
#[derive(Debug, Clone)]
pub struct Band {
    n: usize,
    kl: usize,
    ku: usize,
    data: Vec<f64>,
}

impl Band {
    pub fn new(n: usize, kl: usize, ku: usize) -> Self {
        Self {
            n,
            kl,
            ku,
            data: vec![0.0; n * (kl + ku + 1)],
        }
    }

    fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(
            j + self.kl >= i && j <= i + self.ku,
            "({i}, {j}) outside the band"
        );
        i * (self.kl + self.ku + 1) + (j + self.kl - i)
    }

    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        let k = self.idx(i, j);
        self.data[k] = v;
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        if j + self.kl < i || j > i + self.ku {
            0.0
        } else {
            self.data[self.idx(i, j)]
        }
    }

    /// Solve `A x = b` in place (`b` becomes `x`); `None` on a (near-)zero pivot.
    pub fn solve(mut self, b: &mut [Vector3<f64>]) -> Option<()> {
        let n = self.n;
        let scale = self.data.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for k in 0..n {
            let piv = self.get(k, k);
            if piv.is_nan() || piv.abs() <= 1e-14 * scale {
                return None;
            }
            for i in k + 1..(k + self.kl + 1).min(n) {
                let f = self.get(i, k) / piv;
                if f == 0.0 {
                    continue;
                }
                for j in k..(k + self.ku + 1).min(n) {
                    let v = self.get(i, j) - f * self.get(k, j);
                    self.set(i, j, v);
                }
                let bk = b[k];
                b[i] -= bk * f;
            }
        }
        for k in (0..n).rev() {
            let mut s = b[k];
            for j in k + 1..(k + self.ku + 1).min(n) {
                s -= b[j] * self.get(k, j);
            }
            b[k] = s / self.get(k, k);
        }
        Some(())
    }
}

/// Solve the cyclic tridiagonal system `sub[i] x[i-1] + diag[i] x[i] + sup[i] x[i+1] = rhs[i]`
/// (indices mod n, n >= 3) by Sherman–Morrison on the Thomas algorithm; falls back to a dense
/// LU with partial pivoting when the residual shows the pivot-free path lost accuracy.
/// `None` when the system is singular.
pub fn solve_cyclic_tridiagonal(
    sub: &[f64],
    diag: &[f64],
    sup: &[f64],
    rhs: &[Vector3<f64>],
) -> Option<Vec<Vector3<f64>>> {
    let n = diag.len();
    if n < 3 {
        return None;
    }
    let residual = |x: &[Vector3<f64>]| -> f64 {
        (0..n)
            .map(|i| {
                let r =
                    x[(i + n - 1) % n] * sub[i] + x[i] * diag[i] + x[(i + 1) % n] * sup[i] - rhs[i];
                r.norm()
            })
            .fold(0.0, f64::max)
    };
    let scale = rhs.iter().map(|r| r.norm()).fold(1e-300, f64::max);
    if let Some(x) = sherman_morrison(sub, diag, sup, rhs)
        && x.iter().all(|v| v.iter().all(|c| c.is_finite()))
        && residual(&x) <= 1e-10 * scale
    {
        return Some(x);
    }
    // dense fallback
    let mut a = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        a[(i, (i + n - 1) % n)] += sub[i];
        a[(i, i)] += diag[i];
        a[(i, (i + 1) % n)] += sup[i];
    }
    let lu = a.lu();
    let mut b = DMatrix::<f64>::zeros(n, 3);
    for i in 0..n {
        for c in 0..3 {
            b[(i, c)] = rhs[i][c];
        }
    }
    let x = lu.solve(&b)?;
    let x: Vec<Vector3<f64>> = (0..n)
        .map(|i| Vector3::new(x[(i, 0)], x[(i, 1)], x[(i, 2)]))
        .collect();
    (x.iter().all(|v| v.iter().all(|c| c.is_finite())) && residual(&x) <= 1e-8 * scale).then_some(x)
}

fn sherman_morrison(
    sub: &[f64],
    diag: &[f64],
    sup: &[f64],
    rhs: &[Vector3<f64>],
) -> Option<Vec<Vector3<f64>>> {
    let n = diag.len();
    let alpha = sup[n - 1]; // A[n-1][0]
    let beta = sub[0]; // A[0][n-1]
    let gamma = -diag[0];
    if gamma == 0.0 {
        return None;
    }
    let mut bb = diag.to_vec();
    bb[0] -= gamma;
    bb[n - 1] -= alpha * beta / gamma;
    let x = thomas(sub, &bb, sup, rhs)?;
    let mut u = vec![Vector3::zeros(); n];
    u[0] = Vector3::repeat(gamma);
    u[n - 1] = Vector3::repeat(alpha);
    let z = thomas(sub, &bb, sup, &u)?;
    let mut out = x.clone();
    for c in 0..3 {
        let den = 1.0 + z[0][c] + beta * z[n - 1][c] / gamma;
        if den == 0.0 {
            return None;
        }
        let fact = (x[0][c] + beta * x[n - 1][c] / gamma) / den;
        for i in 0..n {
            out[i][c] = x[i][c] - fact * z[i][c];
        }
    }
    Some(out)
}

/// Tridiagonal solve (sub[0] and sup[n-1] are ignored).
fn thomas(
    sub: &[f64],
    diag: &[f64],
    sup: &[f64],
    rhs: &[Vector3<f64>],
) -> Option<Vec<Vector3<f64>>> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut d = vec![Vector3::zeros(); n];
    let mut den = diag[0];
    if den == 0.0 {
        return None;
    }
    c[0] = sup[0] / den;
    d[0] = rhs[0] / den;
    for i in 1..n {
        den = diag[i] - sub[i] * c[i - 1];
        if den == 0.0 {
            return None;
        }
        c[i] = if i + 1 < n { sup[i] / den } else { 0.0 };
        d[i] = (rhs[i] - d[i - 1] * sub[i]) / den;
    }
    for i in (0..n - 1).rev() {
        let next = d[i + 1];
        d[i] -= next * c[i];
    }
    Some(d)
}

/// A symmetric matrix stored by rows of its lower triangle, row `i` holding columns
/// `first[i]..=i`; factored in place by Cholesky (fill stays inside the envelope).
#[derive(Debug, Clone)]
pub struct Envelope {
    first: Vec<usize>,
    start: Vec<usize>,
    data: Vec<f64>,
}

impl Envelope {
    /// An all-zero matrix whose row `i` may hold entries in columns `first[i]..=i`.
    pub fn new(first: Vec<usize>) -> Self {
        let mut start = Vec::with_capacity(first.len() + 1);
        let mut total = 0;
        for (i, &f) in first.iter().enumerate() {
            start.push(total);
            total += i + 1 - f.min(i);
        }
        start.push(total);
        let first = first.iter().enumerate().map(|(i, &f)| f.min(i)).collect();
        Self {
            first,
            start,
            data: vec![0.0; total],
        }
    }

    pub fn n(&self) -> usize {
        self.first.len()
    }

    /// Add `v` at `(i, j)` (and, by symmetry, `(j, i)`).
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if j > i { (j, i) } else { (i, j) };
        assert!(j >= self.first[i], "({i}, {j}) outside the envelope");
        self.data[self.start[i] + j - self.first[i]] += v;
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        self.data[self.start[i] + j - self.first[i]]
    }

    /// The diagonal entries' sum.
    pub fn trace(&self) -> f64 {
        (0..self.n()).map(|i| self.at(i, i)).sum()
    }

    /// Cholesky-factor in place; `None` if the matrix is not (numerically) positive definite.
    pub fn factor(mut self) -> Option<Cholesky> {
        let n = self.n();
        let max_diag = (0..n).map(|i| self.at(i, i)).fold(0.0f64, f64::max);
        for i in 0..n {
            let fi = self.first[i];
            for j in fi..=i {
                let fj = self.first[j];
                let k0 = fi.max(fj);
                let mut s = self.at(i, j);
                let (ri, rj) = (self.start[i], self.start[j]);
                for k in k0..j {
                    s -= self.data[ri + k - fi] * self.data[rj + k - fj];
                }
                let v = if i == j {
                    if s.is_nan() || s <= 1e-13 * max_diag {
                        return None;
                    }
                    s.sqrt()
                } else {
                    s / self.data[rj + j - fj]
                };
                self.data[ri + j - fi] = v;
            }
        }
        Some(Cholesky(self))
    }
}

/// A factored [`Envelope`] (`L` in the same storage).
#[derive(Debug, Clone)]
pub struct Cholesky(Envelope);

impl Cholesky {
    /// Solve `A x = b` in place.
    pub fn solve(&self, b: &mut [Vector3<f64>]) {
        let l = &self.0;
        let n = l.n();
        for i in 0..n {
            let mut s = b[i];
            for k in l.first[i]..i {
                s -= b[k] * l.at(i, k);
            }
            b[i] = s / l.at(i, i);
        }
        for i in (0..n).rev() {
            b[i] /= l.at(i, i);
            let bi = b[i];
            for k in l.first[i]..i {
                b[k] -= bi * l.at(i, k);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64) -> Vector3<f64> {
        Vector3::new(x, -2.0 * x, x + 1.0)
    }

    #[test]
    fn band_solve_matches_dense() {
        let n = 9;
        let mut band = Band::new(n, 2, 3);
        let mut dense = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in i.saturating_sub(2)..(i + 4).min(n) {
                let val = if i == j {
                    6.0
                } else {
                    1.0 / (1.0 + (i + 2 * j) as f64)
                };
                band.set(i, j, val);
                dense[(i, j)] = val;
            }
        }
        let xs: Vec<Vector3<f64>> = (0..n).map(|i| v(i as f64 * 0.7 - 1.0)).collect();
        let mut b: Vec<Vector3<f64>> = (0..n)
            .map(|i| (0..n).map(|j| xs[j] * dense[(i, j)]).sum())
            .collect();
        band.solve(&mut b).unwrap();
        for i in 0..n {
            assert!((b[i] - xs[i]).norm() < 1e-12);
        }
    }

    #[test]
    fn cyclic_tridiagonal_solves_and_refuses_singular() {
        let n = 7;
        let sub: Vec<f64> = (0..n).map(|i| 1.0 + 0.1 * i as f64).collect();
        let diag = vec![4.0; n];
        let sup: Vec<f64> = (0..n).map(|i| 0.5 + 0.05 * i as f64).collect();
        let xs: Vec<Vector3<f64>> = (0..n).map(|i| v(i as f64)).collect();
        let rhs: Vec<Vector3<f64>> = (0..n)
            .map(|i| xs[(i + n - 1) % n] * sub[i] + xs[i] * diag[i] + xs[(i + 1) % n] * sup[i])
            .collect();
        let x = solve_cyclic_tridiagonal(&sub, &diag, &sup, &rhs).unwrap();
        for i in 0..n {
            assert!((x[i] - xs[i]).norm() < 1e-12);
        }
        // rows all (1, -2, 1): singular (constants in the null space)
        assert!(solve_cyclic_tridiagonal(&[1.0; 5], &[-2.0; 5], &[1.0; 5], &[v(1.0); 5]).is_none());
    }

    #[test]
    fn envelope_cholesky_with_cyclic_corners() {
        let n = 10;
        let b = 2;
        let mut dense = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            dense[(i, i)] += 5.0;
            for d in 1..=b {
                let j = (i + d) % n;
                dense[(i, j)] += -1.0 / d as f64;
                dense[(j, i)] += -1.0 / d as f64;
            }
        }
        let first: Vec<usize> = (0..n)
            .map(|i| (0..=i).find(|&j| dense[(i, j)] != 0.0).unwrap_or(i))
            .collect();
        let mut env = Envelope::new(first);
        for i in 0..n {
            for j in 0..=i {
                if dense[(i, j)] != 0.0 {
                    env.add(i, j, dense[(i, j)]);
                }
            }
        }
        let xs: Vec<Vector3<f64>> = (0..n).map(|i| v(i as f64 - 3.0)).collect();
        let mut rhs: Vec<Vector3<f64>> = (0..n)
            .map(|i| (0..n).map(|j| xs[j] * dense[(i, j)]).sum())
            .collect();
        env.factor().unwrap().solve(&mut rhs);
        for i in 0..n {
            assert!((rhs[i] - xs[i]).norm() < 1e-12);
        }
        let mut bad = Envelope::new(vec![0, 0]);
        bad.add(0, 0, 1.0);
        bad.add(1, 0, 2.0);
        bad.add(1, 1, 1.0);
        assert!(bad.factor().is_none());
    }
}
