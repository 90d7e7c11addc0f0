//! The dual active-set method of Goldfarb and Idnani for strictly convex dense QPs.
//!
//! D. Goldfarb, A. Idnani, "A numerically stable dual method for solving strictly convex
//! quadratic programs", *Mathematical Programming* 27 (1983) 1-33. Section and step numbers below
//! refer to that paper.
//!
//! # Why hand-written
//!
//! The Rust crates that implement this method were checked on crates.io: `quadprog`
//! (0.1.0, GPL-2.0, so unusable in this MIT/Apache workspace; slice API without warm start),
//! `kquadprog` (a single 0.1.0 port, unmaintained) and `quadprogpp` (bindings to the C++
//! QuadProg++, a single 0.1.0 release). None is a maintained, permissively licensed, allocation-free
//! and warm-startable dense solver, so this module implements the method from the paper.
//!
//! # Form and notation
//!
//! Internally every constraint row is written as `n_i^T x >= c_i` with unit normal:
//! `n_i = -a_i / |a_i|`, `c_i = -b_i / |a_i|`, slack `s_i(x) = n_i^T x - c_i` (a signed distance).
//! The multiplier `u_i` of this row relates to the reported one by `lambda_i = u_i / |a_i|`.
//! Equalities are rows with `s_i(x) = 0` and sign-free multipliers; they are never dropped.
//! Zero rows (`a_i = 0`) are decided at once (satisfied and ignored, or infeasible).
//!
//! `H = L L^T` (Cholesky). For an active set `A` with normal matrix `N = [n_i, i in A]`
//! (`q` columns), the method keeps `J = L^{-T} Q` and the upper-triangular `R` of the QR
//! factorisation `L^{-1} N = Q [R; 0]`. Split `J = [J1 | J2]` after column `q`. Then for a normal
//! `n_p`, with `d = J^T n_p = [d1; d2]`:
//!
//! - primal step direction `z = J2 d2` (`H^{-1}`-projected `n_p` onto the null space of `N^T`),
//! - dual step direction `-r`, with `r = R^{-1} d1` (`n_p = N r` when `z = 0`),
//! - `n_p^T z = |d2|^2`.
//!
//! # The algorithm (paper, section 3)
//!
//! 0. `x = -H^{-1} f` (unconstrained minimum), `A = {}`, `J = L^{-T}`. Add every equality row
//!    (and, on a warm start, every row of the initial active set) to the factorisation, then set
//!    `(x, u)` to the minimiser of the QP with these rows as equalities:
//!    `w = R^{-T} (c_A - N^T x0)`, `x = x0 + J1 w`, `u = R^{-1} w`. While an inequality in `A`
//!    has `u_i < 0`, drop the most negative one and recompute. The pair `(x, u)` is then *dual
//!    feasible*: `x` minimises the objective on `{N^T x = c_A}` with `u >= 0` on inequalities.
//! 1. Pick the most violated inactive inequality `p` (`s_p(x) < -tol`). None: `x` is optimal.
//!    Set `u_p = 0`.
//! 2. Step from `(x, u)` towards satisfying row `p`:
//!    - (a) compute `z` and `r`;
//!    - (b) partial (dual) step `t1 = min { u_j / r_j : j in A an inequality, r_j > 0 }`
//!      (index `l`), `+inf` if there is none; full (primal) step `t2 = -s_p(x) / |d2|^2`,
//!      `+inf` if `z = 0`;
//!    - (c) `t1 = t2 = +inf`: **infeasible** (`n_p = N r` with `r <= 0` on inequalities is a
//!      Farkas certificate). `t2 = +inf`: `u -= t1 r`, `u_p += t1`, drop `l`, go to 2(a).
//!      Otherwise `t = min(t1, t2)`, `x += t z`, `u -= t r`, `u_p += t`; if `t = t2` add `p`
//!      to `A` and go to 1, else drop `l` and go to 2(a).
//!
//! The dual objective rises at every step, so no active set repeats except in degenerate ties
//! (`t = 0`); the iteration cap ([`GoldfarbIdnaniSettings::max_iter`]) bounds those.
//!
//! # Factorisation updates (paper, section 4)
//!
//! `J` and `R` are updated in place with orthogonal transformations, `O(n^2)` each:
//!
//! - **add** `p`: one Householder reflection `P` on columns `q..n` of `J` maps `d2` to
//!   `alpha e_1` (`|alpha| = |d2|`); `J2 <- J2 P` keeps `J^T n_p = [d1; alpha; 0]`, and the new
//!   column of `R` is `[d1; alpha]`. The paper uses a sweep of `n - q - 1` Givens rotations for
//!   the same effect; the reflection does it in `4 n (n - q)` instead of `6 n (n - q)` flops, with
//!   the same backward stability, as two contiguous rank-1 passes.
//! - **drop** the `k`-th active row: delete column `k` of `R` (upper Hessenberg from `k` on),
//!   restore the triangle with Givens rotations in the row planes `(j, j+1)`, `j = k .. q-2`, and
//!   apply them to columns `j, j+1` of `J` (as in the paper).
//!
//! `J` is never refactorised within a solve: the updates are orthogonal, so rounding errors grow
//! only linearly in their number, and a solve makes few (a few times `n` at most; the random
//! tests average 7-12). Every solve starts again from `J = L^{-T}`.
//!
//! # Degeneracy and linear dependence
//!
//! - A normal is *dependent* on the active set when `|d2| <= dependency_tol * |d|`; then
//!   `z = 0` exactly (the paper's "no primal step").
//! - A dependent equality is *redundant*: it is not factorised, and it must hold at the point that
//!   satisfies the independent ones (within `eq_consistency_tol`), otherwise the problem is
//!   **infeasible**. Its multiplier is reported as 0 (the multipliers are not unique then).
//! - A dependent inequality goes through the partial-step rule: a duplicate or positively
//!   parallel row swaps place with the active one (`r_j > 0`), an anti-parallel one (`r <= 0`)
//!   proves infeasibility. Exact duplicates of an active row have `s_p = 0` and are never picked.
//! - Entries of `r` below `1e-12 max(1, |r|_inf)` count as zero, so that rounding noise in `r`
//!   does not create spurious partial steps; multipliers that rounding pushes slightly below zero
//!   are reported as 0.
//! - A dependent row of a warm-start set is skipped; its multiplier stays 0.
//!
//! # Allocation and reuse
//!
//! All buffers live in a workspace sized by `(n, m_eq, m_in)`; a solve of the same size allocates
//! nothing through [`GoldfarbIdnani::solve_into`] / [`GoldfarbIdnani::solve_warm_into`] (the
//! [`QpSolver`] entry points allocate only the returned [`QpSolution`]). When `H` is bit-identical
//! to the previous solve's, its Cholesky factor and `L^{-T}` are reused (an `O(n^2)` comparison
//! instead of an `O(n^3)` factorisation), for sequences of QPs that share the cost and differ in
//! `f`, the constraints or the bounds. Likewise, when `A_eq` and `A_in` are bit-identical to the
//! previous solve's, the unit normals are kept and only `c` is recomputed.
//!
//! A row with a single non-zero entry (a bound, such as the box rows of the SRS projection QP)
//! is marked at load time; its products with `x` and with the columns of `J` (the slack scan of
//! step 1 and `d = J^T n`) then cost one multiplication instead of `n`. The result is the same
//! number as the dense dot product (see `Workspace::row_dot`), so this changes speed only.

use nalgebra::{DMatrix, DVector};

use super::{objective_of, QpError, QpProblem, QpSolution, QpSolver, QpStatus};
use crate::small_linalg::dot;

/// Tolerances and limits of [`GoldfarbIdnani`].
#[derive(Debug, Clone, PartialEq)]
pub struct GoldfarbIdnaniSettings {
    /// Cap on active-set changes (adds and drops after the start-up factorisation).
    /// `None`: `10 (n + m_eq + m_in) + 100`.
    pub max_iter: Option<usize>,
    /// An inactive inequality is violated when `s_i < -feas_tol (1 + |c_i| + |x|_inf)`, with the
    /// row scaled to a unit normal (so `s_i` is a distance).
    pub feas_tol: f64,
    /// A normal is linearly dependent on the active set when `|J2^T n| <= dependency_tol |J^T n|`.
    pub dependency_tol: f64,
    /// A redundant (dependent) equality is consistent when `|s_i| <= eq_consistency_tol
    /// (1 + |c_i| + |x|_inf)`.
    pub eq_consistency_tol: f64,
    /// Reuse the Cholesky factor when `H` is bit-identical to the previous solve's, and the
    /// unit normals when `A_eq` and `A_in` are.
    pub reuse_factorization: bool,
}

impl Default for GoldfarbIdnaniSettings {
    fn default() -> Self {
        Self {
            max_iter: None,
            feas_tol: 1e-10,
            dependency_tol: 1e-10,
            eq_consistency_tol: 1e-8,
            reuse_factorization: true,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowKind {
    /// A usable row with a unit normal.
    Normal,
    /// `a_i = 0`: decided at load time; `c` holds the raw `b_i`.
    Zero,
    /// An equality dependent on the earlier ones (checked for consistency).
    Redundant,
}

/// All per-size buffers (column-major `n x n` matrices as flat vectors).
#[derive(Debug, Clone, Default)]
struct Workspace {
    n: usize,
    m_eq: usize,
    m_in: usize,
    /// The `H` whose factor is stored, and whether it is valid.
    h_copy: Vec<f64>,
    factor_valid: bool,
    /// Cholesky factor `L` (lower triangle).
    lfac: Vec<f64>,
    /// `L^{-T}` (upper triangle).
    linvt: Vec<f64>,
    /// `J = L^{-T} Q`.
    j: Vec<f64>,
    /// `R` (upper triangle of the leading `q x q` block; leading dimension `n`).
    r: Vec<f64>,
    /// Unit normals `n_i` as columns (`n x (m_eq + m_in)`), and `c_i`, `1/|a_i|`, kinds.
    nmat: Vec<f64>,
    c: Vec<f64>,
    inv_norm: Vec<f64>,
    kind: Vec<RowKind>,
    /// Per row, the index of its only non-zero entry, or `DENSE`.
    single: Vec<usize>,
    /// The raw `[A_eq; A_in]` (column-major blocks) the normals were made from, and whether
    /// they are valid.
    a_copy: Vec<f64>,
    normals_valid: bool,
    /// Active rows (global index: equalities `0..m_eq`, inequality `i` at `m_eq + i`) and their
    /// multipliers `u` (same order).
    active: Vec<usize>,
    is_active: Vec<bool>,
    u: Vec<f64>,
    x: Vec<f64>,
    x0: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    rv: Vec<f64>,
    tmp: Vec<f64>,
}

impl Workspace {
    fn ensure(&mut self, n: usize, m_eq: usize, m_in: usize) {
        if self.n == n && self.m_eq == m_eq && self.m_in == m_in && self.j.len() == n * n {
            return;
        }
        let m = m_eq + m_in;
        *self = Workspace {
            n,
            m_eq,
            m_in,
            h_copy: vec![0.0; n * n],
            factor_valid: false,
            lfac: vec![0.0; n * n],
            linvt: vec![0.0; n * n],
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            nmat: vec![0.0; n * m],
            c: vec![0.0; m],
            inv_norm: vec![0.0; m],
            kind: vec![RowKind::Normal; m],
            single: vec![DENSE; m],
            a_copy: vec![0.0; n * m],
            normals_valid: false,
            active: Vec::with_capacity(n),
            is_active: vec![false; m],
            u: vec![0.0; n],
            x: vec![0.0; n],
            x0: vec![0.0; n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            rv: vec![0.0; n],
            tmp: vec![0.0; n],
        };
    }

    /// Cholesky `H = L L^T` and `L^{-T}`, unless `H` is unchanged.
    fn factor(&mut self, h: &[f64], reuse: bool) -> Result<(), QpError> {
        let n = self.n;
        if reuse && self.factor_valid && self.h_copy == h {
            return Ok(());
        }
        self.factor_valid = false;
        self.h_copy.copy_from_slice(h);
        let l = &mut self.lfac;
        l.copy_from_slice(h);
        // Left-looking column Cholesky on the lower triangle.
        for jc in 0..n {
            for k in 0..jc {
                let ljk = l[k * n + jc];
                if ljk != 0.0 {
                    let (left, right) = l.split_at_mut(jc * n);
                    let colk = &left[k * n + jc..k * n + n];
                    let colj = &mut right[jc..n];
                    for (a, b) in colj.iter_mut().zip(colk) {
                        *a -= ljk * b;
                    }
                }
            }
            let pivot = l[jc * n + jc];
            let scale = h[jc * n + jc].abs().max(f64::MIN_POSITIVE);
            if !pivot.is_finite() || pivot <= 1e-14 * scale {
                return Err(QpError::NotPositiveDefinite {
                    pivot: jc,
                    value: pivot,
                });
            }
            let sq = pivot.sqrt();
            let inv = 1.0 / sq;
            l[jc * n + jc] = sq;
            for v in &mut l[jc * n + jc + 1..jc * n + n] {
                *v *= inv;
            }
            // Zero the strict upper part of the column, so the buffer holds L exactly.
            for v in &mut l[jc * n..jc * n + jc] {
                *v = 0.0;
            }
        }
        // L^{-T}: column j solves L^T y = e_j (back substitution; y_i = 0 for i > j).
        let li = &mut self.linvt;
        let inv_diag = &mut self.tmp;
        for (k, v) in inv_diag.iter_mut().enumerate() {
            *v = 1.0 / l[k * n + k];
        }
        li.fill(0.0);
        for jc in 0..n {
            let col = &mut li[jc * n..(jc + 1) * n];
            col[jc] = inv_diag[jc];
            for i in (0..jc).rev() {
                let s = dot(&l[i * n + i + 1..i * n + jc + 1], &col[i + 1..=jc]);
                col[i] = -s * inv_diag[i];
            }
        }
        self.factor_valid = true;
        Ok(())
    }

    /// Copies the constraints as unit normals of `n^T x >= c`. When `reuse` is set and `A_eq`,
    /// `A_in` are bit-identical to the previous solve's, the normals are kept and only `c` is
    /// recomputed (the same arithmetic, so the same values).
    fn load_constraints(&mut self, p: &QpProblem, reuse: bool) {
        let (n, m_eq, m_in) = (self.n, self.m_eq, self.m_in);
        let (a_eq, a_in) = (p.a_eq().as_slice(), p.a_in().as_slice());
        let split = n * m_eq;
        let same = reuse
            && self.normals_valid
            && bit_equal(&self.a_copy[..split], a_eq)
            && bit_equal(&self.a_copy[split..], a_in);
        let blocks = [(p.b_eq(), 0usize, m_eq), (p.b_in(), m_eq, m_in)];
        if same {
            for (b, off, m) in blocks {
                for i in 0..m {
                    let g = off + i;
                    self.c[g] = match self.kind[g] {
                        RowKind::Zero => b[i],
                        _ => b[i] * -self.inv_norm[g],
                    };
                    if self.kind[g] == RowKind::Redundant {
                        self.kind[g] = RowKind::Normal;
                    }
                    self.is_active[g] = false;
                }
            }
            return;
        }
        self.a_copy[..split].copy_from_slice(a_eq);
        self.a_copy[split..].copy_from_slice(a_in);
        self.normals_valid = true;
        for (a, (b, off, m)) in [a_eq, a_in].into_iter().zip(blocks) {
            for i in 0..m {
                let g = off + i;
                let col = &mut self.nmat[g * n..(g + 1) * n];
                let mut nrm2 = 0.0;
                let mut nonzeros = 0;
                let mut last = DENSE;
                for (k, v) in col.iter_mut().enumerate() {
                    let aik = a[k * m + i];
                    *v = aik;
                    nrm2 += aik * aik;
                    if aik != 0.0 {
                        nonzeros += 1;
                        last = k;
                    }
                }
                self.single[g] = if nonzeros == 1 { last } else { DENSE };
                let nrm = nrm2.sqrt();
                if nrm == 0.0 {
                    self.kind[g] = RowKind::Zero;
                    self.inv_norm[g] = 0.0;
                    self.c[g] = b[i];
                } else {
                    let s = -1.0 / nrm;
                    for v in col.iter_mut() {
                        *v *= s;
                    }
                    self.kind[g] = RowKind::Normal;
                    self.inv_norm[g] = 1.0 / nrm;
                    self.c[g] = b[i] * s;
                }
                self.is_active[g] = false;
            }
        }
    }

    /// `n_g^T v`. A row with one non-zero entry `n_gj` costs one product: `n_gj v_j + 0`
    /// equals the four-way [`dot`] exactly for finite `v` (the other products are zeros, which
    /// leave the partial sums at `+0`).
    #[inline]
    fn row_dot(&self, g: usize, v: &[f64]) -> f64 {
        let n = self.n;
        match self.single[g] {
            DENSE => dot(&self.nmat[g * n..(g + 1) * n], v),
            j => self.nmat[g * n + j] * v[j] + 0.0,
        }
    }

    /// `s_g(x) = n_g^T x - c_g`.
    fn slack(&self, g: usize) -> f64 {
        self.row_dot(g, &self.x) - self.c[g]
    }

    /// `d = J^T n_g`; returns `(|d|^2, |d2|^2)` with `d2 = d[q..]`.
    fn compute_d(&mut self, g: usize) -> (f64, f64) {
        let n = self.n;
        let q = self.active.len();
        let ng = &self.nmat[g * n..(g + 1) * n];
        let single = self.single[g];
        let (mut all, mut tail) = (0.0, 0.0);
        for k in 0..n {
            let v = match single {
                DENSE => dot(&self.j[k * n..(k + 1) * n], ng),
                // As in `row_dot`.
                j => self.j[k * n + j] * ng[j] + 0.0,
            };
            self.d[k] = v;
            all += v * v;
            if k >= q {
                tail += v * v;
            }
        }
        (all, tail)
    }

    /// `z = J2 d2` and `r = R^{-1} d1`.
    fn compute_step(&mut self) {
        let n = self.n;
        let q = self.active.len();
        self.z.fill(0.0);
        for k in q..n {
            let dk = self.d[k];
            if dk != 0.0 {
                axpy(dk, &self.j[k * n..(k + 1) * n], &mut self.z);
            }
        }
        self.rv[..q].copy_from_slice(&self.d[..q]);
        back_substitute(&self.r, n, q, &mut self.rv);
    }

    /// Adds row `g` (with `d = J^T n_g` already computed and `|d2| > 0`) to the factorisation.
    /// The caller stores its multiplier at `u[q]` (`q` before the call).
    ///
    /// One Householder reflection `P = I - beta v v^T` on columns `q..n` of `J` maps
    /// `d2 = d[q..]` to `alpha e_1`, `alpha = -sign(d2_0) |d2|`: `J2 <- J2 P` keeps
    /// `J^T n_g = [d1; alpha; 0]`. This is the paper's sequence of Givens rotations in one
    /// orthogonal step, at 4 n (n - q) instead of 6 n (n - q) flops.
    fn add(&mut self, g: usize) {
        let n = self.n;
        let q = self.active.len();
        if n - q > 1 {
            let d2 = &mut self.d[q..n];
            let sigma = dot(d2, d2).sqrt();
            let alpha = if d2[0] > 0.0 { -sigma } else { sigma };
            // v = d2 - alpha e_1 (stored in d2), v^T v = 2 sigma (sigma + |d2_0|).
            let vtv = 2.0 * sigma * (sigma + d2[0].abs());
            d2[0] -= alpha;
            let beta = 2.0 / vtv;
            // w = J2 v, then J2 -= beta w v^T.
            let w = &mut self.tmp;
            w.fill(0.0);
            for (k, &vk) in d2.iter().enumerate() {
                if vk != 0.0 {
                    axpy(vk, &self.j[(q + k) * n..(q + k + 1) * n], w);
                }
            }
            for (k, &vk) in d2.iter().enumerate() {
                if vk != 0.0 {
                    axpy(-beta * vk, w, &mut self.j[(q + k) * n..(q + k + 1) * n]);
                }
            }
            self.d[q] = alpha;
        }
        let col = &mut self.r[q * n..q * n + q + 1];
        col.copy_from_slice(&self.d[..=q]);
        self.active.push(g);
        self.is_active[g] = true;
    }

    /// Drops the `k`-th active row (factorisation, active list and multipliers).
    fn drop_at(&mut self, k: usize) {
        let n = self.n;
        let q = self.active.len();
        // Shift the columns of R left; column c+1 has c+2 stored entries.
        for col in k..q - 1 {
            let (dst, src) = self.r.split_at_mut((col + 1) * n);
            dst[col * n..col * n + col + 2].copy_from_slice(&src[..col + 2]);
        }
        // Restore the triangle: zero R[j+1, j] for j = k .. q-2.
        for jj in k..q - 1 {
            let a = self.r[jj * n + jj];
            let b = self.r[jj * n + jj + 1];
            if b == 0.0 {
                continue;
            }
            let h = (a * a + b * b).sqrt();
            let (c, s) = (a / h, b / h);
            self.r[jj * n + jj] = h;
            self.r[jj * n + jj + 1] = 0.0;
            for col in jj + 1..q - 1 {
                let x = self.r[col * n + jj];
                let y = self.r[col * n + jj + 1];
                self.r[col * n + jj] = c * x + s * y;
                self.r[col * n + jj + 1] = -s * x + c * y;
            }
            rotate_columns(&mut self.j, n, jj, c, s);
        }
        let g = self.active.remove(k);
        self.is_active[g] = false;
        self.u.copy_within(k + 1..q, k);
    }

    /// `(x, u)` = minimiser with the active rows as equalities:
    /// `w = R^{-T}(c_A - N^T x0)`, `x = x0 + J1 w`, `u = R^{-1} w`.
    fn solve_eqp(&mut self) {
        let n = self.n;
        let q = self.active.len();
        for k in 0..q {
            let g = self.active[k];
            self.tmp[k] = self.c[g] - self.row_dot(g, &self.x0);
        }
        // Forward substitution with R^T (column i of R holds row i of R^T).
        for i in 0..q {
            let col = &self.r[i * n..i * n + i];
            let s = dot(col, &self.tmp[..i]);
            self.tmp[i] = (self.tmp[i] - s) / self.r[i * n + i];
        }
        self.x.copy_from_slice(&self.x0);
        for k in 0..q {
            axpy(self.tmp[k], &self.j[k * n..(k + 1) * n], &mut self.x);
        }
        self.u[..q].copy_from_slice(&self.tmp[..q]);
        back_substitute(&self.r, n, q, &mut self.u);
    }
}

/// Marks a row with more than one non-zero entry in `Workspace::single`.
const DENSE: usize = usize::MAX;

/// Bitwise equality (unlike `==`, it tells `0.0` from `-0.0`).
fn bit_equal(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[inline]
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Solves `R v = v` in place for the leading `q x q` upper triangle of `r` (leading dim `n`).
fn back_substitute(r: &[f64], n: usize, q: usize, v: &mut [f64]) {
    for k in (0..q).rev() {
        let col = &r[k * n..k * n + k + 1];
        let vk = v[k] / col[k];
        v[k] = vk;
        if vk != 0.0 {
            for (vi, rik) in v[..k].iter_mut().zip(&col[..k]) {
                *vi -= rik * vk;
            }
        }
    }
}

/// `(J[:, a], J[:, a+1]) <- (c J[:, a] + s J[:, a+1], -s J[:, a] + c J[:, a+1])`.
#[inline]
fn rotate_columns(j: &mut [f64], n: usize, a: usize, c: f64, s: f64) {
    let (left, right) = j.split_at_mut((a + 1) * n);
    let ca = &mut left[a * n..];
    let cb = &mut right[..n];
    for (x, y) in ca.iter_mut().zip(cb.iter_mut()) {
        let (xv, yv) = (*x, *y);
        *x = c * xv + s * yv;
        *y = -s * xv + c * yv;
    }
}

/// The dense Goldfarb-Idnani solver (see the module documentation).
///
/// Needs `H` positive definite: a failed Cholesky factorisation returns
/// `Err(QpError::NotPositiveDefinite)`.
#[derive(Debug, Clone, Default)]
pub struct GoldfarbIdnani {
    pub settings: GoldfarbIdnaniSettings,
    ws: Workspace,
}

impl GoldfarbIdnani {
    pub fn new(settings: GoldfarbIdnaniSettings) -> Self {
        Self {
            settings,
            ws: Workspace::default(),
        }
    }

    /// A solver whose workspace is already sized for `(n, m_eq, m_in)`.
    pub fn with_dims(settings: GoldfarbIdnaniSettings, n: usize, m_eq: usize, m_in: usize) -> Self {
        let mut s = Self::new(settings);
        s.ws.ensure(n, m_eq, m_in);
        s
    }

    /// Solves into `out`, reusing its buffers: no allocation once the workspace and `out` have
    /// the problem's size.
    pub fn solve_into(&mut self, problem: &QpProblem, out: &mut QpSolution) -> Result<(), QpError> {
        self.run(problem, &[], out)
    }

    /// [`GoldfarbIdnani::solve_into`] from an initial guess of the active inequality rows
    /// (indices into `A_in`, for example a previous `active_set`; duplicates are ignored).
    /// The optimum is the same as for a cold start.
    pub fn solve_warm_into(
        &mut self,
        problem: &QpProblem,
        initial_active_set: &[usize],
        out: &mut QpSolution,
    ) -> Result<(), QpError> {
        self.run(problem, initial_active_set, out)
    }

    fn run(&mut self, p: &QpProblem, warm: &[usize], out: &mut QpSolution) -> Result<(), QpError> {
        let (n, m_eq, m_in) = p.dims();
        if let Some(&index) = warm.iter().find(|&&i| i >= m_in) {
            return Err(QpError::InvalidActiveSet { index, m_in });
        }
        self.ws.ensure(n, m_eq, m_in);
        self.ws
            .factor(p.h().as_slice(), self.settings.reuse_factorization)?;
        self.ws
            .load_constraints(p, self.settings.reuse_factorization);
        out.fit(n, m_eq, m_in);
        let (status, iterations) = self.iterate(p, warm);
        self.write_solution(p, status, iterations, out);
        Ok(())
    }

    /// Steps 0-2 of the method; returns the status and the number of active-set changes.
    fn iterate(&mut self, p: &QpProblem, warm: &[usize]) -> (QpStatus, usize) {
        let ws = &mut self.ws;
        let st = &self.settings;
        let (n, m_eq, m_in) = (ws.n, ws.m_eq, ws.m_in);
        let max_iter = st.max_iter.unwrap_or(10 * (n + m_eq + m_in) + 100);
        let dep2 = st.dependency_tol * st.dependency_tol;

        // Step 0: x0 = -H^{-1} f = -L^{-T} (L^{-T})^T f; J = L^{-T}.
        let f = p.f().as_slice();
        for k in 0..n {
            ws.tmp[k] = dot(&ws.linvt[k * n..k * n + k + 1], &f[..=k]);
        }
        ws.x0.fill(0.0);
        for k in 0..n {
            let tk = -ws.tmp[k];
            axpy(tk, &ws.linvt[k * n..k * n + k + 1], &mut ws.x0[..=k]);
        }
        ws.j.copy_from_slice(&ws.linvt);
        ws.active.clear();

        // Zero rows are decided here.
        let mut infeasible = false;
        for g in 0..m_eq + m_in {
            if ws.kind[g] == RowKind::Zero {
                let b = ws.c[g];
                let bad = if g < m_eq {
                    b.abs() > st.eq_consistency_tol
                } else {
                    b < -st.feas_tol
                };
                infeasible |= bad;
            }
        }
        if infeasible {
            ws.x.copy_from_slice(&ws.x0);
            return (QpStatus::Infeasible, 0);
        }

        // Equalities, then the warm-start rows, into the factorisation.
        for g in 0..m_eq {
            if ws.kind[g] != RowKind::Normal {
                continue;
            }
            let (all, tail) = ws.compute_d(g);
            if tail <= dep2 * all {
                ws.kind[g] = RowKind::Redundant;
                continue;
            }
            ws.add(g);
        }
        for &i in warm {
            let g = m_eq + i;
            if ws.kind[g] != RowKind::Normal || ws.is_active[g] || ws.active.len() == n {
                continue;
            }
            let (all, tail) = ws.compute_d(g);
            if tail > dep2 * all {
                ws.add(g);
            }
        }
        ws.solve_eqp();
        let mut iterations = 0;
        // Restore dual feasibility of a warm start: drop negative inequality multipliers.
        loop {
            let q = ws.active.len();
            let mut worst = None;
            let mut worst_u = 0.0;
            for k in 0..q {
                if ws.active[k] >= m_eq && ws.u[k] < worst_u {
                    worst_u = ws.u[k];
                    worst = Some(k);
                }
            }
            match worst {
                None => break,
                Some(k) => {
                    ws.drop_at(k);
                    ws.solve_eqp();
                    iterations += 1;
                }
            }
        }
        // Redundant equalities must hold where the independent ones do.
        let xinf = inf_norm(&ws.x);
        for g in 0..m_eq {
            if ws.kind[g] == RowKind::Redundant {
                let s = ws.slack(g);
                if s.abs() > st.eq_consistency_tol * (1.0 + ws.c[g].abs() + xinf) {
                    return (QpStatus::Infeasible, iterations);
                }
            }
        }

        // Steps 1-2.
        loop {
            if !ws.x.iter().all(|v| v.is_finite()) {
                return (QpStatus::NumericalError, iterations);
            }
            // Step 1: the most violated inactive inequality.
            let xinf = inf_norm(&ws.x);
            let mut p_row = usize::MAX;
            let mut p_s = 0.0;
            for g in m_eq..m_eq + m_in {
                if ws.is_active[g] || ws.kind[g] != RowKind::Normal {
                    continue;
                }
                let s = ws.slack(g);
                if s < p_s && s < -st.feas_tol * (1.0 + ws.c[g].abs() + xinf) {
                    p_s = s;
                    p_row = g;
                }
            }
            if p_row == usize::MAX {
                return (QpStatus::Optimal, iterations);
            }
            let mut u_p = 0.0;
            // Step 2.
            loop {
                if iterations >= max_iter {
                    return (QpStatus::IterationLimit, iterations);
                }
                iterations += 1;
                let q = ws.active.len();
                let (all, tail) = ws.compute_d(p_row);
                ws.compute_step();
                let dependent = tail <= dep2 * all;
                // Partial step t1 over active inequalities with r_j > 0.
                let rmax = ws.rv[..q].iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let rthr = 1e-12 * rmax;
                let mut t1 = f64::INFINITY;
                let mut l = usize::MAX;
                for k in 0..q {
                    if ws.active[k] >= m_eq && ws.rv[k] > rthr {
                        let ratio = ws.u[k].max(0.0) / ws.rv[k];
                        if ratio < t1 {
                            t1 = ratio;
                            l = k;
                        }
                    }
                }
                let t2 = if dependent {
                    f64::INFINITY
                } else {
                    -ws.slack(p_row) / tail
                };
                if t1 == f64::INFINITY && t2 == f64::INFINITY {
                    return (QpStatus::Infeasible, iterations);
                }
                let t = t1.min(t2);
                if t2.is_finite() {
                    let (z, x) = (&ws.z, &mut ws.x);
                    axpy(t, z, x);
                }
                for k in 0..q {
                    ws.u[k] -= t * ws.rv[k];
                }
                u_p += t;
                if t2 <= t1 {
                    // Full step: add p.
                    ws.add(p_row);
                    ws.u[q] = u_p;
                    break;
                }
                // Partial step: drop l.
                ws.u[l] = 0.0;
                ws.drop_at(l);
            }
        }
    }

    fn write_solution(
        &self,
        p: &QpProblem,
        status: QpStatus,
        iterations: usize,
        out: &mut QpSolution,
    ) {
        let ws = &self.ws;
        let m_eq = ws.m_eq;
        out.status = status;
        out.iterations = iterations;
        out.x.as_mut_slice().copy_from_slice(&ws.x);
        out.eq_multipliers.fill(0.0);
        out.ineq_multipliers.fill(0.0);
        out.active_set.clear();
        for (k, &g) in ws.active.iter().enumerate() {
            let u = ws.u[k] * ws.inv_norm[g];
            if g < m_eq {
                out.eq_multipliers[g] = u;
            } else {
                out.ineq_multipliers[g - m_eq] = u.max(0.0);
                out.active_set.push(g - m_eq);
            }
        }
        out.active_set.sort_unstable();
        out.objective = match status {
            QpStatus::Infeasible => f64::INFINITY,
            _ => objective_of(p.h(), p.f(), &ws.x),
        };
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

impl QpSolver for GoldfarbIdnani {
    fn solve(&mut self, problem: &QpProblem) -> Result<QpSolution, QpError> {
        let (n, m_eq, m_in) = problem.dims();
        let mut out = QpSolution::with_dims(n, m_eq, m_in);
        self.run(problem, &[], &mut out)?;
        Ok(out)
    }

    fn solve_warm(
        &mut self,
        problem: &QpProblem,
        initial_active_set: &[usize],
    ) -> Result<QpSolution, QpError> {
        let (n, m_eq, m_in) = problem.dims();
        let mut out = QpSolution::with_dims(n, m_eq, m_in);
        self.run(problem, initial_active_set, &mut out)?;
        Ok(out)
    }

    fn name(&self) -> &'static str {
        "goldfarb-idnani"
    }
}

/// How the rows `a y <= b` stand at a point, judged with the Goldfarb-Idnani solver's own test
/// (step 1 of the module docs: a row is violated when its normalised slack
/// `(b - a y) / |a| < -feas_tol (1 + |b| / |a| + |y|_inf)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowsAt {
    /// Every row holds with room to spare.
    Hold,
    /// A row is violated by far more than the tolerance.
    Violated,
    /// Too close to the tolerance to call without the solver.
    Unclear,
}

/// Relative band around the solver's threshold in which [`rows_at`] defers to the solver (its
/// own rounding of `y` is of the order of 1e-15 relative). Callers use it to skip a solve
/// whose outcome a point already decides.
const UNCLEAR_BAND: f64 = 1e-7;

pub(crate) fn rows_at(a: &DMatrix<f64>, b: &[f64], y: &DVector<f64>, feas_tol: f64) -> RowsAt {
    let yinf = y.amax();
    let mut verdict = RowsAt::Hold;
    for (i, &bi) in b.iter().enumerate().take(a.nrows()) {
        let row = a.row(i);
        match row_at(row.tr_dot(y), row.norm(), bi, yinf, feas_tol) {
            RowsAt::Violated => return RowsAt::Violated,
            RowsAt::Unclear => verdict = RowsAt::Unclear,
            RowsAt::Hold => {}
        }
    }
    verdict
}

/// How one row `a y <= b` stands (see [`rows_at`]), from `a y`, `|a|`, `b` and `|y|_inf`.
pub(crate) fn row_at(ay: f64, norm: f64, b: f64, yinf: f64, feas_tol: f64) -> RowsAt {
    let (slack, scale) = if norm == 0.0 {
        (b, 1.0)
    } else {
        ((b - ay) / norm, 1.0 + b.abs() / norm + yinf)
    };
    let threshold = -feas_tol * scale;
    if slack < threshold - UNCLEAR_BAND * scale {
        RowsAt::Violated
    } else if slack < threshold + UNCLEAR_BAND * scale {
        RowsAt::Unclear
    } else {
        RowsAt::Hold
    }
}
