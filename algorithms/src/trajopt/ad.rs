//! Chunked forward-mode derivatives on fixed-size vector dual numbers.
//!
//! A Jacobian over `p` chosen inputs takes `ceil(p / CHUNK)` passes of [`DualJ`] (`CHUNK`
//! directions per pass); a block of second derivatives over `r` row inputs and `c` column inputs
//! takes `ceil(r / CHUNK) ceil(c / CHUNK)` passes of [`DualH`] (`HyperDualVec`: one direction set
//! on `eps1`, one on `eps2`, the `CHUNK x CHUNK` partial Hessian in `eps1eps2`). The chunk width
//! is fixed at compile time so that the numbers are `Copy` (the dynamics routines need it) and
//! live on the stack; any input count works, the last chunk is shorter.

use nalgebra::{DMatrix, DVector};
use num_dual::{DualSVec64, HyperDualSVec64};

/// The number of directions per pass (Draco's `nv`).
pub(crate) const CHUNK: usize = 6;

/// The scalar of the Jacobian passes.
pub(crate) type DualJ = DualSVec64<CHUNK>;

/// The scalar of the Hessian passes.
pub(crate) type DualH = HyperDualSVec64<CHUNK, CHUNK>;

/// `out[(i, j)] = d f_i / d z[idx[j]]` at `z` (`out` is resized to `m x idx.len()`); returns
/// `f(z)`.
pub(crate) fn jacobian_columns<F>(
    z: &[f64],
    idx: &[usize],
    mut f: F,
    out: &mut DMatrix<f64>,
) -> DVector<f64>
where
    F: FnMut(&DVector<DualJ>) -> DVector<DualJ>,
{
    let mut zd: DVector<DualJ> = DVector::from_iterator(z.len(), z.iter().map(|&v| v.into()));
    let mut value = DVector::zeros(0);
    for (c, chunk) in idx.chunks(CHUNK).enumerate() {
        for (j, &i) in chunk.iter().enumerate() {
            zd[i] = DualJ::from_re(z[i]).derivative(j);
        }
        let y = f(&zd);
        if c == 0 {
            out.resize_mut(y.len(), idx.len(), 0.0);
            value = y.map(|v| v.re);
        }
        for (r, yr) in y.iter().enumerate() {
            for j in 0..chunk.len() {
                out[(r, c * CHUNK + j)] = yr.eps.0.as_ref().map_or(0.0, |e| e[j]);
            }
        }
        for &i in chunk {
            zd[i] = z[i].into();
        }
    }
    value
}

/// `out[(i, j)] = d^2 f / dz[rows[i]] dz[cols[j]]` at `z` for a scalar `f` (`out` is resized to
/// `rows.len() x cols.len()`).
pub(crate) fn hessian_block<F>(
    z: &[f64],
    rows: &[usize],
    cols: &[usize],
    mut f: F,
    out: &mut DMatrix<f64>,
) where
    F: FnMut(&DVector<DualH>) -> DualH,
{
    out.resize_mut(rows.len(), cols.len(), 0.0);
    let mut zh: DVector<DualH> = DVector::from_iterator(z.len(), z.iter().map(|&v| v.into()));
    for (a, rch) in rows.chunks(CHUNK).enumerate() {
        for (b, cch) in cols.chunks(CHUNK).enumerate() {
            for (j, &i) in rch.iter().enumerate() {
                zh[i] = zh[i].derivative1(j);
            }
            for (j, &i) in cch.iter().enumerate() {
                zh[i] = zh[i].derivative2(j);
            }
            let y = f(&zh);
            for i in 0..rch.len() {
                for j in 0..cch.len() {
                    out[(a * CHUNK + i, b * CHUNK + j)] =
                        y.eps1eps2.0.as_ref().map_or(0.0, |h| h[(i, j)]);
                }
            }
            for &i in rch.iter().chain(cch) {
                zh[i] = z[i].into();
            }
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
        let v = jacobian_columns(&z, &idx, |zd| f(zd), &mut jac);
        assert!((v[0] - (z[0] * z[0] * z[1] + z[7].sin())).abs() < 1e-15);
        assert!((jac[(0, 0)] - 2.0 * z[0] * z[1]).abs() < 1e-15);
        assert!((jac[(0, 7)] - z[7].cos()).abs() < 1e-15);
        assert!((jac[(1, 8)] - z[3]).abs() < 1e-15);
        assert_eq!(jac[(1, 0)], 0.0);
        let mut h = DMatrix::zeros(0, 0);
        let rows = [7, 0, 3];
        let cols = [0, 1, 7, 8, 2, 4, 5];
        hessian_block(&z, &rows, &cols, |zh| f(zh)[0] + f(zh)[1] * 2.0, &mut h);
        assert!((h[(0, 2)] + z[7].sin()).abs() < 1e-15);
        assert!((h[(1, 0)] - 2.0 * z[1]).abs() < 1e-15);
        assert!((h[(1, 1)] - 2.0 * z[0]).abs() < 1e-15);
        assert!((h[(2, 3)] - 2.0).abs() < 1e-15);
        assert_eq!(h[(2, 0)], 0.0);
    }
}
