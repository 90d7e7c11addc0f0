//! The kernel of [`super::Block::box_least_squares`] (the bound-constrained least squares of
//! one eq. 11 block; its docs state the method) on plain slices, and the Gram factors that the
//! blocks of one eq. 11 solve share.
//!
//! Cost (callgrind, the Draco SRS): the same method on `DVector`s with the sizes known only at
//! run time cost about 3.8 k instructions per block solve (1.2 steps on average), most of it
//! bounds checks and nalgebra's indexing; here each size the SRS meets (Draco: 6 variables,
//! 3 rows) runs a copy compiled for it, loops unrolled. The arithmetic is the same, operation
//! for operation and in the same order, so the iterates are the same bits.

use super::dot;
use crate::small_linalg::{cholesky_factor_upper, cholesky_solve_factored};

/// How many factors one eq. 11 solve keeps (the blocks of Draco's default Jacobian meet one to
/// three free sets each); a further free set is factored in a scratch slot, not kept.
const KEPT_FACTORS: usize = 8;

/// The Cholesky factors of `J_F J_F^T + rho I` met during one eq. 11 solve, by free set `F`,
/// for one `J` (`m` rows). With the default Jacobian both blocks have `J = J_c`, so where
/// their free sets are equal (most often all coordinates free) the second block reuses the
/// first one's factor: built by the same operations in the same order, it is the same bits as
/// a fresh one. [`GramFactors::clear`] whenever `J` changes.
pub(super) struct GramFactors {
    m: usize,
    /// Per kept factor, the free set (bit `i` set: coordinate `i` free).
    free_sets: Vec<u64>,
    /// `KEPT_FACTORS + 1` slots of `m x m` (row-major upper triangles); the last is scratch.
    factors: Vec<f64>,
}

impl GramFactors {
    pub(super) fn new(m: usize) -> Self {
        Self {
            m,
            free_sets: Vec::with_capacity(KEPT_FACTORS),
            factors: vec![0.0; (KEPT_FACTORS + 1) * m * m],
        }
    }

    /// Forgets every factor (`J` changed).
    pub(super) fn clear(&mut self) {
        self.free_sets.clear();
    }

    /// The factor `U` (`U^T U = J_F J_F^T + rho I`, `F` = the coordinates with `held == 0`),
    /// kept from an earlier call with the same free set or built now; `None` when the matrix is
    /// not numerically positive definite.
    #[inline(always)]
    fn factor(&mut self, m: usize, jb: &[f64], held: &[i8], rho: f64) -> Option<&[f64]> {
        debug_assert_eq!(m, self.m);
        let mm = m * m;
        // Free sets of more than 64 coordinates are not kept.
        let free = (held.len() <= 64).then(|| {
            held.iter()
                .enumerate()
                .filter(|(_, &h)| h == 0)
                .fold(0u64, |set, (i, _)| set | 1 << i)
        });
        if let Some(slot) = free.and_then(|f| self.free_sets.iter().position(|&s| s == f)) {
            return Some(&self.factors[slot * mm..(slot + 1) * mm]);
        }
        let kept = free.is_some() && self.free_sets.len() < KEPT_FACTORS;
        let slot = if kept {
            self.free_sets.len()
        } else {
            KEPT_FACTORS
        };
        let g = &mut self.factors[slot * mm..(slot + 1) * mm];
        g.fill(0.0);
        for r in 0..m {
            g[r * m + r] = rho;
        }
        for (k, col) in jb.chunks_exact(m).enumerate() {
            if held[k] == 0 {
                for r in 0..m {
                    for c in r..m {
                        g[r * m + c] += col[r] * col[c];
                    }
                }
            }
        }
        if !cholesky_factor_upper(g, m) {
            return None;
        }
        if let (true, Some(f)) = (kept, free) {
            self.free_sets.push(f);
        }
        Some(&self.factors[slot * mm..(slot + 1) * mm])
    }
}

/// The data of one block solve: `J` (`m x n`, column-major), `h`, the bounds
/// `-lo <= Delta <= up`, `rho` and the solver's feasibility tolerance.
pub(super) struct BoxProblem<'a> {
    pub(super) jb: &'a [f64],
    pub(super) he: &'a [f64],
    pub(super) up: &'a [f64],
    pub(super) lo: &'a [f64],
    pub(super) rho: f64,
    pub(super) feas_tol: f64,
}

/// The buffers of one block solve: the iterate `x`, the free minimiser `target`, `v` (`m`),
/// the held set (`held`: 1 at the upper bound, -1 at the lower one, 0 free) and the kept
/// factors.
pub(super) struct BoxState<'a> {
    pub(super) x: &'a mut [f64],
    pub(super) target: &'a mut [f64],
    pub(super) v: &'a mut [f64],
    pub(super) held: &'a mut [i8],
    pub(super) factors: &'a mut GramFactors,
}

/// The primal active-set iteration of [`super::Block::box_least_squares`] from the held set
/// in `s.held` (the bounds already checked `>= 0`): `true` at the optimum (held set in
/// `s.held`, point in `s.x`), `false` for a singular system or more than `4 n + 4` steps.
/// Draco's size (`n` = 6, `m` = 3) runs a copy compiled for it.
pub(super) fn solve(p: &BoxProblem, s: &mut BoxState) -> bool {
    let (n, m) = (s.x.len(), p.he.len());
    match (n, m) {
        (6, 3) => solve_sized(6, 3, p, s),
        _ => solve_sized(n, m, p, s),
    }
}

#[inline(always)]
fn solve_sized(n: usize, m: usize, p: &BoxProblem, s: &mut BoxState) -> bool {
    // Slices of the block's size (constants in the compiled copy: no bounds checks).
    let p = &BoxProblem {
        jb: &p.jb[..n * m],
        he: &p.he[..m],
        up: &p.up[..n],
        lo: &p.lo[..n],
        ..*p
    };
    let (jb, he, up, lo) = (p.jb, p.he, p.up, p.lo);
    let (x, target, v, held) = (
        &mut s.x[..n],
        &mut s.target[..n],
        &mut s.v[..m],
        &mut s.held[..n],
    );
    for i in 0..n {
        x[i] = match held[i] {
            1 => up[i],
            -1 => -lo[i],
            _ => 0.0,
        };
    }
    let scale = jb.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for _ in 0..4 * n + 4 {
        // r = h + J_W Delta_W, then the free minimiser into `target`.
        v.copy_from_slice(he);
        for (i, col) in jb.chunks_exact(m).enumerate() {
            if held[i] != 0 {
                for (v, a) in v.iter_mut().zip(col) {
                    *v += a * x[i];
                }
            }
        }
        let Some(u) = s.factors.factor(m, jb, held, p.rho) else {
            return false;
        };
        cholesky_solve_factored(u, m, v);
        for (i, col) in jb.chunks_exact(m).enumerate() {
            target[i] = if held[i] == 0 { -dot(col, v) } else { x[i] };
        }
        if let Some((t, i, side)) = first_bound(p, x, target, held) {
            for k in (0..n).filter(|&k| held[k] == 0) {
                x[k] += t * (target[k] - x[k]);
            }
            held[i] = side;
            x[i] = if side == 1 { up[i] } else { -lo[i] };
            continue;
        }
        x.copy_from_slice(target);
        if let Some(i) = wrong_sign_bound(p, x, held, scale, v) {
            held[i] = 0;
            continue;
        }
        return true;
    }
    false
}

/// The longest step from `x` toward `target` that keeps the box, and the bound that stops it:
/// `(t, coordinate, side)`, or `None` when `target` is inside (to the solver's test).
#[inline(always)]
fn first_bound(p: &BoxProblem, x: &[f64], target: &[f64], held: &[i8]) -> Option<(f64, usize, i8)> {
    let (up, lo, feas_tol) = (p.up, p.lo, p.feas_tol);
    let tinf = target.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let beyond = |i: usize, t: f64| -> Option<i8> {
        if up[i] - t < -feas_tol * (1.0 + up[i].abs() + tinf) {
            Some(1)
        } else if lo[i] + t < -feas_tol * (1.0 + lo[i].abs() + tinf) {
            Some(-1)
        } else {
            None
        }
    };
    let mut step = (1.0, usize::MAX, 0i8);
    for i in (0..x.len()).filter(|&i| held[i] == 0) {
        if let Some(side) = beyond(i, target[i]) {
            let bound = if side == 1 { up[i] } else { -lo[i] };
            let t = ((bound - x[i]) / (target[i] - x[i])).clamp(0.0, 1.0);
            if t < step.0 {
                step = (t, i, side);
            }
        }
    }
    (step.1 != usize::MAX).then_some(step)
}

/// The held coordinate whose multiplier has the wrong sign by the most (its gradient
/// `J^T (J x + h) + rho x`, halved, pushes it back inside), if beyond the noise of the residual;
/// leaves the residual `J x + h` in `v`.
#[inline(always)]
fn wrong_sign_bound(
    p: &BoxProblem,
    x: &[f64],
    held: &[i8],
    scale: f64,
    v: &mut [f64],
) -> Option<usize> {
    let m = v.len();
    for (v, &h) in v.iter_mut().zip(p.he) {
        *v = h;
    }
    for (i, col) in p.jb.chunks_exact(m).enumerate() {
        for (v, a) in v.iter_mut().zip(col) {
            *v += a * x[i];
        }
    }
    let mut release = (0.0, usize::MAX);
    for (i, col) in p.jb.chunks_exact(m).enumerate() {
        if held[i] != 0 {
            let grad = dot(col, v) + p.rho * x[i];
            let wrong = grad * held[i] as f64;
            if wrong > release.0 {
                release = (wrong, i);
            }
        }
    }
    let residual = v.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    (release.1 != usize::MAX && release.0 > 1e-12 * (1.0 + scale * residual)).then_some(release.1)
}
