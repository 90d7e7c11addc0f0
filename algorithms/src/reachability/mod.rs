//! Reachability analysis (the paper's Section 6: eqs. 28-33, Algorithm 1, Corollaries 1-2,
//! Theorem 1), with epsilon-RandUP as a modern baseline.
//!
//! # One propagation step: what "QP 30" reduces to
//!
//! Eq. 30 minimises `F_c^T Q_c F_c + (x_{k+1} - x_k)^T Q_x (x_{k+1} - x_k)` over `(F_c, x_{k+1})`
//! for a *given* input `u`, subject to `x_{k+1} = f_D(x_k, u, F_c)`, `h_e(x_{k+1}) = 0`,
//! `h_i(x_{k+1}) <= 0`, `h_c(x_k, F_c) <= 0`. Under the project's contact-consistency rule
//! (`robots::discrete`), `h_e` is imposed at acceleration level,
//! `J_c qdd + Jdot_c qd = -(2 zeta omega J_c qd + omega^2 phi)` (Baumgarte, off by default).
//! With `qdd = M^-1 (S^T u + J_c^T F_c - b)` this is `A F_c = r - J_c M^-1 (S^T u - b)` with
//! `A = J_c M^-1 J_c^T`, positive definite when `J_c` has full row rank. So once `u` is fixed,
//! `F_c` is **unique**, the feasible set of QP 30 is a single point or empty, and its cost does
//! nothing (DESIGN.md 2.8). What is left is, per state `x_k`:
//!
//! ```text
//!   F_c(u)     = G u + f0                    G = -A^-1 J_c M^-1 S^T,  f0 = A^-1 (r + J_c M^-1 b)
//!   qdd(u)     = Q u + qdd0                  (M^-1 [S^T J_c^T] [I; G], ...)
//!   qd_{k+1}   = qd_k + dt qdd(u),   q_{k+1} = q_k + dt qd_{k+1}       (semi-implicit Euler)
//!   feasible  <=>  K u <= k0                 torque limits, the CWC W_c F_c(u) <= 0, and the
//!                                            next-state joint position and velocity limits
//! ```
//!
//! The matrices come from the SRS's eq. 14 kernel (`crate::srs`, the same `P = M^-1 [S^T
//! J_c^T]`, contact rows and inequality rows, with the position rows scaled by `1/dt^2` and the
//! velocity rows by `1/dt`), factorised once per state ([`step::MapBuilder`]). Each input then
//! costs one `m x n_u` product for the checks, one `n_v x n_u` product for the next state, and the
//! forward kinematics of `f_y(q_{k+1})`: for a frame position, only the bodies that move the
//! frame's origin (`robots::dynamics::OriginChain`; on the planar Draco the body frame's two
//! prismatic base joints, no trigonometry). Robots without contacts (`n_c = 0`: no `F_c`, no CWC) and
//! fixed bases work the same way. "`h_e(x_{k+1}) = 0`" holds to `O(dt^2)` per step (the
//! acceleration-level rule); it is not re-projected.
//!
//! # Inputs
//!
//! Two samplers (`input_sampler`):
//!
//! - **feasible** (default, issue 27, [`sampler`]): each state's inputs come from its feasible
//!   set `K u <= k0` (torque limits, the CWC through `F_c(u)`, the next-state joint limits).
//!   The first `extreme_directions` inputs are the feasible inputs that push the next output
//!   furthest in evenly spread directions (small Goldfarb-Idnani QPs, as the SRS's eq. 11
//!   projection), the others box candidates pulled toward a feasible centre (the projection of
//!   `mu_u`) until every row holds. Every input is feasible when the state has any.
//! - **gaussian** (kept for comparison): `u ~ N(mu_u, Sigma_u)`, clipped to the torque limits
//!   `|u| <= effort`; an input that fails a check is counted infeasible. The paper gives
//!   neither moment: `mu_u` defaults to the torques that hold the start state
//!   ([`InputMean::Hold`]: the static wrench split, `crate::trajopt::wrench_split`, at the
//!   segment's first start state) and `Sigma_u = diag((input_std_fraction * effort)^2)`. On
//!   Draco a spread of the whole 200 N m limit puts ~96 % of the inputs outside the CWC; at
//!   0.1 (~50 % feasible) the point mass's boundary mode covers 4.3 % of its exact set at the
//!   CI experiment's settings (the feasible sampler: 99.9 %).
//!
//! Every input has its own random stream: `ChaCha8` seeded with a hash of `(seed, step, state
//! index)`, stream = the input chunk's index, so the result does not depend on the number of
//! threads (work units are `(state, input chunk)` pairs, collected in order).
//!
//! # Cost (the paper-sized Draco segment, issue 27)
//!
//! Per propagation: the draw and its pull onto `P`, the next state and the output, written in
//! place into the unit's slot of the step's set (one buffer per run, reused across steps; the
//! slots of infeasible draws are closed up afterwards, in unit order). Per step, serially: the
//! boundary's centroid, per-cell farthest points and 2-D concave hull (`hull::boundary`; the
//! points' grid cells are computed in parallel), beside which the support, interior and
//! target states are found (the support scan in parallel blocks, merged so that the first
//! maximum is the serial one). Every parallel part returns what the serial code returned, so
//! the sets are the same on any number of threads, and the same, bit for bit, as before these
//! changes.
//!
//! # Modes
//!
//! - **Full** (eq. 31): every state reached at step `k` is propagated with `N_u` inputs. The
//!   count grows as `N_u^k`. Before each step, the worst-case memory of the step (every
//!   propagation feasible; counted as a new state held twice, as when the parallel work was
//!   gathered by copying (it is now written in place, once: the bound has a margin and stops
//!   where it did), and its output recorded: `2 (8 (n_x + n_y) + 12) + 8 n_y + 5` bytes, plus
//!   what is stored) is estimated; over `memory_budget_mib`, the run stops with [`ReachStatus::MemoryBudget`],
//!   recording the last step completed and the bytes the next one would need. Nothing is
//!   allocated past the budget.
//! - **Boundary** (Algorithm 1, eq. 32): only the states whose outputs lie on the boundary of
//!   the output set are propagated. Both rules start from an occupancy grid of
//!   `boundary_grid` cells across the set, and take in each boundary cell (an occupied cell
//!   with an empty neighbour) the state whose output is farthest from the set's centroid. In
//!   2-D the boundary states are the vertices of the concave hull (`geo`'s `ConcaveHull`, with
//!   `concavity` a setting) of those representatives; in 3-D (or any `n_y != 2`) the
//!   representatives themselves (a voxel-boundary rule; [`hull::boundary`]). The grid bounds
//!   `N_b` by its boundary cells (about `4 boundary_grid` in 2-D) whatever the number of
//!   states: without it, a concave hull of a dense set has most of the boundary layer as
//!   vertices, and both `N_b` and the hull's cost grow with `N_u`.
//!   **Support states** (issue 27; a departure from Algorithm 1, chosen): besides the
//!   boundary states, each step propagates, for each of `support_directions` evenly spread
//!   output directions `d` (default 16; 0: Algorithm 1 alone), the newest step's state that
//!   maximises `d . y`: the support points of the step's own set `R_y(t_k)`. The boundary rule
//!   keeps the cumulative set's outline, whose states are mostly of earlier steps, and one
//!   representative per grid cell; the per-step extremes then fall behind as the horizon grows
//!   (the main job's first segment, against the NLP inner bound of [`inner_bound`]: worst
//!   direction 0.820 at step 15 without them, 0.999 with them, seed 0). At most
//!   `support_directions` more states per step. Step 30 of that segment needs the interior
//!   states as well (below).
//!   **Interior states** (issue 27, chosen; `interior_states`, default 0): Algorithm 1 assumes
//!   that the boundary of `R_y(t_{k+1})` comes from the states on the boundary of `R_y(t_k)`.
//!   For a second-order system it does not: a state inside the output set, moving slowly, can
//!   outlast the boundary's fast ones, which run into joint limits that no admissible input can
//!   stop in one step. On the main job's first segment, from step ~15, up to 59 % of the
//!   propagations came from such dead states, and the newest step's set shrank and drifted
//!   (worst-direction coverage of step 30 against the replayed NLP bound of [`inner_bound`]:
//!   0.265, seed 0; -0.72 to 0.79 over seeds 0-3 with the dead-state rule below). With `interior_states: n`, each step also
//!   propagates `n` newest-step states drawn uniformly at random (the lowest hashes of their
//!   lineage identities, so the draw does not depend on the threads); with 4000, step 30's
//!   worst direction is 0.93-0.97 over seeds 0-3, at about 6x the stage's time
//!   (`experiments/draco_fig5b.yaml`, `docs/src/results/fig5b.md`). The main job keeps 0
//!   (its stage's time; its waypoint cells are all reached without them).
//!   **Dead states** (issue 27): with the feasible sampler, a state whose admissible set is
//!   empty draws no input (the Gaussian sampler cannot know, and counts its draws
//!   infeasible), and with `max_propagations_per_step` the step's budget is shared by the
//!   states that have inputs; `StepStats::dead_states` counts them.
//!   **Target states** (issue 27, chosen): with a target cell (the sequential analysis), each
//!   step also propagates the `TARGET_STATES` (16) newest-step states nearest the cell's
//!   centre. A cell inside the set is otherwise crossed by the outline between two steps
//!   without a propagated state landing in it, and the hand-over needs a real state in the
//!   cell: the main job with the feasible sampler left its segment 5 unreached that way (the
//!   Gaussian, whose set grows slowly, did not), and reaches all 12 with them.
//!   [`BoundarySet::Cumulative`] (default) takes the boundary of the
//!   cumulative set as Algorithm 1 does: the candidates are the previous cumulative boundary
//!   states plus the new ones (for a convex hull this is exactly the hull of the union; for a
//!   concave hull it is an approximation that keeps the cost linear in the steps). A state
//!   keeps the time step it was reached at, so a boundary state of an earlier step that is
//!   propagated again lands at *its* next step (Algorithm 1 mixes them; the union of eq. 29 is
//!   the same either way). [`BoundarySet::Step`] uses each step's set alone.
//! - **RandUP** (epsilon-RandUP, Lew, Janson, Bonalli and Pavone, L4DC 2022): `N` particles
//!   (`inputs_per_state`), each propagated with its own random input sequence (an infeasible
//!   input is redrawn up to `randup_retries` times, then the particle dies); the estimate of
//!   each step's output set is the convex hull of the particles' outputs padded by
//!   `randup_epsilon`. With the same propagation budget per step it needs no boundary
//!   extraction, and it carries finite-sample outer-approximation guarantees, **but** it is a
//!   convex over-approximation: a non-convex reachable set (a reachable annulus, a set cut by
//!   a joint limit or the CWC) is filled in, so a waypoint cell inside the hull but outside the
//!   true set counts as "reachable" (false positives in the waypoint queries). The sequential
//!   analysis therefore hands over only real reached states (see below), never hull points.
//!
//! # Queries
//!
//! `R_y` over `[t_0, t_f]` is the union of its steps (eq. 29; compact and connected by
//! Corollaries 1-2). A target output is reached at step `k` when it lies inside the hull of the
//! step's outputs, or within `tolerance` of one of them ([`ReachResult::reached_at`]; the
//! cumulative version takes the hull of every output). **Sequential reachability**
//! (Section 6.5, [`sequential`]): for each pair of consecutive waypoint cells, propagate from the
//! states whose outputs reached the previous cell (at most `max_start_states`, those nearest its
//! centre), and report whether and at which step a reached output enters the next cell (half
//! size `eps_y`, inflated by `tolerance`). A hull point alone gives no state to continue from, so
//! the hand-over uses reached outputs.

pub mod hull;
pub mod inner_bound;
pub mod sampler;
mod settings;
pub mod step;

pub use hull::OutputHull;
pub use settings::{
    BoundarySet, Handover, InputMean, InputSampler, Mode, ReachabilitySettings, SettingsError,
};

use std::time::Instant;

/// With a target cell: the newest step's states nearest its centre propagated each step.
const TARGET_STATES: usize = 16;
/// Candidates per parallel block of the support states' scan.
const SUPPORT_BLOCK: usize = 8192;
/// Salt of the identity hash that draws the interior states.
const INTERIOR_SALT: u64 = 0x1a7e_5107_57a7_e5ed;

use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use robots::dynamics::OriginChain;
use robots::{Contact, Data, Model};

use crate::srs::OutputMap;
use sampler::{FeasibleInputs, SamplerBuilder};
use step::{MapBuilder, StateMap};

/// The system: model, planned contacts (possibly none) and output map `f_y`.
#[derive(Debug, Clone)]
pub struct ReachProblem<'a> {
    pub model: &'a Model,
    pub contacts: &'a [Contact],
    pub output: OutputMap,
}

/// Misuse (never an infeasible propagation: that is a status or a count).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReachError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error("invalid problem: {0}")]
    Problem(String),
}

/// How a propagation ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ReachStatus {
    /// Every step was computed (or the target was reached, see [`ReachResult::target_step`]).
    Completed,
    /// The next step would exceed the memory budget: `step` is the last step completed and
    /// `bytes_needed` the worst-case memory (stored plus the next step) it would have needed.
    MemoryBudget { step: usize, bytes_needed: u64 },
    /// No propagation of step `step` was feasible (no state to continue from).
    Exhausted { step: usize },
}

impl ReachStatus {
    pub fn name(&self) -> &'static str {
        match self {
            ReachStatus::Completed => "completed",
            ReachStatus::MemoryBudget { .. } => "memory_budget",
            ReachStatus::Exhausted { .. } => "exhausted",
        }
    }
}

/// Counters of one step (`iteration` = the step computed, 1-based).
#[derive(Debug, Clone, PartialEq)]
pub struct StepStats {
    pub iteration: usize,
    /// States propagated (the boundary states of the previous step in boundary mode).
    pub propagated_from: usize,
    pub inputs_per_state: usize,
    pub propagations: u64,
    /// Infeasible propagations (the checks failed, or no state map).
    pub infeasible: u64,
    /// Propagated states with no admissible input (feasible sampler: they draw none, and the
    /// step's other states share their inputs; module docs).
    pub dead_states: usize,
    /// New states reached.
    pub reached: usize,
    /// Boundary states selected for the next step (0 in full mode, the hull's vertices in
    /// RandUP mode).
    pub boundary_states: usize,
    pub seconds: f64,
    /// Bytes of stored states and outputs after the step.
    pub bytes: u64,
}

/// One recorded transition, for independent checks.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub x: DVector<f64>,
    pub u: DVector<f64>,
    pub wrench: DVector<f64>,
    pub next: DVector<f64>,
}

/// The reached outputs (all steps, the start states as step 0), flat.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Reached {
    pub ny: usize,
    pub outputs: Vec<f64>,
    /// The time step of each output.
    pub step: Vec<u32>,
    /// Whether the state was selected as a boundary state (boundary mode) or is a vertex of
    /// the step's hull (RandUP).
    pub boundary: Vec<bool>,
}

impl Reached {
    pub fn len(&self) -> usize {
        self.step.len()
    }
    pub fn is_empty(&self) -> bool {
        self.step.is_empty()
    }
    pub fn output(&self, i: usize) -> &[f64] {
        &self.outputs[i * self.ny..(i + 1) * self.ny]
    }
    /// The outputs of time step `k`.
    pub fn of_step(&self, k: usize) -> Vec<&[f64]> {
        (0..self.len())
            .filter(|&i| self.step[i] as usize == k)
            .map(|i| self.output(i))
            .collect()
    }
}

/// States with their outputs and time steps, flat.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateSet {
    pub nx: usize,
    pub ny: usize,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub step: Vec<u32>,
    /// Lineage identities (a hash of the parent's identity, the step and the input index):
    /// the random inputs of a state are drawn from a stream keyed by its identity, so the same
    /// state gets the same inputs in every mode and on any number of threads.
    pub id: Vec<u64>,
}

impl StateSet {
    pub fn new(nx: usize, ny: usize) -> Self {
        Self {
            nx,
            ny,
            ..Self::default()
        }
    }
    fn with_capacity(nx: usize, ny: usize, n: usize) -> Self {
        Self {
            nx,
            ny,
            x: Vec::with_capacity(n * nx),
            y: Vec::with_capacity(n * ny),
            step: Vec::with_capacity(n),
            id: Vec::with_capacity(n),
        }
    }
    /// Room for `n` states, their values left as they are (a buffer of an earlier step,
    /// reused: only its growth is zeroed; every slot is written before it is read).
    fn resize_for(&mut self, nx: usize, ny: usize, n: usize) {
        (self.nx, self.ny) = (nx, ny);
        self.x.resize(n * nx, 0.0);
        self.y.resize(n * ny, 0.0);
        self.step.resize(n, 0);
        self.id.resize(n, 0);
    }
    /// The set cut into consecutive slots, one per unit, of its `room` states.
    fn slots(&mut self, units: &[Unit]) -> Vec<Slot<'_>> {
        let (nx, ny) = (self.nx, self.ny);
        let (mut x, mut y) = (self.x.as_mut_slice(), self.y.as_mut_slice());
        let (mut step, mut id) = (self.step.as_mut_slice(), self.id.as_mut_slice());
        let mut slots = Vec::with_capacity(units.len());
        for &unit in units {
            let n = unit.room;
            let (xs, xr) = std::mem::take(&mut x).split_at_mut(n * nx);
            let (ys, yr) = std::mem::take(&mut y).split_at_mut(n * ny);
            let (ss, sr) = std::mem::take(&mut step).split_at_mut(n);
            let (is, ir) = std::mem::take(&mut id).split_at_mut(n);
            (x, y, step, id) = (xr, yr, sr, ir);
            slots.push(Slot {
                unit,
                x: xs,
                y: ys,
                step: ss,
                id: is,
            });
        }
        slots
    }
    pub fn len(&self) -> usize {
        self.step.len()
    }
    pub fn is_empty(&self) -> bool {
        self.step.is_empty()
    }
    pub fn state(&self, i: usize) -> &[f64] {
        &self.x[i * self.nx..(i + 1) * self.nx]
    }
    pub fn output(&self, i: usize) -> &[f64] {
        &self.y[i * self.ny..(i + 1) * self.ny]
    }
    pub fn push(&mut self, x: &[f64], y: &[f64], step: u32, id: u64) {
        self.x.extend_from_slice(x);
        self.y.extend_from_slice(y);
        self.step.push(step);
        self.id.push(id);
    }
    fn select(&self, idx: &[usize]) -> StateSet {
        let mut s = StateSet::new(self.nx, self.ny);
        for &i in idx {
            s.push(self.state(i), self.output(i), self.step[i], self.id[i]);
        }
        s
    }
    fn bytes(&self) -> u64 {
        (8 * (self.x.len() + self.y.len()) + 12 * self.step.len()) as u64
    }
}

/// A waypoint cell: centre and half size (per axis), for [`propagate`]'s early stop.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetCell {
    pub centre: Vec<f64>,
    pub half_size: f64,
}

impl TargetCell {
    pub fn contains(&self, y: &[f64], tol: f64) -> bool {
        y.iter()
            .zip(&self.centre)
            .all(|(a, c)| (a - c).abs() <= self.half_size + tol)
    }
}

/// The result of one propagation.
#[derive(Debug, Clone)]
pub struct ReachResult {
    pub status: ReachStatus,
    pub mode: Mode,
    pub dt: f64,
    pub stats: Vec<StepStats>,
    pub reached: Reached,
    pub audit: Vec<Transition>,
    pub input_mean: DVector<f64>,
    pub input_std: DVector<f64>,
    /// With a target: the first step at which a reached output entered the cell.
    pub target_step: Option<usize>,
    /// With a target: the states whose outputs are in the cell at `target_step`.
    pub target_states: StateSet,
    /// The largest stored memory, bytes.
    pub peak_bytes: u64,
    hull_settings: (f64, usize, f64),
}

impl ReachResult {
    /// The last time step with reached states.
    pub fn last_step(&self) -> usize {
        self.reached.step.iter().copied().max().unwrap_or(0) as usize
    }

    /// The hull of step `k`'s outputs (`None`: of every output, the cumulative set): the
    /// concave hull / voxel boundary in full and boundary modes, the padded convex hull in
    /// RandUP mode.
    pub fn hull(&self, k: Option<usize>) -> OutputHull {
        let pts: Vec<&[f64]> = match k {
            Some(k) => self.reached.of_step(k),
            None => (0..self.reached.len())
                .map(|i| self.reached.output(i))
                .collect(),
        };
        let (concavity, grid, eps) = self.hull_settings;
        match self.mode {
            Mode::Randup => hull::padded_convex_hull(&pts, eps).1,
            _ => hull::boundary(&pts, concavity, grid).1,
        }
    }

    /// The first step at which `y` is inside the step's hull or within `tol` of one of its
    /// outputs.
    pub fn reached_at(&self, y: &[f64], tol: f64) -> Option<usize> {
        (0..=self.last_step()).find(|&k| {
            let pts = self.reached.of_step(k);
            pts.iter().any(|p| dist(p, y) <= tol) || self.hull(Some(k)).contains(y, tol)
        })
    }
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, z)| (x - z).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// splitmix64 finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of the random inputs of the state `id` at step `step`.
fn stream_seed(seed: u64, step: usize, id: u64) -> u64 {
    mix(mix(mix(seed ^ 0x5eed_0f4e_ac4e) ^ step as u64) ^ id)
}

/// The identity of the child of `parent` by input `input` at step `step`.
fn child_id(parent: u64, step: usize, input: usize) -> u64 {
    mix(parent ^ mix(((step as u64) << 40) ^ (input as u64 + 1)))
}

fn check_problem(p: &ReachProblem, settings: &ReachabilitySettings) -> Result<(), ReachError> {
    let m = p.model;
    let bad = |s: String| Err(ReachError::Problem(s));
    if m.nq() != m.nv() {
        return bad(format!("nq = {} differs from nv = {}", m.nq(), m.nv()));
    }
    if m.nu() == 0 {
        return bad("the robot has no actuated joint".into());
    }
    let nu = m.nu();
    if let InputMean::Values(v) = &settings.input_mean {
        if v.len() != nu {
            return bad(format!(
                "input_mean has {} values, expected n_u = {nu}",
                v.len()
            ));
        }
    }
    if let Some(s) = &settings.input_std {
        if s.len() != nu {
            return bad(format!(
                "input_std has {} values, expected n_u = {nu}",
                s.len()
            ));
        }
    }
    if p.output.dim() == 0 {
        return bad("the output map has no axes".into());
    }
    Ok(())
}

/// `(mu_u, std_u)` of the inputs for a segment starting at `x0`.
pub fn input_moments(
    problem: &ReachProblem,
    settings: &ReachabilitySettings,
    x0: &DVector<f64>,
) -> (DVector<f64>, DVector<f64>) {
    let m = problem.model;
    let nu = m.nu();
    let effort = m.effort_limits();
    let mean = match &settings.input_mean {
        InputMean::Zero => DVector::zeros(nu),
        InputMean::Values(v) => DVector::from_column_slice(v),
        InputMean::Hold => {
            let nq = m.nq();
            let q = x0.rows(0, nq).into_owned();
            let qd = x0.rows(nq, m.nv()).into_owned();
            crate::trajopt::wrench_split(m, problem.contacts, &q, &qd, false).u
        }
    };
    let std = match &settings.input_std {
        Some(s) => DVector::from_column_slice(s),
        None => effort.map(|e| settings.input_std_fraction * e),
    };
    (mean, std)
}

/// What one unit of work (inputs `[a, b)` of frontier state `j`) returns; its new states are
/// written in place ([`Slot`]).
struct UnitOut {
    /// New states written at the start of the unit's slot.
    written: usize,
    infeasible: u64,
    audit: Option<Transition>,
}

/// Inputs `[c chunk_size, c chunk_size + count)` of frontier state `state` (chunk `c`), and
/// the room for their new states: one per input (every input feasible), none for a state
/// that cannot draw (no map, or the feasible sampler's empty `P`).
#[derive(Debug, Clone, Copy)]
struct Unit {
    state: usize,
    chunk: usize,
    count: usize,
    room: usize,
}

/// One unit's place in the step's new states (its `room`); the unit fills it from the
/// start, and [`compact`] closes the gaps.
struct Slot<'a> {
    unit: Unit,
    x: &'a mut [f64],
    y: &'a mut [f64],
    step: &'a mut [u32],
    id: &'a mut [u64],
}

/// Per-worker scratch of the propagation.
struct Scratch {
    data: Data<f64>,
    u: Vec<f64>,
    q: DVector<f64>,
}

/// `f_y(q)` per propagation: a frame position from the frame's [`OriginChain`] (its
/// supporting chain, without the joints that move no origin), the others by
/// [`OutputMap::eval`].
enum OutputEval<'a> {
    Origin {
        chain: OriginChain,
        axes: &'a [usize],
    },
    Map(&'a OutputMap),
}

impl<'a> OutputEval<'a> {
    fn new(m: &Model, output: &'a OutputMap) -> Self {
        match output {
            OutputMap::FramePosition { frame, axes } => OutputEval::Origin {
                chain: OriginChain::new(m, *frame),
                axes,
            },
            OutputMap::Com { .. } => OutputEval::Map(output),
        }
    }

    /// `f_y(q)` into `y`; `q_buf` is scratch for the maps that need `q` as a vector.
    #[inline]
    fn eval_into(
        &self,
        m: &Model,
        data: &mut Data<f64>,
        q: &[f64],
        q_buf: &mut DVector<f64>,
        y: &mut [f64],
    ) {
        match self {
            OutputEval::Origin { chain, axes } => {
                let p = chain.origin(m, data, q);
                for (yi, &a) in y.iter_mut().zip(axes.iter()) {
                    *yi = p[a];
                }
            }
            OutputEval::Map(output) => {
                q_buf.copy_from_slice(q);
                y.copy_from_slice(output.eval(m, data, q_buf).as_slice());
            }
        }
    }
}

/// What a frontier state's inputs are drawn from: its map, and with the feasible sampler its
/// centre and extremes (`None`: no input is feasible).
struct StateInputs {
    map: StateMap,
    feasible: Option<FeasibleInputs>,
}

/// How one unit draws its inputs.
struct Draw<'a> {
    sampler: InputSampler,
    retries: usize,
    mean: &'a DVector<f64>,
    std: &'a DVector<f64>,
    effort: &'a DVector<f64>,
}

impl Draw<'_> {
    /// Input `input` into `u`; `false`: drawn but infeasible. `extreme_index`: the index of
    /// the first input for the feasible sampler's extremes (the particle's index in RandUP
    /// mode, 0 otherwise) and the rotation of the extremes (see [`FeasibleInputs::draw`]).
    fn input<R: Rng>(
        &self,
        state: &StateInputs,
        input: usize,
        extreme_index: (usize, usize),
        rng: &mut R,
        u: &mut [f64],
    ) -> bool {
        match (self.sampler, &state.feasible) {
            (InputSampler::Gaussian, _) => {
                for (k, uk) in u.iter_mut().enumerate() {
                    let n: f64 = rng.sample(StandardNormal);
                    *uk = (self.mean[k] + self.std[k] * n).clamp(-self.effort[k], self.effort[k]);
                }
                state.map.admissible(u)
            }
            (InputSampler::Feasible, Some(f)) => {
                let (first, offset) = extreme_index;
                f.draw(first + input, offset, self.effort, rng, u)
            }
            (InputSampler::Feasible, None) => false,
        }
    }
}

/// The shared inputs of a step's units.
struct UnitContext<'a> {
    problem: &'a ReachProblem<'a>,
    output: OutputEval<'a>,
    draw: Draw<'a>,
    dt: f64,
    want_audit: bool,
}

/// Draws the unit's inputs (`chunk` = (chunk index, index of its first input, inputs in
/// it)) from `state` and writes each feasible input's next state, output, step and
/// identity into `slot`, in input order.
#[allow(clippy::too_many_arguments)]
fn run_unit(
    cx: &UnitContext,
    state: &StateInputs,
    sc: &mut Scratch,
    rng_seed: u64,
    parent: (u64, usize),
    chunk: (usize, usize, usize),
    extreme_index: (usize, usize),
    next_step: u32,
    slot: &mut Slot,
) -> UnitOut {
    let m = cx.problem.model;
    let nv = m.nv();
    let (nx, ny) = (2 * nv, cx.problem.output.dim());
    let map = &state.map;
    let (chunk, first_input, count) = chunk;
    let mut out = UnitOut {
        written: 0,
        infeasible: 0,
        audit: None,
    };
    let (parent_id, step) = parent;
    let mut rng = ChaCha8Rng::seed_from_u64(rng_seed);
    rng.set_stream(chunk as u64);
    for i in 0..count {
        let input = first_input + i;
        for _attempt in 0..=cx.draw.retries {
            if !cx
                .draw
                .input(state, input, extreme_index, &mut rng, &mut sc.u)
            {
                out.infeasible += 1;
                continue;
            }
            let k = out.written;
            let x = &mut slot.x[k * nx..(k + 1) * nx];
            let (q, qd) = x.split_at_mut(nv);
            map.next_state(&sc.u, cx.dt, q, qd);
            let y = &mut slot.y[k * ny..(k + 1) * ny];
            cx.output.eval_into(m, &mut sc.data, q, &mut sc.q, y);
            slot.step[k] = next_step;
            slot.id[k] = child_id(parent_id, step, input);
            out.written += 1;
            if cx.want_audit && out.audit.is_none() {
                let mut x0 = DVector::zeros(nx);
                x0.rows_mut(0, nv).copy_from(&map.q);
                x0.rows_mut(nv, nv).copy_from(&map.qd);
                out.audit = Some(Transition {
                    x: x0,
                    u: DVector::from_column_slice(&sc.u),
                    wrench: map.wrench(&sc.u),
                    next: DVector::from_column_slice(x),
                });
            }
            break;
        }
    }
    out
}

/// The start states with their outputs, at step 0.
fn start_set(problem: &ReachProblem, starts: &[DVector<f64>]) -> StateSet {
    let m = problem.model;
    let mut data = Data::<f64>::new(m);
    let mut current = StateSet::new(2 * m.nv(), problem.output.dim());
    for x0 in starts {
        let q = x0.rows(0, m.nq()).into_owned();
        let y = problem.output.eval(m, &mut data, &q);
        let id = mix(current.len() as u64 + 1);
        current.push(x0.as_slice(), y.as_slice(), 0, id);
    }
    current
}

/// Records the outputs of `set`: all the boundary ones, and at most `cap` in all when it is
/// set (`keep_outputs_per_step`), evenly strided.
fn record_outputs(set: &StateSet, mask: &[bool], cap: usize, reached: &mut Reached) {
    let n = set.len();
    let stride = if cap > 0 && n > cap {
        n.div_ceil(cap)
    } else {
        1
    };
    for (i, &on_boundary) in mask.iter().enumerate().take(n) {
        if on_boundary || i % stride == 0 {
            reached.outputs.extend_from_slice(set.output(i));
            reached.step.push(set.step[i]);
            reached.boundary.push(on_boundary);
        }
    }
}

/// The worst case of a step of `propagations`: every one feasible. A new state is counted
/// twice (`8 (n_x + n_y) + 12` bytes each time; it is written once, in place, since issue 27's
/// speed-up, and the margin is kept so that the budget stops where it did), and its output is
/// recorded (`8 n_y + 5`).
fn step_bytes(propagations: usize, nx: usize, ny: usize) -> u64 {
    let per_new = 2 * (8 * (nx + ny) as u64 + 12) + 8 * ny as u64 + 5;
    propagations as u64 * per_new
}

/// The bytes the recorded outputs hold.
fn reached_bytes(r: &Reached) -> u64 {
    (8 * r.outputs.len() + 5 * r.step.len()) as u64
}

/// The states of `set` whose outputs are in the target cell, if any.
fn in_target(t: &TargetCell, set: &StateSet, tol: f64) -> Option<StateSet> {
    let idx: Vec<usize> = (0..set.len())
        .filter(|&i| t.contains(set.output(i), tol))
        .collect();
    (!idx.is_empty()).then(|| set.select(&idx))
}

/// RandUP's `n` particles, particle `i` starting at start state `i mod (number of starts)`.
fn randup_particles(current: &StateSet, n: usize) -> StateSet {
    let mut particles = StateSet::new(current.nx, current.ny);
    for i in 0..n {
        let j = i % current.len();
        particles.push(
            current.state(j),
            current.output(j),
            0,
            mix(current.id[j] ^ mix(i as u64 + 1)),
        );
    }
    particles
}

/// The inputs drawn per frontier state of `n`: one per particle in RandUP, capped by
/// `max_propagations_per_step` in boundary mode.
fn inputs_per_state(s: &ReachabilitySettings, n: usize) -> usize {
    match s.mode {
        Mode::Randup => 1,
        Mode::Boundary if s.max_propagations_per_step > 0 => s
            .inputs_per_state
            .min((s.max_propagations_per_step / n.max(1)).max(1)),
        _ => s.inputs_per_state,
    }
}

/// The input distribution's moments and the torque limits.
struct Inputs<'a> {
    mean: &'a DVector<f64>,
    std: &'a DVector<f64>,
    effort: &'a DVector<f64>,
}

/// One map per frontier state (factorised once), and the feasible sampler's centre and
/// extremes; `None` where the map cannot be built.
fn state_inputs(
    problem: &ReachProblem,
    s: &ReachabilitySettings,
    inputs: &Inputs,
    frontier: &StateSet,
) -> Vec<Option<StateInputs>> {
    let m = problem.model;
    let baumgarte = (s.baumgarte_omega, s.baumgarte_zeta);
    (0..frontier.len())
        .into_par_iter()
        .map_init(
            || {
                (
                    MapBuilder::new(m, problem.contacts, s.dt, baumgarte, s.constraint_tolerance),
                    SamplerBuilder::new(inputs.effort, problem.output.dim(), s.extreme_directions),
                    Data::<f64>::new(m),
                )
            },
            |(b, sb, data), j| {
                let map = b
                    .build(&DVector::from_column_slice(frontier.state(j)))
                    .ok()?;
                // A RandUP particle draws input `j` of its state (`Draw::extreme_index`):
                // only the first `extreme_directions` particles draw an extreme.
                let with_extremes = s.mode != Mode::Randup || j < s.extreme_directions;
                let feasible = match s.input_sampler {
                    InputSampler::Feasible => sb.build(
                        &map,
                        m,
                        &problem.output,
                        data,
                        inputs.mean,
                        s.dt,
                        with_extremes,
                    ),
                    InputSampler::Gaussian => None,
                };
                Some(StateInputs { map, feasible })
            },
        )
        .collect()
}

/// Whether a frontier state has admissible inputs to draw (its map, and with the feasible
/// sampler a non-empty `P`).
fn has_inputs(state: &Option<StateInputs>) -> bool {
    state.as_ref().is_some_and(|st| st.feasible.is_some())
}

/// Step `it` of the run seeded `seed`: `per_state` inputs from every frontier state (its
/// inputs' source in `states`), in
/// units of `chunk_size` inputs, each unit on its own random stream. Each unit writes its new
/// states in place, into its own slot of the step's set (no copy to gather them), held in
/// `buffer` (an earlier step's, reused); returns the new states in unit order, the
/// infeasible count and the units' audits in unit order.
fn propagate_frontier(
    problem: &ReachProblem,
    s: &ReachabilitySettings,
    inputs: &Inputs,
    (frontier, states): (&StateSet, &[Option<StateInputs>]),
    per_state: usize,
    (seed, it): (u64, usize),
    buffer: StateSet,
) -> (StateSet, u64, Vec<Transition>) {
    let m = problem.model;
    let (nv, nu, ny) = (m.nv(), m.nu(), problem.output.dim());
    let nx = 2 * nv;
    let chunks = per_state.div_ceil(s.chunk_size);
    // The feasible sampler knows a dead state (no map, or an empty `P`): it draws nothing.
    // The Gaussian sampler draws, and counts every draw infeasible.
    let gaussian = s.input_sampler == InputSampler::Gaussian;
    let state = |j: usize| {
        states[j]
            .as_ref()
            .filter(|st| gaussian || st.feasible.is_some())
    };
    let units: Vec<Unit> = (0..frontier.len())
        .flat_map(move |j| {
            let draws = state(j).is_some();
            (0..chunks).map(move |c| {
                let count = (per_state - c * s.chunk_size).min(s.chunk_size);
                Unit {
                    state: j,
                    chunk: c,
                    count,
                    room: if draws { count } else { 0 },
                }
            })
        })
        .filter(|u| gaussian || u.room > 0)
        .collect();
    let mut next = buffer;
    next.resize_for(nx, ny, units.iter().map(|u| u.room).sum());
    let slots = next.slots(&units);
    let cx = UnitContext {
        problem,
        output: OutputEval::new(m, &problem.output),
        draw: Draw {
            sampler: s.input_sampler,
            retries: if s.mode == Mode::Randup {
                s.randup_retries
            } else {
                0
            },
            mean: inputs.mean,
            std: inputs.std,
            effort: inputs.effort,
        },
        dt: s.dt,
        want_audit: s.audit_per_step > 0,
    };
    let outs: Vec<UnitOut> = slots
        .into_par_iter()
        .map_init(
            || Scratch {
                data: Data::new(m),
                u: vec![0.0; nu],
                q: DVector::zeros(nv),
            },
            |sc, mut slot| {
                let Unit {
                    state: j,
                    chunk: c,
                    count,
                    ..
                } = slot.unit;
                let Some(state) = state(j) else {
                    return UnitOut {
                        written: 0,
                        infeasible: count as u64,
                        audit: None,
                    };
                };
                let id = frontier.id[j];
                let extreme_index = if s.mode == Mode::Randup {
                    (j, 0)
                } else {
                    (0, (id % s.extreme_directions.max(1) as u64) as usize)
                };
                run_unit(
                    &cx,
                    state,
                    sc,
                    stream_seed(seed, it, id),
                    (id, it),
                    (c, c * s.chunk_size, count),
                    extreme_index,
                    frontier.step[j] + 1,
                    &mut slot,
                )
            },
        )
        .collect();
    let infeasible = outs.iter().map(|o| o.infeasible).sum();
    compact(&mut next, &units, &outs);
    let audits = outs.into_iter().filter_map(|o| o.audit).collect();
    (next, infeasible, audits)
}

/// Closes the gaps that infeasible inputs left in the units' slots of `next` (unit `i` wrote
/// `outs[i].written` of its `units[i].room` states), keeping the unit order; nothing moves
/// when every input was feasible (the feasible sampler's case).
fn compact(next: &mut StateSet, units: &[Unit], outs: &[UnitOut]) {
    let (nx, ny) = (next.nx, next.ny);
    let (mut from, mut to) = (0, 0);
    for (u, o) in units.iter().zip(outs) {
        if from != to {
            next.x
                .copy_within(from * nx..(from + o.written) * nx, to * nx);
            next.y
                .copy_within(from * ny..(from + o.written) * ny, to * ny);
            next.step.copy_within(from..from + o.written, to);
            next.id.copy_within(from..from + o.written, to);
        }
        from += u.room;
        to += o.written;
    }
    next.x.truncate(to * nx);
    next.y.truncate(to * ny);
    next.step.truncate(to);
    next.id.truncate(to);
}

/// Propagates the reachable set from `starts` (eqs. 30-31, Algorithm 1, or RandUP: see the
/// module docs) on the current rayon pool. With a `target`, stops at the first step whose
/// reached outputs enter the cell when `stop_at_target` is set.
pub fn propagate(
    problem: &ReachProblem,
    starts: &[DVector<f64>],
    settings: &ReachabilitySettings,
    seed: u64,
    target: Option<&TargetCell>,
) -> Result<ReachResult, ReachError> {
    settings.validate()?;
    check_problem(problem, settings)?;
    let m = problem.model;
    let (nx, ny) = (2 * m.nv(), problem.output.dim());
    if starts.is_empty() || starts.iter().any(|x| x.len() != nx) {
        return Err(ReachError::Problem(format!(
            "need at least one start state of length {nx}"
        )));
    }
    let (mean, std) = input_moments(problem, settings, &starts[0]);
    let effort = m.effort_limits();
    let budget = (settings.memory_budget_mib * 1024.0 * 1024.0) as u64;
    let s = settings;
    let inputs = Inputs {
        mean: &mean,
        std: &std,
        effort: &effort,
    };
    let current = start_set(problem, starts);
    let mut reached = Reached {
        ny,
        ..Reached::default()
    };

    // Candidates of the cumulative boundary (with their indices in `reached`).
    let mut cumulative = StateSet::new(nx, ny);
    // The buffer of the next step's new states: the last step's, reused.
    let mut spare = StateSet::new(nx, ny);
    let mut stats = Vec::new();
    let mut audit = Vec::new();
    let mut status = ReachStatus::Completed;
    let mut peak_bytes = 0;
    let in_start = target.and_then(|t| in_target(t, &current, s.tolerance));
    let mut target_step = in_start.as_ref().map(|_| 0);
    let mut target_states = in_start.unwrap_or_else(|| StateSet::new(nx, ny));

    // The states to propagate at the first step.
    let t_sel = Instant::now();
    let (mut frontier, mask, _) = select(s, &current, &mut cumulative, target);
    let mut select_seconds = t_sel.elapsed().as_secs_f64();
    record_outputs(&current, &mask, s.keep_outputs_per_step, &mut reached);
    if s.mode == Mode::Randup {
        frontier = randup_particles(&current, s.inputs_per_state);
    }
    peak_bytes = peak_bytes.max(reached_bytes(&reached) + current.bytes());

    for it in 1..=s.steps {
        if target_step.is_some() && s.stop_at_target {
            break;
        }
        let t0 = Instant::now();
        let n = frontier.len();
        let per_state = inputs_per_state(s, n);
        let new_bytes = step_bytes(n * per_state, nx, ny);
        let stored = reached_bytes(&reached) + frontier.bytes() + cumulative.bytes();
        if stored + new_bytes > budget {
            status = ReachStatus::MemoryBudget {
                step: it - 1,
                bytes_needed: stored + new_bytes,
            };
            break;
        }
        let states = state_inputs(problem, s, &inputs, &frontier);
        let dead_states = if s.input_sampler == InputSampler::Feasible {
            states.iter().filter(|st| !has_inputs(st)).count()
        } else {
            0
        };
        let per_state = inputs_per_state(s, n - dead_states);
        let (next, infeasible, audits) = propagate_frontier(
            problem,
            s,
            &inputs,
            (&frontier, &states),
            per_state,
            (seed, it),
            std::mem::take(&mut spare),
        );
        let room = (s.audit_per_step * it).saturating_sub(audit.len());
        audit.extend(audits.into_iter().take(room));
        // RandUP counts its redrawn inputs too.
        let propagations = if s.mode == Mode::Randup {
            next.len() as u64 + infeasible
        } else {
            ((n - dead_states) * per_state) as u64
        };
        if next.is_empty() {
            stats.push(StepStats {
                iteration: it,
                propagated_from: n,
                inputs_per_state: per_state,
                propagations,
                infeasible,
                dead_states,
                reached: 0,
                boundary_states: 0,
                seconds: t0.elapsed().as_secs_f64() + select_seconds,
                bytes: stored,
            });
            status = ReachStatus::Exhausted { step: it };
            break;
        }
        if let (Some(t), None) = (target, target_step) {
            if let Some(found) = in_target(t, &next, s.tolerance) {
                target_states = found;
                target_step = Some(it);
            }
        }
        let t_sel = Instant::now();
        let (f, mask, boundary_states) = select(s, &next, &mut cumulative, target);
        frontier = f;
        select_seconds = t_sel.elapsed().as_secs_f64();
        record_outputs(&next, &mask, s.keep_outputs_per_step, &mut reached);
        let bytes = reached_bytes(&reached) + frontier.bytes() + cumulative.bytes();
        peak_bytes = peak_bytes.max(bytes + next.bytes());
        stats.push(StepStats {
            iteration: it,
            propagated_from: n,
            inputs_per_state: per_state,
            propagations,
            infeasible,
            dead_states,
            reached: next.len(),
            boundary_states,
            seconds: t0.elapsed().as_secs_f64(),
            bytes,
        });
        spare = next;
    }
    Ok(ReachResult {
        status,
        mode: s.mode,
        dt: s.dt,
        stats,
        reached,
        audit,
        input_mean: mean,
        input_std: std,
        target_step,
        target_states,
        peak_bytes,
        hull_settings: (s.concavity, s.boundary_grid, s.randup_epsilon),
    })
}

/// The states to propagate next from the new states `next`, the boundary flags of `next`
/// (selected as boundary states, or vertices of the RandUP hull), and the boundary count.
fn select(
    s: &ReachabilitySettings,
    next: &StateSet,
    cumulative: &mut StateSet,
    target: Option<&TargetCell>,
) -> (StateSet, Vec<bool>, usize) {
    let mut mask = vec![false; next.len()];
    match s.mode {
        Mode::Full => (next.clone(), mask, 0),
        Mode::Randup => {
            let pts: Vec<&[f64]> = (0..next.len()).map(|i| next.output(i)).collect();
            let (idx, _) = hull::padded_convex_hull(&pts, s.randup_epsilon);
            for &i in &idx {
                mask[i] = true;
            }
            (next.clone(), mask, idx.len())
        }
        Mode::Boundary => {
            // Candidates: the previous cumulative boundary (first), then the new states.
            let offset = match s.boundary_set {
                BoundarySet::Step => 0,
                BoundarySet::Cumulative => cumulative.len(),
            };
            let pts: Vec<&[f64]> = (0..offset)
                .map(|i| cumulative.output(i))
                .chain((0..next.len()).map(|i| next.output(i)))
                .collect();
            // The boundary's concave hull is serial: the other rules run beside it.
            let ((mut idx, _), extra) = rayon::join(
                || hull::boundary(&pts, s.concavity, s.boundary_grid),
                || {
                    let mut extra = support_states(s, next);
                    extra.extend(interior_states(s.interior_states, next));
                    extra.extend(target.map_or(Vec::new(), |t| nearest_to_target(next, t)));
                    extra
                },
            );
            idx.extend(extra.into_iter().map(|i| i + offset));
            idx.sort_unstable();
            idx.dedup();
            let mut frontier = StateSet::with_capacity(next.nx, next.ny, idx.len());
            for &i in &idx {
                let (set, j) = if i < offset {
                    (&*cumulative, i)
                } else {
                    mask[i - offset] = true;
                    (next, i - offset)
                };
                frontier.push(set.state(j), set.output(j), set.step[j], set.id[j]);
            }
            if s.boundary_set == BoundarySet::Cumulative {
                *cumulative = frontier.clone();
            }
            let nb = frontier.len();
            (frontier, mask, nb)
        }
    }
}

/// The support states of the new states `next` (boundary mode, see the module docs): of the
/// newest step's states, for each of `support_directions` output directions `d`, the one that
/// maximises `d . y` (ties: lowest index). Indices into `next`, ascending, without repeats.
fn support_states(s: &ReachabilitySettings, next: &StateSet) -> Vec<usize> {
    // The newest step's states only: the re-propagated boundary states of earlier steps land
    // at their own next steps, and the cumulative boundary keeps those.
    let newest = next.step.iter().copied().max().unwrap_or(0);
    let candidates: Vec<usize> = (0..next.len())
        .filter(|&i| next.step[i] == newest)
        .collect();
    let directions = sampler::output_directions(next.ny, s.support_directions);
    let mut idx = match next.ny {
        2 => first_maxima::<2>(next, &candidates, &directions),
        3 => first_maxima::<3>(next, &candidates, &directions),
        _ => first_maxima_any(next, &candidates, &directions),
    };
    idx.sort_unstable();
    idx.dedup();
    idx
}

/// For each direction `d`, the candidate (an index into `next`) that maximises `d . y`, the
/// first maximum: a later candidate replaces the best only when strictly larger, starting
/// from the first candidate. The dot products are in the order `d_0 y_0 + d_1 y_1 + ...`.
/// The candidates are scanned in parallel blocks, each giving its first maximum over its
/// non-NaN values; merged in block order under the same strict rule, these give the serial
/// scan's answer whatever the threads (a NaN never replaces a best, and a first candidate
/// with a NaN value is never replaced).
fn first_maxima<const NY: usize>(
    next: &StateSet,
    candidates: &[usize],
    directions: &[Vec<f64>],
) -> Vec<usize> {
    let dirs: Vec<[f64; NY]> = directions
        .iter()
        .map(|d| std::array::from_fn(|k| d[k]))
        .collect();
    let dot = |d: &[f64; NY], y: &[f64; NY]| (1..NY).fold(d[0] * y[0], |a, k| a + d[k] * y[k]);
    let output = |i: usize| -> [f64; NY] { std::array::from_fn(|k| next.y[i * NY + k]) };
    let Some(&first) = candidates.first() else {
        return Vec::new();
    };
    let y0 = output(first);
    let mut best: Vec<(f64, usize)> = dirs.iter().map(|d| (dot(d, &y0), first)).collect();
    let blocks: Vec<Vec<Option<(f64, usize)>>> = candidates[1..]
        .par_chunks(SUPPORT_BLOCK)
        .map(|block| {
            let mut local: Vec<Option<(f64, usize)>> = vec![None; dirs.len()];
            for &i in block {
                let y = output(i);
                for (d, b) in dirs.iter().zip(local.iter_mut()) {
                    let v = dot(d, &y);
                    // A NaN never enters a block's best.
                    let better = match b {
                        None => !v.is_nan(),
                        Some((bv, _)) => v > *bv,
                    };
                    if better {
                        *b = Some((v, i));
                    }
                }
            }
            local
        })
        .collect();
    for local in blocks {
        for (b, l) in best.iter_mut().zip(local) {
            if let Some((v, i)) = l {
                if v > b.0 {
                    *b = (v, i);
                }
            }
        }
    }
    best.into_iter().map(|(_, i)| i).collect()
}

/// [`first_maxima`] for any output dimension.
fn first_maxima_any(next: &StateSet, candidates: &[usize], directions: &[Vec<f64>]) -> Vec<usize> {
    let dot = |d: &[f64], y: &[f64]| -> f64 { d.iter().zip(y).map(|(a, b)| a * b).sum() };
    let Some(&first) = candidates.first() else {
        return Vec::new();
    };
    let mut best: Vec<(f64, usize)> = directions
        .iter()
        .map(|d| (dot(d, next.output(first)), first))
        .collect();
    for &i in &candidates[1..] {
        for (d, b) in directions.iter().zip(best.iter_mut()) {
            let v = dot(d, next.output(i));
            if v > b.0 {
                *b = (v, i);
            }
        }
    }
    best.into_iter().map(|(_, i)| i).collect()
}

/// `count` newest-step states of `next` drawn at random (module docs): those whose identity
/// hashes lowest (lineage identities do not depend on the threads), unordered.
fn interior_states(count: usize, next: &StateSet) -> Vec<usize> {
    if count == 0 {
        return Vec::new();
    }
    let newest = next.step.iter().copied().max().unwrap_or(0);
    let mut ranked: Vec<(u64, usize)> = (0..next.len())
        .filter(|&i| next.step[i] == newest)
        .map(|i| (mix(next.id[i] ^ INTERIOR_SALT), i))
        .collect();
    let m = count.min(ranked.len());
    if m == 0 {
        return Vec::new();
    }
    ranked.select_nth_unstable(m - 1);
    ranked[..m].iter().map(|&(_, i)| i).collect()
}

/// The `TARGET_STATES` newest-step states of `next` whose outputs are nearest the target
/// cell's centre (ties: lowest index), unordered.
fn nearest_to_target(next: &StateSet, target: &TargetCell) -> Vec<usize> {
    let newest = next.step.iter().copied().max().unwrap_or(0);
    let mut ranked: Vec<(f64, usize)> = (0..next.len())
        .filter(|&i| next.step[i] == newest)
        .map(|i| (dist(next.output(i), &target.centre), i))
        .collect();
    let m = TARGET_STATES.min(ranked.len());
    if m == 0 {
        return Vec::new();
    }
    ranked.select_nth_unstable_by(m - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    ranked[..m].iter().map(|&(_, i)| i).collect()
}

/// One segment of the sequential analysis.
#[derive(Debug, Clone)]
pub struct SegmentReach {
    /// Index of the segment (waypoint `segment` to `segment + 1`).
    pub segment: usize,
    pub result: ReachResult,
    /// The step at which the next cell was reached (`None`: unreachable within the steps, or
    /// the propagation stopped).
    pub reached_step: Option<usize>,
}

/// The sequential reachability analysis (Section 6.5).
#[derive(Debug, Clone)]
pub struct SequentialResult {
    pub segments: Vec<SegmentReach>,
    /// The first segment whose next cell was not reached (`None`: every cell was reached).
    pub unreachable: Option<usize>,
}

/// Sequential reachability between consecutive waypoint cells (`waypoints[0]` is the start
/// cell; `half_size` is `eps_y`), starting from `x0` (see the module docs). Stops at the first
/// segment that does not reach its cell.
pub fn sequential(
    problem: &ReachProblem,
    x0: &DVector<f64>,
    waypoints: &[Vec<f64>],
    half_size: f64,
    settings: &ReachabilitySettings,
    seed: u64,
) -> Result<SequentialResult, ReachError> {
    let mut starts = vec![x0.clone()];
    let mut segments = Vec::new();
    for (k, w) in waypoints.iter().enumerate().skip(1) {
        let target = TargetCell {
            centre: w.clone(),
            half_size,
        };
        let seg_seed = mix(seed ^ mix(k as u64));
        let result = propagate(problem, &starts, settings, seg_seed, Some(&target))?;
        let reached_step = result.target_step;
        let mut next_starts = nearest_states(&result.target_states, w, settings.max_start_states);
        if settings.handover == Handover::Rest {
            for x in &mut next_starts {
                let nv = x.len() / 2;
                x.rows_mut(nv, nv).fill(0.0);
            }
        }
        segments.push(SegmentReach {
            segment: k - 1,
            result,
            reached_step,
        });
        if reached_step.is_none() || next_starts.is_empty() {
            return Ok(SequentialResult {
                segments,
                unreachable: Some(k - 1),
            });
        }
        starts = next_starts;
    }
    Ok(SequentialResult {
        segments,
        unreachable: None,
    })
}

/// At most `cap` states of `set`, those whose outputs are nearest `centre` (lowest index on
/// ties), in index order.
fn nearest_states(set: &StateSet, centre: &[f64], cap: usize) -> Vec<DVector<f64>> {
    let mut idx: Vec<usize> = (0..set.len()).collect();
    idx.sort_by(|&a, &b| {
        dist(set.output(a), centre)
            .total_cmp(&dist(set.output(b), centre))
            .then(a.cmp(&b))
    });
    idx.truncate(cap);
    idx.sort_unstable();
    idx.iter()
        .map(|&i| DVector::from_column_slice(set.state(i)))
        .collect()
}
