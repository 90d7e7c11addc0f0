//! Alpha-vector value functions and policies, and the common solver result.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

use super::model::{BeliefError, PomdpModel};

/// A set of alpha vectors, each tagged with the action that starts its conditional plan. The
/// value function it represents is `V(b) = max_i b . alpha_i`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlphaSet {
    n_states: usize,
    /// Row-major, `len() x n_states`.
    values: Vec<f64>,
    actions: Vec<usize>,
}

impl AlphaSet {
    pub fn new(n_states: usize) -> Self {
        Self {
            n_states,
            values: Vec::new(),
            actions: Vec::new(),
        }
    }

    pub fn push(&mut self, alpha: &[f64], action: usize) {
        assert_eq!(alpha.len(), self.n_states, "alpha vector length");
        self.values.extend_from_slice(alpha);
        self.actions.push(action);
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
    pub fn n_states(&self) -> usize {
        self.n_states
    }
    pub fn alpha(&self, i: usize) -> &[f64] {
        &self.values[i * self.n_states..(i + 1) * self.n_states]
    }
    pub fn action(&self, i: usize) -> usize {
        self.actions[i]
    }
    /// All vectors, row-major (`len() x n_states()`).
    pub fn raw(&self) -> &[f64] {
        &self.values
    }
    /// `(alpha_i, action_i)` for every vector.
    pub fn iter(&self) -> impl Iterator<Item = (&[f64], usize)> + '_ {
        self.values
            .chunks_exact(self.n_states.max(1))
            .zip(self.actions.iter().copied())
    }

    /// The index and value of the best vector at `b` (the lowest index on ties), or `None` if
    /// the set is empty. Panics if `b` has the wrong length.
    pub fn best(&self, b: &[f64]) -> Option<(usize, f64)> {
        assert_eq!(b.len(), self.n_states, "belief length");
        let mut best: Option<(usize, f64)> = None;
        for (i, (alpha, _)) in self.iter().enumerate() {
            let v = dot(alpha, b);
            if best.is_none_or(|(_, bv)| v > bv) {
                best = Some((i, v));
            }
        }
        best
    }

    /// `V(b) = max_i b . alpha_i` (`-inf` for an empty set).
    pub fn value(&self, b: &[f64]) -> f64 {
        self.best(b).map_or(f64::NEG_INFINITY, |(_, v)| v)
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A policy given by alpha vectors: stationary (infinite horizon) or one [`AlphaSet`] per
/// decision step (finite horizon `H`: the set for step `t` is the value function with `H - t`
/// steps to go).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AlphaVectorPolicy {
    stages: Vec<AlphaSet>,
    horizon: Option<usize>,
}

impl AlphaVectorPolicy {
    /// An infinite-horizon policy.
    pub fn stationary(set: AlphaSet) -> Self {
        assert!(!set.is_empty(), "a policy needs at least one alpha vector");
        Self {
            stages: vec![set],
            horizon: None,
        }
    }

    /// A finite-horizon policy; `stages[t]` is used at decision step `t` (`stages.len()` is the
    /// horizon).
    pub fn finite(stages: Vec<AlphaSet>) -> Self {
        assert!(
            !stages.is_empty() && stages.iter().all(|s| !s.is_empty()),
            "a policy needs at least one alpha vector per stage"
        );
        Self {
            horizon: Some(stages.len()),
            stages,
        }
    }

    /// `None` for a stationary policy.
    pub fn horizon(&self) -> Option<usize> {
        self.horizon
    }
    pub fn n_states(&self) -> usize {
        self.stages[0].n_states()
    }
    pub fn stages(&self) -> &[AlphaSet] {
        &self.stages
    }

    /// The alpha vectors used at decision step `step` (0 = the first decision). Past the end of
    /// a finite horizon, the last stage (one step to go, the greedy policy) is used.
    pub fn alpha_set(&self, step: usize) -> &AlphaSet {
        &self.stages[step.min(self.stages.len() - 1)]
    }

    /// The value of `b` at the first decision: `max_i b . alpha_i`.
    pub fn value(&self, b: &[f64]) -> f64 {
        self.alpha_set(0).value(b)
    }
    /// The action of the best alpha vector at `b` at the first decision.
    pub fn best_action(&self, b: &[f64]) -> usize {
        self.best_action_at_step(b, 0)
    }
    pub fn best_action_at_step(&self, b: &[f64], step: usize) -> usize {
        let set = self.alpha_set(step);
        let (i, _) = set.best(b).expect("non-empty alpha set");
        set.action(i)
    }
    /// The total number of alpha vectors over all stages.
    pub fn n_alpha_vectors(&self) -> usize {
        self.stages.iter().map(AlphaSet::len).sum()
    }
}

/// A solution method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Point-based value iteration ([`super::pbvi`]).
    Pbvi,
    /// The QMDP approximation ([`super::qmdp`]).
    Qmdp,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Pbvi => "pbvi",
            Method::Qmdp => "qmdp",
        })
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "pbvi" => Ok(Method::Pbvi),
            "qmdp" => Ok(Method::Qmdp),
            _ => Err(format!("unknown POMDP method '{s}': expected pbvi or qmdp")),
        }
    }
}

/// What a solve did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolveStats {
    pub method: Method,
    /// `None`: infinite horizon.
    pub horizon: Option<usize>,
    /// Bellman backups of the whole value function (PBVI: of every belief in the set; QMDP:
    /// value-iteration sweeps of the underlying MDP).
    pub iterations: usize,
    /// Finite horizon: always true. Infinite horizon: the change fell below the tolerance
    /// before `max_iterations`.
    pub converged: bool,
    /// The last change: PBVI, `max_b |V_n(b) - V_(n-1)(b)|` over the belief set; QMDP, the
    /// sup-norm change of the MDP value.
    pub residual: f64,
    /// Alpha vectors of the first stage (the policy's size for an infinite horizon).
    pub alpha_vectors: usize,
    /// Alpha vectors of all stages.
    pub alpha_vectors_total: usize,
    /// Beliefs in the PBVI belief set (0 for QMDP).
    pub beliefs: usize,
    /// Belief-set expansion rounds performed (PBVI).
    pub expansions: usize,
    /// Wall-clock time of the solve.
    pub elapsed_seconds: f64,
}

/// The common result of [`super::solve_pbvi`] and [`super::solve_qmdp`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PomdpSolution {
    pub policy: AlphaVectorPolicy,
    /// The value at the model's initial belief, `V(b0)`.
    pub initial_value: f64,
    /// The best first action at the initial belief.
    pub initial_action: usize,
    pub stats: SolveStats,
    /// PBVI's belief set (`beliefs[0]` is the initial belief); empty for QMDP.
    #[serde(skip)]
    pub beliefs: Vec<Vec<f64>>,
}

/// How a solve ended: what [`PomdpSolution::from_solve`] needs beyond the policy.
pub(crate) struct SolveOutcome {
    pub method: Method,
    pub horizon: Option<usize>,
    pub iterations: usize,
    pub converged: bool,
    pub residual: f64,
    pub expansions: usize,
    pub started: std::time::Instant,
}

impl PomdpSolution {
    /// The solution of `policy` at `model`'s initial belief, with the statistics of the solve
    /// that made it (`beliefs`: PBVI's belief set, empty for QMDP).
    pub(crate) fn from_solve(
        model: &PomdpModel,
        policy: AlphaVectorPolicy,
        beliefs: Vec<Vec<f64>>,
        outcome: SolveOutcome,
    ) -> Self {
        let b0 = model.initial_belief();
        let stats = SolveStats {
            method: outcome.method,
            horizon: outcome.horizon,
            iterations: outcome.iterations,
            converged: outcome.converged,
            residual: outcome.residual,
            alpha_vectors: policy.alpha_set(0).len(),
            alpha_vectors_total: policy.n_alpha_vectors(),
            beliefs: beliefs.len(),
            expansions: outcome.expansions,
            elapsed_seconds: outcome.started.elapsed().as_secs_f64(),
        };
        Self {
            initial_value: policy.value(b0),
            initial_action: policy.best_action(b0),
            policy,
            stats,
            beliefs,
        }
    }

    /// `V(b)` at the first decision.
    pub fn value(&self, b: &[f64]) -> f64 {
        self.policy.value(b)
    }
    /// The best action at `b` at the first decision.
    pub fn best_action(&self, b: &[f64]) -> usize {
        self.policy.best_action(b)
    }
    /// The belief update `tau(b, a, o)` of `model` (as [`PomdpModel::tau`]).
    pub fn tau(
        &self,
        model: &PomdpModel,
        b: &[f64],
        a: usize,
        o: usize,
    ) -> Result<Vec<f64>, BeliefError> {
        model.tau(b, a, o)
    }
}
