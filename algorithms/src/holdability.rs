//! Holdability: can the robot be held at rest in a configuration?
//!
//! # The maths
//!
//! A configuration `q` (in contact: `phi(q) = 0`, which the caller ensures) is **holdable** when
//! some admissible torques and contact wrenches keep it at rest, `qd = 0`, `qdd = 0`. With
//! `qd = qdd = 0` the equation of motion (paper eq. 3) reduces to static equilibrium, and the
//! admissible set is the one of eq. 14 without the next-state rows:
//!
//! ```text
//!     S^T u + J_c(q)^T F_c = g(q)           (g(q) = b(q, 0), the generalised gravity)
//!     W_c(q) F_c <= 0                       (the contact wrench cones, eqs. 6 and 37)
//!     |u| <= u_max                          (torque limits)
//! ```
//!
//! [`Holdability`] decides it with one small QP in `y = [u; F_c]`, the least-norm admissible
//! split (the eq. 14 objective with `qdd` gone):
//!
//! ```text
//!     minimise   q_u |u|^2 + q_c |F_c|^2   subject to the three rows above
//! ```
//!
//! solved by the project's dense Goldfarb-Idnani solver (`H = 2 blockdiag(q_u I, q_c I)` is
//! positive definite). The QP is built once per worker and updated in place
//! ([`QpProblem::set_a_eq`], [`QpProblem::set_b_eq`], [`QpProblem::set_a_in`]): no allocation per
//! configuration. Holdable is the QP's [`QpStatus::Optimal`]; [`QpStatus::Infeasible`] is "not
//! holdable"; anything else is a numerical verdict ([`HoldStatus::Numerical`]).
//!
//! # The margins
//!
//! Beside the verdict, [`HoldVerdict`] carries three slacks of the split it found:
//!
//! - `cop_margin` (m): the smallest distance of a loaded contact's centre of pressure inside its
//!   sole edge: `d_x - |tau_y / f_z|` for the planar cone of eq. 37, `min(X - |tau_y / f_z|,
//!   Y - |tau_x / f_z|)` for a rectangle, in the contact frame. A contact counts as loaded when its
//!   normal force exceeds `1e-9 m g`.
//! - `friction_margin` (dimensionless): the smallest `mu - |f_t| / f_z` over loaded contacts
//!   (per tangential axis for the rectangle's pyramid).
//! - `torque_margin` (N m): `min_k (u_max,k - |u_k|)`.
//!
//! When the QP is infeasible, the margins are those of a **relaxed** split: the same QP with
//! only the friction rows of the cones (the centre-of-pressure and yaw-moment rows dropped) and
//! without the torque limits, so that a configuration that cannot be held shows *by how much*
//! its centre of pressure leaves the sole (a negative `cop_margin`). For the one-leg Draco,
//! `n_u = n_c = 3` and `nv = 6`, so `[S^T J_c^T]` is square and the equilibrium has exactly one
//! solution: both splits are that solution, the centre of pressure is the whole-body COM's
//! ground projection, and `cop_margin = d_x - |x_com - x_sole|` exactly. With redundant
//! contacts the relaxed split is the least-norm one, so its negative margin is one admissible
//! reading, not the largest possible one (say so when quoting it). If the relaxed QP is
//! infeasible as well, the margins are NaN.
//!
//! Joint limits and the contact pose are the caller's: the SRS states satisfy both, and
//! [`crate::balance`] imposes them along its curve.
//!
//! # Many configurations
//!
//! [`holdable_states`] checks a list of states (their configuration part) in fixed chunks on
//! the rayon pool, one [`Holdability`] per worker, results in input order: the same numbers on
//! any thread count.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use robots::contact::{contact_dim, contact_terms_into, ContactTerms};
use robots::dynamics::{frame_placement, placed_rnea};
use robots::{Contact, Data, Model, WrenchCone};

use crate::qp::{
    rows_at, GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus, RowsAt,
};
use crate::small_linalg::cholesky_solve_upper;

/// Weights of the least-norm split.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldSettings {
    /// `q_u` (on `|u|^2`).
    pub q_u: f64,
    /// `q_c` (on `|F_c|^2`).
    pub q_c: f64,
}

impl Default for HoldSettings {
    fn default() -> Self {
        Self { q_u: 1.0, q_c: 1.0 }
    }
}

/// The verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HoldStatus {
    /// An admissible `(u, F_c)` holds the configuration at rest.
    Holdable,
    /// None does (the QP is infeasible).
    NotHoldable,
    /// The solver gave no verdict (iteration limit, numerical error, non-finite data).
    Numerical,
}

/// The verdict, the margins (module docs) and the residual of the split.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldVerdict {
    pub status: HoldStatus,
    /// Centre-of-pressure distance inside the sole edge (m); negative outside.
    pub cop_margin: f64,
    /// `mu - |f_t| / f_z` (smallest over loaded contacts).
    pub friction_margin: f64,
    /// `min (u_max - |u|)` (N m).
    pub torque_margin: f64,
    /// `|S^T u + J_c^T F_c - g|_inf` of the split (N or N m).
    pub residual: f64,
}

impl HoldVerdict {
    pub fn holdable(&self) -> bool {
        self.status == HoldStatus::Holdable
    }
}

/// The verdict with the split itself (from [`holdability`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Hold {
    pub verdict: HoldVerdict,
    /// Actuated torques (of the relaxed split when not holdable).
    pub u: DVector<f64>,
    /// Stacked contact wrenches, world axes (of the relaxed split when not holdable).
    pub f: DVector<f64>,
}

/// The local cone rows that the relaxed QP keeps (the friction rows, module docs).
fn friction_rows(cone: &WrenchCone) -> usize {
    match cone {
        WrenchCone::Planar { .. } => 2,
        WrenchCone::Rectangle { .. } => 4,
    }
}

/// The holdability QP of one worker and its buffers (module docs). Reuse one per thread.
pub struct Holdability {
    settings: HoldSettings,
    nu: usize,
    nc: usize,
    data: Data<f64>,
    terms: ContactTerms<f64>,
    zero: DVector<f64>,
    q: DVector<f64>,
    effort: DVector<f64>,
    weight: f64,
    /// Per contact: (first wrench coordinate, first cone row, cone rows, friction rows).
    layout: Vec<(usize, usize, usize, usize)>,
    a_eq: DMatrix<f64>,
    a_in: DMatrix<f64>,
    a_relaxed: DMatrix<f64>,
    qp: QpProblem,
    relaxed: QpProblem,
    solver: GoldfarbIdnani,
    solution: QpSolution,
    relaxed_solver: GoldfarbIdnani,
    relaxed_solution: QpSolution,
    /// Which split `u()` and `f()` read: the full QP's (true) or the relaxed one's.
    last_full: bool,
    /// The only equilibrium split when `[S^T J_c^T]` is square (see [`Holdability::check`]).
    unique: DVector<f64>,
    /// `A_eq^T A_eq` (upper triangle, row-major), factorised in place.
    normal: Vec<f64>,
    feas_tol: f64,
}

impl Holdability {
    /// A worker for `model` with `contacts` (at least one).
    pub fn new(model: &Model, contacts: &[Contact], settings: HoldSettings) -> Self {
        let (nv, nu) = (model.nv(), model.nu());
        let nc = contact_dim(contacts);
        let terms = ContactTerms::<f64>::zeros(model, contacts);
        let n = nu + nc;
        let cone_rows = terms.cone.nrows();
        let mut layout = Vec::with_capacity(contacts.len());
        let (mut col, mut row, mut relaxed_rows) = (0, 0, 0);
        for c in contacts {
            let r = c.cone.local_matrix().nrows();
            let fr = friction_rows(&c.cone);
            layout.push((col, row, r, fr));
            col += c.dim();
            row += r;
            relaxed_rows += fr;
        }
        let mut h = DMatrix::zeros(n, n);
        for k in 0..n {
            h[(k, k)] = 2.0 * if k < nu { settings.q_u } else { settings.q_c };
        }
        let effort = model.effort_limits();
        let m_in = 2 * nu + cone_rows;
        let mut a_in = DMatrix::zeros(m_in, n);
        let mut b_in = DVector::zeros(m_in);
        for k in 0..nu {
            a_in[(k, k)] = 1.0;
            a_in[(nu + k, k)] = -1.0;
            b_in[k] = effort[k];
            b_in[nu + k] = effort[k];
        }
        let a_eq = DMatrix::zeros(nv, n);
        let qp = QpProblem::new(
            h.clone(),
            DVector::zeros(n),
            a_eq.clone(),
            DVector::zeros(nv),
            a_in.clone(),
            b_in,
        )
        .expect("the holdability QP template is valid");
        let a_relaxed = DMatrix::zeros(relaxed_rows, n);
        let relaxed = QpProblem::new(
            h,
            DVector::zeros(n),
            a_eq.clone(),
            DVector::zeros(nv),
            a_relaxed.clone(),
            DVector::zeros(relaxed_rows),
        )
        .expect("the relaxed holdability QP template is valid");
        let gi = GoldfarbIdnaniSettings::default();
        let gi_tol = gi.feas_tol;
        Self {
            settings,
            nu,
            nc,
            data: Data::new(model),
            terms,
            zero: DVector::zeros(nv),
            q: DVector::zeros(model.nq()),
            effort,
            weight: model.total_mass() * model.gravity.norm(),
            layout,
            a_eq,
            a_in,
            a_relaxed,
            qp,
            relaxed,
            solver: GoldfarbIdnani::with_dims(gi.clone(), n, nv, m_in),
            solution: QpSolution::with_dims(n, nv, m_in),
            relaxed_solver: GoldfarbIdnani::with_dims(gi, n, nv, relaxed_rows),
            relaxed_solution: QpSolution::with_dims(n, nv, relaxed_rows),
            last_full: true,
            unique: DVector::zeros(n),
            normal: vec![0.0; n * n],
            feas_tol: gi_tol,
        }
    }

    /// The settings this worker was made with.
    pub fn settings(&self) -> HoldSettings {
        self.settings
    }

    /// Decides configuration `q` (length `nq`; or a state `[q; qd]`, whose `qd` is ignored).
    pub fn check(&mut self, model: &Model, contacts: &[Contact], q: &DVector<f64>) -> HoldVerdict {
        let nq = model.nq();
        self.q.copy_from(&q.rows(0, nq));
        let (q, zero) = (&self.q, &self.zero);
        contact_terms_into(model, &mut self.data, contacts, q, zero, &mut self.terms);
        self.decide(model, contacts)
    }

    /// [`Holdability::check`] from the kinematics of a pass at the configuration already done
    /// elsewhere (the SRS's eq. 14 build of the kept state): `placements` holds the body
    /// placements of `q` and `terms` its contact terms at any `qd` (only `J_c(q)` and `W_c(q)`
    /// are read, which do not depend on `qd`). Copied in, they give the same bits as `check`.
    pub(crate) fn check_placed(
        &mut self,
        model: &Model,
        contacts: &[Contact],
        placements: &Data<f64>,
        terms: &ContactTerms<f64>,
    ) -> HoldVerdict {
        self.data
            .world_m_body
            .copy_from_slice(&placements.world_m_body);
        self.data
            .parent_m_body
            .copy_from_slice(&placements.parent_m_body);
        self.terms.jacobian.copy_from(&terms.jacobian);
        self.terms.cone.copy_from(&terms.cone);
        self.decide(model, contacts)
    }

    /// The verdict from the contact terms in `self.terms` and the placements in `self.data`.
    fn decide(&mut self, model: &Model, contacts: &[Contact]) -> HoldVerdict {
        let numerical = HoldVerdict {
            status: HoldStatus::Numerical,
            cop_margin: f64::NAN,
            friction_margin: f64::NAN,
            torque_margin: f64::NAN,
            residual: f64::NAN,
        };
        let (nu, nc) = (self.nu, self.nc);
        let zero = &self.zero;
        // The contact terms leave the placements of `q`: `g(q)` without the kinematics again
        // (the same bits as `rnea`).
        let g = placed_rnea(model, &mut self.data, zero, zero, -model.gravity);
        // A_eq = [S^T  J_c^T], b_eq = g.
        self.a_eq.fill(0.0);
        for (k, &j) in model.actuated.iter().enumerate() {
            self.a_eq[(j, k)] = 1.0;
        }
        self.a_eq
            .view_mut((0, nu), (model.nv(), nc))
            .tr_copy_from(&self.terms.jacobian);
        let cone = &self.terms.cone;
        self.a_in
            .view_mut((2 * nu, nu), (cone.nrows(), nc))
            .copy_from(cone);
        let mut r = 0;
        for &(_, row, _, fr) in &self.layout {
            self.a_relaxed
                .view_mut((r, nu), (fr, nc))
                .copy_from(&cone.view((row, 0), (fr, nc)));
            r += fr;
        }
        let ok = self.qp.set_a_eq(&self.a_eq).is_ok()
            && self.qp.set_b_eq(g.as_slice()).is_ok()
            && self.qp.set_a_in(&self.a_in).is_ok()
            && self.relaxed.set_a_eq(&self.a_eq).is_ok()
            && self.relaxed.set_b_eq(g.as_slice()).is_ok()
            && self.relaxed.set_a_in(&self.a_relaxed).is_ok();
        if !ok {
            return numerical;
        }
        let status = match self.square_verdict() {
            Some(status) => status,
            None => match self.qp_verdict() {
                Some(status) => status,
                None => {
                    return HoldVerdict {
                        status: HoldStatus::NotHoldable,
                        ..numerical
                    }
                }
            },
        };
        if status == HoldStatus::Numerical {
            return numerical;
        }
        let y = if self.last_full {
            &self.solution.x
        } else {
            &self.relaxed_solution.x
        };
        let (cop_margin, friction_margin) = self.contact_margins(model, contacts, y);
        let torque_margin = (0..nu)
            .map(|k| self.effort[k] - y[k].abs())
            .fold(f64::INFINITY, f64::min);
        let mut residual = 0.0f64;
        for i in 0..model.nv() {
            let mut v = -self.data.tau[i];
            for k in 0..nu + nc {
                v += self.a_eq[(i, k)] * y[k];
            }
            residual = residual.max(v.abs());
        }
        HoldVerdict {
            status,
            cop_margin,
            friction_margin,
            torque_margin,
            residual,
        }
    }

    /// The verdict by the QPs (full, then the relaxed one when not holdable), with
    /// `self.last_full` set; `None` when not holdable and the relaxed QP has no solution.
    fn qp_verdict(&mut self) -> Option<HoldStatus> {
        let status = match self.solver.solve_into(&self.qp, &mut self.solution) {
            Ok(()) => match self.solution.status {
                QpStatus::Optimal => HoldStatus::Holdable,
                QpStatus::Infeasible => HoldStatus::NotHoldable,
                _ => HoldStatus::Numerical,
            },
            Err(_) => HoldStatus::Numerical,
        };
        self.last_full = status == HoldStatus::Holdable;
        if status == HoldStatus::NotHoldable {
            let relaxed_ok = matches!(
                self.relaxed_solver
                    .solve_into(&self.relaxed, &mut self.relaxed_solution),
                Ok(()) if self.relaxed_solution.status == QpStatus::Optimal
            );
            if !relaxed_ok {
                return None;
            }
        }
        Some(status)
    }

    /// Without the QPs when `[S^T J_c^T]` is square (`n_u + n_c = n_v`, the one-leg Draco):
    /// the equilibrium then has one solution `y`, which is both QPs' only feasible point, so
    /// each QP is solved exactly when `y` meets its inequality rows, infeasible otherwise (the
    /// Goldfarb-Idnani solver adds the equalities, which fix `y`, and then finds a violated row
    /// or none). `y` is solved by LU and its rows are judged with the solver's tolerance
    /// ([`rows_at`]). `None` (the QPs decide): not square, singular or inaccurate, a row too
    /// close to the tolerance, or a relaxed QP that would be infeasible (which the caller
    /// reports with NaN margins through [`Holdability::qp_verdict`]).
    fn square_verdict(&mut self) -> Option<HoldStatus> {
        let n = self.nu + self.nc;
        if self.a_eq.nrows() != n {
            return None;
        }
        // The normal equations `A^T A y = A^T g` (allocation-free; their squared condition
        // number is checked by the residual below, and the QPs decide if it is too large).
        let (a, g) = (&self.a_eq, &self.data.tau);
        for r in 0..n {
            for c in r..n {
                self.normal[r * n + c] = a.column(r).dot(&a.column(c));
            }
            self.unique[r] = a.column(r).dot(g);
        }
        if !cholesky_solve_upper(&mut self.normal, n, self.unique.as_mut_slice()) {
            return None;
        }
        let (y, g) = (&self.unique, &self.data.tau);
        let residual = (0..n)
            .map(|i| (self.a_eq.row(i).tr_dot(y) - g[i]).abs())
            .fold(0.0, f64::max);
        if !y.iter().all(|v| v.is_finite()) || residual > 1e-9 * (1.0 + g.amax()) {
            return None;
        }
        let tol = self.feas_tol;
        match rows_at(&self.a_in, self.qp.b_in().as_slice(), y, tol) {
            RowsAt::Hold => {
                self.solution.x.copy_from(y);
                self.last_full = true;
                Some(HoldStatus::Holdable)
            }
            RowsAt::Violated => {
                let relaxed = rows_at(&self.a_relaxed, self.relaxed.b_in().as_slice(), y, tol);
                (relaxed == RowsAt::Hold).then(|| {
                    self.relaxed_solution.x.copy_from(y);
                    self.last_full = false;
                    HoldStatus::NotHoldable
                })
            }
            RowsAt::Unclear => None,
        }
    }

    /// `(cop_margin, friction_margin)` of the split `y = [u; F]` (module docs).
    fn contact_margins(&self, model: &Model, contacts: &[Contact], y: &DVector<f64>) -> (f64, f64) {
        let (mut cop, mut friction) = (f64::INFINITY, f64::INFINITY);
        let loaded = 1e-9 * self.weight;
        for (c, &(col, _, _, _)) in contacts.iter().zip(&self.layout) {
            let r = frame_placement(model, &self.data, c.frame).rotation;
            let f = |k: usize| y[self.nu + col + k];
            match c.cone {
                WrenchCone::Planar {
                    friction: mu,
                    half_length: d,
                } => {
                    // World (f_x, f_z, tau_y) to the contact frame: f_local = (R^T f)_{x,z}.
                    let (fx, fz) = (
                        r[(0, 0)] * f(0) + r[(2, 0)] * f(1),
                        r[(0, 2)] * f(0) + r[(2, 2)] * f(1),
                    );
                    if fz > loaded {
                        cop = cop.min(d - (f(2) / fz).abs());
                        friction = friction.min(mu - (fx / fz).abs());
                    }
                }
                WrenchCone::Rectangle {
                    friction: mu,
                    half_length: x,
                    half_width: w,
                } => {
                    let fw = nalgebra::Vector3::new(f(0), f(1), f(2));
                    let tw = nalgebra::Vector3::new(f(3), f(4), f(5));
                    let (fl, tl) = (r.transpose() * fw, r.transpose() * tw);
                    if fl.z > loaded {
                        cop = cop
                            .min(x - (tl.y / fl.z).abs())
                            .min(w - (tl.x / fl.z).abs());
                        friction = friction
                            .min(mu - (fl.x / fl.z).abs())
                            .min(mu - (fl.y / fl.z).abs());
                    }
                }
            }
        }
        if cop == f64::INFINITY {
            (f64::NEG_INFINITY, f64::NEG_INFINITY)
        } else {
            (cop, friction)
        }
    }

    /// The torques of the last split (see [`Hold::u`]).
    pub fn u(&self) -> DVector<f64> {
        self.split().rows(0, self.nu).into_owned()
    }

    /// The wrenches of the last split (see [`Hold::f`]).
    pub fn f(&self) -> DVector<f64> {
        self.split().rows(self.nu, self.nc).into_owned()
    }

    fn split(&self) -> &DVector<f64> {
        if self.last_full {
            &self.solution.x
        } else {
            &self.relaxed_solution.x
        }
    }
}

/// Decides one configuration and returns the split (allocates a worker: for a few calls).
pub fn holdability(
    model: &Model,
    contacts: &[Contact],
    q: &DVector<f64>,
    settings: HoldSettings,
) -> Hold {
    let mut w = Holdability::new(model, contacts, settings);
    let verdict = w.check(model, contacts, q);
    Hold {
        verdict,
        u: w.u(),
        f: w.f(),
    }
}

/// The verdicts of many states (or configurations), in input order: fixed chunks of `chunk`
/// entries on the rayon pool, one worker each (the result does not depend on the thread count).
pub fn holdable_states(
    model: &Model,
    contacts: &[Contact],
    states: &[DVector<f64>],
    settings: HoldSettings,
    chunk: usize,
) -> Vec<HoldVerdict> {
    states
        .par_chunks(chunk.max(1))
        .map_init(
            || Holdability::new(model, contacts, settings),
            |w, c| {
                c.iter()
                    .map(|x| w.check(model, contacts, x))
                    .collect::<Vec<_>>()
            },
        )
        .flatten_iter()
        .collect()
}

#[cfg(test)]
mod tests {
    //! The square shortcut ([`Holdability::square_verdict`]) against the QPs it stands in for
    //! ([`Holdability::qp_verdict`]) on the one-leg Draco (`n_u + n_c = n_v`).

    use nalgebra::DVector;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use robots::dynamics::{forward_kinematics, frame_placement};
    use robots::{load_robot, Contact, Data, RobotRequest, WrenchCone};

    use super::{HoldSettings, HoldStatus, Holdability};

    #[test]
    fn square_shortcut_matches_the_qps() {
        use fixtures::draco as d;
        let model = load_robot(&RobotRequest::named(d::NAME)).unwrap();
        let q0 = DVector::from_row_slice(&d::Q_INIT);
        // The fixture's cone, built here (this crate's test build does not share its types).
        let cone = WrenchCone::Planar {
            friction: d::FRICTION,
            half_length: d::HALF_LENGTH,
        };
        let contact = Contact::at_configuration(&model, d::SOLE, cone, &q0).unwrap();
        let contacts = vec![contact];
        let mut shortcut = Holdability::new(&model, &contacts, HoldSettings::default());
        let mut reference = Holdability::new(&model, &contacts, HoldSettings::default());
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut data = Data::new(&model);
        let (mut decided, mut holdable) = (0, 0);
        for _ in 0..300 {
            // Hip, knee and ankle over their limits, the foot flat on its planned pose.
            let mut q = DVector::zeros(6);
            for j in 3..6 {
                let (lo, hi) = (model.joints[j].lower, model.joints[j].upper);
                q[j] = rng.random_range(lo..hi);
            }
            q[2] = -(q[3] + q[4] + q[5]);
            forward_kinematics(&model, &mut data, &q);
            let p = frame_placement(&model, &data, contacts[0].frame).translation;
            q[0] = contacts[0].target.translation.x - p.x;
            q[1] = contacts[0].target.translation.z - p.z;
            let fast = shortcut.check(&model, &contacts, &q);
            // The reference worker runs the same set-up, then the QPs themselves.
            reference.check(&model, &contacts, &q);
            let Some(status) = reference.qp_verdict() else {
                continue;
            };
            assert_eq!(fast.status, status, "at {q}");
            let split = (shortcut.split() - reference.split()).amax();
            assert!(
                split < 1e-8 * (1.0 + reference.split().amax()),
                "split differs by {split}"
            );
            decided += 1;
            holdable += usize::from(status == HoldStatus::Holdable);
        }
        assert!(decided > 200 && holdable > 20 && holdable < decided - 20);
    }
}
