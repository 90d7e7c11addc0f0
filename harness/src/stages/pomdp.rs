//! The `pomdp` stage (paper Section 5): waypoint subregions from the SRS outputs around the
//! obstacles, by the waypoint POMDP of `algorithms::waypoints`.
//!
//! The "can reach" test of eq. 23 is `stages.pomdp.reach`: by default the short-horizon test
//! of eq. 14 (`algorithms::waypoints::reach`: an admissible input gives the output a velocity
//! toward the neighbour after `horizon` seconds), or `velocity`, the sign of the sampled output
//! velocity `J_y(q) qd` alone (which DESIGN.md 2.7 warns says little).
//!
//! `stages.pomdp.nodes: holdable` builds the nodes from the SRS samples that can be held at
//! rest only (`algorithms::holdability`, recorded by the srs stage), so that every waypoint is a
//! cell where the robot can stop; the default `all` uses every kept sample, as the paper does.
//!
//! Counters: nodes, actions, waypoints, the value at the initial belief, reach tests, the samples that built the nodes
//! (`node_samples`), and two
//! checks of the sequence: `max_waypoint_step` (the largest Chebyshev cell distance between
//! consecutive waypoints; 1 when they are neighbours) and `obstacle_waypoints` (waypoints whose
//! cell overlaps an obstacle). The recording holds the grid (every node's cell, `node_<k>`),
//! the obstacles and the waypoint cells with the path (`/pomdp/waypoints`); `pomdp.json` beside it holds `eps_y`, every node's cell centre, the
//! waypoint centres, the start and goal outputs, the plan status and the value (Fig. 5(a)).

use std::borrow::Cow;

use anyhow::{bail, Result};
use nalgebra::DVector;
use robots::{Data, Model};

use super::model::{Output, Robot};
use super::products::{Product, ProductId};
use super::srs::{point3, Samples};
use super::start::StartState;
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::{Experiment, Obstacle};
use crate::recorder::SceneBox;
use crate::records::StageStatus;
use algorithms::srs::{OutputMap, SrsResult};
use algorithms::waypoints::{
    self, NodeSamples, PlanStatus, ReachTest, ShortHorizonOracle, VelocityOracle, WaypointModel,
    WaypointPlan, WaypointScene, WaypointSettings,
};

/// Output velocities `J_y(q) qd` of the states (the analytic `J_y`).
fn output_velocities(model: &Model, output: &OutputMap, states: &[DVector<f64>]) -> Vec<Vec<f64>> {
    let nq = model.nq();
    let mut data = Data::<f64>::new(model);
    states
        .iter()
        .map(|x| {
            let q = x.rows(0, nq).into_owned();
            let jy = output.jacobian(model, &mut data, &q);
            (jy * x.rows(nq, nq)).iter().copied().collect()
        })
        .collect()
}

pub struct PomdpStage {
    settings: WaypointSettings,
}

/// The waypoints of the POMDP's path and the cells they were chosen among.
pub struct Waypoints {
    /// The waypoint cells' centres, start first.
    pub centres: Vec<Vec<f64>>,
    /// Every node's cell centre.
    pub nodes: Vec<Vec<f64>>,
    /// The cell half-size `eps_y`.
    pub cell_half_size: f64,
}

impl Product for Waypoints {
    const MADE_BY: &'static str = "the pomdp stage";
}

impl StageKind for PomdpStage {
    const NAME: &'static str = "pomdp";
    type Settings = WaypointSettings;

    fn settings(stages: &StagesConfig) -> Option<&WaypointSettings> {
        stages.pomdp.as_ref()
    }

    fn requires(experiment: &Experiment) -> Vec<Need> {
        vec![
            Need::product::<Robot>(),
            Need::product::<StartState>(),
            Need::product::<Samples>(),
            Need::product::<Output>(),
            Need::given(experiment.goal.is_some(), "a `goal:`"),
        ]
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<Waypoints>()]
    }

    fn validate(settings: &WaypointSettings, experiment: &Experiment) -> Vec<SettingsError> {
        let mut problems = settings.problems();
        let holdability = experiment.stages.srs.as_ref().is_none_or(|s| s.holdability);
        if settings.nodes == NodeSamples::Holdable && !holdability {
            problems.push(SettingsError::new(
                "nodes",
                "holdable nodes need stages.srs.holdability: true",
            ));
        }
        problems
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.pomdp.clone().unwrap_or_default(),
        }
    }
}

impl Stage for PomdpStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model, contacts, ..
        } = ctx.products.get::<Robot>()?;
        let Samples(srs) = ctx.products.get::<Samples>()?;
        let Output(output) = ctx.products.get::<Output>()?;
        let Some(goal) = ctx.experiment.goal.clone() else {
            bail!("stages.pomdp needs a `goal:`")
        };
        let mut data = Data::new(model);
        let dim = output.dim();
        // The waypoints are planned from the state the reachability and NLP stages start at.
        let start = output.eval(
            model,
            &mut data,
            &ctx.products
                .get::<StartState>()?
                .0
                .rows(0, model.nq())
                .into_owned(),
        );
        let obstacles = ctx
            .experiment
            .obstacles
            .iter()
            .map(Obstacle::to_algorithms)
            .collect();
        let scene = WaypointScene {
            start: start.iter().copied().collect(),
            goal,
            obstacles,
        };
        let (scene_start, scene_goal) = (scene.start.clone(), scene.goal.clone());
        let NodeSet {
            indices: keep,
            states,
        } = node_samples(self.settings.nodes, srs)?;
        let flat: Vec<f64> = keep
            .iter()
            .flat_map(|&i| srs.outputs[i].iter().copied())
            .collect();
        let built = match self.settings.reach {
            ReachTest::Velocity => {
                let oracle = VelocityOracle {
                    velocities: output_velocities(model, output, &states),
                    min_cos: 0.0,
                };
                WaypointModel::build_flat(dim, &flat, &oracle, &scene, &self.settings)?
            }
            ReachTest::ShortHorizon { horizon } => {
                let oracle = ShortHorizonOracle::new(model, contacts, output, &states, horizon);
                WaypointModel::build_flat(dim, &flat, &oracle, &scene, &self.settings)?
            }
        };
        let plan = waypoints::plan(&built, &self.settings)?;
        let report = plan_report(&plan, &built, keep.len());
        let boxes = scene_boxes(&plan, &built, &ctx.experiment.obstacles, dim);
        let path: Vec<[f64; 3]> = plan
            .waypoints
            .iter()
            .map(|w| point3(&DVector::from_column_slice(&w.centre)))
            .collect();
        ctx.recorder.scene("/pomdp/waypoints", 0.0, &boxes, &path)?;
        let waypoints = Waypoints {
            centres: path.iter().map(|p| p[..dim].to_vec()).collect(),
            nodes: built.nodes.iter().map(|n| n.centre.clone()).collect(),
            cell_half_size: built.eps_y,
        };
        let json = serde_json::json!({
            "eps_y": built.eps_y, "nodes": waypoints.nodes, "waypoints": waypoints.centres,
            "start": scene_start, "goal": scene_goal, "status": format!("{:?}", plan.status),
            "value": plan.initial_value,
        });
        crate::records::write_file(
            &ctx.run_dir.join("pomdp.json"),
            serde_json::to_string(&json)?,
        )?;
        ctx.products.put(waypoints);
        Ok(report)
    }
}

/// The SRS samples that build the nodes: their indices into the SRS result and their states.
struct NodeSet<'a> {
    indices: Vec<usize>,
    states: Cow<'a, [DVector<f64>]>,
}

/// The SRS samples that build the nodes (`nodes: holdable`: only those that can be held at
/// rest).
fn node_samples(nodes: NodeSamples, srs: &SrsResult) -> Result<NodeSet<'_>> {
    match nodes {
        NodeSamples::All => Ok(NodeSet {
            indices: (0..srs.outputs.len()).collect(),
            states: Cow::Borrowed(&srs.states),
        }),
        NodeSamples::Holdable => {
            if srs.holdable.len() != srs.outputs.len() {
                bail!("stages.pomdp.nodes: holdable needs stages.srs.holdability: true");
            }
            let keep: Vec<usize> = (0..srs.outputs.len())
                .filter(|&i| srs.holdable[i])
                .collect();
            let states = keep.iter().map(|&i| srs.states[i].clone()).collect();
            Ok(NodeSet {
                indices: keep,
                states: Cow::Owned(states),
            })
        }
    }
}

/// The stage's status and counters from the plan.
fn plan_report(plan: &WaypointPlan, built: &WaypointModel, node_samples: usize) -> StageReport {
    let mut report = match &plan.status {
        PlanStatus::Reached => StageReport::ok(),
        other => StageReport::failed(
            StageStatus::Unreachable,
            format!("the waypoint plan did not reach the goal: {other:?}"),
        ),
    };
    report = report
        .counter("nodes", plan.n_nodes as f64)
        .counter("actions", plan.n_actions as f64)
        .counter("waypoints", plan.waypoints.len() as f64)
        .counter("value", plan.initial_value)
        .counter("reach_tests", built.timings.reach_tests as f64)
        .counter("node_samples", node_samples as f64);
    let max_step = plan
        .waypoints
        .windows(2)
        .map(|w| {
            w[0].cell
                .iter()
                .zip(&w[1].cell)
                .map(|(a, b)| (a - b).abs())
                .max()
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0);
    let in_obstacles = plan
        .waypoints
        .iter()
        .filter(|w| built.nodes[w.node].obstacle)
        .count();
    report = report
        .counter("max_waypoint_step", max_step as f64)
        .counter("obstacle_waypoints", in_obstacles as f64);
    if let Some(stats) = &plan.stats {
        report = report.counter("iterations", stats.iterations as f64);
    }
    report
}

/// The recording's scene: the waypoint cells, every node's cell (faint) and the box obstacles.
fn scene_boxes(
    plan: &WaypointPlan,
    built: &WaypointModel,
    obstacles: &[Obstacle],
    dim: usize,
) -> Vec<SceneBox> {
    let side = 2.0 * built.eps_y;
    let size = [side, side, if dim == 3 { side } else { 0.001 }];
    let mut boxes: Vec<SceneBox> = plan
        .waypoints
        .iter()
        .enumerate()
        .map(|(k, w)| SceneBox {
            id: format!("waypoint_{k}"),
            center: point3(&DVector::from_column_slice(&w.centre)),
            size,
            rgba: [0.2, 0.7, 0.3, 0.5],
        })
        .collect();
    boxes.extend(built.nodes.iter().enumerate().map(|(k, n)| SceneBox {
        id: format!("node_{k}"),
        center: point3(&DVector::from_column_slice(&n.centre)),
        size,
        rgba: [0.4, 0.4, 0.8, 0.12],
    }));
    for o in obstacles {
        if let Obstacle::Box { name, min, max } = o {
            let c =
                DVector::from_iterator(min.len(), min.iter().zip(max).map(|(a, b)| 0.5 * (a + b)));
            let s = DVector::from_iterator(min.len(), min.iter().zip(max).map(|(a, b)| b - a));
            let mut s3 = point3(&s);
            if dim < 3 {
                s3[2] = 0.001;
            }
            boxes.push(SceneBox {
                id: name.clone(),
                center: point3(&c),
                size: s3,
                rgba: [0.8, 0.2, 0.2, 0.6],
            });
        }
    }
    boxes
}
