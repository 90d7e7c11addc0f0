//! The robot's "can reach" test of eq. 23, over a short horizon (DESIGN.md 2.7).
//!
//! The paper leaves open when a sample `x = [q; qd]` in cell `Y` "can reach" the neighbour
//! `Y'`. Here it can when some admissible input makes the output move toward `Y'` after a
//! short horizon `h`:
//!
//! ```text
//! max_u  d . J_y(q) (qd + h qdd(u))  >  0      (d: the unit action vector toward Y')
//! s.t.   M qdd + b = S^T u + J_c^T F_c,   J_c qdd + Jdot_c qd = 0      (eq. 14's dynamics)
//!        W_c F_c <= 0,   |u| <= u_max                                 (CWC, torque limits)
//! ```
//!
//! with the acceleration held over `h`. With `x` fixed, the contact condition gives the wrench
//! as an affine map of the input, `F_c = G u + g` with `G = -Lambda J_c M^-1 S^T`,
//! `g = Lambda (J_c M^-1 b - Jdot_c qd)` and `Lambda = (J_c M^-1 J_c^T)^-1`, and then
//! `qdd = P u + p`. What is left is a linear programme in `u` alone (`n_u` variables, `2 n_u`
//! bounds and the cone rows). It is solved as the QP `min 1/2 eps |u|^2 - c^T u` by the
//! Goldfarb-Idnani solver (which needs a positive definite Hessian), with
//! `eps = 1e-6 |c| / u_max`: the regularisation can lower the LP's optimum by at most
//! `eps n_u u_max^2 / 2 = 5e-7 n_u |c| u_max`, negligible against the LP's range `|c| u_max`,
//! and a positive value it finds is a certificate (its `u` is admissible). At `h -> 0` the test
//! degenerates into the sign of the sampled output velocity (the `VelocityOracle`), which is
//! what DESIGN.md warns against; `h` is a setting.
//!
//! # Per sample: the maps
//!
//! The per-state maps are computed once per sample and serve every direction of that sample
//! ([`ReachTester::can_reach_each`], which the waypoint model calls per sample, one tester per
//! cell, cells in parallel). With `M = L L^T` and one forward substitution
//! `Y = L^-1 [S^T | J_c^T | b | J_y^T]`, every product of the maps is a Gram product of `Y`'s
//! columns: `J_c M^-1 S^T = Y_c^T Y_s`, `Lambda^-1 = Y_c^T Y_c`, `J_y M^-1 S^T = Y_y^T Y_s`, ...
//! The tester owns every buffer (the dynamics data, the contact terms, the factors, the maps,
//! the QP and its solver), so a sample allocates nothing; only the buffers persist between
//! samples, so memory does not grow with the sample count. The output Jacobian `J_y` is
//! analytic ([`OutputMap::jacobian_into`]). A state whose `M` or `J_c M^-1 J_c^T` is singular
//! (redundant contacts) cannot be tested and counts as not reaching.
//!
//! # Per direction: few QPs
//!
//! - **Witnesses.** An admissible input found for one direction certifies every other
//!   direction `d` its output velocity `w = A u + a` already moves along (`d . w > 0`, the same
//!   strict test as the QP's own progress), so the QP is solved only for the directions no
//!   earlier solution certifies. The tester solves the first direction's, then
//!   always the one that the witnesses so far miss by the most. `can_reach_each` can therefore
//!   differ from `can_reach` (one QP per direction) only where the LP's optimum lies above zero
//!   by less than the regularisation's bound.
//! - **`H = I`.** The QP is solved in the equivalent form `min 1/2 |u|^2 - (c / eps)^T u` (the
//!   objective divided by `eps`: the same minimiser), so its factor is computed once per tester.
//! - **Warm starts.** Each direction's QP starts from the active rows of the same direction's
//!   last QP in the tester (the cell's previous sample, whose optimal vertex is usually close):
//!   the optimum of the strictly convex QP does not depend on the start, only the active-set
//!   path does. One tester per cell keeps that history independent of the thread count.
//!
//! On `experiments/valkyrie.yaml` (40 105 tested samples, 20 of the 26 directions open on
//! average), the witnesses' order and the warm starts took the QPs from 116 035 (2.9 per
//! sample) to 96 675 (2.4) and their active-set changes from 3.20 M to 0.55 M.

use nalgebra::{DMatrix, DVector};
use robots::contact::{contact_dim, contact_terms_into, Contact, ContactTerms};
use robots::dynamics::{crba, placed_rnea, Data};
use robots::Model;

use super::{ReachOracle, ReachTester};
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus};
use crate::small_linalg::{cholesky_lower, dot, solve_lower, solve_lower_transposed};
use crate::srs::OutputMap;

/// The affine maps of one state: `J_y (qd + h qdd(u)) = A u + a`, and the constraints
/// `C u <= c` (torque limits, then the cone rows of `W_c (G u + g) <= 0`).
struct StateMaps {
    a: DMatrix<f64>,
    a0: DVector<f64>,
    c: DMatrix<f64>,
    c0: DVector<f64>,
}

/// The short-horizon reach test over a set of states (the SRS's kept states).
pub struct ShortHorizonOracle<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    output: &'a OutputMap,
    states: &'a [DVector<f64>],
    horizon: f64,
}

impl<'a> ShortHorizonOracle<'a> {
    /// `states[i]` is the state of sample `i` (the index the waypoint model passes).
    pub fn new(
        model: &'a Model,
        contacts: &'a [Contact],
        output: &'a OutputMap,
        states: &'a [DVector<f64>],
        horizon: f64,
    ) -> Self {
        Self {
            model,
            contacts,
            output,
            states,
            horizon,
        }
    }

    /// `max_u d . J_y (qd + h qdd(u))` for sample `sample` (`None`: not testable, or the
    /// constraints admit no input).
    pub fn best_progress(&self, sample: usize, direction: &[f64]) -> Option<f64> {
        let mut tester = Tester::new(self);
        tester.maps(sample)?;
        tester
            .extreme_input(direction, &mut Vec::new())
            .map(|e| e.progress)
    }
}

/// The buffers of the maps of one state (module docs), sized once per tester.
struct MapBuffers {
    data: Data<f64>,
    terms: ContactTerms<f64>,
    q: DVector<f64>,
    qd: DVector<f64>,
    zero: DVector<f64>,
    /// The output frame's `6 x nv` Jacobian, and `J_y`.
    rows: DMatrix<f64>,
    jy: DMatrix<f64>,
    /// `L` of `M = L L^T`, then `Y = L^-1 [S^T | J_c^T | b | J_y^T]` (`nv x (nu + nc + 1 + ny)`).
    factor: Vec<f64>,
    y: Vec<f64>,
    /// `Lambda^-1 = Y_c^T Y_c` and its factor; `[G | g]` (`nc x (nu + 1)`), first its
    /// right-hand side `[-Y_c^T Y_s | Y_c^T y_b - Jdot_c qd]`.
    lambda: Vec<f64>,
    wrench: Vec<f64>,
    /// One row of `Y_y^T Y_c` (`nc`).
    jy_minv_jct: Vec<f64>,
    /// Per input `k`, its actuated joint: the first row where column `k` of `Y_s` can be
    /// non-zero.
    first_actuated: Vec<usize>,
}

/// One contact's block of the block-diagonal cone `W_c`: its first row, row count, first
/// wrench entry and wrench dimension.
#[derive(Clone, Copy)]
struct ConeBlock {
    row: usize,
    rows: usize,
    col: usize,
    cols: usize,
}

impl MapBuffers {
    /// The kinematics and dynamics terms of state `x`, `M = L L^T`, and
    /// `Y = L^-1 [S^T | J_c^T | b | J_y^T]` (`None`: `M` is singular).
    fn factor_and_solve(&mut self, o: &ShortHorizonOracle, x: &DVector<f64>) -> Option<()> {
        let model = o.model;
        let (nv, nu) = (model.nv(), model.nu());
        let nc = self.terms.jacobian.nrows();
        let ny = self.jy.nrows();
        self.q.copy_from(&x.rows(0, model.nq()));
        self.qd.copy_from(&x.rows(model.nq(), nv));
        // The kinematics of crba serve the bias (rnea at qdd = 0) as well.
        self.factor
            .copy_from_slice(crba(model, &mut self.data, &self.q).as_slice());
        let bias = placed_rnea(model, &mut self.data, &self.qd, &self.zero, -model.gravity);
        let (yc, yb, yy) = (nu * nv, (nu + nc) * nv, (nu + nc + 1) * nv);
        self.y[yb..yy].copy_from_slice(bias.as_slice());
        contact_terms_into(
            model,
            &mut self.data,
            o.contacts,
            &self.q,
            &self.qd,
            &mut self.terms,
        );
        o.output
            .jacobian_into(model, &mut self.data, &self.q, &mut self.rows, &mut self.jy);
        if !cholesky_lower(&mut self.factor, nv) {
            return None;
        }
        self.y[..yc].fill(0.0);
        for (k, &j) in model.actuated.iter().enumerate() {
            self.y[k * nv + j] = 1.0;
        }
        transpose_into(&self.terms.jacobian, &mut self.y[yc..yb]);
        transpose_into(&self.jy, &mut self.y[yy..]);
        solve_lower(&self.factor, nv, &mut self.y, nu + nc + 1 + ny);
        Some(())
    }

    /// `[G | g] = Lambda [-J_c M^-1 S^T | J_c M^-1 b - Jdot_c qd]` into `wrench`, from `Y`'s
    /// Gram products (`None`: `Lambda^-1` is singular). Column `k` of `Y_s = L^-1 S^T` is zero
    /// above row `first_actuated[k]`, so its products start there.
    fn contact_wrench_map(&mut self, nu: usize) -> Option<()> {
        let nc = self.terms.jacobian.nrows();
        if nc == 0 {
            return Some(());
        }
        let nv = self.q.len();
        let col = |k: usize| &self.y[k * nv..(k + 1) * nv];
        for i in 0..nc {
            let yci = col(nu + i);
            // The lower triangle is all the factorisation reads.
            for j in 0..=i {
                self.lambda[j * nc + i] = dot(yci, col(nu + j));
            }
            for (k, &from) in self.first_actuated.iter().enumerate() {
                self.wrench[k * nc + i] = -dot(&yci[from..], &col(k)[from..]);
            }
            self.wrench[nu * nc + i] = dot(yci, col(nu + nc)) - self.terms.jdot_qd[i];
        }
        if !cholesky_lower(&mut self.lambda, nc) {
            return None;
        }
        solve_lower(&self.lambda, nc, &mut self.wrench, nu + 1);
        solve_lower_transposed(&self.lambda, nc, &mut self.wrench, nu + 1);
        Some(())
    }

    /// `A = h (Y_y^T Y_s + (Y_y^T Y_c) G)`, `a = J_y qd + h ((Y_y^T Y_c) g - Y_y^T y_b)` and the
    /// cone rows `W_c G u <= -W_c g` (block by block) into `maps`.
    fn output_and_cone_maps(
        &mut self,
        o: &ShortHorizonOracle,
        blocks: &[ConeBlock],
        maps: &mut StateMaps,
    ) {
        let (nv, nu) = (o.model.nv(), o.model.nu());
        let nc = self.terms.jacobian.nrows();
        let ny = self.jy.nrows();
        let h = o.horizon;
        let y = &self.y;
        let col = |k: usize| &y[k * nv..(k + 1) * nv];
        let (g_mat, g0) = self.wrench.split_at(nu * nc);
        for r in 0..ny {
            let yyr = col(nu + nc + 1 + r);
            for i in 0..nc {
                self.jy_minv_jct[i] = dot(yyr, col(nu + i));
            }
            let hyc = &self.jy_minv_jct[..nc];
            for (k, &from) in self.first_actuated.iter().enumerate() {
                let through_contacts = dot(hyc, &g_mat[k * nc..(k + 1) * nc]);
                maps.a[(r, k)] = h * (dot(&yyr[from..], &col(k)[from..]) + through_contacts);
            }
            let drift = dot(hyc, g0) - dot(yyr, col(nu + nc));
            let jy_qd = dot(self.jy.row(r).transpose().as_slice(), self.qd.as_slice());
            maps.a0[r] = jy_qd + h * drift;
        }
        let m = maps.c.nrows();
        let cone = self.terms.cone.as_slice();
        let cone_rows = self.terms.cone.nrows();
        let (c, c0) = (maps.c.as_mut_slice(), maps.c0.as_mut_slice());
        for k in 0..=nu {
            // Column k of W_c G (k = nu: W_c g, negated into c0).
            let (out, wrench) = if k < nu {
                (
                    &mut c[k * m + 2 * nu..(k + 1) * m],
                    &g_mat[k * nc..(k + 1) * nc],
                )
            } else {
                (&mut c0[2 * nu..], g0)
            };
            out.fill(0.0);
            for blk in blocks {
                let rows = &mut out[blk.row..blk.row + blk.rows];
                for i in blk.col..blk.col + blk.cols {
                    let wi = &cone[i * cone_rows + blk.row..i * cone_rows + blk.row + blk.rows];
                    let gi = wrench[i];
                    for (v, w) in rows.iter_mut().zip(wi) {
                        *v += w * gi;
                    }
                }
            }
            if k == nu {
                for v in out.iter_mut() {
                    *v = -*v;
                }
            }
        }
    }
}

/// Writes the transpose of `m` (`r x n`) into `out` (`n x r`, column-major): column `i` of
/// `out` is row `i` of `m`.
fn transpose_into(m: &DMatrix<f64>, out: &mut [f64]) {
    let (r, n) = m.shape();
    for (i, column) in out[..r * n].chunks_exact_mut(n).enumerate() {
        for (j, v) in column.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
}

/// The extreme input of one direction: its progress `d . (A u + a)`, and whether an admissible
/// input gives it (its output velocity `w = A u + a` is then in the tester's `velocity`; not
/// when no input moves the output and only the drift counts).
struct Extreme {
    progress: f64,
    witness: bool,
}

/// The reach test of one cell's samples, with every buffer of the per-sample work.
struct Tester<'o> {
    oracle: &'o ShortHorizonOracle<'o>,
    buffers: MapBuffers,
    cone_blocks: Vec<ConeBlock>,
    maps: StateMaps,
    /// The largest torque limit, for the regularisation's scale.
    u_max: f64,
    problem: QpProblem,
    solver: GoldfarbIdnani,
    solution: QpSolution,
    grad: DVector<f64>,
    f: Vec<f64>,
    velocity: DVector<f64>,
    /// Per direction, `max_w d . w` over the output velocities `w` of this sample's admissible
    /// inputs found so far (NaN once its QP is solved).
    best: Vec<f64>,
    /// Per direction (by its index in the caller's list), the active rows of its last solved
    /// QP: the warm start of the next sample's QP along it.
    warm: Vec<Vec<usize>>,
}

impl<'o> Tester<'o> {
    fn new(oracle: &'o ShortHorizonOracle<'o>) -> Self {
        let model = oracle.model;
        let (nv, nu) = (model.nv(), model.nu());
        let nc = contact_dim(oracle.contacts);
        let ny = oracle.output.dim();
        let terms = ContactTerms::zeros(model, oracle.contacts);
        let rows = 2 * nu + terms.cone.nrows();
        let mut c = DMatrix::zeros(rows, nu);
        let mut c0 = DVector::zeros(rows);
        let mut u_max = 0.0f64;
        for (k, &j) in model.actuated.iter().enumerate() {
            let limit = model.joints[j].effort_limit;
            c[(2 * k, k)] = 1.0;
            c[(2 * k + 1, k)] = -1.0;
            c0[2 * k] = limit;
            c0[2 * k + 1] = limit;
            u_max = u_max.max(limit);
        }
        let mut cone_blocks = Vec::with_capacity(oracle.contacts.len());
        let (mut row, mut col) = (0, 0);
        for contact in oracle.contacts {
            let (rows, cols) = (contact.cone.num_rows(), contact.dim());
            cone_blocks.push(ConeBlock {
                row,
                rows,
                col,
                cols,
            });
            row += rows;
            col += cols;
        }
        let problem = QpProblem::with_inequalities(
            DMatrix::identity(nu, nu),
            DVector::zeros(nu),
            c.clone(),
            c0.clone(),
        )
        .expect("the reach QP's shapes agree");
        Self {
            oracle,
            buffers: MapBuffers {
                data: Data::new(model),
                terms,
                q: DVector::zeros(model.nq()),
                qd: DVector::zeros(nv),
                zero: DVector::zeros(nv),
                rows: DMatrix::zeros(6, nv),
                jy: DMatrix::zeros(ny, nv),
                factor: vec![0.0; nv * nv],
                y: vec![0.0; nv * (nu + nc + 1 + ny)],
                lambda: vec![0.0; nc * nc],
                wrench: vec![0.0; nc * (nu + 1)],
                jy_minv_jct: vec![0.0; nc],
                first_actuated: model.actuated.clone(),
            },
            cone_blocks,
            maps: StateMaps {
                a: DMatrix::zeros(ny, nu),
                a0: DVector::zeros(ny),
                c,
                c0,
            },
            u_max: u_max.max(1e-12),
            problem,
            solver: GoldfarbIdnani::with_dims(GoldfarbIdnaniSettings::default(), nu, 0, rows),
            solution: QpSolution::with_dims(nu, 0, rows),
            grad: DVector::zeros(nu),
            f: vec![0.0; nu],
            velocity: DVector::zeros(ny),
            best: Vec::new(),
            warm: Vec::new(),
        }
    }

    /// The maps of sample `sample` into `self.maps` and the QP's constraints (`None`: `M` or
    /// `Lambda^-1` is singular).
    fn maps(&mut self, sample: usize) -> Option<()> {
        let o = self.oracle;
        self.buffers.factor_and_solve(o, &o.states[sample])?;
        self.buffers.contact_wrench_map(o.model.nu())?;
        self.buffers
            .output_and_cone_maps(o, &self.cone_blocks, &mut self.maps);
        self.problem.set_a_in(&self.maps.c).ok()?;
        self.problem.set_b_in(self.maps.c0.as_slice()).ok()?;
        Some(())
    }
    /// The regularised QP of the module docs for one direction of the current maps: the
    /// progress of its solution, and its output velocity in `self.velocity` (`None`: not
    /// solved, or no input is admissible).
    fn extreme_input(&mut self, direction: &[f64], warm: &mut Vec<usize>) -> Option<Extreme> {
        let maps = &self.maps;
        let d = DVector::from_column_slice(direction);
        maps.a.tr_mul_to(&d, &mut self.grad);
        let offset = d.dot(&maps.a0);
        let scale = self.grad.norm();
        if scale == 0.0 {
            // The input does not move the output: only the drift counts (if inputs exist).
            return Some(Extreme {
                progress: offset,
                witness: false,
            });
        }
        // min 1/2 eps |u|^2 - grad^T u, divided by eps = 1e-6 |grad| / u_max.
        let inv_eps = self.u_max / (1e-6 * scale);
        for (f, g) in self.f.iter_mut().zip(self.grad.iter()) {
            *f = -g * inv_eps;
        }
        self.problem.set_f(&self.f).ok()?;
        self.solver
            .solve_warm_into(&self.problem, warm, &mut self.solution)
            .ok()?;
        if self.solution.status != QpStatus::Optimal {
            return None;
        }
        warm.clone_from(&self.solution.active_set);
        let u = &self.solution.x;
        maps.a.mul_to(u, &mut self.velocity);
        self.velocity += &maps.a0;
        Some(Extreme {
            progress: self.grad.dot(u) + offset,
            witness: true,
        })
    }

    /// Whether the current state can reach along each of `directions` (into `out`). An
    /// admissible input found for one direction is a certificate for every other direction `d`
    /// its output velocity `w` already moves along (`d . w > 0` bounds the LP's optimum from
    /// below), so the QP is solved only for the directions no earlier witness certifies: first
    /// the first direction, then always the open direction that the witnesses so far miss by
    /// the most (the least `max_w d . w`; the lowest index on ties), whose witness then covers
    /// most of what is left.
    fn reach_each(&mut self, directions: &[&[f64]], out: &mut Vec<bool>) {
        let n = directions.len();
        self.warm.resize_with(n, Vec::new);
        let mut warm = std::mem::take(&mut self.warm);
        out.clear();
        out.resize(n, false);
        // best[k]: max_w d_k . w over the witnesses so far; NaN once direction k is decided.
        self.best.clear();
        self.best.resize(n, f64::NEG_INFINITY);
        while let Some(k) = least_covered(&self.best) {
            self.best[k] = f64::NAN;
            out[k] = match self.extreme_input(directions[k], &mut warm[k]) {
                Some(extreme) => {
                    if extreme.witness {
                        let w = self.velocity.as_slice();
                        for (best, d) in self.best.iter_mut().zip(directions) {
                            // A decided direction keeps its QP's answer.
                            if !best.is_nan() {
                                *best = best.max(dot(w, d));
                            }
                        }
                    }
                    extreme.progress > 0.0
                }
                None => false,
            };
        }
        for (reaches, &best) in out.iter_mut().zip(&self.best) {
            *reaches |= best > 0.0;
        }
        self.warm = warm;
    }
}

/// The open direction (`best` not NaN, not yet certified: `best <= 0`) with the least `best`,
/// the lowest index on ties.
fn least_covered(best: &[f64]) -> Option<usize> {
    let mut pick: Option<usize> = None;
    for (k, &b) in best.iter().enumerate() {
        if b <= 0.0 && pick.is_none_or(|p| b < best[p]) {
            pick = Some(k);
        }
    }
    pick
}

impl ReachTester for Tester<'_> {
    fn can_reach_each(&mut self, sample: usize, directions: &[&[f64]], out: &mut Vec<bool>) {
        out.clear();
        if self.maps(sample).is_none() {
            out.resize(directions.len(), false);
            return;
        }
        self.reach_each(directions, out);
    }
}

impl ReachOracle for ShortHorizonOracle<'_> {
    fn can_reach(&self, sample: usize, direction: &[f64]) -> bool {
        self.best_progress(sample, direction)
            .is_some_and(|v| v > 0.0)
    }

    fn tester(&self) -> Box<dyn ReachTester + '_> {
        Box::new(Tester::new(self))
    }
}
