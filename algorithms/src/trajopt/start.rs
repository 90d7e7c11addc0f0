//! Start states: the start check, the static wrench split (and eq. 38), and the statically
//! balanced start nearest to a reference configuration.

#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use robots::contact::{contact_dim, Contact, WrenchCone};
use robots::derivatives::jacobian;
use robots::dynamics::{bias, crba, frame_jdot_qd, gravity, Data};
use robots::Model;

use super::problem::contact_kinematics;
use crate::nlp::{
    HessianMode, InteriorPoint, NlpProblem, NlpSettings, NlpSolver, NlpStatus, SparsityPattern,
};
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpProblem, QpSolution, QpStatus};

/// Why a start state is not a valid start (never a solver failure).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartCheck {
    /// `x_0` has the wrong length.
    #[error("start state has length {got}, expected {expected}")]
    Dimension {
        /// `2 nv`.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A joint position or velocity is outside its limits.
    #[error(
        "start state outside the limits of joint `{joint}`: {value} not in [{lower}, {upper}]"
    )]
    Limits {
        /// The joint's name.
        joint: String,
        /// The offending value.
        value: f64,
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
    /// The contact pose error `|phi(q_0)|_inf` exceeds the tolerance.
    #[error("start contact pose error {residual:.3e} exceeds {tolerance:.1e}")]
    ContactPose {
        /// `|phi(q_0)|_inf`.
        residual: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// The contact velocity `|J_c qd_0|_inf` exceeds the tolerance.
    #[error("start contact velocity {residual:.3e} exceeds {tolerance:.1e}")]
    ContactVelocity {
        /// `|J_c qd_0|_inf`.
        residual: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// The start's output lies inside an obstacle's NLP region (see `obstacles.rs`).
    #[error("start output inside obstacle `{name}` (row value {value:.3e} < 0)")]
    InObstacle {
        /// The obstacle's name.
        name: String,
        /// The obstacle row `g_o(f_y(q_0))`.
        value: f64,
    },
    /// No torques within their limits and wrench inside the CWC hold the state (at rest:
    /// `S^T u + J_c^T F = g(q)`; moving: some contact-consistent `qdd` exists).
    #[error(
        "infeasible start: no admissible (u, F) {what}; least-squares residual {residual:.3e} N"
    )]
    NoAdmissibleWrench {
        /// "holds the state at rest" or "gives a contact-consistent acceleration".
        what: &'static str,
        /// The best residual of the equation, under the torque limits and the CWC.
        residual: f64,
    },
}

/// Torques and wrenches that hold a state (the output of the start check).
#[derive(Clone, Debug, PartialEq)]
pub struct WrenchSplit {
    /// `qdd` (zero at rest).
    pub qdd: DVector<f64>,
    /// Actuated joint torques.
    pub u: DVector<f64>,
    /// Stacked contact wrenches.
    pub f: DVector<f64>,
    /// `|M qdd + b - S^T u - J_c^T F|_inf`.
    pub residual: f64,
}

/// Tolerances of the start check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartTolerances {
    /// On `|phi(q_0)|_inf`.
    pub pose: f64,
    /// On `|J_c qd_0|_inf`.
    pub velocity: f64,
    /// On the residual of the equation of motion (N or N m).
    pub wrench: f64,
    /// Below this `|qd_0|_inf` the start counts as at rest (`qdd = 0` is required).
    pub rest: f64,
}

impl Default for StartTolerances {
    fn default() -> Self {
        Self {
            pose: 1e-6,
            velocity: 1e-6,
            wrench: 1e-6,
            rest: 1e-9,
        }
    }
}

/// The best `(qdd, u, F)` for the equation of motion under the torque limits and the CWC.
///
/// At rest (`moving = false`): `w = [u; F]`, `S^T u + J_c^T F = b(q, qd)`. Moving: `w = [qdd; u;
/// F]`, `M qdd - S^T u - J_c^T F = -b` and `J_c qdd = -Jdot_c qd` (eq. 4 at acceleration level).
/// Solved as the least-squares QP `min |A w - c|^2 + eps |w|^2` under `|u| <= u_max` and
/// `W_c F <= 0` (Goldfarb-Idnani), so that an infeasible equation shows as a residual, never as
/// a QP failure.
pub fn wrench_split(
    model: &Model,
    contacts: &[Contact],
    q: &DVector<f64>,
    qd: &DVector<f64>,
    moving: bool,
) -> WrenchSplit {
    let nv = model.nv();
    let nu = model.nu();
    let nc = contact_dim(contacts);
    let mut data = Data::<f64>::new(model);
    let (_, jc, w) = contact_kinematics(model, &mut data, contacts, q);
    let b = bias(model, &mut data, q, qd).clone();
    let na = if moving { nv } else { 0 };
    let n = na + nu + nc;
    let rows = if moving { nv + nc } else { nv };
    let mut a = DMatrix::zeros(rows, n);
    let mut c = DVector::zeros(rows);
    if moving {
        let m = crba(model, &mut data, q).clone();
        a.view_mut((0, 0), (nv, nv)).copy_from(&m);
        let mut jdot = DVector::zeros(nc);
        let mut row = 0;
        for ct in contacts {
            let jd = frame_jdot_qd(model, &mut data, q, qd, ct.frame);
            let sel: &[usize] = if ct.dim() == 3 {
                &[0, 2, 4]
            } else {
                &[0, 1, 2, 3, 4, 5]
            };
            for (k, &r) in sel.iter().enumerate() {
                jdot[row + k] = jd[r];
            }
            row += ct.dim();
        }
        a.view_mut((nv, 0), (nc, nv)).copy_from(&jc);
        c.rows_mut(nv, nc).copy_from(&(-jdot));
        c.rows_mut(0, nv).copy_from(&(-&b));
        for (k, &j) in model.actuated.iter().enumerate() {
            a[(j, na + k)] = -1.0;
        }
        a.view_mut((0, na + nu), (nv, nc))
            .copy_from(&(-jc.transpose()));
    } else {
        c.copy_from(&b);
        for (k, &j) in model.actuated.iter().enumerate() {
            a[(j, k)] = 1.0;
        }
        a.view_mut((0, nu), (nv, nc)).copy_from(&jc.transpose());
    }
    // Scale: wrenches are O(m g); a relative eps keeps H positive definite.
    let eps = 1e-10;
    let h = a.transpose() * &a * 2.0 + DMatrix::identity(n, n) * (2.0 * eps);
    let f = -(a.transpose() * &c) * 2.0;
    let nw = w.nrows();
    let m_in = 2 * nu + nw;
    let mut a_in = DMatrix::zeros(m_in, n);
    let mut b_in = DVector::zeros(m_in);
    for (k, &j) in model.actuated.iter().enumerate() {
        let e = model.joints[j].effort_limit;
        a_in[(2 * k, na + k)] = 1.0;
        b_in[2 * k] = e;
        a_in[(2 * k + 1, na + k)] = -1.0;
        b_in[2 * k + 1] = e;
    }
    a_in.view_mut((2 * nu, na + nu), (nw, nc)).copy_from(&w);
    let qp = QpProblem::new(h, f, DMatrix::zeros(0, n), DVector::zeros(0), a_in, b_in)
        .expect("wrench split QP is well formed");
    let mut solver = GoldfarbIdnani::with_dims(GoldfarbIdnaniSettings::default(), n, 0, m_in);
    let mut sol = QpSolution::with_dims(n, 0, m_in);
    let x = match solver.solve_into(&qp, &mut sol) {
        Ok(()) if sol.status == QpStatus::Optimal => sol.x.clone(),
        // The feasible set (box and cone) always contains w = 0, so this is a numerical
        // failure; report the zero point with its (large) residual.
        _ => DVector::zeros(n),
    };
    let residual = (&a * &x - &c).amax();
    WrenchSplit {
        qdd: if moving {
            x.rows(0, nv).into_owned()
        } else {
            DVector::zeros(nv)
        },
        u: x.rows(na, nu).into_owned(),
        f: x.rows(na + nu, nc).into_owned(),
        residual,
    }
}

/// Checks a start state `x_0 = [q_0; qd_0]` before optimising: limits, the contact pose
/// `phi(q_0)`, the contact velocity `J_c qd_0`, and that an admissible `(u, F)` exists (at rest:
/// one that holds it with `qdd = 0`, i.e. static balance under the torque limits and the CWC;
/// moving: one that gives a contact-consistent acceleration). Returns that `(u, F)`.
pub fn check_start(
    model: &Model,
    contacts: &[Contact],
    x0: &DVector<f64>,
    tol: &StartTolerances,
) -> Result<WrenchSplit, StartCheck> {
    let nv = model.nv();
    if x0.len() != 2 * nv {
        return Err(StartCheck::Dimension {
            expected: 2 * nv,
            got: x0.len(),
        });
    }
    let q = x0.rows(0, nv).into_owned();
    let qd = x0.rows(nv, nv).into_owned();
    for (j, joint) in model.joints.iter().enumerate() {
        for (value, lower, upper) in [
            (q[j], joint.lower, joint.upper),
            (qd[j], -joint.velocity_limit, joint.velocity_limit),
        ] {
            if !(value >= lower && value <= upper) {
                return Err(StartCheck::Limits {
                    joint: joint.name.clone(),
                    value,
                    lower,
                    upper,
                });
            }
        }
    }
    let mut data = Data::<f64>::new(model);
    let (phi, jc, _) = contact_kinematics(model, &mut data, contacts, &q);
    let pose = phi.amax();
    if pose > tol.pose {
        return Err(StartCheck::ContactPose {
            residual: pose,
            tolerance: tol.pose,
        });
    }
    let vel = (&jc * &qd).amax();
    if vel > tol.velocity {
        return Err(StartCheck::ContactVelocity {
            residual: vel,
            tolerance: tol.velocity,
        });
    }
    let moving = qd.amax() > tol.rest;
    let split = wrench_split(model, contacts, &q, &qd, moving);
    if split.residual > tol.wrench {
        return Err(StartCheck::NoAdmissibleWrench {
            what: if moving {
                "gives a contact-consistent acceleration"
            } else {
                "holds the state at rest"
            },
            residual: split.residual,
        });
    }
    Ok(split)
}

/// The wrench the robot stands on before a plan that starts at rest (`qd_0 = 0`): the static
/// split of [`wrench_split`] at the start; `None` for a moving start. The wrench-rate term of
/// the trajectory NLP joins the plan's first wrench to it (`super::TrajoptSettings::q_wrench_rate`),
/// and the peers pose the same join.
pub fn holding_wrench(
    model: &Model,
    contacts: &[Contact],
    x0: &DVector<f64>,
) -> Option<DVector<f64>> {
    let nv = model.nv();
    let (q, qd) = (x0.rows(0, nv).into_owned(), x0.rows(nv, nv).into_owned());
    qd.iter()
        .all(|&v| v == 0.0)
        .then(|| wrench_split(model, contacts, &q, &qd, false).f)
}

/// The initial torques of the paper's whole-body controller, eq. 38:
/// `u = (M^-1 N_c^T S^T (S N_c M^-1 S^T)^+)^T g(q)` with
/// `N_c = I - M^-1 J_c^T (J_c M^-1 J_c^T)^+ J_c` (at rest, `b(0, q) = g(q)`).
///
/// It ignores the torque limits and the CWC; [`wrench_split`] is the constrained version used
/// for the initial guesses (for Draco, where `n_u = n_c` and `S^T u + J_c^T F = g` has a unique
/// solution, the two agree whenever that solution is admissible).
pub fn whole_body_torques(model: &Model, contacts: &[Contact], q: &DVector<f64>) -> DVector<f64> {
    let nv = model.nv();
    let nu = model.nu();
    let mut data = Data::<f64>::new(model);
    let (_, jc, _) = contact_kinematics(model, &mut data, contacts, q);
    let g = gravity(model, &mut data, q).clone();
    let m = crba(model, &mut data, q).clone();
    let minv = m.try_inverse().expect("M(q) is positive definite");
    let lambda = (&jc * &minv * jc.transpose())
        .pseudo_inverse(1e-12)
        .expect("pseudo-inverse");
    let nc_proj = DMatrix::identity(nv, nv) - &minv * jc.transpose() * lambda * &jc;
    let mut s = DMatrix::zeros(nu, nv);
    for (k, &j) in model.actuated.iter().enumerate() {
        s[(k, j)] = 1.0;
    }
    let inner = (&s * &nc_proj * &minv * s.transpose())
        .pseudo_inverse(1e-12)
        .expect("pseudo-inverse");
    let jbar = &minv * nc_proj.transpose() * s.transpose() * inner;
    jbar.transpose() * g
}

/// Settings of [`balanced_start`].
#[derive(Clone, Debug, PartialEq)]
pub struct BalanceSettings {
    /// The CWC is imposed with the sole half-length (and width) scaled by `1 - margin`, so that
    /// the centre of pressure stays a fraction `margin` inside the sole edge.
    pub margin: f64,
    /// Weights of `|q - q_ref|^2` per coordinate (`None`: all ones).
    pub weights: Option<DVector<f64>>,
    /// Solver settings of the small NLP.
    pub nlp: NlpSettings,
}

impl Default for BalanceSettings {
    fn default() -> Self {
        Self {
            margin: 0.1,
            weights: None,
            nlp: NlpSettings {
                tolerance: 1e-10,
                constraint_violation_tolerance: 1e-10,
                max_iterations: 500,
                hessian: HessianMode::LimitedMemory,
                ..NlpSettings::default()
            },
        }
    }
}

/// A statically balanced configuration with the torques and wrenches that hold it.
#[derive(Clone, Debug, PartialEq)]
pub struct BalancedStart {
    /// The configuration.
    pub q: DVector<f64>,
    /// The holding torques.
    pub u: DVector<f64>,
    /// The contact wrenches.
    pub f: DVector<f64>,
}

/// The statically balanced configuration nearest to `q_ref`.
///
/// A small NLP in `z = [q; u; F]`: `min sum w_i (q_i - q_ref_i)^2` subject to `phi(q) = 0` (the
/// contacts keep their planned poses), `S^T u + J_c(q)^T F = g(q)` (static equilibrium),
/// `W'_c(q) F <= 0` with the cone shrunk by `margin`, the joint limits and the torque limits.
/// Returns `(q, u, F)` as a [`BalancedStart`]; `Err` carries the NLP status when it does not converge.
pub fn balanced_start(
    model: &Model,
    contacts: &[Contact],
    q_ref: &DVector<f64>,
    settings: &BalanceSettings,
) -> Result<BalancedStart, NlpStatus> {
    let shrink = 1.0 - settings.margin;
    let shrunk: Vec<Contact> = contacts
        .iter()
        .map(|c| {
            let mut c = c.clone();
            c.cone = match c.cone {
                WrenchCone::Planar {
                    friction,
                    half_length,
                } => WrenchCone::Planar {
                    friction: friction * shrink,
                    half_length: half_length * shrink,
                },
                WrenchCone::Rectangle {
                    friction,
                    half_length,
                    half_width,
                } => WrenchCone::Rectangle {
                    friction: friction * shrink,
                    half_length: half_length * shrink,
                    half_width: half_width * shrink,
                },
            };
            c
        })
        .collect();
    let nv = model.nv();
    let weights = settings
        .weights
        .clone()
        .unwrap_or_else(|| DVector::from_element(nv, 1.0));
    let split = wrench_split(model, contacts, q_ref, &DVector::zeros(nv), false);
    let mut problem = Balance {
        model,
        contacts: &shrunk,
        q_ref: q_ref.clone(),
        weights,
        nu: model.nu(),
        nc: contact_dim(contacts),
        nw: shrunk.iter().map(|c| c.cone.local_matrix().nrows()).sum(),
        start: split,
        data: Data::new(model),
        ddata: Data::new(model),
    };
    let mut solver =
        InteriorPoint::new(settings.nlp.clone()).map_err(|_| NlpStatus::NumericalError)?;
    let sol = solver
        .solve(&mut problem)
        .map_err(|_| NlpStatus::NumericalError)?;
    if sol.status != NlpStatus::Converged {
        return Err(sol.status);
    }
    let z = DVector::from_vec(sol.x);
    let nu = model.nu();
    Ok(BalancedStart {
        q: z.rows(0, nv).into_owned(),
        u: z.rows(nv, nu).into_owned(),
        f: z.rows(nv + nu, problem.nc).into_owned(),
    })
}

struct Balance<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    q_ref: DVector<f64>,
    weights: DVector<f64>,
    nu: usize,
    nc: usize,
    nw: usize,
    start: WrenchSplit,
    data: Data<f64>,
    ddata: Data<Dual64>,
}

impl Balance<'_> {
    fn rows<T: robots::spatial::Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        nu: usize,
        nc: usize,
        z: &DVector<T>,
    ) -> DVector<T> {
        let nv = model.nv();
        let q = z.rows(0, nv).into_owned();
        let u = z.rows(nv, nu).into_owned();
        let f = z.rows(nv + nu, nc).into_owned();
        let (phi, jc, w) = contact_kinematics(model, data, contacts, &q);
        let g = gravity(model, data, &q).clone();
        let eq = robots::discrete::actuation(model, &u) + jc.transpose() * &f - g;
        let cone = w * f;
        let mut out = DVector::zeros(nc + nv + cone.len());
        out.rows_mut(0, nc).copy_from(&phi);
        out.rows_mut(nc, nv).copy_from(&eq);
        out.rows_mut(nc + nv, cone.len()).copy_from(&cone);
        out
    }
}

impl NlpProblem for Balance<'_> {
    fn num_variables(&self) -> usize {
        self.model.nv() + self.nu + self.nc
    }
    fn num_constraints(&self) -> usize {
        self.nc + self.model.nv() + self.nw
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        let nv = self.model.nv();
        for (j, joint) in self.model.joints.iter().enumerate() {
            x_l[j] = joint.lower;
            x_u[j] = joint.upper;
        }
        for (k, &j) in self.model.actuated.iter().enumerate() {
            x_l[nv + k] = -self.model.joints[j].effort_limit;
            x_u[nv + k] = self.model.joints[j].effort_limit;
        }
        for i in 0..self.nc {
            x_l[nv + self.nu + i] = f64::NEG_INFINITY;
            x_u[nv + self.nu + i] = f64::INFINITY;
        }
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        g_l.fill(0.0);
        g_u.fill(0.0);
        for i in self.nc + self.model.nv()..g_l.len() {
            g_l[i] = f64::NEG_INFINITY;
        }
    }
    fn initial_point(&self, x: &mut [f64]) {
        let nv = self.model.nv();
        x[..nv].copy_from_slice(self.q_ref.as_slice());
        x[nv..nv + self.nu].copy_from_slice(self.start.u.as_slice());
        x[nv + self.nu..].copy_from_slice(self.start.f.as_slice());
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        (0..self.model.nv())
            .map(|i| self.weights[i] * (x[i] - self.q_ref[i]).powi(2))
            .sum()
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        for i in 0..self.model.nv() {
            grad[i] = 2.0 * self.weights[i] * (x[i] - self.q_ref[i]);
        }
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let z = DVector::from_column_slice(x);
        let r = Self::rows(
            self.model,
            self.contacts,
            &mut self.data,
            self.nu,
            self.nc,
            &z,
        );
        g.copy_from_slice(r.as_slice());
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let (m, n) = (self.num_constraints(), self.num_variables());
        let mut p = SparsityPattern::new();
        for i in 0..m {
            for j in 0..n {
                p.push(i, j);
            }
        }
        p
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        let z = DVector::from_column_slice(x);
        let (model, contacts, nu, nc, dd) =
            (self.model, self.contacts, self.nu, self.nc, &mut self.ddata);
        let (_, j) = jacobian(&z, |zd: &DVector<Dual64>| {
            Self::rows(model, contacts, dd, nu, nc, zd)
        });
        let n = j.ncols();
        for i in 0..j.nrows() {
            for c in 0..n {
                values[i * n + c] = j[(i, c)];
            }
        }
    }
}
