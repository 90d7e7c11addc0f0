//! Sparse nonlinear programming: the problem and solver traits and their backends.
//!
//! A problem ([`NlpProblem`], in the style of IPOPT's `TNLP`) is
//!
//! ```text
//! min_x f(x)   s.t.   g_l <= g(x) <= g_u,   x_l <= x <= x_u
//! ```
//!
//! with a sparse constraint Jacobian and (optionally) a sparse Hessian of the Lagrangian, both
//! with patterns fixed once. A solver ([`NlpSolver`]) returns an [`NlpSolution`] whose
//! [`NlpStatus`] says honestly how the run ended; `Err` is reserved for misuse (inconsistent
//! dimensions, bad bounds, NaN in the start point or in a callback output).
//!
//! A solve can also start from a primal-dual point ([`WarmStart`], usually a previous
//! [`NlpSolution`]) through [`NlpSolver::solve_warm`]: IPOPT uses the multipliers
//! (`warm_start_init_point`); the pure-Rust backend starts from the primal point only. Warm
//! starting IPOPT at another solver's optimum is the KKT check of the trajectory tests: at a KKT
//! point it stops within a few iterations.
//!
//! Multiplier convention (IPOPT's): at a KKT point
//! `grad f(x) + J(x)^T lambda - z_l + z_u = 0`, with `z_l, z_u >= 0`, `lambda_i >= 0` when the
//! upper bound `g_u[i]` is active and `<= 0` when the lower bound is.
//!
//! # Backends
//!
//! - [`InteriorPoint`] (pure Rust, the default): a primal-dual interior-point method after
//!   Wächter and Biegler (2006), the algorithm of IPOPT, on faer's sparse `LDL^T`.
//! - `Ipopt` (cargo feature `ipopt`): the system IPOPT library through a small FFI to its C
//!   interface, linked dynamically via pkg-config (`scripts/install_ipopt.sh`).
//!
//! # Why an interior-point method (and not SQP with Clarabel subproblems)
//!
//! The trajectory NLPs of the paper (direct transcription, section 7) have thousands of
//! variables, a banded Jacobian (each defect couples two neighbouring knots), mostly equality
//! constraints (dynamics defects, contact equalities) and many simple bounds (joint, velocity
//! and torque limits) plus the contact wrench cones. An interior-point method handles all the
//! bounds through the barrier at no combinatorial cost, and each iteration is *one* sparse
//! symmetric indefinite factorisation whose pattern never changes, so the ordering and the
//! symbolic analysis are done once. An SQP would solve a whole QP (itself an interior-point
//! solve of 10-30 factorisations in Clarabel) per major iteration, and needs a convexified
//! (positive semidefinite) Hessian for Clarabel, which throws away the exact second
//! derivatives that autodiff provides. IPOPT, the paper's solver, is the same method, so the
//! two backends can be compared iteration for iteration.
//!
//! # The method (see [`ipm`] for the details)
//!
//! Inequality rows get slacks, `g_i(x) - s_i = 0` with `g_l <= s <= g_u`, so the problem becomes
//! `min f(z) s.t. c(z) = 0, l <= z <= u` for `z = (x, s)`; fixed variables are removed. The
//! bounds enter a log barrier, `phi_mu(z) = f(z) - mu sum ln(z - l) - mu sum ln(u - z)`, and for a
//! decreasing sequence of `mu` (monotone Fiacco-McCormick: `mu <- max(tol/10, min(0.2 mu,
//! mu^1.5))`) Newton steps are taken on the primal-dual optimality conditions
//! `grad f + J^T lambda - z_l + z_u = 0`, `c(z) = 0`, `Z_l (z - l) = mu`, `Z_u (u - z) = mu`.
//! Eliminating the bound multipliers leaves the symmetric indefinite system
//!
//! ```text
//! [ W + Sigma + dw I    J^T  ] [dz]     [ grad phi_mu + J^T lambda ]
//! [ J                  -dc I ] [dl] = - [ c                        ]
//! ```
//!
//! with `Sigma = Z_l/(z - l) + Z_u/(u - z)`. faer's sparse `LDL^T` (AMD ordering, symbolic
//! analysis once) gives `D`, whose signs are the inertia: if it is not `(n, m, 0)`, `dw` is raised
//! (IPOPT's inertia correction) so that the step is a descent direction for the barrier problem
//! on the null space of `J`; a small `dc` keeps the factorisation quasi-definite, and iterative
//! refinement removes its effect. Steps keep the iterates interior (fraction to the boundary,
//! `tau = max(0.99, 1 - mu)`), and a filter line search (with second-order corrections) accepts
//! a step if it reduces either the infeasibility `||c||_1` or the barrier objective. When the
//! line search fails, a feasibility restoration phase minimises `rho ||c(z)||_1` plus a
//! proximity term with the same interior-point machinery; if it converges to a point of
//! nonzero minimal infeasibility, the status is [`NlpStatus::Infeasible`].
//! [`HessianMode::LimitedMemory`] replaces `W` by a compact L-BFGS matrix
//! `xi I - U M^{-1} U^T`, and the KKT system is solved through the Sherman-Morrison-Woodbury
//! formula on top of the same sparse factorisation.
//!
//! # Derivative strategies
//!
//! [`solve_with`] applies a [`DerivativeStrategy`] between a problem and any backend: finite
//! differences of the first derivatives ([`FiniteDifferences`], with or without a
//! Curtis-Powell-Reid colouring) and dense patterns ([`DensePattern`]); see
//! [`finite_difference`]. They are the settings of the solver study of issue 11.

pub mod finite_difference;
pub mod ipm;
#[cfg(feature = "ipopt")]
pub mod ipopt;
mod problem;

use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use finite_difference::{
    Colouring, ColumnGroups, DensePattern, Derivatives, FdCounts, FdScheme,
    FiniteDifferenceSettings, FiniteDifferences, GradientSource, PatternMode,
};
pub use ipm::{InteriorPoint, Restart};
#[cfg(feature = "ipopt")]
pub use ipopt::Ipopt;
pub use problem::{NlpProblem, SparsityPattern, INFINITE_BOUND};

/// Where the Hessian of the Lagrangian comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianMode {
    /// The problem's [`NlpProblem::hessian_values`] (IPOPT's `hessian_approximation exact`).
    #[default]
    Exact,
    /// A limited-memory BFGS approximation (IPOPT's `hessian_approximation limited-memory`);
    /// the problem need not provide a Hessian.
    LimitedMemory,
}

/// Solver settings, shared by all backends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NlpSettings {
    /// Convergence tolerance on the scaled optimality error (IPOPT's `tol`).
    pub tolerance: f64,
    /// Absolute tolerance on the unscaled constraint violation (IPOPT's `constr_viol_tol`).
    pub constraint_violation_tolerance: f64,
    /// The iteration limit (IPOPT's `max_iter`); restoration iterations count too.
    pub max_iterations: usize,
    /// Exact Hessian or L-BFGS.
    pub hessian: HessianMode,
    /// The number of L-BFGS pairs kept (IPOPT's `limited_memory_max_history`).
    pub lbfgs_memory: usize,
    /// Output verbosity, 0 (silent) to 12 (IPOPT's `print_level`). The pure-Rust backend prints
    /// one line per iteration to stderr for any level >= 1 and details at >= 5.
    pub print_level: u8,
}

impl Default for NlpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-8,
            constraint_violation_tolerance: 1e-4,
            max_iterations: 3000,
            hessian: HessianMode::Exact,
            lbfgs_memory: 6,
            print_level: 0,
        }
    }
}

impl NlpSettings {
    /// Checks that every setting is in range.
    pub fn validate(&self) -> Result<(), NlpError> {
        let bad = |field: &'static str, reason: &str| {
            Err(NlpError::InvalidSettings(format!("{field}: {reason}")))
        };
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad("tolerance", "must be finite and > 0");
        }
        if !(self.constraint_violation_tolerance.is_finite()
            && self.constraint_violation_tolerance > 0.0)
        {
            return bad("constraint_violation_tolerance", "must be finite and > 0");
        }
        if self.max_iterations > i32::MAX as usize {
            return bad("max_iterations", "must fit in a 32-bit integer");
        }
        if self.lbfgs_memory == 0 || self.lbfgs_memory > 1000 {
            return bad("lbfgs_memory", "must be in 1..=1000");
        }
        if self.print_level > 12 {
            return bad("print_level", "must be in 0..=12");
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NlpStatus {
    /// The optimality conditions hold to the tolerances.
    Converged,
    /// Locally infeasible: the solver converged to a point of minimal (nonzero) infeasibility.
    Infeasible,
    /// The iteration limit was reached.
    IterationLimit,
    /// No progress: the line search (and the restoration phase) failed, or the step became too
    /// small before the tolerances were met.
    Stalled,
    /// The linear algebra failed (e.g. the KKT matrix could not be regularised) or the iterates
    /// diverged.
    NumericalError,
}

/// The result of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct NlpSolution {
    /// How the solve ended.
    pub status: NlpStatus,
    /// A human-readable reason (e.g. the IPOPT return code).
    pub message: String,
    /// The final point (`n` values).
    pub x: Vec<f64>,
    /// The constraint values `g(x)` (`m` values).
    pub constraints: Vec<f64>,
    /// The constraint multipliers `lambda` (`m` values, IPOPT's `mult_g`).
    pub constraint_multipliers: Vec<f64>,
    /// The lower-bound multipliers `z_l >= 0` (`n` values, zero for an infinite bound).
    pub lower_bound_multipliers: Vec<f64>,
    /// The upper-bound multipliers `z_u >= 0` (`n` values, zero for an infinite bound).
    pub upper_bound_multipliers: Vec<f64>,
    /// `f(x)`.
    pub objective: f64,
    /// The unscaled, bound-aware max-norm violation of the constraints and variable bounds.
    pub constraint_violation: f64,
    /// The iteration count (including restoration iterations).
    pub iterations: usize,
    /// The wall-clock time of the solve.
    pub wall_time: Duration,
}

/// Misuse of the NLP layer (never a solver failure: that is an [`NlpStatus`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NlpError {
    /// A setting is out of range.
    #[error("invalid NLP settings: {0}")]
    InvalidSettings(String),
    /// Two lengths that must agree do not.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// What was being checked.
        what: &'static str,
        /// The expected length.
        expected: usize,
        /// The length found.
        got: usize,
    },
    /// A sparsity pattern entry is out of range.
    #[error("{what}: entry {entry} at ({row}, {col}) is out of range")]
    PatternOutOfRange {
        /// The callback that returned the pattern.
        what: &'static str,
        /// The entry's index.
        entry: usize,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
    },
    /// A bound pair is NaN or has `lower > upper`.
    #[error("invalid {what} bounds at index {index}: [{lower}, {upper}]")]
    InvalidBounds {
        /// `"variable"` or `"constraint"`.
        what: &'static str,
        /// The index of the offending pair.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// The start point or a callback output holds a NaN or an infinity.
    #[error("non-finite value at index {index} from callback `{callback}`")]
    NonFinite {
        /// The callback (`initial_point`, `objective`, `gradient`, `constraints`,
        /// `jacobian_values`, `hessian_values`).
        callback: &'static str,
        /// The index of the first non-finite entry.
        index: usize,
    },
    /// Exact Hessians were requested but the problem provides no Hessian structure.
    #[error("hessian mode `exact` needs NlpProblem::hessian_structure; use `limited_memory`")]
    HessianUnavailable,
    /// More equality constraints than free variables.
    #[error(
        "too few degrees of freedom: {equalities} equality constraints, {free} free variables"
    )]
    TooFewDegreesOfFreedom {
        /// The number of equality constraints.
        equalities: usize,
        /// The number of variables that are not fixed.
        free: usize,
    },
    /// The backend rejected the problem or an option (IPOPT's invalid-definition codes).
    #[error("backend error: {0}")]
    Backend(String),
}

/// A primal-dual start (IPOPT's `warm_start_init_point`), usually a previous solution.
#[derive(Clone, Debug, PartialEq)]
pub struct WarmStart {
    /// The primal point (`n` values).
    pub x: Vec<f64>,
    /// `lambda` (`m` values, the sign convention of [`NlpSolution`]).
    pub constraint_multipliers: Vec<f64>,
    /// `z_l` (`n` values).
    pub lower_bound_multipliers: Vec<f64>,
    /// `z_u` (`n` values).
    pub upper_bound_multipliers: Vec<f64>,
}

impl From<&NlpSolution> for WarmStart {
    fn from(s: &NlpSolution) -> Self {
        Self {
            x: s.x.clone(),
            constraint_multipliers: s.constraint_multipliers.clone(),
            lower_bound_multipliers: s.lower_bound_multipliers.clone(),
            upper_bound_multipliers: s.upper_bound_multipliers.clone(),
        }
    }
}

impl WarmStart {
    /// Checks the lengths against `n` variables and `m` constraints.
    pub fn check(&self, n: usize, m: usize) -> Result<(), NlpError> {
        for (what, expected, got) in [
            ("warm start x", n, self.x.len()),
            (
                "warm start constraint multipliers",
                m,
                self.constraint_multipliers.len(),
            ),
            (
                "warm start lower bound multipliers",
                n,
                self.lower_bound_multipliers.len(),
            ),
            (
                "warm start upper bound multipliers",
                n,
                self.upper_bound_multipliers.len(),
            ),
        ] {
            if expected != got {
                return Err(NlpError::Dimension {
                    what,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }
}

/// A problem whose initial point is replaced (the default [`NlpSolver::solve_warm`]).
struct StartedAt<'a> {
    problem: &'a mut dyn NlpProblem,
    x: &'a [f64],
}

impl NlpProblem for StartedAt<'_> {
    fn num_variables(&self) -> usize {
        self.problem.num_variables()
    }
    fn num_constraints(&self) -> usize {
        self.problem.num_constraints()
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        self.problem.variable_bounds(x_l, x_u)
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        self.problem.constraint_bounds(g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(self.x)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        self.problem.objective(x)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        self.problem.gradient(x, grad)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        self.problem.constraints(x, g)
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        self.problem.jacobian_structure()
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        self.problem.jacobian_values(x, values)
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.problem.hessian_structure()
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        self.problem.hessian_values(x, sigma, lambda, values)
    }
}

/// A nonlinear programming solver.
pub trait NlpSolver {
    /// A short name for logs and tables.
    fn name(&self) -> &'static str;

    /// Solves `problem` from its [`NlpProblem::initial_point`].
    fn solve(&mut self, problem: &mut dyn NlpProblem) -> Result<NlpSolution, NlpError>;

    /// Solves `problem` from a primal-dual start. This default uses `start.x` only (the
    /// multipliers are estimated as from a cold start); `Ipopt` (feature `ipopt`) overrides
    /// it with IPOPT's warm start, which uses the multipliers and a small initial barrier.
    fn solve_warm(
        &mut self,
        problem: &mut dyn NlpProblem,
        start: &WarmStart,
    ) -> Result<NlpSolution, NlpError> {
        start.check(problem.num_variables(), problem.num_constraints())?;
        self.solve(&mut StartedAt {
            problem,
            x: &start.x,
        })
    }
}

/// How a solver sees a problem's derivatives (see [`finite_difference`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DerivativeStrategy {
    /// Exact first derivatives or finite differences.
    pub derivatives: Derivatives,
    /// The finite differences' settings (used with [`Derivatives::FiniteDifferences`]).
    pub finite_differences: FiniteDifferenceSettings,
    /// Sparse or dense patterns.
    pub pattern: PatternMode,
}

/// Solves `problem` with `solver` through the wrappers of `strategy` (finite differences
/// innermost, then the dense patterns), from the problem's initial point.
pub fn solve_with(
    solver: &mut dyn NlpSolver,
    problem: &mut dyn NlpProblem,
    strategy: &DerivativeStrategy,
) -> Result<NlpSolution, NlpError> {
    strategy.finite_differences.validate()?;
    let mut fd;
    let inner: &mut dyn NlpProblem = match strategy.derivatives {
        Derivatives::Exact => problem,
        Derivatives::FiniteDifferences => {
            fd = FiniteDifferences::new(problem, strategy.finite_differences.clone());
            &mut fd
        }
    };
    match strategy.pattern {
        PatternMode::Sparse => solver.solve(inner),
        PatternMode::Dense => solver.solve(&mut DensePattern::new(inner)),
    }
}
