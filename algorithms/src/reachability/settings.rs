//! Settings of the reachability propagation (Section 6).

use serde::{Deserialize, Serialize};

/// Which states are propagated at each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Every reached state (eq. 31): the state count grows as `N_u^k`; runs under the memory
    /// budget.
    Full,
    /// Only the states whose outputs lie on the boundary of the output set (Algorithm 1, eq. 32).
    Boundary,
    /// epsilon-RandUP (Lew, Janson, Bonalli and Pavone, L4DC 2022): `N` particles, each with its
    /// own random input sequence (one propagation per particle and step); the estimate of each
    /// step's output set is the epsilon-padded convex hull of the particles' outputs.
    Randup,
}

impl Mode {
    pub fn name(&self) -> &'static str {
        match self {
            Mode::Full => "full",
            Mode::Boundary => "boundary",
            Mode::Randup => "randup",
        }
    }
}

/// Which output set the boundary of eq. 32 is taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundarySet {
    /// The cumulative set `R_y([t_0, t_k])`, as Algorithm 1 does (and as eq. 33's `N_t^4` term
    /// implies). A state keeps the time step at which it was reached, so a boundary state of
    /// an earlier step, propagated again, lands at its own next step.
    Cumulative,
    /// The set of the current step, `R_y(t_k)`, alone.
    Step,
}

/// The mean `mu_u` of the sampled inputs (the paper gives none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputMean {
    /// The torques that hold the segment's first start state: the least-squares static wrench
    /// split `S^T u + J_c^T F_c = b(q, qd)` under the torque limits and the CWC
    /// (`crate::trajopt::wrench_split`, the eq. 14-like QP at rest).
    Hold,
    /// `mu_u = 0`.
    Zero,
    /// Given values, one per actuated joint.
    Values(Vec<f64>),
}

/// How the inputs of a propagated state are drawn.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputSampler {
    /// From the feasible set of the step (issue 27, [`super::sampler`]): the first
    /// `extreme_directions` inputs of a state are the feasible inputs that push the next
    /// output furthest in evenly spread directions (small QPs), the others uniform candidates
    /// from the torque box pulled toward a feasible centre until every check holds. Every input
    /// is feasible when the state has any feasible input.
    #[default]
    Feasible,
    /// `u ~ N(mu_u, Sigma_u)` clipped to the torque limits (`input_mean`, `input_std_fraction`,
    /// `input_std`); an input that fails a check is counted infeasible and dropped.
    Gaussian,
}

impl InputSampler {
    pub fn name(&self) -> &'static str {
        match self {
            InputSampler::Feasible => "feasible",
            InputSampler::Gaussian => "gaussian",
        }
    }
}

/// What a segment of [`super::sequential`] hands to the next.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Handover {
    /// The reached states as they are, moving (Section 6.5 read literally).
    #[default]
    Reached,
    /// The reached configurations at rest: the rule of the NLP segments that end at rest
    /// (`trajopt` `end: rest`), so that reachability and trajectory optimisation chain the same
    /// way.
    Rest,
}

/// Settings of [`super::propagate`] and [`super::sequential`]. Unknown fields are rejected when
/// deserialised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReachabilitySettings {
    pub mode: Mode,
    /// Steps `N_t` per propagation (per segment in the sequential analysis).
    pub steps: usize,
    /// `Delta t` of `f_D` (the paper: 0.001 for a segment, 0.01 for Fig. 6).
    pub dt: f64,
    /// `N_u`: inputs sampled per propagated state (the paper: 1e5). In `randup` mode, the
    /// number of particles.
    pub inputs_per_state: usize,
    /// Boundary mode: cap on the propagations of one step (0: none). When `states * N_u`
    /// exceeds it, each boundary state gets `max(1, cap / states)` inputs. Full mode ignores
    /// it (every state gets `N_u` inputs: that is what makes it full); RandUP propagates
    /// `N_u` particles once per step.
    pub max_propagations_per_step: usize,
    /// How inputs are drawn (default: from the feasible set).
    pub input_sampler: InputSampler,
    /// Feasible sampler: output directions whose extreme inputs each state gets first.
    pub extreme_directions: usize,
    /// The Gaussian's mean, and the feasible sampler's centre (projected onto the feasible set).
    pub input_mean: InputMean,
    /// Gaussian sampler: `Sigma_u = diag((input_std_fraction * effort_limit)^2)` unless
    /// `input_std` is given.
    pub input_std_fraction: f64,
    /// Standard deviations of the inputs, one per actuated joint (overrides the fraction).
    pub input_std: Option<Vec<f64>>,
    /// Memory the stored states may use (MiB). Before each step the memory of the step's
    /// worst case (every propagation feasible) is estimated; over budget, the run stops with
    /// [`super::ReachStatus::MemoryBudget`].
    pub memory_budget_mib: f64,
    pub boundary_set: BoundarySet,
    /// Concavity of the 2-D concave hull (`geo::ConcaveHull`; larger is more convex).
    pub concavity: f64,
    /// Cells along the longest axis of the occupancy grid: the 3-D voxel-boundary rule, and the
    /// 2-D pre-filter of the concave hull.
    pub boundary_grid: usize,
    /// Boundary mode: the output directions `d` of the support states propagated besides the
    /// boundary states (each step, the newest step's state that maximises `d . y`, for each
    /// `d`); 0: none (the boundary of eq. 32 alone).
    pub support_directions: usize,
    /// Boundary mode: newest-step states drawn at random (by a hash of their identity) and
    /// propagated besides the boundary and support states, each step (issue 27; 0: none).
    pub interior_states: usize,
    /// epsilon of epsilon-RandUP (output units, m): the padding of the convex hull.
    pub randup_epsilon: f64,
    /// RandUP: new inputs tried for a particle whose propagation is infeasible before it dies.
    pub randup_retries: usize,
    /// Query tolerance (output units): a target counts as reached within this distance of a
    /// reached output.
    pub tolerance: f64,
    /// Slack of the inequality checks, relative: `row <= bound + tol (1 + |bound|)`.
    pub constraint_tolerance: f64,
    /// Baumgarte gains of the contact acceleration row (robots::discrete); `omega = 0` is off.
    pub baumgarte_omega: f64,
    pub baumgarte_zeta: f64,
    /// Inputs per unit of parallel work (and per random stream).
    pub chunk_size: usize,
    /// Sequential analysis: at most this many states (those nearest the cell centre) start the
    /// next segment.
    pub max_start_states: usize,
    /// What a segment of the sequential analysis hands to the next.
    pub handover: Handover,
    /// Sequential analysis: stop a segment at the first step that reaches its target cell.
    pub stop_at_target: bool,
    /// Transitions `(x_k, u, F_c, x_{k+1})` kept per step for independent checks.
    pub audit_per_step: usize,
    /// Outputs kept in the result per step (0: all): every boundary output, and the others
    /// evenly strided. The queries and hulls of the result use what is kept; the propagation
    /// itself uses every state.
    pub keep_outputs_per_step: usize,
}

impl Default for ReachabilitySettings {
    fn default() -> Self {
        Self {
            mode: Mode::Boundary,
            steps: 50,
            dt: 1e-3,
            inputs_per_state: 1000,
            max_propagations_per_step: 100_000,
            input_sampler: InputSampler::Feasible,
            extreme_directions: 16,
            input_mean: InputMean::Hold,
            input_std_fraction: 1.0,
            input_std: None,
            memory_budget_mib: 1024.0,
            boundary_set: BoundarySet::Cumulative,
            concavity: 2.0,
            boundary_grid: 64,
            support_directions: 16,
            interior_states: 0,
            randup_epsilon: 1e-4,
            randup_retries: 10,
            tolerance: 1e-3,
            constraint_tolerance: 1e-9,
            baumgarte_omega: 0.0,
            baumgarte_zeta: 0.0,
            chunk_size: 512,
            max_start_states: 64,
            handover: Handover::Reached,
            stop_at_target: true,
            audit_per_step: 8,
            keep_outputs_per_step: 0,
        }
    }
}

pub use crate::settings::SettingsError;

impl ReachabilitySettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::first(self.problems())
    }

    /// Every setting out of range.
    pub fn problems(&self) -> Vec<SettingsError> {
        const POSITIVE: &str = "must be finite and > 0";
        const NON_NEGATIVE: &str = "must be finite and >= 0";
        let nonneg = |v: &f64| v.is_finite() && *v >= 0.0;
        let mut c = crate::settings::Checks::default();
        c.require(self.steps > 0, "steps", "must be >= 1");
        c.positive("dt", self.dt, POSITIVE);
        c.require(
            self.inputs_per_state > 0,
            "inputs_per_state",
            "must be >= 1",
        );
        c.non_negative("input_std_fraction", self.input_std_fraction, NON_NEGATIVE);
        if let Some(s) = &self.input_std {
            c.require(s.iter().all(nonneg), "input_std", NON_NEGATIVE);
        }
        if let InputMean::Values(v) = &self.input_mean {
            c.require(
                v.iter().all(|x| x.is_finite()),
                "input_mean",
                "values must be finite",
            );
        }
        c.positive("memory_budget_mib", self.memory_budget_mib, POSITIVE);
        c.positive("concavity", self.concavity, POSITIVE);
        c.require(self.boundary_grid >= 2, "boundary_grid", "must be >= 2");
        c.non_negative("randup_epsilon", self.randup_epsilon, NON_NEGATIVE);
        c.non_negative("tolerance", self.tolerance, NON_NEGATIVE);
        c.non_negative(
            "constraint_tolerance",
            self.constraint_tolerance,
            NON_NEGATIVE,
        );
        c.non_negative("baumgarte_omega", self.baumgarte_omega, "must be >= 0");
        c.non_negative("baumgarte_zeta", self.baumgarte_zeta, "must be >= 0");
        c.require(self.chunk_size > 0, "chunk_size", "must be >= 1");
        c.require(
            self.max_start_states > 0,
            "max_start_states",
            "must be >= 1",
        );
        c.into_problems()
    }
}
