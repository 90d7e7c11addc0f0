//! POMDP models and solvers: the generic layer under Section 5 of the paper.
//!
//! - [`PomdpModel`]: a finite POMDP stored densely, with [`PomdpModel::validate`].
//! - [`parse_pomdp`] / [`write_pomdp`]: Cassandra's `.pomdp` text format.
//! - [`solve_qmdp`] (QMDP) and [`solve_pbvi`] (point-based value iteration), both returning a
//!   [`PomdpSolution`] whose policy is a set of alpha vectors.
//! - [`simulate()`], [`simulate_most_likely`], [`simulate_until`]: follow a policy from a belief.
//! - [`solve_file`]: read a file, solve it, and report (`ctbench pomdp solve`).
//!
//! # Notation
//!
//! The paper's `T(s', s, a)` (eq. 26) is [`PomdpModel::transition`]`(a, s, s')`, its
//! `Z(s', a, o) = Pr(o | s', a)` (eq. 24) is [`PomdpModel::observation`]`(a, s', o)`, and its
//! reward `R(s, a)` (eq. 25) is [`PomdpModel::reward`]`(s, a)`. The model builder has to make
//! every `T(. | s, a)` and `Z(. | s', a)` a distribution (see `DESIGN.md` 2.7); `validate`
//! rejects anything else.
//!
//! # The belief MDP
//!
//! A belief `b` is a distribution over the states `S`. After action `a` and observation `o`
//! it becomes (the "belief update" of eq. 22b)
//!
//! ```text
//! tau(b, a, o)(s') = Z(o | s', a) sum_s T(s' | s, a) b(s) / Pr(o | b, a),
//! Pr(o | b, a)     = sum_s' Z(o | s', a) sum_s T(s' | s, a) b(s)                  (eq. 22c)
//! ```
//!
//! and the optimal value satisfies the Bellman equation of the belief MDP (eq. 27, with
//! `beta` the discount):
//!
//! ```text
//! V(b) = max_a [ sum_s b(s) R(s, a) + beta sum_o Pr(o | b, a) V(tau(b, a, o)) ].
//! ```
//!
//! The paper's eq. 27 is a finite-horizon problem: with horizon `H`, `V_0 = 0` and eq. 27
//! maps `V_(k-1)` to `V_k`; the value reported is `V_H(b0)`, the best expected
//! `sum_(t<H) beta^t r_t`. Without a horizon the solvers find the fixed point (discount < 1).
//!
//! # Alpha vectors and the backup
//!
//! Every `V_k` is piecewise linear and convex, `V(b) = max_i b . alpha_i`, each `alpha_i`
//! being the value of a conditional plan whose first action is `action_i`. The backup of eq.
//! 27 at a belief `b` (Pineau, Gordon and Thrun 2003) is
//!
//! ```text
//! g_(a,o)^i(s) = sum_s' T(s' | s, a) Z(o | s', a) alpha_i(s'),
//! backup(b)    = R_a* + beta sum_o argmax_(g_(a*,o)^i) b . g_(a*,o)^i,
//! a*           = argmax_a [ b . R_a + beta sum_o max_i b . g_(a,o)^i ],
//! ```
//!
//! which is exact at `b` and a lower bound elsewhere: point-based value iteration
//! ([`pbvi`]) backs up a finite set of beliefs reachable from `b0`, so its value is a lower
//! bound on the optimum.
//!
//! # QMDP
//!
//! [`qmdp`] solves the underlying MDP, `Q(s, a) = R(s, a) + beta sum_s' T(s' | s, a)
//! max_a' Q(s', a')`, and uses `V_QMDP(b) = max_a sum_s b(s) Q(s, a)`: the value if the state
//! became known after one step. Since information can only help, `V_QMDP >= V*` (for the same
//! horizon), and `V_PBVI(b) <= V*(b) <= V_QMDP(b)`.
//!
//! # Determinism
//!
//! PBVI's belief expansion draws from ChaCha8 streams keyed by seed, round and belief index,
//! and backups are computed per belief and gathered in belief order, so results are
//! bit-identical for a seed whatever the number of threads (on one machine: the matrix
//! products pick SIMD kernels by CPU, which may round differently elsewhere).

pub mod model;
pub mod parse;
pub mod pbvi;
pub mod policy;
pub mod qmdp;
pub mod simulate;

pub use model::{
    most_likely_state, tau, BeliefError, ModelError, PomdpModel, ValueKind, PROBABILITY_TOLERANCE,
};
pub use parse::{parse_pomdp, write_pomdp, PomdpParseError, PARSE_ROW_TOLERANCE};
pub use pbvi::{
    blind_lower_bound, expand_beliefs, point_backup, solve_pbvi, BeliefExpansion, PbviSettings,
};
pub(crate) use policy::SolveOutcome;
pub use policy::{AlphaSet, AlphaVectorPolicy, Method, PomdpSolution, SolveStats};
pub use qmdp::{solve_qmdp, QmdpSettings};
pub use simulate::{
    simulate, simulate_most_likely, simulate_until, ObservationMode, SimStep, SimulateError,
    Trajectory,
};

use serde::Serialize;

/// The stopping settings QMDP and PBVI share: a horizon of at least one step (when set), a
/// positive tolerance and at least one iteration.
pub(crate) fn check_stopping(
    c: &mut crate::settings::Checks,
    horizon: Option<usize>,
    tolerance: f64,
    max_iterations: usize,
) {
    c.require(horizon != Some(0), "horizon", "expected at least 1 step");
    c.positive("tolerance", tolerance, "expected a positive number");
    c.require(max_iterations > 0, "max_iterations", "expected at least 1");
}
use std::path::Path;
use thiserror::Error;

pub use crate::settings::SettingsError;

/// Why a solve could not run.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum SolveError {
    #[error("invalid model: {0}")]
    Model(#[from] ModelError),
    #[error("invalid solver settings: {0}")]
    Settings(#[from] SettingsError),
    #[error(
        "an infinite-horizon solve needs a discount below 1 (this model's is {0}); give a horizon"
    )]
    UndiscountedInfiniteHorizon(f64),
}

/// Solves `model` with the default settings of `method`, for `horizon` steps (`None`:
/// infinite horizon).
pub fn solve(
    model: &PomdpModel,
    method: Method,
    horizon: Option<usize>,
) -> Result<PomdpSolution, SolveError> {
    match method {
        Method::Pbvi => solve_pbvi(
            model,
            &PbviSettings {
                horizon,
                ..PbviSettings::default()
            },
        ),
        Method::Qmdp => solve_qmdp(
            model,
            &QmdpSettings {
                horizon,
                ..QmdpSettings::default()
            },
        ),
    }
}

/// What `ctbench pomdp solve` prints (`--json`: this, serialised).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolveReport {
    /// The file.
    pub source: String,
    pub method: Method,
    /// `None`: infinite horizon.
    pub horizon: Option<usize>,
    pub discount: f64,
    pub states: usize,
    pub actions: usize,
    pub observations: usize,
    /// Whether the file's numbers are rewards or costs (`initial_value` is in the same unit).
    pub values: ValueKind,
    /// The value at the file's initial belief: expected discounted reward, or for a
    /// `values: cost` file, expected discounted cost.
    pub initial_value: f64,
    /// The best first action at the initial belief.
    pub first_action: String,
    pub first_action_index: usize,
    pub stats: SolveStats,
}

/// Why [`solve_file`] failed.
#[derive(Debug, Error)]
pub enum SolveFileError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Parse(#[from] PomdpParseError),
    #[error("{path}: {source}")]
    Solve {
        path: String,
        #[source]
        source: SolveError,
    },
}

/// Reads a `.pomdp` file, solves it with `method` (default settings) for `horizon` steps
/// (`None`: infinite horizon), and reports the value and best first action at the file's
/// initial belief.
pub fn solve_file(
    path: impl AsRef<Path>,
    method: Method,
    horizon: Option<usize>,
) -> Result<SolveReport, SolveFileError> {
    let path = path.as_ref();
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SolveFileError::Io {
        path: shown.clone(),
        source,
    })?;
    let model = parse_pomdp(&text, &shown)?;
    let solution = solve(&model, method, horizon).map_err(|source| SolveFileError::Solve {
        path: shown.clone(),
        source,
    })?;
    let sign = match model.value_kind() {
        ValueKind::Reward => 1.0,
        ValueKind::Cost => -1.0,
    };
    Ok(SolveReport {
        source: shown,
        method,
        horizon,
        discount: model.discount(),
        states: model.n_states(),
        actions: model.n_actions(),
        observations: model.n_observations(),
        values: model.value_kind(),
        initial_value: sign * solution.initial_value,
        first_action: model.action_names()[solution.initial_action].clone(),
        first_action_index: solution.initial_action,
        stats: solution.stats,
    })
}
