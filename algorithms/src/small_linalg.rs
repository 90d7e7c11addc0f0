//! Allocation-free dense kernels for the per-sample systems of the SRS (`m <= 12`).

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
