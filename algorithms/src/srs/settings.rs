//! Settings of the SRS stage.

use serde::{Deserialize, Serialize};

/// How the eq. 12 targets of the joint limit rows are chosen (DESIGN.md 2.5, second trap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitTarget {
    /// Each limit pair `L <= z_j <= U` is one box. The eq. 12 target of the coordinate is the
    /// nearest point of the shrunk box, `clamp(z0_j, L + |alpha|, U - |alpha|)`: the drawn sample
    /// is moved there before the projection, and every projection step keeps the coordinate in
    /// `[L + |alpha|, U - |alpha|]`.
    Box,
    /// Every limit row gets the target `alpha` (satisfied rows too): the steps keep
    /// `h_i(z_{k+1}) <= alpha`, starting from the drawn sample itself (the first full step moves it
    /// into the shrunk box).
    Alpha,
    /// The paper's letter, `phi^d = min(h_i(z0), alpha)` row by row. It freezes satisfied limits at
    /// their initial depth and makes eq. 11 infeasible for a sample beyond one side of a two-sided
    /// limit; kept only to measure that trap.
    Literal,
}

/// Which Jacobian of `h_e = [phi(q); J_c(q) qd]` the projection uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProjectionJacobian {
    /// `[[J_c, 0], [0, J_c]]`: exact at a solution (`dphi/dq = J_c` when `phi = 0`), but without
    /// the term `d(J_c qd)/dq`. The `q` block is then the exact Gauss-Newton step for planar
    /// contacts, and the `qd` block solves the (linear) velocity constraint at the current `q`.
    /// Converges superlinearly; one kinematics pass per iteration.
    Contact,
    /// The exact `dh_e/dx` by forward-mode autodiff (`nq` dual passes per iteration).
    Exact,
}

/// The step length `gamma_k` of eq. 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepRule {
    /// Eq. 10 (Barzilai-Borwein) with `gamma_0 = 1`, clipped to `[1e-3, 1]`.
    BarzilaiBorwein,
    /// `gamma = 1`: plain (damped) Gauss-Newton steps.
    Unit,
}

/// Settings of [`super::run_srs`]. Unknown fields are rejected when deserialised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SrsSettings {
    /// Number of drawn samples.
    pub samples: usize,
    /// Target depth of the limit rows (eq. 12), `alpha < 0`.
    pub alpha: f64,
    /// Convergence threshold on `||h_e||` (eq. 13).
    pub eps: f64,
    /// Cap on projection iterations per sample (the paper: 1e6; DESIGN.md 2.5: 50-100).
    pub max_iterations: usize,
    /// Weight `rho` of `rho ||Delta z||^2` in eq. 11, which makes the step unique.
    pub step_regularisation: f64,
    /// `Q_c = q_c I` in eq. 14.
    pub q_c: f64,
    /// `Q_u = q_u I` in eq. 14.
    pub q_u: f64,
    /// Time step of the next-state check `f_D(x, u, F_c)` in eq. 14 (the paper: 0.001).
    pub dt: f64,
    /// Samples per reduction chunk (the unit of parallel work; the results do not depend on it
    /// beyond rounding, and not at all on the number of threads).
    pub chunk_size: usize,
    pub limit_target: LimitTarget,
    pub jacobian: ProjectionJacobian,
    pub step_rule: StepRule,
    /// Early stop of a stalled projection: give up (as "no convergence") when `||h_e||` has not
    /// dropped by a factor 10 over the last `stall_window` iterations; 0 disables the rule.
    /// Converging samples contract by far more (Gauss-Newton); samples that stall sit at a
    /// limit-constrained local minimum of `||h_e||` and would only burn `max_iterations`.
    pub stall_window: usize,
    /// Baumgarte gains of the eq. 14 contact acceleration row,
    /// `J_c qdd + Jdot_c qd = -(2 zeta omega J_c qd + omega^2 phi)`; `omega = 0` is off.
    pub baumgarte_omega: f64,
    pub baumgarte_zeta: f64,
    /// Bins of the per-coordinate histograms (before and after projection).
    pub histogram_bins: usize,
    /// Also decide, for every kept state, whether its configuration can be held at rest
    /// (`crate::holdability`, with `q_u` and `q_c` above): [`super::SrsResult::holdable`].
    pub holdability: bool,
}

impl Default for SrsSettings {
    fn default() -> Self {
        Self {
            samples: 10_000,
            alpha: -1e-3,
            eps: 1e-7,
            max_iterations: 100,
            step_regularisation: 1e-8,
            q_c: 1.0,
            q_u: 1.0,
            dt: 1e-3,
            chunk_size: 256,
            limit_target: LimitTarget::Box,
            jacobian: ProjectionJacobian::Contact,
            step_rule: StepRule::BarzilaiBorwein,
            stall_window: 10,
            baumgarte_omega: 0.0,
            baumgarte_zeta: 0.0,
            histogram_bins: 40,
            holdability: true,
        }
    }
}

pub use crate::settings::SettingsError;

impl SrsSettings {
    /// Checks ranges: `alpha < 0`, `eps > 0`, positive weights, `dt > 0`, non-zero counts;
    /// the first problem ([`SrsSettings::problems`] lists them all).
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::first(self.problems())
    }

    /// Every setting out of range.
    pub fn problems(&self) -> Vec<SettingsError> {
        let mut c = crate::settings::Checks::default();
        c.require(self.samples > 0, "samples", "must be >= 1");
        c.require(
            self.alpha.is_finite() && self.alpha < 0.0,
            "alpha",
            "must be finite and < 0",
        );
        c.positive("eps", self.eps, "must be finite and > 0");
        c.require(self.max_iterations > 0, "max_iterations", "must be >= 1");
        c.positive(
            "step_regularisation",
            self.step_regularisation,
            "must be > 0 (eq. 11 is degenerate without it)",
        );
        c.positive("q_c", self.q_c, "must be > 0");
        c.positive("q_u", self.q_u, "must be > 0");
        c.positive("dt", self.dt, "must be > 0");
        c.require(self.chunk_size > 0, "chunk_size", "must be >= 1");
        c.non_negative("baumgarte_omega", self.baumgarte_omega, "must be >= 0");
        c.non_negative("baumgarte_zeta", self.baumgarte_zeta, "must be >= 0");
        c.require(self.histogram_bins > 0, "histogram_bins", "must be >= 1");
        c.into_problems()
    }
}
