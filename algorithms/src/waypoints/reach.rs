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
//! The per-state maps are computed once per sample and serve every direction of that sample
//! ([`ReachTester::can_reach_each`], which the waypoint model calls per sample, one tester per
//! cell, cells in parallel). With `M = L L^T` and one forward substitution
//! `Y = L^-1 [S^T | J_c^T | b | J_y^T]`, every product of the maps is a Gram product of `Y`'s
//! columns: `J_c M^-1 S^T = Y_c^T Y_s`, `Lambda^-1 = Y_c^T Y_c`, `J_y M^-1 S^T = Y_y^T Y_s`, ...
//! The tester owns every buffer (the dynamics data, the contact terms, the factors, the maps,
//! the QP and its solver), so a sample allocates nothing; only the buffers persist between
//! samples, so memory does not grow with the sample count. The QP is solved in the equivalent
//! form `min 1/2 |u|^2 - (c / eps)^T u` (the objective divided by `eps`: the same minimiser), so
//! that `H = I` and its factor is computed once per tester. Each direction's QP starts from the
//! active rows of the same direction's last QP in the tester (the cell's previous sample, whose
//! optimal vertex is usually this one's): the optimum of the strictly convex QP does not depend
//! on the start, only the active-set path does (27.6 active-set changes per QP cold, on
//! Valkyrie). One tester per cell keeps that history independent of the thread count.
//! Across the directions of one sample, an admissible input found for one direction certifies
//! every direction `d` its output velocity `w = A u + a` already moves along (`d . w > 0`, the
//! same strict test as the QP's own progress), so the QP is solved only for the directions no
//! earlier solution certifies: about 3 of Valkyrie's 26 per sample. `can_reach_each` can
//! therefore differ from `can_reach` (one QP per direction) only where the LP's optimum lies
//! above zero by less than the regularisation's bound; the output Jacobian `J_y` is analytic
//! ([`OutputMap::jacobian`]).
//! A state whose `J_c M^-1 J_c^T` is singular (redundant contacts) cannot be tested and counts
//! as not reaching.

use nalgebra::{DMatrix, DVector};
use robots::contact::{contact_dim, contact_terms_into, Contact, ContactTerms};
use robots::dynamics::{crba, placed_rnea, Data};
use robots::Model;

use super::{ReachOracle, ReachTester};
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus};
use crate::small_linalg::{cholesky_lower, solve_lower, solve_lower_transposed};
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
    /// `Y_y^T Y_c` (`ny x nc`).
    jy_minv_jct: Vec<f64>,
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
    maps: StateMaps,
    /// The largest torque limit, for the regularisation's scale.
    u_max: f64,
    problem: QpProblem,
    solver: GoldfarbIdnani,
    solution: QpSolution,
    grad: DVector<f64>,
    f: Vec<f64>,
    velocity: DVector<f64>,
    /// The output velocities of this sample's admissible inputs found so far (`ny` each).
    witnesses: Vec<f64>,
    /// Per direction (by its index in the caller's list), the active rows of its last solved
    /// QP: the warm start of the next sample's QP along it.
    warm: Vec<Vec<usize>>,
}

/// `a . b` of two equal-length slices.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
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
                jy_minv_jct: vec![0.0; ny * nc],
            },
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
            witnesses: Vec::new(),
            warm: Vec::new(),
        }
    }

    /// The maps of sample `sample` into `self.maps` (`None`: `M` or `Lambda^-1` is singular).
    fn maps(&mut self, sample: usize) -> Option<()> {
        let o = self.oracle;
        let model = o.model;
        let b = &mut self.buffers;
        let x = &o.states[sample];
        b.q.copy_from(&x.rows(0, model.nq()));
        b.qd.copy_from(&x.rows(model.nq(), model.nv()));
        // The kinematics of crba serve the bias (rnea at qdd = 0) as well.
        b.factor
            .copy_from_slice(crba(model, &mut b.data, &b.q).as_slice());
        let bias = placed_rnea(model, &mut b.data, &b.qd, &b.zero, -model.gravity);
        let (nv, nu) = (model.nv(), model.nu());
        let nc = b.terms.jacobian.nrows();
        let ny = b.jy.nrows();
        let (yc, yb, yy) = (nu * nv, (nu + nc) * nv, (nu + nc + 1) * nv);
        b.y[yb..yy].copy_from_slice(bias.as_slice());
        contact_terms_into(model, &mut b.data, o.contacts, &b.q, &b.qd, &mut b.terms);
        o.output
            .jacobian_into(model, &mut b.data, &b.q, &mut b.rows, &mut b.jy);
        if !cholesky_lower(&mut b.factor, nv) {
            return None;
        }
        // Y = L^-1 [S^T | J_c^T | b | J_y^T].
        b.y[..yc].fill(0.0);
        for (k, &j) in model.actuated.iter().enumerate() {
            b.y[k * nv + j] = 1.0;
        }
        for i in 0..nc {
            for (v, &jc) in b.y[yc + i * nv..yc + (i + 1) * nv]
                .iter_mut()
                .zip(b.terms.jacobian.row(i).iter())
            {
                *v = jc;
            }
        }
        for r in 0..ny {
            for (v, &j) in b.y[yy + r * nv..yy + (r + 1) * nv]
                .iter_mut()
                .zip(b.jy.row(r).iter())
            {
                *v = j;
            }
        }
        solve_lower(&b.factor, nv, &mut b.y, nu + nc + 1 + ny);
        let y = &b.y;
        let col = |k: usize| &y[k * nv..(k + 1) * nv];
        // [G | g] = Lambda [-J_c M^-1 S^T | J_c M^-1 b - Jdot_c qd].
        for i in 0..nc {
            let yci = col(nu + i);
            for j in 0..nc {
                b.lambda[j * nc + i] = dot(yci, col(nu + j));
            }
            for k in 0..nu {
                b.wrench[k * nc + i] = -dot(yci, col(k));
            }
            b.wrench[nu * nc + i] = dot(yci, col(nu + nc)) - b.terms.jdot_qd[i];
        }
        if nc > 0 {
            if !cholesky_lower(&mut b.lambda, nc) {
                return None;
            }
            solve_lower(&b.lambda, nc, &mut b.wrench, nu + 1);
            solve_lower_transposed(&b.lambda, nc, &mut b.wrench, nu + 1);
        }
        let (g_mat, g0) = b.wrench.split_at(nu * nc);
        // A = h J_y P = h (Y_y^T Y_s + (Y_y^T Y_c) G), a = J_y qd + h ((Y_y^T Y_c) g - Y_y^T y_b).
        let h = o.horizon;
        for r in 0..ny {
            let yyr = col(nu + nc + 1 + r);
            for i in 0..nc {
                b.jy_minv_jct[i * ny + r] = dot(yyr, col(nu + i));
            }
            let hyc = |i: usize| b.jy_minv_jct[i * ny + r];
            for k in 0..nu {
                let through_contacts: f64 = (0..nc).map(|i| hyc(i) * g_mat[k * nc + i]).sum();
                self.maps.a[(r, k)] = h * (dot(yyr, col(k)) + through_contacts);
            }
            let drift: f64 = (0..nc).map(|i| hyc(i) * g0[i]).sum::<f64>() - dot(yyr, col(nu + nc));
            let jy_qd: f64 =
                b.jy.row(r)
                    .iter()
                    .zip(b.qd.iter())
                    .map(|(a, v)| a * v)
                    .sum();
            self.maps.a0[r] = jy_qd + h * drift;
        }
        // The cone rows: W_c G u <= -W_c g.
        let cone = &b.terms.cone;
        for t in 0..cone.nrows() {
            let w = |i: usize| cone[(t, i)];
            for k in 0..nu {
                self.maps.c[(2 * nu + t, k)] = (0..nc).map(|i| w(i) * g_mat[k * nc + i]).sum();
            }
            self.maps.c0[2 * nu + t] = -(0..nc).map(|i| w(i) * g0[i]).sum::<f64>();
        }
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
    /// below), so the QP is solved only for the directions no earlier witness certifies.
    fn reach_each(&mut self, directions: &[&[f64]], out: &mut Vec<bool>) {
        self.witnesses.clear();
        self.warm.resize_with(directions.len(), Vec::new);
        let mut warm = std::mem::take(&mut self.warm);
        let ny = self.maps.a0.len();
        for (d, warm) in directions.iter().zip(&mut warm) {
            let certified = self.witnesses.chunks_exact(ny).any(|w| dot(w, d) > 0.0);
            let reaches = certified
                || match self.extreme_input(d, warm) {
                    Some(extreme) => {
                        if extreme.witness {
                            self.witnesses.extend_from_slice(self.velocity.as_slice());
                        }
                        extreme.progress > 0.0
                    }
                    None => false,
                };
            out.push(reaches);
        }
        self.warm = warm;
    }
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
