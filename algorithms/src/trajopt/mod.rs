//! Contact-constrained trajectory optimisation (paper Section 7): direct transcription of the
//! optimal control problem of eq. 36 for one segment, staged (Algorithm 2) and single solves.
//!
//! # The transcription
//!
//! A segment has `N` intervals of length `dt` and `N + 1` knots. The decision variables are
//! `x_k = [q_k; qd_k]` (`k = 0..=N`), the torques `u_k` and the contact wrenches `F_k`
//! (`k = 0..N-1`, and `k = N` when the segment ends at rest); the accelerations are eliminated.
//! The constraints are (see [`SegmentProblem`]):
//!
//! - `f_D` (eq. 3, semi-implicit Euler) as defects: `q_{k+1} = q_k + dt qd_{k+1}` and
//!   `M(q_k) (qd_{k+1} - qd_k) = dt (S^T u_k + J_c(q_k)^T F_k - b(q_k, qd_k))`;
//! - the contact equalities of eq. 4, imposed in the consistent way of DESIGN.md 2.3 (below);
//! - the joint position and velocity limits (`h_i`) and the torque limits (`h_u`) as variable
//!   bounds;
//! - the CWC `W_c(q_k) F_k <= 0` (`h_c`, eq. 6, eq. 37 for the planar foot) as inequality rows;
//! - the obstacles (output space, every knot `k >= 1`, on by default: [`ObstacleRule`]) as one
//!   smooth inequality row per obstacle and knot, `g_o(f_y(q_k)) >= 0`: a ball exactly, a box
//!   through a super-ellipse that contains it (conservative; see `obstacles.rs`). The chords
//!   between knots are checked afterwards by [`verify`];
//! - the start state fixed (equal bounds), the segment's end ([`EndCondition`], below), and
//!   optionally a terminal output set `|f_y(q_N) - y^f| <= tol` beside the quadratic final
//!   cost, a Euclidean ball by default or a max-norm box ([`GoalShape`]) ([`TrajoptSettings::terminal_tolerance`] for a segment that aims at the goal,
//!   [`TrajoptSettings::waypoint_tolerance`] for the intermediate segments of a staged plan).
//!
//! # How a segment ends, and the velocity hand-over
//!
//! eq. 36 leaves the final state free, and a staged plan (Algorithm 2) hands each segment's
//! final state, velocity included, to the next. On Draco such a hand-over can carry momentum that
//! no admissible input stops (issue 11: every segment ended in a near free fall). So a segment
//! ends where the next can go on ([`EndCondition::Rest`], the default; chosen, not the paper's):
//!
//! - `qd_N = 0` (equal bounds) and a final torque and wrench `(u_N, F_N)` with the static
//!   equilibrium `S^T u_N + J_c(q_N)^T F_N = g(q_N)`, the CWC `W_c(q_N) F_N <= 0` and the
//!   torque limits: the final state is at rest and **holdable**. eq. 35's final wrench `F_f` is
//!   this `F_N`, a variable of its own;
//! - LICQ: with `qd_N = 0` the last position defect reads `q_N = q_{N-1}`, so `phi(q_N) = 0`
//!   (and the obstacle rows of `q_N`) would repeat the rows of `q_{N-1}` with the same
//!   gradients. They are dropped: `phi(q_N) = phi(q_{N-1})` holds exactly through the defect.
//!   (`contact.terminal_velocity` is then implied and rejected as a setting.)
//! - The hand-over: each staged segment starts at rest (`qd_0 = 0` exactly), at the previous
//!   segment's held configuration. The running `Q_x` term `e_x = x_0 - x_k` of eq. 35 then pulls
//!   every knot toward that configuration **at rest**: its velocity part penalises speed (it
//!   helps braking), its position part the distance travelled. With [`EndCondition::Free`] the
//!   start velocity is the previous segment's final one, and the `Q_x` term pulls toward that
//!   inherited velocity, which discourages braking (issue 11, item 5).
//!
//! [`EndCondition::Free`] is the paper's free end: no wrench at the last knot, `F_f` identified
//! with `F_{N-1}` (below).
//!
//! **Moving hand-overs** ([`Handover::Moving`], issue 21): a plan that stops at every waypoint
//! is not the paper's Algorithm 2, which hands the final state, velocity included, to the next
//! segment. The hand-over must then stay *viable*: a moving state from which no admissible
//! input reaches the next waypoint and stops is a plan that falls later. So each intermediate
//! segment `i` is solved as the first half of a receding-horizon window of `2N` intervals:
//! knots `0..=N` aim at waypoint `i` (the output cost's target) and knot `N` must lie in its
//! set (`|f_y(q_N) - y_i| <= waypoint_tolerance`); knots `N+1..=2N` aim at waypoint `i + 1`, and
//! the window ends there at rest and holdable (its terminal set). Only the first `N` intervals
//! are kept, and the next window starts from the kept end, moving. The window's second half is
//! a certificate: a feasible continuation from the hand-over state to the next waypoint and to
//! rest exists. The last segment is an ordinary segment to the goal that ends at rest (the last
//! window's second half is a feasible point of it). A kept segment's cost is eq. 34 over its
//! own knots toward its own waypoint (with the free end's `F_f = F_{N-1}`); its iterations and
//! time are the window's. This is chosen here (the paper does not say how it keeps hand-overs
//! viable).
//!
//! # Counting degrees of freedom: the contact rule
//!
//! Per interval there are `2 nv + n_u + n_c` new unknowns (`x_{k+1}, u_k, F_k`) and `2 nv`
//! defect equations. For Draco (`nv = 6`, `n_u = n_c = 3`) that is 18 unknowns, 12 defects, so
//! 6 free per interval; `phi(q_{k+1}) = 0` takes 3 and leaves `n_u = 3` (the torques steer the
//! robot, the wrench is the multiplier of the contact). Imposing `J_c qd_{k+1} = 0` as well would
//! take the last 3: the path would be pinned. So:
//!
//! - `phi(q_k) = 0` at every knot `k >= 1` (position level; `phi(q_0) = 0` is checked on the
//!   fixed start by [`check_start`]),
//! - `J_c qd_0 = 0` at the first knot only (also checked on the fixed start),
//! - `F_k` is a free variable of the dynamics defect: the contact multiplier,
//! - optionally (`contact.terminal_velocity`, **off** by default, free end only)
//!   `J_c(q_N) qd_N = 0` at the last knot too. Measured: with `phi(q_{N-1}) = phi(q_N) = 0` this forces `qd_N` to an
//!   isolated solution (`qd_N = 0` for the flat foot), where the constraint gradients are
//!   dependent (LICQ fails) and the interior point stalls at a primal infeasibility ~5e-7. So
//!   the chained starts of [`solve_staged`] are checked with the looser
//!   `contact.chained_velocity_tolerance` (default 1e-2 m/s), above the `O(dt)` residual.
//!
//! Because `phi(q_k) = phi(q_{k+1}) = 0` and `q_{k+1} - q_k = dt qd_{k+1}`, the velocity-level
//! residual is `J_c qd_{k+1} = O(dt)`; [`SegmentResult::velocity_residual`] reports
//! `max_k |J_c(q_k) qd_k|_inf`.
//!
//! # The cost (eqs. 34-35)
//!
//! `J = sum_{k=0}^{N-1} l(x_k, F_k) + l_f(x_N, F_f)` with
//! `l = e_y^T Q_y e_y + F_k^T Q_c F_k + e_x^T Q_x e_x` (running; `e_y = y^f - f_y(x_k)`,
//! `e_x = x_0 - x_k`) and `l_f = e_y(x_N)^T Q_y e_y(x_N) + F_f^T Q_c F_f`. Read carefully, eq.
//! 35 puts the `Q_x` term on the line of the **running** cost `l` (after its equation number),
//! not in `l_f`; so the final cost has no state term, and that is what is implemented. The paper
//! has `N + 1` wrenches `F_{c,0..N}` but `f_D` uses only `N` of them. With the rest end the
//! final wrench `F_f` is the holding wrench `F_N`; with the free end it is identified with
//! `F_{N-1}` (it is counted twice), since a free, unconstrained `F_N` would only be driven to
//! zero. The paper puts no cost on `u`; neither does this code.
//!
//! Beside eq. 35, the final cost may hold `qd_N^T Q_v qd_N` (`q_v`, default 0: the paper's
//! cost; it is zero with the rest end). With the free end, a positive `Q_v` asks each segment
//! to arrive slowly (the "stabilizable end points" of the paper's Fig. 4(f)).
//!
//! For plans meant to be executed (issue 21; none of this is the paper's, and every default is
//! off):
//! - a **wrench-rate** term `sum_k (F_{k+1} - F_k)^T Q_r (F_{k+1} - F_k)` over consecutive
//!   wrenches (`q_wrench_rate`), and the term `(F_0 - F_prev)^T Q_r (F_0 - F_prev)` to the
//!   wrench before the segment: across a staged plan's joins the previous segment's last one,
//!   and before a plan that starts at rest the start's holding wrench (the static split of
//!   [`check_start`]). Contact forces that a physical contact can follow, instead of a jump
//!   when a segment leaves rest;
//! - **margins** ([`Margins`], `margins.rs`): the cone of a shrunk sole with scaled friction,
//!   a minimum normal force, joint-limit and torque-use margins, the same for every plan.
//!
//! # Derivatives
//!
//! The dynamics defect is evaluated through inverse dynamics,
//! `M(q_k) (qd_{k+1} - qd_k) + dt b(q_k, qd_k) = dt rnea(q_k, qd_k, (qd_{k+1} - qd_k) / dt)`
//! (one recursive pass instead of `M` and `b`; the same function, rounded differently).
//!
//! The constraint Jacobian is exact: per interval, forward-mode autodiff on fixed-size vector
//! dual numbers (`DualSVec64<6>`, six directions per pass, see `ad.rs`) over `[q_k, qd_k]` for
//! the dynamics and CWC rows; their `u_k`, `F_k`, `qd_{k+1}` columns are the constant or
//! `f64` coefficients `-dt S^T`, `-dt J_c(q_k)^T` (cone rows: `W_c(q_k)`) and `M(q_k)`, since
//! the rows are affine in those variables. `phi(q_{k+1})`, the terminal rows and the output
//! cost are differentiated over `q`; the position defects are linear with constant entries. The
//! sparsity pattern is built once. The objective gradient is exact.
//!
//! The Hessian of the Lagrangian is exact too ([`HessianMode::Exact`], the default). Per
//! interval only the blocks that can be nonzero are formed (`u` enters linearly; `F_k` and
//! `qd_{k+1}` only in products with functions of `q_k`), each from the smallest function that
//! carries it:
//!
//! - `q_k x q_k`: scalar forward-over-forward autodiff (`HyperDual64`, one pass per
//!   lower-triangle pair) of the inertial part `h = dt lambda_d^T rnea(q, qd, (qd_{k+1} - qd) /
//!   dt)` and, separately, of the kinematic part `lambda_w^T W_c(q) F_k - dt lambda_d^T
//!   J_c(q)^T F_k + lambda_phi^T phi(q) + sigma e_y^T Q_y e_y` (with `lambda_phi` the multiplier
//!   of `phi(q_k)`, a row of interval `k - 1`);
//! - `qd_k x qd_k` and `qd_k x q_k`: inverse dynamics of a tree of one-degree-of-freedom joints
//!   is a quadratic polynomial in the velocity and affine in the acceleration, so `h` is
//!   quadratic in `qd_k`: its second differences with unit steps are exact (`f64`, no
//!   truncation error), and `dh/dqd_j = (h(qd + e_j) - h(qd - e_j)) / 2` exactly, whose
//!   `q`-Jacobian (vector duals) is the mixed block;
//! - `[F_k; qd_{k+1}] x q_k`: the `q`-Jacobian (vector duals) of the gradient
//!   `[W_c^T lambda_w - dt J_c lambda_d; M lambda_d]`, with `M lambda_d = rnea(q, 0,
//!   lambda_d) - rnea(q, 0, 0)`;
//!
//! plus the constant diagonals of the `Q_x` and `Q_c` terms and one `[q_N, qd_N] x [q_N, qd_N]`
//! block (scalar hyper-duals) for the last knot, with the rest end also `F_N x q_N` (the
//! `q`-Jacobian of `J_c(q) lambda_e + W_c(q)^T lambda_w`). The obstacle rows of knot `k` join
//! the kinematic part of `q_k x q_k`. The per-interval Jacobian and Hessian blocks are
//! independent and are evaluated in parallel on the current rayon pool (at least 8 intervals
//! per task, one scratch workspace per task); both backends call the same callbacks. Measured (callgrind, 20 intervals, 16
//! iterations): 6.4e9 instructions per solve with one hyper-dual pass per entry of the full
//! interval function (`crba`, `bias` and contact terms), 1.9e9 now; num-dual's vector
//! hyper-duals (`HyperDualVec<6, 6>`) were no cheaper per entry than the scalar passes. With
//! L-BFGS ([`HessianMode::LimitedMemory`], which the problem also supports) the interior point
//! did not converge on a 30-interval Draco segment in 1000 iterations; with the exact Hessian it
//! converges in 19.
//!
//! For the solver study of issue 11, [`TrajoptSettings::derivatives`],
//! [`TrajoptSettings::finite_differences`] and [`TrajoptSettings::pattern`] replace these
//! derivatives, where [`solve_segment`] calls the solver, by finite differences of the
//! constraints and objective (Curtis-Powell-Reid coloured or per column) and/or declare dense
//! patterns ([`crate::nlp::finite_difference`], `examples/solver_study.rs`). The default is the
//! exact sparse derivatives above.
//!
//! # Start states
//!
//! [`check_start`] checks every start before optimising and returns a [`StartCheck`] error for
//! an infeasible start: that is not a solver failure. At the paper's `q_init` Draco's COM is
//! 0.14 m ahead of the sole centre (DESIGN.md 4), beyond `d_x = 0.1`, so at rest the start is
//! infeasible; [`balanced_start`] finds the nearest statically balanced configuration. Initial
//! guesses ([`InitialGuess`]): hold the start with the static torque/wrench split (a
//! least-squares QP split of gravity over the contacts under the torque limits and the CWC; eq.
//! 38 is [`whole_body_torques`]), or interpolate toward an output-shifted configuration; a
//! moving start is braked to rest in the guess (see [`initial_guess`]).
//!
//! # Verification
//!
//! [`verify`] re-checks a recorded plan with independent code (dynamics, contact, limits, CWC,
//! exact obstacles at and between knots, goal, end at rest and holdable). A plan counts as
//! converged only when the solver converged **and** [`verify`] passed (the harness does both).

mod ad;
mod margins;
mod obstacles;
mod problem;
mod start;
mod verify;
mod yardstick;

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use robots::contact::{contact_dim, Contact};
use robots::derivatives::jacobian;
use robots::dynamics::Data;
use robots::{FrameId, Model};
use serde::{Deserialize, Serialize};

pub use margins::{achieved, AchievedMargins, Margins};
pub use obstacles::ObstacleRule;
use problem::Layout;
pub use problem::SegmentProblem;
pub use start::{
    balanced_start, check_start, holding_wrench, whole_body_torques, wrench_split, BalanceSettings,
    BalancedStart, StartCheck, StartTolerances, WrenchSplit,
};
pub use verify::{sole_corners, verify, SupportRegion, Verification, VerifyTolerances};
pub use yardstick::{yardstick, Yardstick};

use crate::nlp::{
    solve_with, DerivativeStrategy, Derivatives, FiniteDifferenceSettings, HessianMode, NlpError,
    NlpProblem, NlpSettings, NlpSolver, NlpStatus, PatternMode,
};
use crate::waypoints::Obstacle;

/// A weighting matrix: a scalar times the identity, or a diagonal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Weight {
    /// `w I`.
    Scalar(f64),
    /// `diag(w)`.
    Diagonal(Vec<f64>),
}

impl Weight {
    /// The diagonal for dimension `n` (a diagonal of the wrong length is caught by
    /// [`TrajoptSettings::validate_for`]).
    pub fn diagonal(&self, n: usize) -> DVector<f64> {
        match self {
            Weight::Scalar(w) => DVector::from_element(n, *w),
            Weight::Diagonal(d) => DVector::from_fn(n, |i, _| d.get(i).copied().unwrap_or(0.0)),
        }
    }

    fn check(&self, name: &str, n: Option<usize>) -> Result<(), TrajoptError> {
        let bad = |r: String| Err(TrajoptError::Settings(format!("{name}: {r}")));
        let vals: Vec<f64> = match self {
            Weight::Scalar(w) => vec![*w],
            Weight::Diagonal(d) => {
                if let Some(n) = n {
                    if d.len() != n {
                        return bad(format!("diagonal of length {}, expected {n}", d.len()));
                    }
                }
                d.clone()
            }
        };
        if vals.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return bad("weights must be finite and >= 0".into());
        }
        Ok(())
    }
}

/// How the contact equalities are imposed and the start is checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactRule {
    /// Also impose `J_c(q_N) qd_N = 0` at the last knot (see the module docs).
    pub terminal_velocity: bool,
    /// Start check: tolerance on `|phi(q_0)|_inf`.
    pub pose_tolerance: f64,
    /// Start check: tolerance on `|J_c qd_0|_inf`.
    pub velocity_tolerance: f64,
    /// Start check of the chained starts of [`solve_staged`] (the last state of the previous
    /// segment, whose velocity residual is `O(dt)`): tolerance on `|J_c qd_0|_inf`.
    pub chained_velocity_tolerance: f64,
    /// Start check: tolerance on the residual of the equation of motion (N, N m).
    pub wrench_tolerance: f64,
}

impl Default for ContactRule {
    fn default() -> Self {
        Self {
            terminal_velocity: false,
            pose_tolerance: 1e-6,
            velocity_tolerance: 1e-6,
            chained_velocity_tolerance: 1e-2,
            wrench_tolerance: 1e-6,
        }
    }
}

/// The initial guess of the NLP.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialGuess {
    /// Every knot at the start state, with the static torque/wrench split of the start.
    #[default]
    Hold,
    /// Configurations linearly interpolated from `q_0` to `q_0 + dq`, where `dq` is the
    /// minimum-norm step with `J_c dq = 0` and `J_y dq = y^f - f_y(q_0)`; constant velocity,
    /// static splits at each knot.
    Interpolate,
}

/// How a segment ends (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndCondition {
    /// At rest and holdable: `qd_N = 0` and a final torque and wrench `(u_N, F_N)` in static
    /// equilibrium, inside the CWC and the torque limits.
    #[default]
    Rest,
    /// The paper's free final state (eq. 36 constrains nothing at the last knot); the final
    /// wrench `F_f` of eq. 35 is identified with `F_{N-1}`.
    Free,
}

/// How the segments of a staged plan (Algorithm 2) hand over (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Handover {
    /// Every segment ends at rest and holdable; the next starts there (chosen in issue 11).
    #[default]
    Rest,
    /// The paper's hand-over of the moving state: each intermediate segment is the first half
    /// of a receding-horizon window that goes on to the next waypoint and ends there at rest,
    /// so that every hand-over state is viable.
    Moving,
}

/// The shape of a terminal set `|f_y(q_N) - y^f| <= tol` (see `terminal_tolerance`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalShape {
    /// The Euclidean ball: "within 1 mm" is a distance (the default; `verify` measures it).
    #[default]
    Ball,
    /// The max-norm box `|f_y(q_N) - y^f|_inf <= tol` (its corners are `sqrt(n_y) tol` away).
    Box,
}

/// How the exact derivatives of the dynamics rows are computed (with `derivatives: exact`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsDerivatives {
    /// The analytic RNEA derivatives of [`robots::analytic`] (Carpentier and Mansard), and
    /// forward-mode dual numbers over them for the Hessian.
    #[default]
    Analytic,
    /// Forward-mode dual numbers through the dynamics (the reference that tests the analytic
    /// path; [`ad`]).
    Autodiff,
}

/// Settings of a segment (and of staged / single solves).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajoptSettings {
    /// The number of intervals `N` (`N + 1` knots).
    pub knots: usize,
    /// The time step `dt` (s).
    pub dt: f64,
    /// `Q_y`: output error weight.
    pub q_y: Weight,
    /// `Q_c`: contact wrench weight.
    pub q_c: Weight,
    /// `Q_x`: weight of the state deviation from the start (running cost).
    pub q_x: Weight,
    /// `Q_v`: weight of the final velocity, `qd_N^T Q_v qd_N` in the final cost (not the
    /// paper's; default 0, see the module docs).
    pub q_v: Weight,
    /// `Q_r`: the wrench-rate weight, `(F_{k+1} - F_k)^T Q_r (F_{k+1} - F_k)` summed over
    /// consecutive wrenches and across the joins of a staged plan (not the paper's; default 0).
    pub q_wrench_rate: Weight,
    /// If set, the terminal constraint `|f_y(q_N) - y^f|_inf <= tolerance` (m) of a segment
    /// that aims at the goal: [`solve_segment`], [`solve_single`] and the last segment of
    /// [`solve_staged`].
    pub terminal_tolerance: Option<f64>,
    /// If set, the terminal set of the intermediate segments of [`solve_staged`] (m; the
    /// harness uses the waypoint cell's half-size `eps_y`).
    pub waypoint_tolerance: Option<f64>,
    /// The shape of the terminal sets of `terminal_tolerance` and `waypoint_tolerance`
    /// (default: a ball).
    pub goal_shape: GoalShape,
    /// How each segment ends (default: at rest).
    pub end: EndCondition,
    /// How the segments of a staged plan hand over (default: at rest).
    pub handover: Handover,
    /// The obstacle rows (on by default).
    pub obstacles: ObstacleRule,
    /// The contact rule and start-check tolerances.
    pub contact: ContactRule,
    /// The margins of a plan meant to be executed (default: none, the paper's problem).
    pub margins: Margins,
    /// The initial guess.
    pub initial_guess: InitialGuess,
    /// Passed to the NLP solver.
    pub nlp: NlpSettings,
    /// Where the solver's first derivatives come from (`exact`, the default, or
    /// `finite_differences`; see [`crate::nlp::finite_difference`]). The Hessian is chosen by
    /// `nlp.hessian`.
    pub derivatives: Derivatives,
    /// With exact derivatives: analytic RNEA derivatives (default) or dual numbers through the
    /// dynamics.
    pub dynamics_derivatives: DynamicsDerivatives,
    /// The finite differences' scheme, colouring, gradient and step (with
    /// `derivatives: finite_differences`).
    pub finite_differences: FiniteDifferenceSettings,
    /// `sparse` (the default) or `dense`: whether the solver sees the transcription's sparse
    /// patterns or full ones (what a solver that ignores sparsity pays).
    pub pattern: PatternMode,
}

impl Default for TrajoptSettings {
    fn default() -> Self {
        Self {
            knots: 20,
            dt: 0.01,
            q_y: Weight::Scalar(1e3),
            q_c: Weight::Scalar(1e-6),
            q_x: Weight::Scalar(1.0),
            q_v: Weight::Scalar(0.0),
            q_wrench_rate: Weight::Scalar(0.0),
            terminal_tolerance: None,
            waypoint_tolerance: None,
            goal_shape: GoalShape::Ball,
            end: EndCondition::Rest,
            handover: Handover::Rest,
            obstacles: ObstacleRule::default(),
            contact: ContactRule::default(),
            margins: Margins::default(),
            initial_guess: InitialGuess::Hold,
            nlp: NlpSettings {
                tolerance: 1e-8,
                constraint_violation_tolerance: 1e-8,
                max_iterations: 1000,
                hessian: HessianMode::Exact,
                lbfgs_memory: 10,
                print_level: 0,
            },
            derivatives: Derivatives::Exact,
            dynamics_derivatives: DynamicsDerivatives::Analytic,
            finite_differences: FiniteDifferenceSettings::default(),
            pattern: PatternMode::Sparse,
        }
    }
}

impl TrajoptSettings {
    /// Checks ranges (dimensions of diagonals are checked by [`Self::validate_for`]).
    pub fn validate(&self) -> Result<(), TrajoptError> {
        let bad = |r: &str| Err(TrajoptError::Settings(r.to_string()));
        if self.knots == 0 {
            return bad("knots: must be >= 1");
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt: must be finite and > 0");
        }
        self.q_y.check("q_y", None)?;
        self.q_c.check("q_c", None)?;
        self.q_x.check("q_x", None)?;
        self.q_v.check("q_v", None)?;
        self.q_wrench_rate.check("q_wrench_rate", None)?;
        for (name, t) in [
            ("terminal_tolerance", self.terminal_tolerance),
            ("waypoint_tolerance", self.waypoint_tolerance),
        ] {
            if let Some(t) = t {
                if !(t.is_finite() && t >= 0.0) {
                    return Err(TrajoptError::Settings(format!(
                        "{name}: must be finite and >= 0"
                    )));
                }
                if t == 0.0 && self.goal_shape == GoalShape::Ball {
                    return Err(TrajoptError::Settings(format!(
                        "{name}: a ball (goal_shape: ball) needs a radius > 0"
                    )));
                }
            }
        }
        if self.handover == Handover::Moving && self.end != EndCondition::Rest {
            return bad(
                "handover: moving needs `end: rest` (each window, and the plan, ends at rest)",
            );
        }
        if self.end == EndCondition::Rest && self.contact.terminal_velocity {
            return bad("contact.terminal_velocity: implied by `end: rest` (qd_N = 0); it needs `end: free`");
        }
        self.obstacles.check().map_err(TrajoptError::Settings)?;
        self.margins.validate().map_err(TrajoptError::Settings)?;
        let c = &self.contact;
        for (name, v) in [
            ("contact.pose_tolerance", c.pose_tolerance),
            ("contact.velocity_tolerance", c.velocity_tolerance),
            (
                "contact.chained_velocity_tolerance",
                c.chained_velocity_tolerance,
            ),
            ("contact.wrench_tolerance", c.wrench_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TrajoptError::Settings(format!(
                    "{name}: must be finite and > 0"
                )));
            }
        }
        self.finite_differences
            .validate()
            .map_err(TrajoptError::Nlp)?;
        self.nlp.validate().map_err(TrajoptError::Nlp)
    }

    /// The derivative strategy the solver is called with ([`crate::nlp::solve_with`]).
    pub fn derivative_strategy(&self) -> DerivativeStrategy {
        DerivativeStrategy {
            derivatives: self.derivatives,
            finite_differences: self.finite_differences.clone(),
            pattern: self.pattern,
        }
    }

    /// [`Self::validate`] plus the lengths of diagonal weights.
    pub fn validate_for(&self, nx: usize, nc: usize, ny: usize) -> Result<(), TrajoptError> {
        self.validate()?;
        self.q_y.check("q_y", Some(ny))?;
        self.q_c.check("q_c", Some(nc))?;
        self.q_x.check("q_x", Some(nx))?;
        self.q_v.check("q_v", Some(nx / 2))?;
        self.q_wrench_rate.check("q_wrench_rate", Some(nc))
    }

    fn start_tolerances(&self) -> StartTolerances {
        StartTolerances {
            pose: self.contact.pose_tolerance,
            velocity: self.contact.velocity_tolerance,
            wrench: self.contact.wrench_tolerance,
            ..StartTolerances::default()
        }
    }
}

/// The output map `f_y(q)`: chosen world coordinates (0 = x, 1 = y, 2 = z) of a frame's origin.
/// For Draco the paper's output is the body-frame origin in the sagittal plane (axes `[0, 2]`).
#[derive(Clone, Debug, PartialEq)]
pub struct OutputMap {
    /// The frame.
    pub frame: FrameId,
    /// The world axes kept.
    pub axes: Vec<usize>,
}

impl OutputMap {
    /// `f_y(q)`.
    pub fn value(&self, model: &Model, q: &DVector<f64>) -> DVector<f64> {
        problem::output_value(model, &mut Data::new(model), self, q)
    }
}

/// Errors of the trajectory layer. An infeasible start is [`TrajoptError::Start`]; a solver
/// that does not converge is *not* an error but a [`SegmentResult::status`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajoptError {
    /// A setting is out of range.
    #[error("invalid trajopt settings: {0}")]
    Settings(String),
    /// The start state is not a valid start.
    #[error("start state rejected: {0}")]
    Start(#[from] StartCheck),
    /// The target has the wrong length.
    #[error("target output has length {got}, expected {expected}")]
    Target {
        /// `n_y`.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// Misuse of the NLP layer.
    #[error(transparent)]
    Nlp(#[from] NlpError),
}

/// The result of one segment.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentResult {
    /// The NLP's status.
    pub status: NlpStatus,
    /// The NLP's message.
    pub message: String,
    /// NLP iterations.
    pub iterations: usize,
    /// The cost of eq. 34.
    pub cost: f64,
    /// The NLP's max-norm constraint violation.
    pub constraint_violation: f64,
    /// Wall time of the solve call (problem setup and start check included).
    pub wall_time: Duration,
    /// `dt`.
    pub dt: f64,
    /// `q_k`, `k = 0..=N`.
    pub q: Vec<DVector<f64>>,
    /// `qd_k`, `k = 0..=N`.
    pub qd: Vec<DVector<f64>>,
    /// `u_k`, `k = 0..N-1`, and `u_N` when the segment ends at rest (`N + 1` entries then).
    pub u: Vec<DVector<f64>>,
    /// `F_k`, `k = 0..N-1`, and `F_N` when the segment ends at rest.
    pub f: Vec<DVector<f64>>,
    /// `f_y(q_k)`, `k = 0..=N`.
    pub outputs: Vec<DVector<f64>>,
    /// `max_k |J_c(q_k) qd_k|_inf`, the velocity-level contact residual (`O(dt)`).
    pub velocity_residual: f64,
    /// The number of variables and constraints of the NLP.
    pub size: (usize, usize),
}

impl SegmentResult {
    /// The number of intervals `N`.
    pub fn intervals(&self) -> usize {
        self.q.len() - 1
    }

    /// The last state `[q_N; qd_N]`.
    pub fn final_state(&self) -> DVector<f64> {
        let q = self.q.last().expect("at least one knot");
        let qd = self.qd.last().expect("at least one knot");
        DVector::from_iterator(q.len() + qd.len(), q.iter().chain(qd.iter()).copied())
    }
}

/// The initial guess vector of a segment (see [`InitialGuess`]).
///
/// The configurations are `q_k = q_0 + s_k dq + b_k`, clamped to the joint limits, and the
/// velocities their backward differences `qd_k = (q_k - q_{k-1}) / dt` (`k >= 1`), so that
/// every position defect holds on the guess:
///
/// - `dq = 0` for [`InitialGuess::Hold`], the output-shifted step for
///   [`InitialGuess::Interpolate`]; `s_k = k / N`, or the smooth step `3 s^2 - 2 s^3` when the
///   segment ends at rest (zero velocity at both ends);
/// - `b_k = dt sum_{j=1..k} (1 - j / N) qd_0` brakes a moving start uniformly to rest over the
///   segment (the guess never contradicts the start's velocity: `qd_1 = (1 - 1/N) qd_0`);
/// - with the rest end the last interval is held still (`q_N = q_{N-1}`, `qd_N = 0`);
/// - the torques and wrenches are the static splits of `q_k` (and of `q_N` with the rest end).
pub fn initial_guess(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    x0: &DVector<f64>,
    target: &DVector<f64>,
    settings: &TrajoptSettings,
) -> Vec<f64> {
    let nv = model.nv();
    let (nu, nc) = (model.nu(), contact_dim(contacts));
    let n = settings.knots;
    let rest = settings.end == EndCondition::Rest;
    let stride = 2 * nv + nu + nc;
    let mut x = vec![0.0; n * stride + 2 * nv + if rest { nu + nc } else { 0 }];
    let q0 = x0.rows(0, nv).into_owned();
    let qd0 = x0.rows(nv, nv).into_owned();
    let dq = match settings.initial_guess {
        InitialGuess::Hold => DVector::zeros(nv),
        InitialGuess::Interpolate => {
            let mut data = Data::<f64>::new(model);
            let (_, jc, _) = problem::contact_kinematics(model, &mut data, contacts, &q0);
            let (y0, jy) = jacobian(&q0, |qd: &DVector<Dual64>| {
                problem::output_value(model, &mut Data::new(model), output, qd)
            });
            let ny = y0.len();
            let mut a = DMatrix::zeros(nc + ny, nv);
            a.view_mut((0, 0), (nc, nv)).copy_from(&jc);
            a.view_mut((nc, 0), (ny, nv)).copy_from(&jy);
            let mut rhs = DVector::zeros(nc + ny);
            rhs.rows_mut(nc, ny).copy_from(&(target - y0));
            a.pseudo_inverse(1e-10)
                .map(|p| p * rhs)
                .unwrap_or_else(|_| DVector::zeros(nv))
        }
    };
    let dt = settings.dt;
    let mut brake = DVector::zeros(nv);
    let mut prev = q0.clone();
    for k in 0..=n {
        let lin = k as f64 / n as f64;
        let s = if rest {
            lin * lin * (3.0 - 2.0 * lin)
        } else {
            lin
        };
        if k > 0 {
            brake += &qd0 * (dt * (1.0 - lin));
        }
        let mut q = &q0 + &dq * s + &brake;
        // Keep the guess inside the joint limits.
        for (j, joint) in model.joints.iter().enumerate() {
            q[j] = q[j].clamp(joint.lower, joint.upper);
        }
        if rest && k == n {
            q = prev.clone();
        }
        let qd = if k == 0 {
            qd0.clone()
        } else {
            (&q - &prev) / dt
        };
        x[k * stride..k * stride + nv].copy_from_slice(q.as_slice());
        x[k * stride + nv..k * stride + 2 * nv].copy_from_slice(qd.as_slice());
        if k < n || rest {
            let split = wrench_split(model, contacts, &q, &DVector::zeros(nv), false);
            x[k * stride + 2 * nv..k * stride + 2 * nv + nu].copy_from_slice(split.u.as_slice());
            x[k * stride + 2 * nv + nu..k * stride + stride].copy_from_slice(split.f.as_slice());
        }
        prev = q;
    }
    x
}

/// Optimises one segment from `x0` toward `target` (`y^f`) with `solver`, outside
/// `obstacles` (output space; rows per [`TrajoptSettings::obstacles`]).
///
/// The start is checked first ([`check_start`], and that its output is outside every
/// obstacle's region); an infeasible start is `Err(TrajoptError::Start)`. A solver that fails
/// returns `Ok` with its status.
#[allow(clippy::too_many_arguments)]
pub fn solve_segment(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    x0: &DVector<f64>,
    target: &DVector<f64>,
    settings: &TrajoptSettings,
    solver: &mut dyn NlpSolver,
) -> Result<SegmentResult, TrajoptError> {
    solve_segment_with(
        model, contacts, output, obstacles, x0, target, None, None, None, settings, solver,
    )
}

/// [`solve_segment`] from the primal point `guess` instead of [`initial_guess`]: a warm start,
/// usually a previous solution shifted by [`shifted_guess`]. Its knot 0 is replaced by `x0`
/// (the start is fixed). A guess of the wrong length is an error.
#[allow(clippy::too_many_arguments)]
pub fn solve_segment_from(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    x0: &DVector<f64>,
    target: &DVector<f64>,
    settings: &TrajoptSettings,
    solver: &mut dyn NlpSolver,
    guess: Vec<f64>,
) -> Result<SegmentResult, TrajoptError> {
    solve_segment_with(
        model,
        contacts,
        output,
        obstacles,
        x0,
        target,
        None,
        None,
        Some(guess),
        settings,
        solver,
    )
}

/// The primal point of a segment of `settings.knots` intervals made of `previous` advanced by
/// `shift` knots: knot `k` is `previous`'s knot `k + shift` (its state, torque and wrench),
/// and the knots past `previous`'s end repeat its last knot (the receding horizon's warm
/// start; `shift` 0 is `previous` itself). The torque and wrench of a free end's last knot
/// (which it has not) are those of its last interval.
pub fn shifted_guess(
    previous: &SegmentResult,
    shift: usize,
    settings: &TrajoptSettings,
) -> Vec<f64> {
    let n = settings.knots;
    let rest = settings.end == EndCondition::Rest;
    let last = previous.intervals();
    let mut x = Vec::new();
    for k in 0..=n {
        let src = (k + shift).min(last);
        x.extend(previous.q[src].iter());
        x.extend(previous.qd[src].iter());
        if k < n || rest {
            let w = src.min(previous.u.len().saturating_sub(1));
            x.extend(previous.u[w].iter());
            x.extend(previous.f[w].iter());
        }
    }
    x
}

/// A receding-horizon window of a staged plan with moving hand-overs: knot `knot` must lie in
/// the set of `waypoint` (`|f_y - waypoint| <= tolerance`), the knots up to it aim at it, and
/// only they are kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window<'a> {
    pub knot: usize,
    pub waypoint: &'a DVector<f64>,
    pub tolerance: f64,
}

/// Segment `i` of a staged plan through `waypoints` as [`solve_staged`] poses it: its settings
/// (knots, terminal set, start tolerances), its target and its window.
#[derive(Clone, Debug)]
pub struct StagedSegment<'a> {
    pub settings: TrajoptSettings,
    /// The NLP's own target: the waypoint, or with a window the next one.
    pub target: &'a DVector<f64>,
    pub window: Option<Window<'a>>,
}

/// How Algorithm 2 poses segment `i` (the hand-over rules of [`solve_staged`], shared with the
/// peers that solve the staged plan segment by segment): after the first, the chained start's
/// velocity tolerance; the intermediate segments end in their waypoint's set, the last in the
/// goal's; with moving hand-overs every segment but the last is the first half of a window of
/// `2 knots` intervals that ends at the next waypoint.
pub fn staged_segment<'a>(
    settings: &TrajoptSettings,
    waypoints: &'a [DVector<f64>],
    i: usize,
) -> StagedSegment<'a> {
    let moving = settings.handover == Handover::Moving;
    let mut s = settings.clone();
    if i > 0 {
        s.contact.velocity_tolerance = settings.contact.chained_velocity_tolerance;
    }
    let wp = &waypoints[i];
    let next = waypoints.get(i + 1);
    if i + 2 < waypoints.len() || (next.is_some() && !moving) {
        s.terminal_tolerance = settings.waypoint_tolerance;
    }
    let (target, window) = match next {
        Some(next) if moving => {
            s.knots = 2 * settings.knots;
            let window = Window {
                knot: settings.knots,
                waypoint: wp,
                tolerance: settings.waypoint_tolerance.unwrap_or_default(),
            };
            (next, Some(window))
        }
        _ => (wp, None),
    };
    StagedSegment {
        settings: s,
        target,
        window,
    }
}

/// [`solve_segment`] with the join term of `q_wrench_rate` to `previous_wrench`, the last
/// wrench of the previous segment of a staged plan.
#[allow(clippy::too_many_arguments)]
fn solve_segment_with(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    x0: &DVector<f64>,
    target: &DVector<f64>,
    previous_wrench: Option<&DVector<f64>>,
    window: Option<Window>,
    guess: Option<Vec<f64>>,
    settings: &TrajoptSettings,
    solver: &mut dyn NlpSolver,
) -> Result<SegmentResult, TrajoptError> {
    let t0 = Instant::now();
    let nv = model.nv();
    let nc = contact_dim(contacts);
    settings.validate_for(2 * nv, nc, output.axes.len())?;
    if target.len() != output.axes.len() {
        return Err(TrajoptError::Target {
            expected: output.axes.len(),
            got: target.len(),
        });
    }
    settings
        .margins
        .check_contacts(contacts)
        .map_err(TrajoptError::Settings)?;
    let rows = obstacles::smooth_obstacles(obstacles, &settings.obstacles, output.axes.len())
        .map_err(TrajoptError::Settings)?;
    check_start(model, contacts, x0, &settings.start_tolerances())?;
    // Before a plan that starts at rest the robot stands on its holding wrench: the wrench-rate
    // term joins the first wrench to it (needed only when that term is on).
    let rate = settings
        .q_wrench_rate
        .diagonal(nc)
        .iter()
        .any(|&w| w != 0.0);
    let hold = (rate && previous_wrench.is_none())
        .then(|| holding_wrench(model, contacts, x0))
        .flatten();
    let previous_wrench = previous_wrench.or(hold.as_ref());
    check_start_outside_obstacles(model, output, x0, &rows)?;
    let guess = match guess {
        None => initial_guess(model, contacts, output, x0, target, settings),
        Some(g) => warm_start(g, model, nc, x0, settings)?,
    };
    let mut problem =
        SegmentProblem::from_rows(model, contacts, output, rows, x0, target, settings, guess)
            .after_wrench(previous_wrench);
    if let Some(w) = window {
        problem = problem.windowed(w.knot, w.waypoint, settings.goal_shape, w.tolerance);
    }
    let size = (problem.num_variables(), problem.num_constraints());
    let sol = solve_with(solver, &mut problem, &settings.derivative_strategy())?;
    let mut l = problem.layout;
    let mut x = &sol.x[..];
    let mut cost = sol.objective;
    if let Some(w) = window {
        // Keep the knots up to the hand-over: a free-end segment of `w.knot` intervals, whose
        // variables are the window's first ones; its cost is eq. 34 toward its own waypoint.
        l = Layout {
            n: w.knot,
            rest: false,
            ..l
        };
        x = &x[..l.num_variables()];
        cost = kept_cost(
            model,
            contacts,
            output,
            x0,
            w.waypoint,
            previous_wrench,
            settings,
            x,
        );
    }
    let mut res = SegmentResult {
        status: sol.status,
        message: sol.message.clone(),
        iterations: sol.iterations,
        cost,
        constraint_violation: sol.constraint_violation,
        wall_time: Duration::ZERO,
        dt: settings.dt,
        q: Vec::new(),
        qd: Vec::new(),
        u: Vec::new(),
        f: Vec::new(),
        outputs: Vec::new(),
        velocity_residual: 0.0,
        size,
    };
    fill_trajectory(&mut res, model, contacts, output, &l, x);
    res.wall_time = t0.elapsed();
    Ok(res)
}

/// A start whose output lies inside an obstacle (beyond the tolerance) cannot be planned from.
fn check_start_outside_obstacles(
    model: &Model,
    output: &OutputMap,
    x0: &DVector<f64>,
    rows: &[obstacles::SmoothObstacle],
) -> Result<(), TrajoptError> {
    let y0 = output.value(model, &x0.rows(0, model.nv()).into_owned());
    for o in rows {
        let value = o.value(&y0);
        if value < -OBSTACLE_START_TOLERANCE {
            return Err(TrajoptError::Start(StartCheck::InObstacle {
                name: o.name.clone(),
                value,
            }));
        }
    }
    Ok(())
}

/// A caller's initial guess, checked against the transcription's size, its first state set
/// to the start.
fn warm_start(
    mut g: Vec<f64>,
    model: &Model,
    nc: usize,
    x0: &DVector<f64>,
    settings: &TrajoptSettings,
) -> Result<Vec<f64>, TrajoptError> {
    let nv = model.nv();
    let stride = 2 * nv + model.nu() + nc;
    let rest = settings.end == EndCondition::Rest;
    let expected = settings.knots * stride + 2 * nv + if rest { stride - 2 * nv } else { 0 };
    if g.len() != expected {
        return Err(TrajoptError::Nlp(NlpError::Dimension {
            what: "warm start x",
            expected,
            got: g.len(),
        }));
    }
    g[..2 * nv].copy_from_slice(x0.as_slice());
    Ok(g)
}

/// The knots of the solution `x` (laid out by `l`) into `res`: states, inputs, wrenches, the
/// outputs, and the largest contact velocity `|J_c qd|`.
fn fill_trajectory(
    res: &mut SegmentResult,
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    l: &Layout,
    x: &[f64],
) {
    let nv = model.nv();
    let mut data = Data::<f64>::new(model);
    for k in 0..=l.n {
        let q = DVector::from_column_slice(&x[l.q(k)..l.q(k) + nv]);
        let qd = DVector::from_column_slice(&x[l.qd(k)..l.qd(k) + nv]);
        let (_, jc, _) = problem::contact_kinematics(model, &mut data, contacts, &q);
        res.velocity_residual = res.velocity_residual.max((&jc * &qd).amax());
        res.outputs
            .push(problem::output_value(model, &mut data, output, &q));
        res.q.push(q);
        res.qd.push(qd);
        if k < l.n || l.rest {
            res.u
                .push(DVector::from_column_slice(&x[l.u(k)..l.u(k) + l.nu]));
            res.f
                .push(DVector::from_column_slice(&x[l.f(k)..l.f(k) + l.nc]));
        }
    }
}

/// The cost (eqs. 34-35, with the wrench-rate join) of the kept part `x` of a window: a
/// free-end segment of `x`'s knots toward `waypoint`.
#[allow(clippy::too_many_arguments)]
fn kept_cost(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    x0: &DVector<f64>,
    waypoint: &DVector<f64>,
    previous_wrench: Option<&DVector<f64>>,
    settings: &TrajoptSettings,
    x: &[f64],
) -> f64 {
    let stride = 2 * model.nv() + model.nu() + contact_dim(contacts);
    let kept = TrajoptSettings {
        knots: (x.len() - 2 * model.nv()) / stride,
        end: EndCondition::Free,
        terminal_tolerance: None,
        ..settings.clone()
    };
    let mut p = SegmentProblem::new(model, contacts, output, x0, waypoint, &kept, x.to_vec())
        .after_wrench(previous_wrench);
    p.objective(x)
}

/// A chained start may sit this far inside an obstacle row (its previous segment met the row
/// to the solver's constraint tolerance).
const OBSTACLE_START_TOLERANCE: f64 = 1e-6;

/// Per-segment results and totals of a staged or single solve.
#[derive(Clone, Debug, PartialEq)]
pub struct MultiResult {
    /// One result per segment, in order. A staged solve stops after the first segment that
    /// does not converge (its result is the last one here).
    pub segments: Vec<SegmentResult>,
    /// Whether every segment converged and all waypoints were attempted.
    pub converged: bool,
    /// The sum of the segments' wall times.
    pub total_time: Duration,
    /// The sum of the segments' iterations.
    pub total_iterations: usize,
    /// The sum of the segments' costs.
    pub total_cost: f64,
}

impl MultiResult {
    fn from_segments(segments: Vec<SegmentResult>, expected: usize) -> Self {
        let converged =
            segments.len() == expected && segments.iter().all(|s| s.status == NlpStatus::Converged);
        Self {
            converged,
            total_time: segments.iter().map(|s| s.wall_time).sum(),
            total_iterations: segments.iter().map(|s| s.iterations).sum(),
            total_cost: segments.iter().map(|s| s.cost).sum(),
            segments,
        }
    }
}

/// Algorithm 2 (staged): one NLP of `settings.knots` intervals per waypoint, each starting from
/// the last state of the previous segment (at rest with [`EndCondition::Rest`]). The last
/// segment has the terminal set [`TrajoptSettings::terminal_tolerance`], the others
/// [`TrajoptSettings::waypoint_tolerance`].
#[allow(clippy::too_many_arguments)]
pub fn solve_staged(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    start: &DVector<f64>,
    waypoints: &[DVector<f64>],
    settings: &TrajoptSettings,
    solver: &mut dyn NlpSolver,
) -> Result<MultiResult, TrajoptError> {
    let mut segments = Vec::with_capacity(waypoints.len());
    let mut x0 = start.clone();
    let moving = settings.handover == Handover::Moving;
    if moving && waypoints.len() > 1 && settings.waypoint_tolerance.is_none() {
        return Err(TrajoptError::Settings(
            "handover: moving needs waypoint_tolerance (the hand-over sets)".into(),
        ));
    }
    for i in 0..waypoints.len() {
        let StagedSegment {
            settings: s,
            target,
            window,
        } = staged_segment(settings, waypoints, i);
        let previous = segments.last().and_then(|p: &SegmentResult| p.f.last());
        let seg = solve_segment_with(
            model, contacts, output, obstacles, &x0, target, previous, window, None, &s, solver,
        )?;
        let ok = seg.status == NlpStatus::Converged;
        x0 = seg.final_state();
        segments.push(seg);
        if !ok {
            break;
        }
    }
    Ok(MultiResult::from_segments(segments, waypoints.len()))
}

/// The paper's baseline: one NLP of `n_total` intervals from `start` to the final target.
#[allow(clippy::too_many_arguments)]
pub fn solve_single(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    start: &DVector<f64>,
    target: &DVector<f64>,
    n_total: usize,
    settings: &TrajoptSettings,
    solver: &mut dyn NlpSolver,
) -> Result<MultiResult, TrajoptError> {
    let s = TrajoptSettings {
        knots: n_total,
        ..settings.clone()
    };
    let seg = solve_segment(
        model, contacts, output, obstacles, start, target, &s, solver,
    )?;
    Ok(MultiResult::from_segments(vec![seg], 1))
}
