//! The waypoint POMDP of eqs. 18-26 (with the fixes listed in the module docs).

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::time::Instant;

use super::settings::{GridWindow, WaypointScene, WaypointSettings};
use super::WaypointError;
use crate::pomdp::PomdpModel;

/// The "can reach" test of eq. 23: whether sample `sample` (an index into the sample set given
/// to [`WaypointModel::build`]) can give the output a velocity component along `direction`
/// (a unit vector from its cell towards a neighbour cell). `Sync`: the model tests the cells
/// in parallel.
pub trait ReachOracle: Sync {
    fn can_reach(&self, sample: usize, direction: &[f64]) -> bool;

    /// A tester for the samples of one task (the model makes one per cell): it may keep
    /// buffers between samples, so that the per-sample work allocates nothing. Its decisions
    /// are [`ReachOracle::can_reach`]'s (see each oracle for where they may differ). Oracles
    /// whose per-sample work can serve every direction override it; by default it asks
    /// `can_reach` per direction.
    fn tester(&self) -> Box<dyn ReachTester + '_> {
        Box::new(OneByOne(self))
    }

    /// [`ReachTester::can_reach_each`] of a fresh [`ReachOracle::tester`].
    fn can_reach_each(&self, sample: usize, directions: &[&[f64]], out: &mut Vec<bool>) {
        self.tester().can_reach_each(sample, directions, out);
    }
}

/// The reach tests of one task's samples (see [`ReachOracle::tester`]).
pub trait ReachTester {
    /// [`ReachOracle::can_reach`] along each of `directions`, into `out` (cleared first, same
    /// order).
    fn can_reach_each(&mut self, sample: usize, directions: &[&[f64]], out: &mut Vec<bool>);
}

/// The default tester: one [`ReachOracle::can_reach`] per direction.
struct OneByOne<'a, O: ?Sized>(&'a O);

impl<O: ReachOracle + ?Sized> ReachTester for OneByOne<'_, O> {
    fn can_reach_each(&mut self, sample: usize, directions: &[&[f64]], out: &mut Vec<bool>) {
        out.clear();
        out.extend(directions.iter().map(|d| self.0.can_reach(sample, d)));
    }
}

impl<F: Fn(usize, &[f64]) -> bool + Sync> ReachOracle for F {
    fn can_reach(&self, sample: usize, direction: &[f64]) -> bool {
        self(sample, direction)
    }
}

/// Every sample can reach every neighbour.
#[derive(Clone, Copy, Debug, Default)]
pub struct AlwaysReach;

impl ReachOracle for AlwaysReach {
    fn can_reach(&self, _sample: usize, _direction: &[f64]) -> bool {
        true
    }
}

/// A geometric oracle from one output velocity per sample: sample `i` can reach along `d`
/// when `v_i . d > min_cos |v_i|` (`min_cos = 0`: any positive component, as in DESIGN 2.7).
#[derive(Clone, Debug, Default)]
pub struct VelocityOracle {
    pub velocities: Vec<Vec<f64>>,
    pub min_cos: f64,
}

impl ReachOracle for VelocityOracle {
    fn can_reach(&self, sample: usize, direction: &[f64]) -> bool {
        let v = &self.velocities[sample];
        let dot: f64 = v.iter().zip(direction).map(|(a, b)| a * b).sum();
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        dot > self.min_cos * norm
    }
}

/// What the model knows about one node (a cell holding sample outputs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeInfo {
    /// Integer cell coordinates in the grid (from the window's lower corner).
    pub cell: Vec<i64>,
    /// The cell centre `y^c` of eq. 18.
    pub centre: Vec<f64>,
    /// `card(Y_i n Y)`.
    pub samples: usize,
    /// The principal singular vector of eq. 21 (unit; its sign is meaningless).
    pub psv: Vec<f64>,
    /// The singular values of the centred covariance, largest first.
    pub singular_values: Vec<f64>,
    /// `sigma_2 / sigma_1` (1 when the covariance vanishes).
    pub ratio: f64,
    /// Whether the transitions out of this node are deterministic (Proposition 1, or too few
    /// samples).
    pub deterministic: bool,
    /// Whether the cell overlaps an obstacle.
    pub obstacle: bool,
}

/// Timings of the model construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BuildTimings {
    /// The whole construction (includes `reach_seconds`).
    pub build_seconds: f64,
    /// The reach tests of eq. 23.
    pub reach_seconds: f64,
    /// The number of reach tests.
    pub reach_tests: usize,
}

/// The waypoint POMDP: grid, nodes, actions, and the [`PomdpModel`].
#[derive(Clone, Debug)]
pub struct WaypointModel {
    pub dim: usize,
    pub eps_y: f64,
    /// The window's lower corner (the grid origin) and upper corner.
    pub window_min: Vec<f64>,
    pub window_max: Vec<f64>,
    /// Cells per dimension.
    pub grid_shape: Vec<i64>,
    /// The nodes, in increasing linear cell order; node `i` is POMDP state `i`.
    pub nodes: Vec<NodeInfo>,
    /// The actions' cell offsets (in `{-1, 0, 1}^dim \ {0}`, lexicographic).
    pub action_offsets: Vec<Vec<i64>>,
    /// The unit action vectors `a_hat`.
    pub action_vectors: Vec<Vec<f64>>,
    /// `target[s][a]`: the node an action aims at, `None` when the neighbour cell is not a
    /// node or lies outside the window (the move is blocked: the robot stays).
    pub target: Vec<Vec<Option<usize>>>,
    /// `reach[s][a]`: the fraction of the tested samples of node `s` that can reach the
    /// neighbour `target[s][a]` (eq. 23; 0 when blocked).
    pub reach: Vec<Vec<f64>>,
    pub start_node: Option<usize>,
    pub goal_node: Option<usize>,
    /// Samples inside the window.
    pub samples_in_window: usize,
    pub pomdp: PomdpModel,
    pub timings: BuildTimings,
}

/// Observation index "the move arrived".
pub const OBS_ARRIVED: usize = 0;
/// Observation index "the move did not arrive".
pub const OBS_NOT_ARRIVED: usize = 1;

fn offsets(dim: usize) -> Vec<Vec<i64>> {
    let mut out = vec![vec![]];
    for _ in 0..dim {
        out = out
            .into_iter()
            .flat_map(|p: Vec<i64>| {
                (-1..=1).map(move |k| {
                    let mut q = p.clone();
                    q.push(k);
                    q
                })
            })
            .collect();
    }
    out.retain(|o| o.iter().any(|&k| k != 0));
    out
}

fn action_name(o: &[i64]) -> String {
    let parts: Vec<String> = o.iter().map(|k| format!("{k:+}")).collect();
    format!("m{}", parts.join(","))
}

/// Eq. 23 for one cell: per action, the fraction of the cell's tested samples (all of
/// `members`, or `max_reach_tests_per_cell` of them evenly spread) that can reach the
/// neighbour `targets[a]` (0 when there is none), and the number of tests. Each sample is
/// tested along every open action at once, by one tester for the cell
/// ([`ReachTester::can_reach_each`]).
fn reach_fractions(
    oracle: &dyn ReachOracle,
    members: &[usize],
    targets: &[Option<usize>],
    action_vectors: &[Vec<f64>],
    settings: &WaypointSettings,
) -> (Vec<f64>, usize) {
    let tested: Vec<usize> = match settings.max_reach_tests_per_cell {
        0 => members.to_vec(),
        m if members.len() <= m => members.to_vec(),
        m => (0..m).map(|j| members[j * members.len() / m]).collect(),
    };
    let open: Vec<usize> = (0..targets.len())
        .filter(|&a| targets[a].is_some())
        .collect();
    let directions: Vec<&[f64]> = open.iter().map(|&a| action_vectors[a].as_slice()).collect();
    let mut reached = vec![0usize; open.len()];
    let mut out = Vec::with_capacity(open.len());
    let mut tester = oracle.tester();
    for &k in &tested {
        tester.can_reach_each(k, &directions, &mut out);
        for (count, &ok) in reached.iter_mut().zip(&out) {
            *count += usize::from(ok);
        }
    }
    let mut fractions = vec![0.0; targets.len()];
    for (&a, &count) in open.iter().zip(&reached) {
        fractions[a] = count as f64 / tested.len() as f64;
    }
    (fractions, tested.len() * open.len())
}

/// The samples, the start, the goal and the obstacles all have `dim` coordinates.
fn check_dimensions(dim: usize, flat: &[f64], scene: &WaypointScene) -> Result<(), WaypointError> {
    let mismatch = |what, got| WaypointError::Dimension {
        what,
        expected: dim,
        got,
    };
    if dim == 0 || flat.len() / dim * dim != flat.len() {
        return Err(mismatch("samples", flat.len()));
    }
    for (what, v) in [("start", &scene.start), ("goal", &scene.goal)] {
        if v.len() != dim {
            return Err(mismatch(what, v.len()));
        }
    }
    match scene.obstacles.iter().find(|ob| ob.dim() != dim) {
        Some(ob) => Err(mismatch("obstacle", ob.dim())),
        None => Ok(()),
    }
}

/// Grid cells, each with the indices of its samples.
type Cells = Vec<(Vec<i64>, Vec<usize>)>;

/// The grid of eqs. 18-20: cells of side `2 eps_y` over the window `[min, max]`.
struct Grid {
    min: Vec<f64>,
    max: Vec<f64>,
    side: f64,
    shape: Vec<i64>,
}

impl Grid {
    fn new(
        dim: usize,
        scene: &WaypointScene,
        settings: &WaypointSettings,
    ) -> Result<Self, WaypointError> {
        let (min, max) = match &settings.window {
            GridWindow::Explicit { min, max } => {
                if min.len() != dim {
                    return Err(WaypointError::Dimension {
                        what: "window",
                        expected: dim,
                        got: min.len(),
                    });
                }
                (min.clone(), max.clone())
            }
            GridWindow::AroundStartGoal { margin } => (
                (0..dim)
                    .map(|i| scene.start[i].min(scene.goal[i]) - margin)
                    .collect(),
                (0..dim)
                    .map(|i| scene.start[i].max(scene.goal[i]) + margin)
                    .collect::<Vec<f64>>(),
            ),
        };
        let side = 2.0 * settings.eps_y;
        let shape = (0..dim)
            .map(|i| (((max[i] - min[i]) / side).ceil() as i64).max(1))
            .collect();
        Ok(Self {
            min,
            max,
            side,
            shape,
        })
    }

    /// The cell holding `y`, if it is inside the window.
    fn cell_of(&self, y: &[f64]) -> Option<Vec<i64>> {
        let bounds = self.min.iter().zip(&self.max).zip(&self.shape);
        y.iter()
            .zip(bounds)
            .map(|(&v, ((&lo, &hi), &n))| {
                (v >= lo && v <= hi).then(|| (((v - lo) / self.side).floor() as i64).min(n - 1))
            })
            .collect()
    }

    /// Eqs. 18-20: the cells holding at least `min_samples` of the samples in `flat` (sorted
    /// by cell, each with the indices of its samples), and the number of samples in the window.
    fn bin(&self, flat: &[f64], min_samples: usize) -> (Cells, usize) {
        let dim = self.min.len();
        let mut bins: HashMap<Vec<i64>, Vec<usize>> = HashMap::new();
        let mut in_window = 0;
        for k in 0..flat.len() / dim {
            if let Some(c) = self.cell_of(&flat[k * dim..(k + 1) * dim]) {
                bins.entry(c).or_default().push(k);
                in_window += 1;
            }
        }
        let mut cells: Cells = bins
            .into_iter()
            .filter(|(_, v)| v.len() >= min_samples)
            .collect();
        cells.sort_by(|a, b| a.0.cmp(&b.0));
        (cells, in_window)
    }
}

/// Eq. 21: a node's centre, its samples' principal singular vector and singular-value ratio
/// (deterministic when too few samples or too round), and whether an obstacle overlaps it.
fn node_info(
    grid: &Grid,
    cell: &[i64],
    members: &[usize],
    flat: &[f64],
    scene: &WaypointScene,
    settings: &WaypointSettings,
) -> NodeInfo {
    let dim = grid.min.len();
    let centre: Vec<f64> = (0..dim)
        .map(|i| grid.min[i] + (cell[i] as f64 + 0.5) * grid.side)
        .collect();
    let lo: Vec<f64> = centre.iter().map(|x| x - settings.eps_y).collect();
    let hi: Vec<f64> = centre.iter().map(|x| x + settings.eps_y).collect();
    let n = members.len() as f64;
    let mut mean = vec![0.0; dim];
    for &k in members {
        for i in 0..dim {
            mean[i] += flat[k * dim + i] / n;
        }
    }
    let mut cov = DMatrix::<f64>::zeros(dim, dim);
    for &k in members {
        for i in 0..dim {
            for j in 0..dim {
                cov[(i, j)] += (flat[k * dim + i] - mean[i]) * (flat[k * dim + j] - mean[j]) / n;
            }
        }
    }
    let eig = cov.symmetric_eigen();
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let singular_values: Vec<f64> = order.iter().map(|&k| eig.eigenvalues[k].max(0.0)).collect();
    let psv: Vec<f64> = (0..dim).map(|i| eig.eigenvectors[(i, order[0])]).collect();
    let s1 = singular_values[0];
    let s2 = if dim > 1 { singular_values[1] } else { s1 };
    let ratio = if s1 <= 1e-300 {
        1.0
    } else {
        (s2 / s1).min(1.0)
    };
    let deterministic =
        members.len() < settings.min_psv_samples || ratio >= settings.deterministic_ratio;
    NodeInfo {
        cell: cell.to_vec(),
        centre,
        samples: members.len(),
        psv,
        singular_values,
        ratio,
        deterministic,
        obstacle: scene.obstacles.iter().any(|o| o.overlaps_cell(&lo, &hi)),
    }
}

/// The POMDP of the nodes (named after their cells) and actions (named after their offsets),
/// with the two observations, before its tables are filled.
fn empty_pomdp(
    nodes: &[NodeInfo],
    action_offsets: &[Vec<i64>],
    settings: &WaypointSettings,
) -> Result<PomdpModel, WaypointError> {
    let states: Vec<String> = nodes
        .iter()
        .map(|n| {
            let parts: Vec<String> = n.cell.iter().map(|k| k.to_string()).collect();
            format!("c{}", parts.join("_"))
        })
        .collect();
    let actions: Vec<String> = action_offsets.iter().map(|o| action_name(o)).collect();
    let observations = vec!["arrived".to_string(), "not_arrived".to_string()];
    Ok(PomdpModel::new(
        states,
        actions,
        observations,
        settings.discount,
    )?)
}

impl WaypointModel {
    /// Builds the model from sample outputs `samples`, the reach oracle, the scene and the
    /// settings.
    pub fn build<const D: usize>(
        samples: &[[f64; D]],
        oracle: &dyn ReachOracle,
        scene: &WaypointScene,
        settings: &WaypointSettings,
    ) -> Result<Self, WaypointError> {
        let flat: Vec<f64> = samples.iter().flat_map(|p| p.iter().copied()).collect();
        Self::build_flat(D, &flat, oracle, scene, settings)
    }

    /// As [`WaypointModel::build`], with the samples stored row after row in `flat`
    /// (`flat.len() = dim * n_samples`).
    pub fn build_flat(
        dim: usize,
        flat: &[f64],
        oracle: &dyn ReachOracle,
        scene: &WaypointScene,
        settings: &WaypointSettings,
    ) -> Result<Self, WaypointError> {
        let t0 = Instant::now();
        settings.validate()?;
        check_dimensions(dim, flat, scene)?;
        let grid = Grid::new(dim, scene, settings)?;
        let (cells, in_window) = grid.bin(flat, settings.min_samples_per_node);
        if cells.is_empty() {
            return Err(WaypointError::NoNodes);
        }
        let index: HashMap<Vec<i64>, usize> = cells
            .iter()
            .enumerate()
            .map(|(i, (c, _))| (c.clone(), i))
            .collect();
        let nodes: Vec<NodeInfo> = cells
            .iter()
            .map(|(c, members)| node_info(&grid, c, members, flat, scene, settings))
            .collect();
        let action_offsets = offsets(dim);
        let action_vectors: Vec<Vec<f64>> = action_offsets
            .iter()
            .map(|o| {
                let n = (o.iter().map(|&k| (k * k) as f64).sum::<f64>()).sqrt();
                o.iter().map(|&k| k as f64 / n).collect()
            })
            .collect();
        let target: Vec<Vec<Option<usize>>> = cells
            .iter()
            .map(|(c, _)| {
                action_offsets
                    .iter()
                    .map(|o| {
                        let t: Vec<i64> = c.iter().zip(o).map(|(a, b)| a + b).collect();
                        index.get(&t).copied()
                    })
                    .collect()
            })
            .collect();

        // Eq. 23: reach tests, one cell per parallel task (each cell's fractions are counts
        // over its own samples, so they do not depend on the thread count).
        let tr = Instant::now();
        let per_cell: Vec<(Vec<f64>, usize)> = cells
            .par_iter()
            .enumerate()
            .map(|(s, (_, members))| {
                reach_fractions(oracle, members, &target[s], &action_vectors, settings)
            })
            .collect();
        let reach_tests = per_cell.iter().map(|c| c.1).sum();
        let reach: Vec<Vec<f64>> = per_cell.into_iter().map(|c| c.0).collect();
        let reach_seconds = tr.elapsed().as_secs_f64();

        let start_node = grid
            .cell_of(&scene.start)
            .and_then(|c| index.get(&c).copied());
        let goal_node = grid
            .cell_of(&scene.goal)
            .and_then(|c| index.get(&c).copied());
        let mut model = Self {
            dim,
            eps_y: settings.eps_y,
            window_min: grid.min,
            window_max: grid.max,
            grid_shape: grid.shape,
            pomdp: empty_pomdp(&nodes, &action_offsets, settings)?,
            nodes,
            action_offsets,
            action_vectors,
            target,
            reach,
            start_node,
            goal_node,
            samples_in_window: in_window,
            timings: BuildTimings::default(),
        };
        model.fill_transitions(settings);
        model.fill_observations(&index);
        model.fill_rewards(settings);
        if let Some(s0) = start_node {
            let mut b = vec![0.0; model.nodes.len()];
            b[s0] = 1.0;
            model.pomdp.set_initial_belief(b)?;
        }
        model.pomdp.validate()?;
        model.timings = BuildTimings {
            build_seconds: t0.elapsed().as_secs_f64(),
            reach_seconds,
            reach_tests,
        };
        Ok(model)
    }

    /// Eq. 26 (fixed): `T(. | s, a)` over `{target, s}`.
    fn fill_transitions(&mut self, settings: &WaypointSettings) {
        for s in 0..self.nodes.len() {
            for a in 0..self.action_offsets.len() {
                let row = self.pomdp.transition_row_mut(a, s);
                match self.target[s][a] {
                    Some(t) if Some(s) != self.goal_node => {
                        let p =
                            success_probability(&self.nodes[s], &self.action_vectors[a], settings);
                        row[t] = p;
                        row[s] += 1.0 - p;
                    }
                    _ => row[s] = 1.0,
                }
            }
        }
    }

    /// Eq. 24 (fixed): `Z(arrived | s', a)` = the reach fraction of the cell that `a` leads
    /// into `s'` from.
    fn fill_observations(&mut self, index: &HashMap<Vec<i64>, usize>) {
        for (s2, node) in self.nodes.iter().enumerate() {
            for (a, off) in self.action_offsets.iter().enumerate() {
                let pred: Vec<i64> = node.cell.iter().zip(off).map(|(c, o)| c - o).collect();
                let z = index.get(&pred).map_or(0.0, |&p| self.reach[p][a]);
                self.pomdp.set_observation(a, s2, OBS_ARRIVED, z);
                self.pomdp.set_observation(a, s2, OBS_NOT_ARRIVED, 1.0 - z);
            }
        }
    }

    /// Eq. 25 (with the documented reading): density, goal reward, obstacle penalties and a
    /// step cost, 0 at the goal.
    fn fill_rewards(&mut self, settings: &WaypointSettings) {
        let ns = self.nodes.len();
        for s in 0..ns {
            for a in 0..self.action_offsets.len() {
                let r = if Some(s) == self.goal_node {
                    0.0
                } else {
                    let row = self.pomdp.transition_row(a, s);
                    let p_goal = self.goal_node.map_or(0.0, |g| row[g]);
                    let p_enter_obstacle: f64 = (0..ns)
                        .filter(|&k| k != s && self.nodes[k].obstacle)
                        .map(|k| row[k])
                        .sum();
                    let here = if self.nodes[s].obstacle {
                        settings.obstacle_penalty
                    } else {
                        0.0
                    };
                    settings.density_gain * self.nodes[s].samples as f64
                        / self.samples_in_window as f64
                        + settings.goal_reward * p_goal
                        - settings.obstacle_penalty * p_enter_obstacle
                        - here
                        - settings.step_cost
                };
                self.pomdp.set_reward(s, a, r);
            }
        }
    }

    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }
    pub fn n_actions(&self) -> usize {
        self.action_offsets.len()
    }

    /// Whether two nodes' cells are grid neighbours (Chebyshev distance 1).
    pub fn are_neighbours(&self, a: usize, b: usize) -> bool {
        self.cell_distance(a, b) == 1
    }

    /// The Chebyshev distance between two nodes' cells, in cells.
    pub fn cell_distance(&self, a: usize, b: usize) -> i64 {
        self.nodes[a]
            .cell
            .iter()
            .zip(&self.nodes[b].cell)
            .map(|(x, y)| (x - y).abs())
            .max()
            .unwrap_or(0)
    }

    /// The node whose cell holds `y`, if any.
    #[allow(clippy::needless_range_loop)]
    pub fn node_at(&self, y: &[f64]) -> Option<usize> {
        let side = 2.0 * self.eps_y;
        let mut c = Vec::with_capacity(self.dim);
        for i in 0..self.dim {
            if !(y[i] >= self.window_min[i] && y[i] <= self.window_max[i]) {
                return None;
            }
            c.push(
                (((y[i] - self.window_min[i]) / side).floor() as i64).min(self.grid_shape[i] - 1),
            );
        }
        self.nodes.iter().position(|n| n.cell == c)
    }
}

/// `Pr(arrive | s, a)` for a move that is not blocked: 1 when the node is deterministic
/// (Proposition 1), else `1 - (1 - r) (1 - p_a)` with `r = sigma_2 / sigma_1` and
/// `p_a = min_success + (1 - min_success) |<V(s), a_hat>|`.
pub fn success_probability(node: &NodeInfo, a_hat: &[f64], settings: &WaypointSettings) -> f64 {
    if node.deterministic {
        return 1.0;
    }
    let align: f64 = node
        .psv
        .iter()
        .zip(a_hat)
        .map(|(v, a)| v * a)
        .sum::<f64>()
        .abs()
        .min(1.0);
    let pa = settings.min_success + (1.0 - settings.min_success) * align;
    1.0 - (1.0 - node.ratio) * (1.0 - pa)
}
