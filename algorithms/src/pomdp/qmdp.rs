//! QMDP (Littman, Cassandra and Kaelbling 1995): the value of the underlying MDP, used at
//! beliefs as if the state became fully observable after one step. An upper bound on the
//! optimal POMDP value.

use serde::{Deserialize, Serialize};
use std::time::Instant;

use super::model::PomdpModel;
use super::policy::{AlphaSet, AlphaVectorPolicy, Method, PomdpSolution, SolveOutcome};
use super::{SettingsError, SolveError};

/// Settings of [`solve_qmdp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QmdpSettings {
    /// `Some(H)`: the `H`-step problem (terminal value 0); `None`: infinite horizon, which
    /// needs a discount below 1.
    pub horizon: Option<usize>,
    /// Infinite horizon: stop when the sup-norm change of the MDP value is at most this. The
    /// value is then within `discount * tolerance / (1 - discount)` of the fixed point.
    pub tolerance: f64,
    /// Infinite horizon: the most value-iteration sweeps.
    pub max_iterations: usize,
}

impl Default for QmdpSettings {
    fn default() -> Self {
        Self {
            horizon: None,
            tolerance: 1e-9,
            max_iterations: 100_000,
        }
    }
}

impl QmdpSettings {
    /// The first setting out of range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let mut c = crate::settings::Checks::default();
        super::check_stopping(&mut c, self.horizon, self.tolerance, self.max_iterations);
        crate::settings::first(c.into_problems())
    }
}

/// `Q(s, a) = R(s, a) + discount * sum_s' T(s' | s, a) V(s')`, as `q[a][s]`.
fn q_values(model: &PomdpModel, v: &[f64]) -> Vec<Vec<f64>> {
    let (ns, na, g) = (model.n_states(), model.n_actions(), model.discount());
    (0..na)
        .map(|a| {
            (0..ns)
                .map(|s| {
                    let next: f64 = model
                        .transition_row(a, s)
                        .iter()
                        .zip(v)
                        .map(|(t, x)| t * x)
                        .sum();
                    model.reward(s, a) + g * next
                })
                .collect()
        })
        .collect()
}

fn max_over_actions(q: &[Vec<f64>]) -> Vec<f64> {
    let ns = q[0].len();
    (0..ns)
        .map(|s| q.iter().map(|qa| qa[s]).fold(f64::NEG_INFINITY, f64::max))
        .collect()
}

fn alpha_set(q: &[Vec<f64>]) -> AlphaSet {
    let mut set = AlphaSet::new(q[0].len());
    for (a, qa) in q.iter().enumerate() {
        set.push(qa, a);
    }
    set
}

/// Solves the underlying MDP by value iteration and returns one alpha vector per action,
/// `alpha_a(s) = Q_MDP(s, a)`, so that `V_QMDP(b) = max_a sum_s b(s) Q_MDP(s, a)`.
pub fn solve_qmdp(
    model: &PomdpModel,
    settings: &QmdpSettings,
) -> Result<PomdpSolution, SolveError> {
    let start = Instant::now();
    settings.validate()?;
    model.validate()?;
    let ns = model.n_states();
    let mut v = vec![0.0; ns];
    let (policy, iterations, converged, residual) = match settings.horizon {
        Some(h) => {
            let mut stages = Vec::with_capacity(h);
            let mut residual = 0.0;
            for _ in 0..h {
                let q = q_values(model, &v);
                let next = max_over_actions(&q);
                residual = sup_diff(&next, &v);
                v = next;
                stages.push(alpha_set(&q));
            }
            stages.reverse();
            (AlphaVectorPolicy::finite(stages), h, true, residual)
        }
        None => {
            if model.discount() >= 1.0 {
                return Err(SolveError::UndiscountedInfiniteHorizon(model.discount()));
            }
            let mut residual = f64::INFINITY;
            let mut iterations = 0;
            let mut q = q_values(model, &v);
            while iterations < settings.max_iterations {
                let next = max_over_actions(&q);
                residual = sup_diff(&next, &v);
                v = next;
                iterations += 1;
                q = q_values(model, &v);
                if residual <= settings.tolerance {
                    break;
                }
            }
            let converged = residual <= settings.tolerance;
            (
                AlphaVectorPolicy::stationary(alpha_set(&q)),
                iterations,
                converged,
                residual,
            )
        }
    };
    let outcome = SolveOutcome {
        method: Method::Qmdp,
        horizon: settings.horizon,
        iterations,
        converged,
        residual,
        expansions: 0,
        started: start,
    };
    Ok(PomdpSolution::from_solve(
        model,
        policy,
        Vec::new(),
        outcome,
    ))
}

fn sup_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
