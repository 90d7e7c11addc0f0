//! The paper's waypoint POMDP (Section 5, eqs. 18-27): from sample outputs to a sequence of
//! output-space cells from the start to the goal that avoids obstacles.
//!
//! The inputs are generic: one output point `y` per SRS sample, a [`ReachOracle`] (the "can
//! reach" test of eq. 23), a [`WaypointScene`] (start, goal, obstacles) and
//! [`WaypointSettings`]. This module does not know the robot.
//!
//! # The model ([`WaypointModel::build`])
//!
//! - **Cells (eq. 18).** The window (explicit, or the bounding box of start and goal plus a
//!   margin) is cut into cells of side `2 eps_y` from its lower corner; samples outside the
//!   window are ignored. **Nodes (eq. 20)** are the cells holding at least
//!   `min_samples_per_node` samples; node `i` is POMDP state `i`.
//! - **Actions.** A move to one of the `3^n - 1` neighbour cells (8 in 2-D, 26 in 3-D), with
//!   unit action vector `a_hat = offset / |offset|`.
//! - **Blocked moves (fix).** The paper does not say what a move into a cell that is not a
//!   node (or lies outside the window) does: here the robot stays, `T(s | s, a) = 1`.
//! - **Goal (fix).** The goal cell is absorbing: every action stays, with reward 0.
//! - **Transitions (eq. 26, fixed).** `V(s)` is the principal singular vector of the centred
//!   covariance of the cell's outputs (eq. 21), `sigma_1 >= sigma_2` its two leading singular
//!   values, `r = sigma_2 / sigma_1`. The paper's `max{0, <V, a>}` depends on the arbitrary
//!   sign of `V`, and its normaliser `sum_a` runs over actions, so `sum_s' T(s' | s, a) != 1`.
//!   Here, with `t` the target node of `a` from `s`, `T(. | s, a)` is a distribution over the
//!   successor states `{t, s}`:
//!   `T(t | s, a) = p = 1 - (1 - r) (1 - p_a)`, `p_a = min_success + (1 - min_success)
//!   |<V(s), a_hat>|`, `T(s | s, a) = 1 - p` (a failed move stays). Sign-free; moves along the
//!   PSV succeed, moves across it succeed with `min_success` in a fully anisotropic cell;
//!   `p -> 1` as the cell becomes isotropic.
//! - **Proposition 1.** The paper's statement (`T = 0` for uniform samples) would make no move
//!   possible; its text says the transition "is considered as deterministic", which is what is
//!   built: when `r >= deterministic_ratio` (or the cell has fewer than `min_psv_samples`
//!   samples, so no meaningful covariance) `T(t | s, a) = 1`.
//! - **Observations (eqs. 23-24, fixed).** The paper never defines the alphabet; here it is
//!   binary, `{arrived, not_arrived}`. Eq. 24 divides `card(O^)` (samples of the source cell
//!   `Y` that can reach `Y'`) by `card(Y' n Y)`, the target's count, so it can exceed 1; since
//!   `O^ ⊂ Y` it is divided here by `card(Y n Y)` (the tested samples of `Y`):
//!   `rho(Y, a) = card(O^) / card(tested samples of Y) in [0, 1]`. Then
//!   `Z(arrived | s', a) = rho(P, a)` with `P` the cell from which `a` leads into `s'`
//!   (`0` when `P` is not a node: nothing can have arrived in `s'` by `a`), and
//!   `Z(not_arrived | s', a) = 1 - Z(arrived | s', a)`. As in any POMDP `Z` sees only `s'`.
//!   The "can reach" test is the oracle's: the robot's is [`ShortHorizonOracle`] (an
//!   admissible `(qdd, u, F_c)` of eq. 14 that gives `J_y qd+ . d > 0` after a short horizon,
//!   module [`reach`]); [`VelocityOracle`] (the sign of the sampled output velocity) and
//!   [`AlwaysReach`] serve tests. [`WaypointSettings::reach`] says which one a caller should
//!   build. `max_reach_tests_per_cell` caps the tests.
//! - **Rewards (eq. 25, read as follows).** For `s` not the goal,
//!
//!   ```text
//!   R(s, a) = K_r card(Y_s n Y) / card(Y) + eta T(goal | s, a)
//!             - penalty [s overlaps an obstacle]
//!             - penalty sum_(s' != s, s' overlaps an obstacle) T(s' | s, a) - step_cost,
//!   ```
//!
//!   and `0` at the goal. The goal offset `eta` is paid on arrival (with an absorbing goal a
//!   per-step reward would count it many times), the obstacle offset both in an obstacle cell
//!   and on the expected entry into one (so that even the last decision of a finite horizon
//!   avoids them). `K_r` (default 0) would reward dense cells. A cell overlaps an obstacle
//!   (axis-aligned box or ball) when they share interior points.
//!
//! The [`crate::pomdp::PomdpModel`] is validated (every row sums to 1) before it is returned.
//!
//! # The planner ([`plan`])
//!
//! The finite-horizon belief MDP (eq. 27, horizon `horizon`, discount `beta`) is solved from
//! the point belief at the start cell with PBVI ([`solve_pbvi_with_points`]: the pomdp layer's
//! point backups over its belief expansion plus the point beliefs at every node) or QMDP. The node
//! sequence is extracted by this deterministic rule: from the belief `b` (first the point mass
//! at the start) at decision `t`, take the policy's action `a`, the most likely observation
//! `o*`, and `b' = tau(b, a, o*)`. The candidate is the most likely state of `b'` among the
//! current waypoint and its neighbours (lowest index on ties). If it differs from the current
//! waypoint it becomes the next waypoint and the belief collapses to it (the waypoint is taken
//! as reached; the reachability stage checks each connection), else `b'` is kept, so repeated
//! attempts accumulate belief in the target. The run ends with [`PlanStatus::Reached`] at the
//! goal, or [`PlanStatus::NeverArrived`] after `max_extraction_steps` decisions.
//!
//! [`astar`] is the deterministic shortest path on the same node graph (unit move cost,
//! Chebyshev heuristic), the baseline that ignores the probabilities.

pub mod model;
pub mod reach;
pub mod settings;
pub mod synthetic;

pub use model::{
    success_probability, AlwaysReach, BuildTimings, NodeInfo, ReachOracle, ReachTester,
    VelocityOracle, WaypointModel, OBS_ARRIVED, OBS_NOT_ARRIVED,
};
pub use reach::ShortHorizonOracle;
pub use settings::{
    GridWindow, NodeSamples, Obstacle, ReachTest, WaypointScene, WaypointSettings, WaypointSolver,
};

use serde::Serialize;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;
use thiserror::Error;

use crate::pomdp::{
    expand_beliefs, most_likely_state, solve_qmdp, AlphaSet, AlphaVectorPolicy, BeliefError,
    Method, ModelError, PbviSettings, PomdpModel, PomdpSolution, QmdpSettings, SettingsError,
    SolveError, SolveOutcome, SolveStats,
};

#[derive(Debug, Error)]
pub enum WaypointError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error("{what}: expected dimension {expected}, got {got}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("no cell of the window holds enough samples")]
    NoNodes,
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Solve(#[from] SolveError),
    #[error(transparent)]
    Belief(#[from] BeliefError),
}

/// How the extraction ended.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum PlanStatus {
    /// The sequence ends in the goal cell.
    Reached,
    /// The goal was not reached within `steps` decisions.
    NeverArrived { steps: usize },
    /// The start output is in no node (outside the window or in an empty cell).
    StartNotANode,
    /// The goal output is in no node.
    GoalNotANode,
}

/// One waypoint: a node and its cell.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Waypoint {
    pub node: usize,
    pub cell: Vec<i64>,
    pub centre: Vec<f64>,
}

/// Timings of a plan.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PlanTimings {
    /// Model building, including the reach tests (copied from the model).
    pub build_seconds: f64,
    pub reach_seconds: f64,
    pub solve_seconds: f64,
    pub extract_seconds: f64,
}

/// The result of [`plan`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WaypointPlan {
    pub status: PlanStatus,
    /// The waypoints from the start cell (first) on; the goal cell last when reached.
    pub waypoints: Vec<Waypoint>,
    pub n_nodes: usize,
    pub n_actions: usize,
    /// The value of eq. 27 at the initial belief (NaN when not solved).
    pub initial_value: f64,
    /// The actions taken during extraction (one per decision).
    pub actions: Vec<usize>,
    pub stats: Option<SolveStats>,
    pub timings: PlanTimings,
}

impl WaypointPlan {
    pub fn nodes(&self) -> Vec<usize> {
        self.waypoints.iter().map(|w| w.node).collect()
    }
}

fn waypoint(model: &WaypointModel, node: usize) -> Waypoint {
    Waypoint {
        node,
        cell: model.nodes[node].cell.clone(),
        centre: model.nodes[node].centre.clone(),
    }
}

/// Solves eq. 27 on `model` and extracts the node sequence (see the module docs).
pub fn plan(
    model: &WaypointModel,
    settings: &WaypointSettings,
) -> Result<WaypointPlan, WaypointError> {
    settings.validate()?;
    let mut out = WaypointPlan {
        status: PlanStatus::Reached,
        waypoints: vec![],
        n_nodes: model.n_nodes(),
        n_actions: model.n_actions(),
        initial_value: f64::NAN,
        actions: vec![],
        stats: None,
        timings: PlanTimings {
            build_seconds: model.timings.build_seconds,
            reach_seconds: model.timings.reach_seconds,
            ..PlanTimings::default()
        },
    };
    let Some(start) = model.start_node else {
        out.status = PlanStatus::StartNotANode;
        return Ok(out);
    };
    let Some(goal) = model.goal_node else {
        out.status = PlanStatus::GoalNotANode;
        return Ok(out);
    };
    let t0 = Instant::now();
    let pomdp = &model.pomdp;
    let solution = match settings.solver {
        WaypointSolver::Pbvi => solve_pbvi_with_points(pomdp, &settings.pbvi_settings())?,
        WaypointSolver::Qmdp => solve_qmdp(
            pomdp,
            &QmdpSettings {
                horizon: Some(settings.horizon),
                ..QmdpSettings::default()
            },
        )?,
    };
    out.timings.solve_seconds = t0.elapsed().as_secs_f64();
    out.initial_value = solution.initial_value;
    out.stats = Some(solution.stats.clone());

    let t1 = Instant::now();
    let ns = model.n_nodes();
    let point = |s: usize| {
        let mut b = vec![0.0; ns];
        b[s] = 1.0;
        b
    };
    let mut current = start;
    let mut b = point(start);
    out.waypoints.push(waypoint(model, start));
    let limit = settings.extraction_steps();
    let mut steps = 0;
    while current != goal && steps < limit {
        let a = solution.policy.best_action_at_step(&b, steps);
        out.actions.push(a);
        steps += 1;
        let probs = pomdp.observation_probabilities(&b, a)?;
        let o = most_likely_state(&probs);
        let next = pomdp.tau(&b, a, o)?;
        let mut cand = current;
        for s in 0..ns {
            if (s == current || model.are_neighbours(s, current)) && next[s] > next[cand] {
                cand = s;
            }
        }
        if cand != current {
            current = cand;
            out.waypoints.push(waypoint(model, current));
            b = point(current);
        } else {
            b = next;
        }
    }
    if current != goal {
        out.status = PlanStatus::NeverArrived { steps };
    }
    out.timings.extract_seconds = t1.elapsed().as_secs_f64();
    Ok(out)
}

/// Finite-horizon PBVI (the point backup of [`crate::pomdp::point_backup`], on sparse rows) over the belief set
/// `B = expand_beliefs(b0) ∪ {e_s : s a node}`: the beliefs the pomdp layer's expansion reaches
/// from the start, plus the point belief at every node. The point beliefs are where the
/// extraction re-localises at each waypoint, and they let the goal's value propagate back over
/// long distances, which a doubling expansion from `b0` alone cannot do within `max_beliefs`.
/// Identical alpha vectors are merged. Stage `t` of the policy has `H - t` steps to go.
pub fn solve_pbvi_with_points(
    model: &PomdpModel,
    settings: &PbviSettings,
) -> Result<PomdpSolution, WaypointError> {
    use rayon::prelude::*;
    let start = Instant::now();
    let horizon = settings.horizon.unwrap_or(1);
    let mut beliefs = expand_beliefs(model, settings)?;
    let expanded = beliefs.len();
    let ns = model.n_states();
    for s in 0..ns {
        let mut e = vec![0.0; ns];
        e[s] = 1.0;
        if !beliefs.iter().any(|b| b == &e) {
            beliefs.push(e);
        }
    }
    let kernel = SparseKernel::new(model);
    let mut set = AlphaSet::new(ns);
    set.push(&vec![0.0; ns], 0);
    let mut stages = Vec::with_capacity(horizon);
    let mut residual = 0.0;
    for _ in 0..horizon {
        let backups: Vec<(Vec<f64>, usize)> =
            beliefs.par_iter().map(|b| kernel.backup(&set, b)).collect();
        let mut next = AlphaSet::new(ns);
        let mut kept: Vec<(Vec<f64>, usize)> = Vec::with_capacity(backups.len());
        for (alpha, a) in backups {
            if !kept.iter().any(|(k, ka)| *ka == a && k == &alpha) {
                next.push(&alpha, a);
                kept.push((alpha, a));
            }
        }
        residual = beliefs
            .iter()
            .map(|b| (next.value(b) - set.value(b)).abs())
            .fold(0.0, f64::max);
        stages.push(next.clone());
        set = next;
    }
    stages.reverse();
    let policy = AlphaVectorPolicy::finite(stages);
    let outcome = SolveOutcome {
        method: Method::Pbvi,
        horizon: Some(horizon),
        iterations: horizon,
        converged: true,
        residual,
        expansions: expanded,
        started: start,
    };
    Ok(PomdpSolution::from_solve(model, policy, beliefs, outcome))
}

/// Sparse transition rows, for the point backup of eq. 27.
struct SparseKernel<'m> {
    model: &'m PomdpModel,
    /// `t[a * ns + s]`: the `(s', T(s' | s, a))` with `T > 0`.
    t: Vec<Vec<(usize, f64)>>,
}

impl<'m> SparseKernel<'m> {
    fn new(model: &'m PomdpModel) -> Self {
        let (ns, na) = (model.n_states(), model.n_actions());
        let mut t = Vec::with_capacity(na * ns);
        for a in 0..na {
            for s in 0..ns {
                t.push(
                    model
                        .transition_row(a, s)
                        .iter()
                        .copied()
                        .enumerate()
                        .filter(|&(_, p)| p > 0.0)
                        .collect(),
                );
            }
        }
        Self { model, t }
    }

    /// The point-based backup at `b` (as [`crate::pomdp::point_backup`], on sparse rows):
    /// `a* = argmax_a [b . R_a + beta sum_o max_i alpha_i . beta_(a,o)]` with
    /// `beta_(a,o)(s') = Z(o | s', a) sum_s T(s' | s, a) b(s)`, and the new vector
    /// `R_a* + beta sum_o g_(a*,o)^(i_o)`. Lowest action and vector index on ties.
    fn backup(&self, set: &AlphaSet, b: &[f64]) -> (Vec<f64>, usize) {
        let m = self.model;
        let (ns, na, no, g) = (
            m.n_states(),
            m.n_actions(),
            m.n_observations(),
            m.discount(),
        );
        let support: Vec<usize> = (0..ns).filter(|&s| b[s] != 0.0).collect();
        let mut best: Option<(f64, usize, Vec<usize>)> = None;
        let mut pred = vec![0.0; ns];
        for a in 0..na {
            pred.fill(0.0);
            let mut value = 0.0;
            for &s in &support {
                value += b[s] * m.reward(s, a);
                for &(s2, p) in &self.t[a * ns + s] {
                    pred[s2] += b[s] * p;
                }
            }
            let nz: Vec<usize> = (0..ns).filter(|&s2| pred[s2] != 0.0).collect();
            let mut choice = Vec::with_capacity(no);
            for o in 0..no {
                let (mut bi, mut bv) = (0, f64::NEG_INFINITY);
                for (i, (alpha, _)) in set.iter().enumerate() {
                    let v: f64 = nz
                        .iter()
                        .map(|&s2| pred[s2] * m.observation(a, s2, o) * alpha[s2])
                        .sum();
                    if v > bv {
                        (bi, bv) = (i, v);
                    }
                }
                value += g * bv;
                choice.push(bi);
            }
            if best.as_ref().is_none_or(|(v, _, _)| value > *v) {
                best = Some((value, a, choice));
            }
        }
        let (_, a, choice) = best.expect("at least one action");
        let mut alpha = vec![0.0; ns];
        for (s, x) in alpha.iter_mut().enumerate() {
            let mut acc = 0.0;
            for &(s2, p) in &self.t[a * ns + s] {
                for (o, &i) in choice.iter().enumerate() {
                    acc += p * m.observation(a, s2, o) * set.alpha(i)[s2];
                }
            }
            *x = m.reward(s, a) + g * acc;
        }
        (alpha, a)
    }
}

/// Builds the model and plans: the whole stage.
pub fn plan_waypoints<const D: usize>(
    samples: &[[f64; D]],
    oracle: &dyn ReachOracle,
    scene: &WaypointScene,
    settings: &WaypointSettings,
) -> Result<(WaypointModel, WaypointPlan), WaypointError> {
    let model = WaypointModel::build(samples, oracle, scene, settings)?;
    let plan = plan(&model, settings)?;
    Ok((model, plan))
}

/// The deterministic shortest path (A*, unit cost per move, Chebyshev heuristic) from `from`
/// to `to` over the nodes, moving only between neighbour nodes and, with
/// `avoid_obstacles`, never entering an obstacle cell. Ignores every probability. Ties are
/// broken by the lowest node index, so the result is deterministic.
pub fn astar(
    model: &WaypointModel,
    from: usize,
    to: usize,
    avoid_obstacles: bool,
) -> Option<Vec<usize>> {
    let ns = model.n_nodes();
    let mut g = vec![usize::MAX; ns];
    let mut parent = vec![usize::MAX; ns];
    let mut closed = vec![false; ns];
    let mut heap = BinaryHeap::new();
    g[from] = 0;
    heap.push(Reverse((
        model.cell_distance(from, to) as usize,
        0usize,
        from,
    )));
    while let Some(Reverse((_, gs, s))) = heap.pop() {
        if closed[s] {
            continue;
        }
        closed[s] = true;
        if s == to {
            let mut path = vec![to];
            let mut k = to;
            while k != from {
                k = parent[k];
                path.push(k);
            }
            path.reverse();
            return Some(path);
        }
        for t in model.target[s].iter().flatten().copied() {
            if closed[t] || (avoid_obstacles && model.nodes[t].obstacle) {
                continue;
            }
            let gt = gs + 1;
            if gt < g[t] {
                g[t] = gt;
                parent[t] = s;
                heap.push(Reverse((gt + model.cell_distance(t, to) as usize, gt, t)));
            }
        }
    }
    None
}
