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
//! ([`ReachOracle::can_reach_each`], which the waypoint model calls per sample, cells in
//! parallel); nothing is kept between samples, so memory does not grow with the sample count.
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
use robots::contact::{contact_dim, contact_terms, Contact};
use robots::dynamics::{bias, crba, Data};
use robots::Model;

use super::ReachOracle;
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus};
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

    fn maps(&self, x: &DVector<f64>) -> Option<StateMaps> {
        let model = self.model;
        let (nv, nu) = (model.nv(), model.nu());
        let nc = contact_dim(self.contacts);
        let q = x.rows(0, model.nq()).into_owned();
        let qd = x.rows(model.nq(), nv).into_owned();
        let mut data = Data::<f64>::new(model);
        let m_chol = crba(model, &mut data, &q).clone().cholesky()?;
        let b = bias(model, &mut data, &q, &qd).clone();
        let terms = contact_terms(model, &mut data, self.contacts, &q, &qd);
        let mut st = DMatrix::zeros(nv, nu);
        for (k, &j) in model.actuated.iter().enumerate() {
            st[(j, k)] = 1.0;
        }
        let jc = &terms.jacobian;
        let minv_st = m_chol.solve(&st);
        let minv_jct = m_chol.solve(&jc.transpose());
        let minv_b = m_chol.solve(&b);
        let (g_mat, g0) = if nc == 0 {
            (DMatrix::zeros(0, nu), DVector::zeros(0))
        } else {
            let lambda_inv = jc * &minv_jct;
            let chol = lambda_inv.cholesky()?;
            (
                -chol.solve(&(jc * &minv_st)),
                chol.solve(&(jc * &minv_b - &terms.jdot_qd)),
            )
        };
        let p = &minv_st + &minv_jct * &g_mat;
        let p0 = &minv_jct * &g0 - minv_b;
        let jy = self.output.jacobian(model, &mut data, &q);
        let h = self.horizon;
        let a = &jy * &p * h;
        let a0 = &jy * (&qd + &p0 * h);
        let cone_rows = terms.cone.nrows();
        let mut c = DMatrix::zeros(2 * nu + cone_rows, nu);
        let mut c0 = DVector::zeros(2 * nu + cone_rows);
        for (k, &j) in model.actuated.iter().enumerate() {
            let limit = model.joints[j].effort_limit;
            c[(2 * k, k)] = 1.0;
            c[(2 * k + 1, k)] = -1.0;
            c0[2 * k] = limit;
            c0[2 * k + 1] = limit;
        }
        if cone_rows > 0 {
            c.view_mut((2 * nu, 0), (cone_rows, nu))
                .copy_from(&(&terms.cone * &g_mat));
            c0.rows_mut(2 * nu, cone_rows)
                .copy_from(&(-(&terms.cone * &g0)));
        }
        Some(StateMaps { a, a0, c, c0 })
    }

    /// `max_u d . J_y (qd + h qdd(u))` for sample `sample` (`None`: not testable, or the
    /// constraints admit no input).
    pub fn best_progress(&self, sample: usize, direction: &[f64]) -> Option<f64> {
        let maps = self.maps(&self.states[sample])?;
        let mut solver = GoldfarbIdnani::new(GoldfarbIdnaniSettings::default());
        best_progress(&maps, direction, &mut solver)
    }
}

/// The extreme input of one direction: its progress `d . (A u + a)`, and the output velocity
/// `w = A u + a` of the admissible input `u` that gives it (`None` when no input moves the
/// output and only the drift counts).
struct Extreme {
    progress: f64,
    velocity: Option<DVector<f64>>,
}

/// `max_u d . (A u + a)` subject to `C u <= c` for the maps of one state (module docs).
fn best_progress(maps: &StateMaps, direction: &[f64], solver: &mut GoldfarbIdnani) -> Option<f64> {
    extreme_input(maps, direction, solver).map(|e| e.progress)
}

/// The regularised QP of the module docs for one direction: the progress of its solution and
/// the admissible input itself (`None`: not solved, or no input is admissible).
fn extreme_input(
    maps: &StateMaps,
    direction: &[f64],
    solver: &mut GoldfarbIdnani,
) -> Option<Extreme> {
    let d = DVector::from_column_slice(direction);
    let grad = maps.a.transpose() * &d;
    let offset = d.dot(&maps.a0);
    let nu = grad.len();
    let u_max = (0..nu)
        .map(|k| maps.c0[2 * k])
        .fold(0.0, f64::max)
        .max(1e-12);
    let scale = grad.norm();
    if scale == 0.0 {
        // The input does not move the output: only the drift counts (if inputs exist).
        return Some(Extreme {
            progress: offset,
            velocity: None,
        });
    }
    let eps = 1e-6 * scale / u_max;
    let problem = QpProblem::with_inequalities(
        DMatrix::identity(nu, nu) * eps,
        -&grad,
        maps.c.clone(),
        maps.c0.clone(),
    )
    .ok()?;
    let mut sol = QpSolution::with_dims(nu, 0, maps.c.nrows());
    solver.solve_into(&problem, &mut sol).ok()?;
    (sol.status == QpStatus::Optimal).then(|| Extreme {
        progress: grad.dot(&sol.x) + offset,
        velocity: Some(&maps.a * &sol.x + &maps.a0),
    })
}

/// Whether the state of `maps` can reach along each of `directions` (into `out`). An
/// admissible input found for one direction is a certificate for every other direction `d`
/// its output velocity `w` already moves along (`d . w > 0` bounds the LP's optimum from
/// below), so the QP is solved only for the directions no earlier witness certifies.
fn reach_each(
    maps: &StateMaps,
    directions: &[&[f64]],
    solver: &mut GoldfarbIdnani,
    out: &mut Vec<bool>,
) {
    let mut witnesses: Vec<DVector<f64>> = Vec::new();
    for d in directions {
        let dv = DVector::from_column_slice(d);
        let reaches = if witnesses.iter().any(|w| w.dot(&dv) > 0.0) {
            true
        } else {
            match extreme_input(maps, d, solver) {
                Some(extreme) => {
                    witnesses.extend(extreme.velocity);
                    extreme.progress > 0.0
                }
                None => false,
            }
        };
        out.push(reaches);
    }
}

impl ReachOracle for ShortHorizonOracle<'_> {
    fn can_reach(&self, sample: usize, direction: &[f64]) -> bool {
        self.best_progress(sample, direction)
            .is_some_and(|v| v > 0.0)
    }

    fn can_reach_each(&self, sample: usize, directions: &[&[f64]], out: &mut Vec<bool>) {
        out.clear();
        let Some(maps) = self.maps(&self.states[sample]) else {
            out.resize(directions.len(), false);
            return;
        };
        let mut solver = GoldfarbIdnani::new(GoldfarbIdnaniSettings::default());
        reach_each(&maps, directions, &mut solver, out);
    }
}
