//! Settings and scene description of the waypoint planner.

use serde::{Deserialize, Serialize};

use crate::pomdp::{PbviSettings, SettingsError};

/// The window of output space that is gridded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum GridWindow {
    /// An explicit box `[min, max]` (one entry per output dimension).
    Explicit { min: Vec<f64>, max: Vec<f64> },
    /// The bounding box of the start and goal outputs, grown by `margin` on every side.
    AroundStartGoal { margin: f64 },
}

/// Which "can reach" test of eq. 23 a caller builds for the model (the model itself takes any
/// [`super::ReachOracle`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum ReachTest {
    /// The sign of the sampled output velocity, `J_y qd . d > 0` ([`super::VelocityOracle`]).
    Velocity,
    /// An admissible input of eq. 14 gives `J_y (qd + h qdd) . d > 0` after `horizon = h`
    /// seconds ([`super::ShortHorizonOracle`]).
    ShortHorizon { horizon: f64 },
}

/// The POMDP solver used for eq. 27.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaypointSolver {
    /// Point-based value iteration over the beliefs reachable from the start.
    #[default]
    Pbvi,
    /// QMDP (the underlying MDP; baseline, ignores the observations).
    Qmdp,
}

/// Which samples the nodes are built from. The model takes whatever samples its caller gives
/// it; this setting tells the caller (the harness's `pomdp` stage) which to give.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeSamples {
    /// Every kept SRS sample (the paper).
    #[default]
    All,
    /// Only the samples whose configuration can be held at rest (`crate::holdability`; not in
    /// the paper): every node, hence every waypoint, is a cell where the robot can stop.
    Holdable,
}

/// Settings of the waypoint model (eqs. 18-26) and planner (eq. 27). See the module docs
/// for the meaning of every term.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaypointSettings {
    /// Cell half-size `eps_y` of eq. 18 (cells have side `2 eps_y`).
    pub eps_y: f64,
    /// The gridded window.
    pub window: GridWindow,
    /// A cell is a node when it holds at least this many sample outputs.
    pub min_samples_per_node: usize,
    /// `eta` of eq. 25 at the goal: paid once, on arrival at the goal cell.
    pub goal_reward: f64,
    /// The large negative offset of eq. 25 at cells overlapping an obstacle (given as a
    /// positive number): charged while in such a cell and on (expected) entry into one.
    pub obstacle_penalty: f64,
    /// Cost charged at every decision taken outside the goal cell (0: none).
    pub step_cost: f64,
    /// `K_r` of eq. 25, the gain of the sample-density term `card(Y_i n Y) / card(Y)`.
    pub density_gain: f64,
    /// Discount `beta` of eq. 27.
    pub discount: f64,
    /// Horizon of the finite-horizon belief MDP (eq. 27), in decisions.
    pub horizon: usize,
    /// Proposition 1: the transition is deterministic when `sigma_2 / sigma_1 >=` this ratio
    /// (`sigma_1 >= sigma_2` the two leading singular values of the cell covariance).
    pub deterministic_ratio: f64,
    /// Success probability of a move orthogonal to the principal singular vector in a fully
    /// anisotropic cell (`sigma_2 = 0`); keeps every move possible.
    pub min_success: f64,
    /// Cells with fewer samples have no meaningful covariance: their transitions are
    /// deterministic.
    pub min_psv_samples: usize,
    /// The most reach tests (eq. 23) per cell and action; `0`: every sample. An evenly strided
    /// subset of the cell's samples is tested.
    pub max_reach_tests_per_cell: usize,
    /// The reach test to build (default: the short-horizon test over 0.05 s).
    pub reach: ReachTest,
    pub solver: WaypointSolver,
    /// PBVI settings; its `horizon` and `seed` are replaced by `horizon` and `seed` above.
    pub pbvi: PbviSettings,
    /// The most decisions followed when extracting the node sequence (0: `2 * horizon`).
    pub max_extraction_steps: usize,
    /// Seed of the PBVI belief expansion.
    pub seed: u64,
    /// The samples that build the nodes.
    pub nodes: NodeSamples,
}

impl Default for WaypointSettings {
    fn default() -> Self {
        Self {
            eps_y: 0.0125,
            window: GridWindow::AroundStartGoal { margin: 0.03 },
            min_samples_per_node: 1,
            goal_reward: 100.0,
            obstacle_penalty: 1000.0,
            step_cost: 1.0,
            density_gain: 0.0,
            discount: 0.95,
            horizon: 30,
            deterministic_ratio: 0.8,
            min_success: 0.2,
            min_psv_samples: 5,
            max_reach_tests_per_cell: 0,
            reach: ReachTest::ShortHorizon { horizon: 0.05 },
            solver: WaypointSolver::Pbvi,
            pbvi: PbviSettings {
                max_beliefs: 200,
                expansions: 8,
                ..PbviSettings::default()
            },
            max_extraction_steps: 0,
            seed: 0,
            nodes: NodeSamples::All,
        }
    }
}

/// A PBVI setting's field, inside the `pbvi` section.
fn in_pbvi(field: &'static str) -> &'static str {
    match field {
        "horizon" => "pbvi.horizon",
        "tolerance" => "pbvi.tolerance",
        "max_iterations" => "pbvi.max_iterations",
        "max_beliefs" => "pbvi.max_beliefs",
        "belief_resolution" => "pbvi.belief_resolution",
        other => other,
    }
}

impl WaypointSettings {
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::settings::first(self.problems())
    }

    /// Every setting out of range.
    pub fn problems(&self) -> Vec<SettingsError> {
        const POSITIVE: &str = "expected a positive number";
        const NON_NEGATIVE: &str = "expected a finite number >= 0";
        let mut c = crate::settings::Checks::default();
        c.positive("eps_y", self.eps_y, POSITIVE);
        match &self.window {
            GridWindow::Explicit { min, max } => {
                let same = !min.is_empty() && min.len() == max.len();
                c.require(
                    same,
                    "window",
                    "min and max need the same, non-zero, length",
                );
                c.require(
                    !same
                        || min
                            .iter()
                            .zip(max)
                            .all(|(a, b)| a.is_finite() && b.is_finite() && a < b),
                    "window",
                    "expected min < max",
                );
            }
            GridWindow::AroundStartGoal { margin } => {
                c.non_negative("window.margin", *margin, NON_NEGATIVE)
            }
        }
        if let ReachTest::ShortHorizon { horizon } = self.reach {
            c.positive("reach.horizon", horizon, POSITIVE);
        }
        c.require(
            self.min_samples_per_node > 0,
            "min_samples_per_node",
            "expected >= 1",
        );
        c.positive("goal_reward", self.goal_reward, POSITIVE);
        c.non_negative("obstacle_penalty", self.obstacle_penalty, NON_NEGATIVE);
        c.non_negative("step_cost", self.step_cost, NON_NEGATIVE);
        c.non_negative("density_gain", self.density_gain, NON_NEGATIVE);
        c.require(
            self.discount > 0.0 && self.discount <= 1.0,
            "discount",
            "expected a number in (0, 1]",
        );
        c.require(self.horizon > 0, "horizon", "expected at least 1 step");
        c.require(
            (0.0..=1.0).contains(&self.deterministic_ratio),
            "deterministic_ratio",
            "expected a number in [0, 1]",
        );
        c.require(
            self.min_success > 0.0 && self.min_success <= 1.0,
            "min_success",
            "expected a number in (0, 1]",
        );
        c.require(
            self.min_psv_samples >= 2,
            "min_psv_samples",
            "expected >= 2",
        );
        // The solver runs with `pbvi_settings()`, which differs only in `horizon` (checked
        // above); a `pbvi.horizon` out of range is reported even though `horizon` replaces it.
        c.nested(self.pbvi.problems(), in_pbvi);
        c.into_problems()
    }

    /// The PBVI settings actually used (horizon and seed from this struct).
    pub fn pbvi_settings(&self) -> PbviSettings {
        PbviSettings {
            horizon: Some(self.horizon),
            seed: self.seed,
            ..self.pbvi.clone()
        }
    }

    /// The extraction limit actually used.
    pub fn extraction_steps(&self) -> usize {
        if self.max_extraction_steps == 0 {
            2 * self.horizon
        } else {
            self.max_extraction_steps
        }
    }
}

/// An obstacle in output space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Obstacle {
    /// An axis-aligned box `[min, max]`.
    Box {
        #[serde(default)]
        name: String,
        min: Vec<f64>,
        max: Vec<f64>,
    },
    /// A ball.
    Ball {
        #[serde(default)]
        name: String,
        centre: Vec<f64>,
        radius: f64,
    },
}

impl Obstacle {
    pub fn dim(&self) -> usize {
        match self {
            Obstacle::Box { min, .. } => min.len(),
            Obstacle::Ball { centre, .. } => centre.len(),
        }
    }

    /// Whether the closed cell `[lo, hi]` and the obstacle share interior points (cells that
    /// only touch the obstacle's boundary do not count).
    pub fn overlaps_cell(&self, lo: &[f64], hi: &[f64]) -> bool {
        match self {
            Obstacle::Box { min, max, .. } => {
                (0..lo.len()).all(|i| lo[i] < max[i] && min[i] < hi[i])
            }
            Obstacle::Ball { centre, radius, .. } => {
                let d2: f64 = (0..lo.len())
                    .map(|i| {
                        let c = centre[i].clamp(lo[i], hi[i]);
                        (c - centre[i]).powi(2)
                    })
                    .sum();
                d2 < radius * radius
            }
        }
    }
}

/// Start and goal outputs and obstacles (one entry per output dimension each).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointScene {
    pub start: Vec<f64>,
    pub goal: Vec<f64>,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}
