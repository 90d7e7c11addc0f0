//! Forward-mode derivatives for the transcription.
//!
//! A Jacobian over `p` chosen inputs takes `ceil(p / N)` passes of a fixed-size vector dual
//! number with `N` directions per pass (fixed at compile time so that the number is `Copy`,
//! which the dynamics routines need; any input count works, the last chunk is shorter): [`DualJ`]
//! (`N` = [`CHUNK`]) in general, and [`DualNarrow`] where fewer directions cost less
//! ([`narrow_is_cheaper`]). Second derivatives use scalar hyper-dual numbers, one pass per lower-triangle pair:
//! measured on the Draco transcription, num-dual's vector hyper-dual numbers
//! (`HyperDualVec<6, 6>`, 36 entries per pass) cost about as much per entry as the scalar ones
//! and more per pass than the 21 scalar passes of a `6 x 6` block.

use nalgebra::{DMatrix, DMatrixViewMut, DVector};
use num_dual::{DualSVec64, HyperDual64};

/// The number of directions per pass (Draco's `nv`).
pub(crate) const CHUNK: usize = 6;

/// The scalar of the Jacobian passes.
pub(crate) type DualJ = DualSVec64<CHUNK>;

/// The number of directions of [`DualNarrow`].
const NARROW: usize = 4;

/// A narrower pass: its entries cost less than [`DualJ`]'s, per pass (on the Draco interval
/// Hessian, four columns on `DualNarrow` take about 36 % fewer instructions than on `DualJ`).
pub(crate) type DualNarrow = DualSVec64<NARROW>;

/// Whether `columns` inputs cost less on [`DualNarrow`] passes than on [`DualJ`] ones, counting
/// per pass its directions and about two entries' worth of the value and its overhead.
pub(crate) fn narrow_is_cheaper(columns: usize) -> bool {
    let cost = |n: usize| columns.div_ceil(n) * (n + 2);
    cost(NARROW) < cost(CHUNK)
}

/// `out[(i, j)] = d f_i / d z[idx[j]]` at `z` (`out` is resized to `m x idx.len()`), in passes
/// of `N` directions; returns `f(z)` (empty, and `out` untouched, when `idx` is).
pub(crate) fn jacobian_columns<const N: usize, F>(
    z: &[f64],
    idx: &[usize],
    mut f: F,
    out: &mut DMatrix<f64>,
) -> DVector<f64>
where
    F: FnMut(&DVector<DualSVec64<N>>) -> DVector<DualSVec64<N>>,
{
    let mut zd: DVector<DualSVec64<N>> =
        DVector::from_iterator(z.len(), z.iter().map(|&v| v.into()));
    let mut value = DVector::zeros(0);
    for (c, chunk) in idx.chunks(N).enumerate() {
        for (j, &i) in chunk.iter().enumerate() {
            zd[i] = DualSVec64::<N>::from_re(z[i]).derivative(j);
        }
        let y = f(&zd);
        if c == 0 {
            out.resize_mut(y.len(), idx.len(), 0.0);
            value = y.map(|v| v.re);
        }
        for (r, yr) in y.iter().enumerate() {
            for j in 0..chunk.len() {
                out[(r, c * N + j)] = yr.eps.0.as_ref().map_or(0.0, |e| e[j]);
            }
        }
        for &i in chunk {
            zd[i] = z[i].into();
        }
    }
    value
}

/// The symmetric `n x n` Hessian of a scalar `f` at `z` (`n = z.len()`) by scalar
/// forward-over-forward passes (`HyperDual64`), one per lower-triangle pair: cheaper than the
/// vector numbers per entry when `f` is long and `n` small.
pub(crate) fn hessian_pairs<F>(z: &[f64], mut f: F, out: &mut DMatrixViewMut<f64>)
where
    F: FnMut(&DVector<HyperDual64>) -> HyperDual64,
{
    let mut zh: DVector<HyperDual64> = DVector::from_iterator(z.len(), z.iter().map(|&v| v.into()));
    for a in 0..z.len() {
        for b in 0..=a {
            zh[a].eps1 = 1.0;
            zh[b].eps2 = 1.0;
            let h = f(&zh).eps1eps2;
            out[(a, b)] = h;
            out[(b, a)] = h;
            zh[a].eps1 = 0.0;
            zh[b].eps2 = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `f(z) = [z0^2 z1 + sin(z7), z3 z8]` over 9 inputs (two chunks).
    fn f<T: nalgebra::RealField + Copy>(z: &DVector<T>) -> DVector<T> {
        DVector::from_vec(vec![z[0] * z[0] * z[1] + z[7].sin(), z[3] * z[8]])
    }

    #[test]
    fn chunked_jacobian_and_hessian_match_the_closed_form() {
        let z: Vec<f64> = (0..9).map(|i| 0.3 + 0.1 * i as f64).collect();
        let idx: Vec<usize> = (0..9).collect();
        let mut jac = DMatrix::zeros(0, 0);
        let v = jacobian_columns::<CHUNK, _>(&z, &idx, f, &mut jac);
        // The narrow passes (3 of them over 9 inputs) give the same numbers.
        let mut narrow = DMatrix::zeros(0, 0);
        let vn = jacobian_columns::<NARROW, _>(&z, &idx, f, &mut narrow);
        assert_eq!((v.clone(), jac.clone()), (vn, narrow));
        assert!(narrow_is_cheaper(4) && !narrow_is_cheaper(6));
        assert!((v[0] - (z[0] * z[0] * z[1] + z[7].sin())).abs() < 1e-15);
        assert!((jac[(0, 0)] - 2.0 * z[0] * z[1]).abs() < 1e-15);
        assert!((jac[(0, 7)] - z[7].cos()).abs() < 1e-15);
        assert!((jac[(1, 8)] - z[3]).abs() < 1e-15);
        assert_eq!(jac[(1, 0)], 0.0);
        let mut h = DMatrix::zeros(9, 9);
        hessian_pairs(
            &z,
            |zh| f(zh)[0] + f(zh)[1] * 2.0,
            &mut h.view_mut((0, 0), (9, 9)),
        );
        assert!((h[(7, 7)] + z[7].sin()).abs() < 1e-15);
        assert!((h[(0, 1)] - 2.0 * z[0]).abs() < 1e-15);
        assert!((h[(1, 0)] - 2.0 * z[0]).abs() < 1e-15);
        assert!((h[(0, 0)] - 2.0 * z[1]).abs() < 1e-15);
        assert!((h[(8, 3)] - 2.0).abs() < 1e-15);
        assert_eq!(h[(3, 0)], 0.0);
    }
}
