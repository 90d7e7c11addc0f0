//! Allocation-free dense kernels for the per-sample systems of the SRS (`m <= 12`) and of the
//! waypoint reach test (`algorithms::waypoints::reach`: the mass matrix, `nv <= ~40`, and
//! `J_c M^-1 J_c^T`). Matrices are flat column-major slices (`a[c * n + r]`), as nalgebra's.

/// Dot product with four independent partial sums (vectorisable, no serial FP chain).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        sum += x * y;
    }
    sum
}

/// Solves `G v = b` in place for a symmetric positive definite `m x m` matrix `G` given by its
/// upper triangle (row-major, `g[r * m + c]` for `c >= r`), which is overwritten by the
/// Cholesky factor `U` (`G = U^T U`). `false` when `G` is not numerically positive definite.
/// By hand: nalgebra's dynamic Cholesky costs about 700 instructions per factorise-and-solve
/// of the SRS's 3 x 3 systems, this about 60, and it needs no allocation (nalgebra's LU
/// allocates its permutation).
pub(crate) fn cholesky_solve_upper(g: &mut [f64], m: usize, b: &mut [f64]) -> bool {
    for r in 0..m {
        let mut d = g[r * m + r];
        for k in 0..r {
            d -= g[k * m + r] * g[k * m + r];
        }
        // Not positive, or NaN.
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        g[r * m + r] = d;
        for c in r + 1..m {
            let mut v = g[r * m + c];
            for k in 0..r {
                v -= g[k * m + r] * g[k * m + c];
            }
            g[r * m + c] = v / d;
        }
    }
    // U^T w = b, then U v = w.
    for r in 0..m {
        let mut v = b[r];
        for k in 0..r {
            v -= g[k * m + r] * b[k];
        }
        b[r] = v / g[r * m + r];
    }
    for r in (0..m).rev() {
        let mut v = b[r];
        for c in r + 1..m {
            v -= g[r * m + c] * b[c];
        }
        b[r] = v / g[r * m + r];
    }
    true
}

/// Overwrites the symmetric positive definite `n x n` matrix `a` (column-major, both triangles
/// stored) by its Cholesky factor `L` (`A = L L^T`, lower triangle; the strict upper triangle
/// is zeroed). `false` when `A` is not numerically positive definite (a pivot not above
/// `1e-14` times its diagonal entry, or NaN).
pub(crate) fn cholesky_lower(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let diagonal = a[j * n + j];
        for k in 0..j {
            let ljk = a[k * n + j];
            if ljk != 0.0 {
                let (left, right) = a.split_at_mut(j * n);
                for (x, l) in right[j..n].iter_mut().zip(&left[k * n + j..k * n + n]) {
                    *x -= ljk * l;
                }
            }
        }
        let pivot = a[j * n + j];
        if pivot.is_nan() || pivot <= 1e-14 * diagonal.abs() {
            return false;
        }
        let root = pivot.sqrt();
        let inv = 1.0 / root;
        a[j * n + j] = root;
        for v in &mut a[j * n + j + 1..(j + 1) * n] {
            *v *= inv;
        }
        a[j * n..j * n + j].fill(0.0);
    }
    true
}

/// Solves `L X = B` in place for the `cols` columns of `b` (`n x cols`, column-major), with
/// `L` from [`cholesky_lower`]. Leading zeros of a column cost nothing (unit columns, such as
/// those of an actuation matrix, start where their entry is).
pub(crate) fn solve_lower(l: &[f64], n: usize, b: &mut [f64], cols: usize) {
    for col in b[..n * cols].chunks_exact_mut(n) {
        for k in 0..n {
            if col[k] == 0.0 {
                continue;
            }
            let xk = col[k] / l[k * n + k];
            col[k] = xk;
            for (x, lik) in col[k + 1..].iter_mut().zip(&l[k * n + k + 1..(k + 1) * n]) {
                *x -= lik * xk;
            }
        }
    }
}

/// Solves `L^T X = B` in place for the `cols` columns of `b`, with `L` from
/// [`cholesky_lower`].
pub(crate) fn solve_lower_transposed(l: &[f64], n: usize, b: &mut [f64], cols: usize) {
    for col in b[..n * cols].chunks_exact_mut(n) {
        for k in (0..n).rev() {
            let lk = &l[k * n + k + 1..(k + 1) * n];
            let s: f64 = lk.iter().zip(&col[k + 1..]).map(|(a, b)| a * b).sum();
            col[k] = (col[k] - s) / l[k * n + k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// The factor and both triangular solves against nalgebra's Cholesky solve.
    #[test]
    fn cholesky_solves_match_nalgebra() {
        let n = 7;
        let r = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 5.0 - 1.0);
        let a = &r * r.transpose() + DMatrix::identity(n, n);
        let mut b = DMatrix::from_fn(n, 3, |i, j| (i as f64 - 2.0 * j as f64).sin());
        b[(0, 1)] = 0.0;
        b[(1, 1)] = 0.0;
        let expected = a.clone().cholesky().unwrap().solve(&b);
        let mut l = a.as_slice().to_vec();
        assert!(cholesky_lower(&mut l, n));
        let mut x = b.as_slice().to_vec();
        solve_lower(&l, n, &mut x, 3);
        solve_lower_transposed(&l, n, &mut x, 3);
        let err = (DMatrix::from_column_slice(n, 3, &x) - expected).amax();
        assert!(err < 1e-12, "error {err:e}");
        let mut singular = vec![1.0, 1.0, 1.0, 1.0];
        assert!(!cholesky_lower(&mut singular, 2));
    }
}
