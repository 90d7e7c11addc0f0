//! The static-balance problem: can the robot hold its output at `y`?
//!
//! # The problem
//!
//! ```text
//!     m*(y) = max  cop_margin(q)
//!             s.t. phi(q) = 0,  f_y(q) = y,  q_lo <= q <= q_hi,
//!                  q holdable but for the centre of pressure (friction and torque limits)
//! ```
//!
//! where `cop_margin` is the [`crate::holdability`] margin: the distance of the centre of
//! pressure inside the sole edge (`d_x - |x_cop - x_sole|` for a planar foot, the smaller of the
//! two rectangle sides otherwise). The output `y` can be held at rest if and only if
//! `m*(y) >= 0` (for the one-leg Draco, where the equilibrium split is unique; module docs of
//! [`crate::holdability`]). For Draco the centre of pressure at rest is the whole-body COM's
//! ground projection, so `m* = d_x - min |x_com - x_sole|`.
//!
//! # The one-dimensional case and its certificate ([`static_balance`])
//!
//! The feasible set `C = {q : phi(q) = 0, f_y(q) = y}` has dimension `nv - n_c - n_y` where the
//! constraint Jacobian `J_h = [J_c; J_y]` has full rank. For the one-leg Draco that is
//! `6 - 3 - 2 = 1`: a curve. The curve is swept by one free coordinate `q_j`, chosen as the
//! coordinate whose removal leaves the best-conditioned `(nv - 1)`-square reduced Jacobian at a
//! point of `C` found from the seed, among the unactuated (base) coordinates when one of them
//! leaves a regular system (smallest singular value above 1e-3), else among all (for Draco
//! the body pitch: the output fixes the body position, and the leg closes the chain). On `N` evenly spaced values `theta_k` of `q_j` over its
//! limits (spacing `Delta`), the other coordinates are found by Newton's method on the reduced
//! system (from the solutions at `theta_{k-1}`, by continuation, and from the seed: every
//! branch that either start reaches is kept), and at each point the holdability QP gives the
//! margin. Revolute coordinates are wrapped to `(-pi, pi]` (one representative per physical
//! configuration). Joint limits are *not* imposed when the points are found, only when they are
//! scored, so that the margin is known on both sides of a limit.
//!
//! The **certificate**. Let `L_m` bound `|d m / d theta|` and `L_q` bound `|d q / d theta|_inf`
//! along a branch. Every feasible configuration `q*` on that branch lies within `Delta / 2` (in
//! `theta`) of a swept point `q_k` of the same branch, so `m(q*) <= m(q_k) + L_m Delta / 2`, and
//! `q_k` is within `L_q Delta / 2` of the joint limits. Hence
//!
//! ```text
//!     m*(y) <= U = max { m(q_k) : limit violation of q_k <= L_q Delta / 2 } + L_m Delta / 2
//! ```
//!
//! and `U < 0` certifies that **no configuration holds the output `y`**. The bounds `L_m` and
//! `L_q` are *estimated* from the sweep (the largest finite-difference slope between
//! consecutive points of a branch, times [`CurveSettings::lipschitz_safety`], default 2): the
//! argument is exact given them, and they are stated in [`Certificate`]. Two more assumptions,
//! both true for Draco: (a) every branch of `C` within the limits is met by the sweep (for
//! Draco, fixing the pitch and the body position leaves a two-link chain from hip to ankle,
//! whose two mirror solutions differ in the knee's sign; the knee limits `[0.5, 2.6]` keep one,
//! and the chain is never straight there, so the reduced Jacobian is regular along it); (b)
//! Newton's method from the neighbouring point converges when `Delta` is small, which the
//! sweep's converged fraction shows. The lower side is constructive: `best` is a configuration
//! that achieves the reported margin.
//!
//! With more freedom (`nv - n_c - n_y > 1`, e.g. Valkyrie) a sweep is no certificate;
//! [`static_balance`] then returns [`BalanceError::NotOneDimensional`] and callers may use the
//! best found by an NLP instead (not a global certificate).

use nalgebra::{DMatrix, DVector};
use robots::contact::contact_dim;
use robots::dynamics::{com_jacobian, forward_kinematics, frame_jacobian};
use robots::{Contact, Data, Model, WrenchCone};

use crate::holdability::{HoldSettings, HoldStatus, HoldVerdict, Holdability};
use crate::srs::OutputMap;

/// Settings of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveSettings {
    /// Sweep points `N` over the free coordinate's limits.
    pub points: usize,
    /// Newton stops when `|h|_inf <= tolerance`.
    pub tolerance: f64,
    pub max_newton_iterations: usize,
    /// The factor on the sweep's finite-difference slopes that gives `L_m` and `L_q`.
    pub lipschitz_safety: f64,
    pub hold: HoldSettings,
}

impl Default for CurveSettings {
    fn default() -> Self {
        Self {
            points: 2001,
            tolerance: 1e-10,
            max_newton_iterations: 30,
            lipschitz_safety: 2.0,
            hold: HoldSettings::default(),
        }
    }
}

/// Misuse, or a problem the sweep cannot certify.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BalanceError {
    #[error("the output has {got} coordinates, expected {expected}")]
    Dimension { expected: usize, got: usize },
    #[error(
        "the set {{phi = 0, f_y = y}} has dimension {dim} (nv - n_c - n_y), not 1: a sweep is no certificate"
    )]
    NotOneDimensional { dim: i64 },
    #[error("the free coordinate `{joint}` has no finite limits")]
    UnboundedCoordinate { joint: String },
    #[error("no contacts")]
    NoContacts,
}

/// One configuration of the curve with its holdability.
#[derive(Clone, Debug, PartialEq)]
pub struct BalancePoint {
    pub q: DVector<f64>,
    pub verdict: HoldVerdict,
    /// The largest joint-limit violation (`<= 0`: inside).
    pub limit_violation: f64,
}

/// The certificate data (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Certificate {
    /// The free coordinate's index and name.
    pub free_coordinate: usize,
    pub free_joint: String,
    /// Its swept range and the spacing `Delta`.
    pub range: (f64, f64),
    pub spacing: f64,
    /// `L_m` (m per unit of the free coordinate) and `L_q`.
    pub lipschitz_margin: f64,
    pub lipschitz_q: f64,
    /// Swept values and the number at which Newton found at least one point.
    pub points: usize,
    pub converged_points: usize,
    /// Points found (all branches) and those within the limits.
    pub curve_points: usize,
    pub within_limits: usize,
    /// Distinct branches seen at one sweep value, at most.
    pub max_branches: usize,
}

/// The answer.
#[derive(Clone, Debug, PartialEq)]
pub struct BalanceMargin {
    /// The best point within the joint limits and the friction and torque limits (the largest
    /// `cop_margin`); `None` when the sweep met none.
    pub best: Option<BalancePoint>,
    /// `best`'s `cop_margin`, or `-inf`.
    pub margin: f64,
    /// The upper bound `U` on `m*(y)` (module docs); `-inf` when no point lies near the limits.
    pub upper_bound: f64,
    pub certificate: Certificate,
}

impl BalanceMargin {
    /// Whether some configuration holds `y` (the best point is holdable).
    pub fn holdable(&self) -> bool {
        self.best
            .as_ref()
            .is_some_and(|b| b.verdict.status == HoldStatus::Holdable)
    }

    /// Whether the certificate proves that no configuration holds `y` (`U < 0`).
    pub fn certainly_unholdable(&self) -> bool {
        self.upper_bound < 0.0
    }
}

/// `h(q) = [phi(q); f_y(q) - y]` and its Jacobian `[J_c; J_y]` (the frame Jacobian rows of the
/// contacts, as in the SRS projection; exact at `phi = 0`).
struct Constraint<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    output: &'a OutputMap,
    y: &'a [f64],
    data: Data<f64>,
    frame_jac: DMatrix<f64>,
    h: DVector<f64>,
    jac: DMatrix<f64>,
}

impl Constraint<'_> {
    fn eval(&mut self, q: &DVector<f64>) {
        let (model, nc) = (self.model, contact_dim(self.contacts));
        forward_kinematics(model, &mut self.data, q);
        let mut row = 0;
        for c in self.contacts {
            frame_jacobian(model, &self.data, c.frame, &mut self.frame_jac);
            let rows: &[usize] = match c.cone {
                WrenchCone::Planar { .. } => &[0, 2, 4],
                WrenchCone::Rectangle { .. } => &[0, 1, 2, 3, 4, 5],
            };
            c.pose_error_into(model, &self.data, &mut self.h.rows_mut(row, c.dim()));
            for (k, &r) in rows.iter().enumerate() {
                self.jac.row_mut(row + k).copy_from(&self.frame_jac.row(r));
            }
            row += c.dim();
        }
        let yv = self.output.eval(model, &mut self.data, q);
        for (i, v) in yv.iter().enumerate() {
            self.h[nc + i] = v - self.y[i];
        }
        match self.output {
            OutputMap::FramePosition { frame, axes } => {
                frame_jacobian(model, &self.data, *frame, &mut self.frame_jac);
                for (i, &a) in axes.iter().enumerate() {
                    self.jac.row_mut(nc + i).copy_from(&self.frame_jac.row(a));
                }
            }
            OutputMap::Com { axes } => {
                let (_, j) = com_jacobian(model, &mut self.data, q);
                for (i, &a) in axes.iter().enumerate() {
                    self.jac.row_mut(nc + i).copy_from(&j.row(a));
                }
            }
        }
    }

    /// Newton on the coordinates other than `free` (held at `q[free]`). `Some(q)` on convergence.
    fn newton(
        &mut self,
        mut q: DVector<f64>,
        free: usize,
        s: &CurveSettings,
    ) -> Option<DVector<f64>> {
        let nv = q.len();
        let cols: Vec<usize> = (0..nv).filter(|&c| c != free).collect();
        for _ in 0..=s.max_newton_iterations {
            self.eval(&q);
            let r = self.h.amax();
            if !r.is_finite() {
                return None;
            }
            if r <= s.tolerance {
                return Some(q);
            }
            let reduced = DMatrix::from_fn(self.h.len(), cols.len(), |i, k| self.jac[(i, cols[k])]);
            let step = reduced.lu().solve(&(-&self.h))?;
            for (k, &c) in cols.iter().enumerate() {
                q[c] += step[k];
            }
        }
        None
    }

    /// A point of the constraint set near `q` by minimum-norm Gauss-Newton in all coordinates.
    fn project(&mut self, mut q: DVector<f64>, s: &CurveSettings) -> Option<DVector<f64>> {
        for _ in 0..=s.max_newton_iterations {
            self.eval(&q);
            if self.h.amax() <= s.tolerance {
                return Some(q);
            }
            let jt = self.jac.transpose();
            let step = jt.clone() * (&self.jac * &jt).lu().solve(&(-&self.h))?;
            q += step;
        }
        None
    }
}

/// `a` wrapped to `(-pi, pi]`.
fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a - TAU * ((a + PI) / TAU).floor();
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// The largest joint-limit violation of `q`.
fn limit_violation(model: &Model, q: &DVector<f64>) -> f64 {
    model
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| (q[j] - joint.upper).max(joint.lower - q[j]))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The smallest singular value of `jac` without column `j`.
fn reduced_conditioning(jac: &DMatrix<f64>, j: usize) -> f64 {
    let cols: Vec<usize> = (0..jac.ncols()).filter(|&c| c != j).collect();
    let reduced = DMatrix::from_fn(jac.nrows(), cols.len(), |i, k| jac[(i, cols[k])]);
    reduced
        .singular_values()
        .iter()
        .fold(f64::INFINITY, |m, v| m.min(*v))
}

/// The best static-balance margin at output `y`, with its certificate (module docs). `seed`
/// is a configuration near the curve (for example `q_init`), used to choose the free coordinate
/// and as a Newton start at every sweep value.
pub fn static_balance(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    y: &[f64],
    seed: &DVector<f64>,
    settings: &CurveSettings,
) -> Result<BalanceMargin, BalanceError> {
    if contacts.is_empty() {
        return Err(BalanceError::NoContacts);
    }
    if y.len() != output.dim() {
        return Err(BalanceError::Dimension {
            expected: output.dim(),
            got: y.len(),
        });
    }
    let (nv, nc, ny) = (model.nv(), contact_dim(contacts), output.dim());
    let dim = nv as i64 - nc as i64 - ny as i64;
    if dim != 1 {
        return Err(BalanceError::NotOneDimensional { dim });
    }
    let mut con = Constraint {
        model,
        contacts,
        output,
        y,
        data: Data::new(model),
        frame_jac: DMatrix::zeros(6, nv),
        h: DVector::zeros(nc + ny),
        jac: DMatrix::zeros(nc + ny, nv),
    };
    let start = con
        .project(seed.clone(), settings)
        .unwrap_or_else(|| seed.clone());
    con.eval(&start);
    let free = free_coordinate(model, &con.jac);
    let joint = &model.joints[free];
    let (lo, hi) = (joint.lower, joint.upper);
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return Err(BalanceError::UnboundedCoordinate {
            joint: joint.name.clone(),
        });
    }
    let n = settings.points.max(2);
    let delta = (hi - lo) / (n - 1) as f64;
    let sweep = trace_curve(&mut con, &start, free, (lo, delta, n), settings);
    let (slope_m, slope_q) = branch_slopes(&sweep, delta);
    let l_m = settings.lipschitz_safety * slope_m;
    let l_q = settings.lipschitz_safety * slope_q;
    let mut best: Option<BalancePoint> = None;
    let mut upper = f64::NEG_INFINITY;
    let (mut curve_points, mut within, mut converged, mut branches) = (0, 0, 0, 0);
    for pts in &sweep {
        converged += usize::from(!pts.is_empty());
        branches = branches.max(pts.len());
        for p in pts {
            curve_points += 1;
            let m = p.verdict.cop_margin;
            if p.limit_violation <= l_q * delta / 2.0 && m.is_finite() {
                upper = upper.max(m + l_m * delta / 2.0);
            }
            if p.limit_violation <= 0.0 {
                within += 1;
                let v = &p.verdict;
                let admissible = v.friction_margin >= 0.0 && v.torque_margin >= 0.0;
                if admissible
                    && m.is_finite()
                    && best.as_ref().is_none_or(|b| m > b.verdict.cop_margin)
                {
                    best = Some(p.clone());
                }
            }
        }
    }
    let margin = best
        .as_ref()
        .map_or(f64::NEG_INFINITY, |b| b.verdict.cop_margin);
    Ok(BalanceMargin {
        best,
        margin,
        upper_bound: upper,
        certificate: Certificate {
            free_coordinate: free,
            free_joint: joint.name.clone(),
            range: (lo, hi),
            spacing: delta,
            lipschitz_margin: l_m,
            lipschitz_q: l_q,
            points: n,
            converged_points: converged,
            curve_points,
            within_limits: within,
            max_branches: branches,
        },
    })
}

/// The coordinate that parametrises the curve: the best-conditioned unactuated coordinate (the
/// base's) when its reduced Jacobian is well conditioned, else the best-conditioned of all.
fn free_coordinate(model: &Model, jac: &DMatrix<f64>) -> usize {
    let nv = model.nv();
    let best_of = |cands: &mut dyn Iterator<Item = usize>| {
        cands
            .map(|j| (j, reduced_conditioning(jac, j)))
            .fold((0, f64::NEG_INFINITY), |b, c| if c.1 > b.1 { c } else { b })
    };
    let unactuated = best_of(&mut (0..nv).filter(|j| !model.actuated.contains(j)));
    if unactuated.1 > 1e-3 {
        unactuated.0
    } else {
        best_of(&mut (0..nv)).0
    }
}

/// The curve's points at `n` values `lo + k delta` of the free coordinate, each branch
/// continued by Newton from the previous value's points (and from `start`), with its
/// holdability verdict and joint-limit violation; one representative per configuration.
fn trace_curve(
    con: &mut Constraint,
    start: &DVector<f64>,
    free: usize,
    (lo, delta, n): (f64, f64, usize),
    settings: &CurveSettings,
) -> Vec<Vec<BalancePoint>> {
    let (model, contacts) = (con.model, con.contacts);
    let mut hold = Holdability::new(model, contacts, settings.hold);
    let mut sweep: Vec<Vec<BalancePoint>> = Vec::with_capacity(n);
    let same = |a: &DVector<f64>, b: &DVector<f64>| (a - b).amax() < 1e-6;
    for k in 0..n {
        let theta = lo + delta * k as f64;
        let mut guesses: Vec<DVector<f64>> = sweep
            .last()
            .map(|prev| prev.iter().map(|p| p.q.clone()).collect())
            .unwrap_or_default();
        guesses.push(start.clone());
        let mut found: Vec<BalancePoint> = Vec::new();
        for mut g in guesses {
            g[free] = theta;
            if let Some(mut q) = con.newton(g, free, settings) {
                // One physical configuration, one representative: angles in (-pi, pi].
                for (j, joint) in model.joints.iter().enumerate() {
                    if j != free && !joint.kind.is_prismatic() {
                        q[j] = wrap_angle(q[j]);
                    }
                }
                if found.iter().all(|p| !same(&p.q, &q)) {
                    let verdict = hold.check(model, contacts, &q);
                    let limit_violation = limit_violation(model, &q);
                    found.push(BalancePoint {
                        q,
                        verdict,
                        limit_violation,
                    });
                }
            }
        }
        sweep.push(found);
    }
    sweep
}

/// The largest slopes along a branch, of the CoP margin and of the configuration, between
/// consecutive sweep values (each point to the nearest point at the next value; a jump to
/// another branch is not a slope along one).
fn branch_slopes(sweep: &[Vec<BalancePoint>], delta: f64) -> (f64, f64) {
    let (mut slope_m, mut slope_q) = (0.0f64, 0.0f64);
    for w in sweep.windows(2) {
        for p in &w[0] {
            let Some(next) = w[1]
                .iter()
                .min_by(|a, b| (&a.q - &p.q).amax().total_cmp(&(&b.q - &p.q).amax()))
            else {
                continue;
            };
            let dq = (&next.q - &p.q).amax() / delta;
            if dq > 100.0 {
                continue;
            }
            slope_q = slope_q.max(dq);
            let dm = (next.verdict.cop_margin - p.verdict.cop_margin).abs() / delta;
            if dm.is_finite() {
                slope_m = slope_m.max(dm);
            }
        }
    }
    (slope_m, slope_q)
}
