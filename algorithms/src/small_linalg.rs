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
/// of the SRS's 3 x 3 systems, and it allocates (nalgebra's LU allocates its permutation).
/// [`cholesky_factor_upper`] then [`cholesky_solve_factored`]: the same bits, and a factor can
/// be kept for more right-hand sides.
#[inline]
pub(crate) fn cholesky_solve_upper(g: &mut [f64], m: usize, b: &mut [f64]) -> bool {
    cholesky_factor_upper(g, m) && {
        cholesky_solve_factored(g, m, b);
        true
    }
}

/// The factor `U` of [`cholesky_solve_upper`] in place of `G`; `false` when `G` is not
/// numerically positive definite. The sizes the SRS meets most (3: Draco's eq. 11 Gram
/// matrices; 6: its holdability normal equations) run a copy compiled for that size (loops
/// unrolled, no bounds checks): the same operations in the same order, so the same bits.
#[inline]
pub(crate) fn cholesky_factor_upper(g: &mut [f64], m: usize) -> bool {
    match m {
        3 => factor_upper_sized(&mut g[..9], 3),
        6 => factor_upper_sized(&mut g[..36], 6),
        _ => factor_upper_sized(g, m),
    }
}

/// Solves `U^T U v = b` in place with `U` from [`cholesky_factor_upper`] (sizes 3 and 6
/// compiled for their size, as there).
#[inline]
pub(crate) fn cholesky_solve_factored(u: &[f64], m: usize, b: &mut [f64]) {
    match m {
        3 => solve_factored_sized(&u[..9], 3, &mut b[..3]),
        6 => solve_factored_sized(&u[..36], 6, &mut b[..6]),
        _ => solve_factored_sized(u, m, b),
    }
}

/// [`cholesky_factor_upper`] for any size (inlined at each constant size).
#[inline(always)]
fn factor_upper_sized(g: &mut [f64], m: usize) -> bool {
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
    true
}

/// [`cholesky_solve_factored`] for any size (inlined at each constant size).
#[inline(always)]
fn solve_factored_sized(g: &[f64], m: usize, b: &mut [f64]) {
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

/// nalgebra's Cholesky factorisation (`Matrix::cholesky`) of the symmetric positive definite
/// `n x n` matrix `a` (column-major, both triangles stored), in place and without its
/// allocation and generic indexing: the same operations in the same order (column `j` updated
/// by `-l_jk` times column `k` as an `axpy`, then divided by its pivot's root), so the same
/// bits. The factor `L` is left in the lower triangle; the strict upper triangle is not
/// touched. `false` where nalgebra returns `None` (a pivot zero, negative or NaN).
/// Draco's size (`n` = 6) runs a copy compiled for it.
pub(crate) fn cholesky_like_nalgebra(a: &mut [f64], n: usize) -> bool {
    match n {
        6 => cholesky_like_nalgebra_sized(a, 6),
        _ => cholesky_like_nalgebra_sized(a, n),
    }
}

/// [`cholesky_like_nalgebra`] for any size (inlined at each constant size).
#[inline(always)]
fn cholesky_like_nalgebra_sized(a: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    for j in 0..n {
        let (left, right) = a.split_at_mut(j * n);
        let col_j = &mut right[j..n];
        for k in 0..j {
            let col_k = &left[k * n + j..(k + 1) * n];
            let factor = -col_k[0];
            for (y, x) in col_j.iter_mut().zip(col_k) {
                *y += factor * x;
            }
        }
        let diag = col_j[0];
        if diag.is_nan() || diag <= 0.0 {
            return false;
        }
        let denom = diag.sqrt();
        col_j[0] = denom;
        for v in &mut col_j[1..] {
            *v /= denom;
        }
    }
    true
}

/// nalgebra's `Cholesky::solve_mut` for the `cols` columns of `b` (`n x cols`, column-major),
/// with `l` from [`cholesky_like_nalgebra`]: `L w = b` by columns (`b_i / l_ii`, then an `axpy`
/// into the rows below), then `L^T x = w` (`(w_i - l_{i+1.., i} . x_{i+1..}) / l_ii`, the dot
/// product as nalgebra's), the same operations in the same order, so the same bits.
/// Draco's size (`n` = 6) runs a copy compiled for it.
pub(crate) fn cholesky_solve_like_nalgebra(l: &[f64], n: usize, b: &mut [f64], cols: usize) {
    match n {
        6 => solve_like_nalgebra_sized(&l[..36], 6, b, cols),
        _ => solve_like_nalgebra_sized(l, n, b, cols),
    }
}

/// [`cholesky_solve_like_nalgebra`] for any size (inlined at each constant size).
#[inline(always)]
fn solve_like_nalgebra_sized(l: &[f64], n: usize, b: &mut [f64], cols: usize) {
    for col in b[..n * cols].chunks_exact_mut(n) {
        for i in 0..n {
            let coeff = col[i] / l[i * n + i];
            col[i] = coeff;
            for (y, x) in col[i + 1..].iter_mut().zip(&l[i * n + i + 1..(i + 1) * n]) {
                *y += -coeff * x;
            }
        }
    }
    for col in b[..n * cols].chunks_exact_mut(n) {
        for i in (0..n).rev() {
            let dot = dot_like_nalgebra(&l[i * n + i + 1..(i + 1) * n], &col[i + 1..]);
            col[i] = (col[i] - dot) / l[i * n + i];
        }
    }
}

/// nalgebra's dot product of two dynamic vectors (`Matrix::dot`): eight partial sums over the
/// blocks of eight, combined in pairs into `res`, then the remaining products added in order.
#[inline(always)]
fn dot_like_nalgebra(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut res = 0.0;
    let mut acc = [0.0f64; 8];
    let blocks = len / 8 * 8;
    for (x, y) in a[..blocks].chunks_exact(8).zip(b[..blocks].chunks_exact(8)) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for (x, y) in a[blocks..].iter().zip(&b[blocks..]) {
        res += x * y;
    }
    res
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

    /// The nalgebra-order Cholesky factor and solve against nalgebra's own, bit for bit, on
    /// random SPD matrices of sizes 1 to 12 (dot products shorter and longer than nalgebra's
    /// blocks of eight), with zero entries in the right-hand sides as `[S^T J_c^T]` has.
    #[test]
    fn cholesky_like_nalgebra_is_bit_identical_to_nalgebra() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for trial in 0..600 {
            let n = trial % 12 + 1;
            let r = DMatrix::from_fn(n, n + 2, |_, _| rng.random_range(-1.0..1.0));
            let a = &r * r.transpose() + DMatrix::identity(n, n) * 1e-6;
            let cols = trial % 4 + 1;
            let b = DMatrix::from_fn(n, cols, |_, _| {
                if rng.random_bool(0.3) {
                    0.0
                } else {
                    rng.random_range(-3.0..3.0)
                }
            });
            let chol = a.clone().cholesky().expect("SPD");
            let mut expected = b.clone();
            chol.solve_mut(&mut expected);
            let mut factor = a.as_slice().to_vec();
            assert!(cholesky_like_nalgebra(&mut factor, n));
            assert_eq!(
                bits(&factor),
                bits(chol.unpack_dirty().as_slice()),
                "trial {trial}"
            );
            let mut x = b.as_slice().to_vec();
            cholesky_solve_like_nalgebra(&factor, n, &mut x, cols);
            assert_eq!(bits(&x), bits(expected.as_slice()), "trial {trial}");
        }
        let mut indefinite = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_like_nalgebra(&mut indefinite, 2));
        assert!(DMatrix::from_column_slice(2, 2, &[1.0, 2.0, 2.0, 1.0])
            .cholesky()
            .is_none());
    }

    /// The copies compiled for 3 x 3 and 6 x 6 against the any-size routines, bit for bit (the
    /// factor and the solution) on random SPD matrices (some nearly singular, as the SRS's
    /// Gram matrices with `rho` = 1e-8), and the same verdict on non-positive-definite ones.
    #[test]
    fn fixed_size_cholesky_is_bit_identical() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for trial in 0..2000 {
            let m = if trial % 2 == 0 { 3 } else { 6 };
            let k = rng.random_range(1..=m + 2);
            let r = DMatrix::from_fn(m, k, |_, _| rng.random_range(-1.0..1.0));
            let shift = if trial % 3 == 0 { 1e-8 } else { 1.0 };
            let mut a = &r * r.transpose() + DMatrix::identity(m, m) * shift;
            if trial % 7 == 0 {
                a[(m - 1, m - 1)] = -1.0;
            }
            let mut upper = vec![0.0; m * m];
            for i in 0..m {
                for j in i..m {
                    upper[i * m + j] = a[(i, j)];
                }
            }
            let rhs: Vec<f64> = (0..m).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (mut g_fixed, mut b_fixed) = (upper.clone(), rhs.clone());
            let (mut g_any, mut b_any) = (upper, rhs);
            let ok_fixed = cholesky_solve_upper(&mut g_fixed, m, &mut b_fixed);
            let any = std::hint::black_box(m);
            let ok_any = factor_upper_sized(&mut g_any, any) && {
                solve_factored_sized(&g_any, any, &mut b_any);
                true
            };
            assert_eq!(ok_fixed, ok_any, "trial {trial}");
            if ok_any {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&g_fixed), bits(&g_any), "trial {trial}: factor");
                assert_eq!(bits(&b_fixed), bits(&b_any), "trial {trial}: solution");
            }
        }
    }
}
