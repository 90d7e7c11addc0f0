//! The finite POMDP model, its validation, and the belief update `tau(b, a, o)`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Tolerance of [`PomdpModel::validate`]: every `T(. | s, a)`, `Z(. | s', a)` and the initial
/// belief must sum to 1 within it.
pub const PROBABILITY_TOLERANCE: f64 = 1e-9;

/// Whether the numbers of a model file were rewards or costs (`values: cost` in the Cassandra
/// format). A [`PomdpModel`] always stores rewards and solvers always maximise; a cost file's
/// entries are negated when it is read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueKind {
    #[default]
    Reward,
    Cost,
}

/// An invalid model: reported by [`PomdpModel::validate`] and the constructors.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ModelError {
    #[error("a POMDP needs at least one {0}")]
    Empty(&'static str),
    #[error("duplicate {kind} name '{name}'")]
    DuplicateName { kind: &'static str, name: String },
    #[error("the discount {0} is outside [0, 1]")]
    Discount(f64),
    #[error("{what} has {got} entries, expected {expected}")]
    Dimension {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("T(. | s = {state}, a = {action}) is not a probability distribution: {reason}")]
    TransitionRow {
        action: String,
        state: String,
        reason: String,
    },
    #[error("Z(. | s' = {state}, a = {action}) is not a probability distribution: {reason}")]
    ObservationRow {
        action: String,
        state: String,
        reason: String,
    },
    #[error("the initial belief is not a probability distribution: {reason}")]
    InitialBelief { reason: String },
    #[error("R(s = {state}, a = {action}) = {value} is not finite")]
    Reward {
        state: String,
        action: String,
        value: f64,
    },
}

/// A belief that cannot be updated or used with a model.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum BeliefError {
    #[error("the belief has {got} entries, the model has {expected} states")]
    Length { expected: usize, got: usize },
    #[error("action index {index} is out of range ({count} actions)")]
    Action { index: usize, count: usize },
    #[error("observation index {index} is out of range ({count} observations)")]
    Observation { index: usize, count: usize },
    /// `Pr(o | b, a) = 0`: the update of eq. 22b is undefined.
    #[error(
        "observation '{observation}' has probability 0 after action '{action}' from this belief"
    )]
    ImpossibleObservation { action: String, observation: String },
}

/// A finite POMDP `(S, A, O, T, Z, R, gamma, b0)` (the paper's Definition 2 plus the reward of
/// eq. 25, the discount `beta` of eq. 27 and the start belief), stored densely.
///
/// Layout: `T[a][s][s'] = Pr(s' | s, a)`, `Z[a][s'][o] = Pr(o | s', a)` and `R[s][a]`, the
/// expected immediate reward of taking `a` in `s`. Indices out of range panic, as slice indices
/// do. Setters do not check that rows are distributions: call [`PomdpModel::validate`] once the
/// model is filled in (every solver does).
#[derive(Clone, Debug, PartialEq)]
pub struct PomdpModel {
    states: Vec<String>,
    actions: Vec<String>,
    observations: Vec<String>,
    discount: f64,
    transition: Vec<f64>,
    observation: Vec<f64>,
    reward: Vec<f64>,
    initial_belief: Vec<f64>,
    value_kind: ValueKind,
}

fn check_names(kind: &'static str, names: &[String]) -> Result<(), ModelError> {
    if names.is_empty() {
        return Err(ModelError::Empty(kind));
    }
    let mut seen = std::collections::HashSet::new();
    for n in names {
        if !seen.insert(n.as_str()) {
            return Err(ModelError::DuplicateName {
                kind,
                name: n.clone(),
            });
        }
    }
    Ok(())
}

fn check_discount(discount: f64) -> Result<(), ModelError> {
    if (0.0..=1.0).contains(&discount) {
        Ok(())
    } else {
        Err(ModelError::Discount(discount))
    }
}

/// Why `row` is not a probability distribution (`name(i)` names entry `i`), or `None`.
fn distribution_defect(row: &[f64], name: impl Fn(usize) -> String) -> Option<String> {
    for (i, &p) in row.iter().enumerate() {
        if !p.is_finite() || p < 0.0 {
            return Some(format!("the entry for {} is {p}", name(i)));
        }
    }
    let sum: f64 = row.iter().sum();
    if (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
        return Some(format!(
            "it sums to {sum} (it must be 1 within {PROBABILITY_TOLERANCE:e})"
        ));
    }
    None
}

fn index_names(n: usize) -> Vec<String> {
    (0..n).map(|i| i.to_string()).collect()
}

impl PomdpModel {
    /// A model with the given names, all of `T`, `Z`, `R` zero, and a uniform initial belief.
    pub fn new(
        states: Vec<String>,
        actions: Vec<String>,
        observations: Vec<String>,
        discount: f64,
    ) -> Result<Self, ModelError> {
        check_names("state", &states)?;
        check_names("action", &actions)?;
        check_names("observation", &observations)?;
        check_discount(discount)?;
        let (ns, na, no) = (states.len(), actions.len(), observations.len());
        Ok(Self {
            transition: vec![0.0; na * ns * ns],
            observation: vec![0.0; na * ns * no],
            reward: vec![0.0; ns * na],
            initial_belief: vec![1.0 / ns as f64; ns],
            states,
            actions,
            observations,
            discount,
            value_kind: ValueKind::Reward,
        })
    }

    /// As [`PomdpModel::new`], with the names `"0"`, `"1"`, ... .
    pub fn with_counts(
        n_states: usize,
        n_actions: usize,
        n_observations: usize,
        discount: f64,
    ) -> Result<Self, ModelError> {
        Self::new(
            index_names(n_states),
            index_names(n_actions),
            index_names(n_observations),
            discount,
        )
    }

    /// A model filled in from functions `t(a, s, s')`, `z(a, s', o)` and `r(s, a)`, then
    /// validated. `initial_belief: None` means uniform.
    #[allow(clippy::too_many_arguments)]
    pub fn from_fns(
        states: Vec<String>,
        actions: Vec<String>,
        observations: Vec<String>,
        discount: f64,
        t: impl Fn(usize, usize, usize) -> f64,
        z: impl Fn(usize, usize, usize) -> f64,
        r: impl Fn(usize, usize) -> f64,
        initial_belief: Option<Vec<f64>>,
    ) -> Result<Self, ModelError> {
        let mut m = Self::new(states, actions, observations, discount)?;
        let (ns, na, no) = (m.n_states(), m.n_actions(), m.n_observations());
        for a in 0..na {
            for s in 0..ns {
                for s2 in 0..ns {
                    m.transition[(a * ns + s) * ns + s2] = t(a, s, s2);
                }
                for o in 0..no {
                    m.observation[(a * ns + s) * no + o] = z(a, s, o);
                }
                m.reward[s * na + a] = r(s, a);
            }
        }
        if let Some(b) = initial_belief {
            m.set_initial_belief(b)?;
        }
        m.validate()?;
        Ok(m)
    }

    pub fn n_states(&self) -> usize {
        self.states.len()
    }
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }
    pub fn n_observations(&self) -> usize {
        self.observations.len()
    }
    pub fn state_names(&self) -> &[String] {
        &self.states
    }
    pub fn action_names(&self) -> &[String] {
        &self.actions
    }
    pub fn observation_names(&self) -> &[String] {
        &self.observations
    }
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|n| n == name)
    }
    pub fn action_index(&self, name: &str) -> Option<usize> {
        self.actions.iter().position(|n| n == name)
    }
    /// The discount `beta` of eq. 27.
    pub fn discount(&self) -> f64 {
        self.discount
    }
    pub fn initial_belief(&self) -> &[f64] {
        &self.initial_belief
    }
    pub fn value_kind(&self) -> ValueKind {
        self.value_kind
    }

    /// `T(s' | s, a)`.
    pub fn transition(&self, a: usize, s: usize, s2: usize) -> f64 {
        self.transition[self.t_index(a, s) + s2]
    }
    /// The distribution `T(. | s, a)` over successors.
    pub fn transition_row(&self, a: usize, s: usize) -> &[f64] {
        let i = self.t_index(a, s);
        &self.transition[i..i + self.n_states()]
    }
    /// `Z(o | s', a)`: the probability of observing `o` on arriving in `s'` by action `a`.
    pub fn observation(&self, a: usize, s2: usize, o: usize) -> f64 {
        self.observation[self.z_index(a, s2) + o]
    }
    /// The distribution `Z(. | s', a)` over observations.
    pub fn observation_row(&self, a: usize, s2: usize) -> &[f64] {
        let i = self.z_index(a, s2);
        &self.observation[i..i + self.n_observations()]
    }
    /// `R(s, a)`, the expected immediate reward.
    pub fn reward(&self, s: usize, a: usize) -> f64 {
        self.reward[s * self.n_actions() + a]
    }

    fn t_index(&self, a: usize, s: usize) -> usize {
        assert!(
            a < self.n_actions() && s < self.n_states(),
            "T index out of range"
        );
        (a * self.n_states() + s) * self.n_states()
    }
    fn z_index(&self, a: usize, s2: usize) -> usize {
        assert!(
            a < self.n_actions() && s2 < self.n_states(),
            "Z index out of range"
        );
        (a * self.n_states() + s2) * self.n_observations()
    }

    pub fn set_transition(&mut self, a: usize, s: usize, s2: usize, p: f64) {
        assert!(s2 < self.n_states(), "T index out of range");
        let i = self.t_index(a, s);
        self.transition[i + s2] = p;
    }
    pub fn transition_row_mut(&mut self, a: usize, s: usize) -> &mut [f64] {
        let (i, n) = (self.t_index(a, s), self.n_states());
        &mut self.transition[i..i + n]
    }
    pub fn set_observation(&mut self, a: usize, s2: usize, o: usize, p: f64) {
        assert!(o < self.n_observations(), "Z index out of range");
        let i = self.z_index(a, s2);
        self.observation[i + o] = p;
    }
    pub fn observation_row_mut(&mut self, a: usize, s2: usize) -> &mut [f64] {
        let (i, n) = (self.z_index(a, s2), self.n_observations());
        &mut self.observation[i..i + n]
    }
    pub fn set_reward(&mut self, s: usize, a: usize, r: f64) {
        assert!(
            s < self.n_states() && a < self.n_actions(),
            "R index out of range"
        );
        let na = self.n_actions();
        self.reward[s * na + a] = r;
    }
    /// Replaces the initial belief (its length is checked here, its sum by `validate`).
    pub fn set_initial_belief(&mut self, belief: Vec<f64>) -> Result<(), ModelError> {
        if belief.len() != self.n_states() {
            return Err(ModelError::Dimension {
                what: "the initial belief".into(),
                expected: self.n_states(),
                got: belief.len(),
            });
        }
        self.initial_belief = belief;
        Ok(())
    }
    pub fn set_value_kind(&mut self, kind: ValueKind) {
        self.value_kind = kind;
    }

    /// Checks that every `T(. | s, a)` and `Z(. | s', a)` row and the initial belief are
    /// probability distributions (entries finite and non-negative, sum 1 within
    /// [`PROBABILITY_TOLERANCE`]), that the rewards are finite and the discount is in `[0, 1]`.
    /// The error names the first offending row.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_discount(self.discount)?;
        let (ns, na) = (self.n_states(), self.n_actions());
        for a in 0..na {
            for s in 0..ns {
                if let Some(reason) = distribution_defect(self.transition_row(a, s), |i| {
                    format!("s' = {}", self.states[i])
                }) {
                    return Err(ModelError::TransitionRow {
                        action: self.actions[a].clone(),
                        state: self.states[s].clone(),
                        reason,
                    });
                }
            }
        }
        for a in 0..na {
            for s2 in 0..ns {
                if let Some(reason) = distribution_defect(self.observation_row(a, s2), |i| {
                    format!("o = {}", self.observations[i])
                }) {
                    return Err(ModelError::ObservationRow {
                        action: self.actions[a].clone(),
                        state: self.states[s2].clone(),
                        reason,
                    });
                }
            }
        }
        if let Some(reason) =
            distribution_defect(&self.initial_belief, |i| format!("s = {}", self.states[i]))
        {
            return Err(ModelError::InitialBelief { reason });
        }
        for s in 0..ns {
            for a in 0..na {
                let value = self.reward(s, a);
                if !value.is_finite() {
                    return Err(ModelError::Reward {
                        state: self.states[s].clone(),
                        action: self.actions[a].clone(),
                        value,
                    });
                }
            }
        }
        Ok(())
    }

    fn check_belief(&self, b: &[f64]) -> Result<(), BeliefError> {
        if b.len() != self.n_states() {
            return Err(BeliefError::Length {
                expected: self.n_states(),
                got: b.len(),
            });
        }
        Ok(())
    }

    fn check_action(&self, a: usize) -> Result<(), BeliefError> {
        if a >= self.n_actions() {
            return Err(BeliefError::Action {
                index: a,
                count: self.n_actions(),
            });
        }
        Ok(())
    }

    /// The predicted state distribution `sum_s T(s' | s, a) b(s)`.
    pub fn predict(&self, b: &[f64], a: usize) -> Result<Vec<f64>, BeliefError> {
        self.check_belief(b)?;
        self.check_action(a)?;
        let mut out = vec![0.0; self.n_states()];
        for (s, &bs) in b.iter().enumerate() {
            if bs != 0.0 {
                for (o, &t) in out.iter_mut().zip(self.transition_row(a, s)) {
                    *o += bs * t;
                }
            }
        }
        Ok(out)
    }

    /// `Pr(o | b, a)` for every observation `o` (eq. 22c).
    pub fn observation_probabilities(&self, b: &[f64], a: usize) -> Result<Vec<f64>, BeliefError> {
        let pred = self.predict(b, a)?;
        let mut out = vec![0.0; self.n_observations()];
        for (s2, &p) in pred.iter().enumerate() {
            if p != 0.0 {
                for (o, &z) in out.iter_mut().zip(self.observation_row(a, s2)) {
                    *o += p * z;
                }
            }
        }
        Ok(out)
    }

    /// The belief update `tau(b, a, o)` (the "belief update" of eq. 22b):
    /// `b'(s') = Z(o | s', a) sum_s T(s' | s, a) b(s) / Pr(o | b, a)`.
    pub fn tau(&self, b: &[f64], a: usize, o: usize) -> Result<Vec<f64>, BeliefError> {
        if o >= self.n_observations() {
            return Err(BeliefError::Observation {
                index: o,
                count: self.n_observations(),
            });
        }
        let mut out = self.predict(b, a)?;
        for (s2, p) in out.iter_mut().enumerate() {
            *p *= self.observation(a, s2, o);
        }
        let norm: f64 = out.iter().sum();
        if norm.is_nan() || norm <= 0.0 {
            return Err(BeliefError::ImpossibleObservation {
                action: self.actions[a].clone(),
                observation: self.observations[o].clone(),
            });
        }
        for p in &mut out {
            *p /= norm;
        }
        Ok(out)
    }

    /// The expected immediate reward `sum_s b(s) R(s, a)`.
    pub fn expected_reward(&self, b: &[f64], a: usize) -> Result<f64, BeliefError> {
        self.check_belief(b)?;
        self.check_action(a)?;
        Ok(b.iter()
            .enumerate()
            .map(|(s, &bs)| bs * self.reward(s, a))
            .sum())
    }
}

/// The belief update `tau(b, a, o)`; see [`PomdpModel::tau`].
pub fn tau(model: &PomdpModel, b: &[f64], a: usize, o: usize) -> Result<Vec<f64>, BeliefError> {
    model.tau(b, a, o)
}

/// The index of the largest entry of a belief (the lowest index on ties).
pub fn most_likely_state(b: &[f64]) -> usize {
    let mut best = 0;
    for (i, &p) in b.iter().enumerate() {
        if p > b[best] {
            best = i;
        }
    }
    best
}
