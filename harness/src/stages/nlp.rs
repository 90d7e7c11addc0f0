//! The `nlp` stage (paper Section 7): contact-constrained trajectory optimisation by direct
//! transcription (`algorithms::trajopt`, eq. 36), from a checked start state.
//!
//! Plans (`stages.nlp.plan`):
//! - `segment`: one segment of `trajopt.knots` intervals toward `target` (an output), or
//!   `f_y(start) + target_offset`, or else the experiment's `goal`;
//! - `staged` (Algorithm 2): one segment per waypoint of the `pomdp` stage, each from the last
//!   state of the previous one; the last waypoint's cell centre is replaced by the goal itself;
//! - `single`: the paper's baseline, one NLP of `knots x segments` intervals to the goal;
//! - `compare`: `staged`, then `single` over the same horizon: the two rows of Table 1.
//!
//! Every plan starts at the run's start state (the `start` stage: the experiment's `start:`,
//! `q_init` at rest or the statically balanced configuration nearest to it), the state the
//! waypoints were planned from.
//!
//! Every NLP avoids the experiment's `obstacles:` (output-space rows at every knot, on by
//! default: `trajopt.obstacles`) and, with `trajopt.end: rest` (the default), every segment
//! ends at rest and holdable, so each staged segment starts at rest. Terminal boxes: the plans
//! that aim at the goal (the single NLP, the staged plan's last segment, the segment plan's
//! target) get `trajopt.terminal_tolerance`, 1 mm unless the experiment sets it; the staged
//! plan's intermediate segments get `trajopt.waypoint_tolerance`, by default the waypoint
//! cell's half-size `eps_y` of the pomdp stage (their end must lie in the waypoint's cell).
//!
//! Each plan's trajectory is re-checked by `algorithms::trajopt::verify` (dynamics, contact,
//! limits, CWC, the exact obstacles at and between knots, the goal within the terminal
//! tolerance, and with `end: rest` every segment at rest and holdable). A plan is converged
//! (`*_converged`) only when its solver converged **and** it verified (`*_verified`).
//!
//! Counters: per plan `*_converged`, `*_verified`, segments, iterations, costs, constraint
//! violations, the velocity-level contact residual, the final output error against the last
//! segment's target (`*_final_output_error`) and against the goal (`*_goal_error`), and the
//! verify maxima `*_defect_max`, `*_phi_max`, `*_cone_max`, `*_limits_max`,
//! `*_obstacle_penetration`, `*_end_speed`, `*_hold_residual`, and `*_com_margin` (the COM's
//! smallest signed distance inside the support polygon over the knots), and the plan's
//! yardstick `*_yardstick_*` (issue 26, `algorithms::trajopt::yardstick`: the single NLP's
//! objective toward the goal on the whole trajectory, effort, duration, path length, CoP
//! distance, friction ratio, joint-limit distance; one scale for staged and single); metrics: solve seconds per plan
//! and `single_over_staged`. Outputs beside the recording: `trajectory.parquet` (one row per
//! knot of every plan that ran: `plan`, `segment`, `knot`, `t`, `q.<joint>`, `qd.<joint>`,
//! `u.<joint>`, `f.<i>`, `y.<i>`; `u` and `f` at a segment's last knot are its holding torque
//! and wrench with `end: rest`, null with `end: free`). The recording holds the first plan's
//! joint states (`/nlp/joint_states`), contact wrenches (`/nlp/wrenches`), output path with
//! its targets (`/nlp/output_path`), and for Foxglove's 3-D panel the URDF (attached, and on
//! `/robot_description`) with every link's transform at every knot (`/nlp/transforms`,
//! `crate::robot_view`). The NLPs of the `segment` and `single` plans, as posed (start, target,
//! settings: `Trajectory::posed`), are what the `peers` stage solves again with other tools
//! (issue 15).

use anyhow::{bail, Context, Result};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::model::{Output, Robot};
use super::pomdp::Waypoints;
use super::products::{Product, ProductId};
use super::srs::point3;
use super::start::StartState;
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::recorder::SceneBox;
use crate::records::StageStatus;
use crate::table::{write_columns, Column};
use algorithms::nlp::{InteriorPoint, NlpSolver, NlpStatus};
use algorithms::srs;
use algorithms::trajopt::{
    solve_segment, solve_single, solve_staged, verify, yardstick, EndCondition, GoalShape,
    Handover, MultiResult, OutputMap, SegmentResult, TrajoptError, TrajoptSettings, Verification,
    VerifyTolerances, Yardstick,
};
use algorithms::waypoints;
use robots::{Contact, Model};

/// The terminal box of the plans that aim at the goal when the experiment sets none (m).
pub const GOAL_TOLERANCE: f64 = 1e-3;

/// The tolerances of the independent check (`trajopt::verify`) of a plan posed with `settings`
/// and an output of `output_dim` axes. verify measures the goal's Euclidean distance, so a
/// box's corners are `sqrt(n_y)` tolerances away.
pub fn plan_tolerances(settings: &TrajoptSettings, output_dim: usize) -> VerifyTolerances {
    let corner = match settings.goal_shape {
        GoalShape::Ball => 1.0,
        GoalShape::Box => (output_dim as f64).sqrt(),
    };
    VerifyTolerances {
        goal: settings.terminal_tolerance.unwrap_or(GOAL_TOLERANCE) * corner + 1e-8,
        require_rest: settings.end == EndCondition::Rest && settings.handover == Handover::Rest,
        require_final_rest: settings.end == EndCondition::Rest,
        ..VerifyTolerances::default()
    }
}

/// The NLP backend.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The pure-Rust primal-dual interior point (`algorithms::nlp::InteriorPoint`).
    #[default]
    InteriorPoint,
    /// IPOPT, the paper's solver (needs `ctbench` built with `--features ipopt`).
    Ipopt,
}

/// What the stage optimises.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Plan {
    #[default]
    Segment,
    Staged,
    Single,
    Compare,
}

impl Plan {
    /// Whether the plan needs the waypoints of the `pomdp` stage.
    pub fn needs_waypoints(self) -> bool {
        matches!(self, Plan::Staged | Plan::Single | Plan::Compare)
    }
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NlpStageConfig {
    #[serde(default)]
    pub backend: Backend,
    #[serde(default)]
    pub plan: Plan,
    /// `segment` plan: the target output.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<Vec<f64>>,
    /// `segment` plan: the target as an offset from the start's output.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_offset: Option<Vec<f64>>,
    /// The transcription and solver settings (per segment).
    #[serde(default)]
    pub trajopt: TrajoptSettings,
}

impl NlpStageConfig {
    /// Every problem of the settings that needs no model, against the experiment's output
    /// dimension and contacts.
    pub fn problems(&self, experiment: &Experiment) -> Vec<SettingsError> {
        let mut problems = Vec::new();
        if let Err(e) = self.trajopt.validate() {
            problems.push(SettingsError::new("trajopt", e.to_string()));
        }
        if self.target.is_some() && self.target_offset.is_some() {
            problems.push(SettingsError::new(
                "target_offset",
                "give either target or target_offset, not both",
            ));
        }
        let targets = [
            ("target", &self.target),
            ("target_offset", &self.target_offset),
        ];
        let output_dim = experiment.output.as_ref().map(|o| o.axes.len());
        for (field, v) in targets {
            let Some(v) = v else { continue };
            if self.plan != Plan::Segment {
                problems.push(SettingsError::new(
                    field,
                    "only the segment plan takes a target; the others aim at the goal",
                ));
            } else if let Some(dim) = output_dim {
                if v.len() != dim || v.iter().any(|x| !x.is_finite()) {
                    problems.push(SettingsError::new(
                        field,
                        format!("expected {dim} finite values, one per output axis"),
                    ));
                }
            }
        }
        for (i, c) in experiment.contacts.iter().enumerate() {
            let half_sizes: Vec<f64> = std::iter::once(c.half_length).chain(c.half_width).collect();
            let sole = format!("contacts[{i}]");
            if let Err(e) = self.trajopt.margins.check_sole(&sole, &half_sizes) {
                problems.push(SettingsError::new("trajopt.margins.cop", e));
            }
        }
        problems
    }
}

impl NlpStageConfig {
    /// The `segment` plan's target output: `target`, else the start's output `y0` plus
    /// `target_offset`, else the experiment's `goal`.
    pub fn segment_target(
        &self,
        y0: &DVector<f64>,
        goal: Option<&DVector<f64>>,
    ) -> Result<DVector<f64>> {
        Ok(match (&self.target, &self.target_offset, goal) {
            (Some(t), _, _) => DVector::from_column_slice(t),
            (None, Some(d), _) => y0 + DVector::from_column_slice(d),
            (None, None, Some(g)) => g.clone(),
            (None, None, None) => bail!("stages.nlp: give a target, a target_offset or a goal"),
        })
    }
}

/// The trajectory optimiser's output map of the experiment's output (a frame position only).
pub fn trajopt_output(output: &srs::OutputMap) -> Result<OutputMap> {
    match output {
        srs::OutputMap::FramePosition { frame, axes } => Ok(OutputMap {
            frame: *frame,
            axes: axes.clone(),
        }),
        srs::OutputMap::Com { .. } => {
            bail!("stages.nlp: the trajectory optimiser supports frame_position outputs only")
        }
    }
}

/// The optimised trajectory of the executed plan, for the figures.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub plan: &'static str,
    pub dt: f64,
    pub segments: Vec<SegmentResult>,
    /// The other plans that ran (`compare`: the single NLP), drawn beside it.
    pub others: Vec<(&'static str, Vec<SegmentResult>)>,
    /// The segments' targets.
    pub targets: Vec<DVector<f64>>,
    pub joint_names: Vec<String>,
    /// Every NLP of a `segment` or `single` plan as posed (start, target, settings), for the
    /// `peers` stage, which solves the same problems with other tools.
    pub posed: Vec<PosedNlp>,
}

/// One NLP as the stage posed it to `algorithms::trajopt::solve_segment`.
#[derive(Clone, Debug)]
pub struct PosedNlp {
    pub plan: &'static str,
    pub start: DVector<f64>,
    pub target: DVector<f64>,
    /// The settings of the call (`knots` the NLP's own number of intervals).
    pub settings: TrajoptSettings,
    pub backend: Backend,
    /// A staged plan's segment targets (the last the goal, `target`); empty for a segment or
    /// single NLP. Each segment is posed by `algorithms::trajopt::staged_segment`.
    pub waypoints: Vec<DVector<f64>>,
    /// The start state of each staged segment as ctbench's plan handed it over (the peers'
    /// initial guesses are ctbench's from these); empty for a segment or single NLP.
    pub handovers: Vec<DVector<f64>>,
}

pub struct NlpStage {
    settings: NlpStageConfig,
}

impl Product for Trajectory {
    const MADE_BY: &'static str = "the nlp stage";
}

impl StageKind for NlpStage {
    const NAME: &'static str = "nlp";
    type Settings = NlpStageConfig;

    fn settings(stages: &StagesConfig) -> Option<&NlpStageConfig> {
        stages.nlp.as_ref()
    }

    fn requires(experiment: &Experiment) -> Vec<Need> {
        let mut needs = vec![
            Need::product::<Robot>(),
            Need::product::<StartState>(),
            Need::product::<Output>(),
        ];
        let plan = Self::settings(&experiment.stages).map_or(Plan::default(), |s| s.plan);
        if plan.needs_waypoints() {
            needs.push(Need::product::<Waypoints>().by("plan"));
        }
        needs
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<Trajectory>()]
    }

    fn validate(settings: &NlpStageConfig, experiment: &Experiment) -> Vec<SettingsError> {
        settings.problems(experiment)
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.nlp.clone().unwrap_or_default(),
        }
    }
}

fn solver(backend: Backend, settings: &TrajoptSettings) -> Result<Box<dyn NlpSolver>> {
    Ok(match backend {
        Backend::InteriorPoint => Box::new(InteriorPoint::new(settings.nlp.clone())?),
        #[cfg(feature = "ipopt")]
        Backend::Ipopt => Box::new(algorithms::nlp::Ipopt::new(settings.nlp.clone())?),
        #[cfg(not(feature = "ipopt"))]
        Backend::Ipopt => bail!(
            "stages.nlp.backend: ipopt needs ctbench built with `--features ipopt` \
             (bash scripts/install_ipopt.sh installs the library)"
        ),
    })
}

/// Adds the counters and metric of one plan's result and verification under `prefix`.
fn summarise(
    mut report: StageReport,
    prefix: &str,
    r: &MultiResult,
    v: &Verification,
) -> StageReport {
    let max = |f: &dyn Fn(&SegmentResult) -> f64| r.segments.iter().map(f).fold(0.0, f64::max);
    report = report
        .counter(
            &format!("{prefix}_converged"),
            f64::from(u8::from(r.converged && v.passed())),
        )
        .counter(
            &format!("{prefix}_verified"),
            f64::from(u8::from(v.passed())),
        )
        .counter(&format!("{prefix}_defect_max"), v.dynamics_defect)
        .counter(&format!("{prefix}_phi_max"), v.contact_error)
        .counter(&format!("{prefix}_cone_max"), v.cone_violation)
        .counter(&format!("{prefix}_limits_max"), v.limit_violation)
        .counter(
            &format!("{prefix}_obstacle_penetration"),
            v.obstacle_penetration,
        )
        .counter(&format!("{prefix}_end_speed"), v.end_speed)
        .counter(&format!("{prefix}_hold_residual"), v.hold_residual)
        .counter(&format!("{prefix}_com_margin"), v.com_margin)
        .counter(
            &format!("{prefix}_cop_edge_min"),
            v.margins.cop_edge_distance,
        )
        .counter(
            &format!("{prefix}_friction_ratio_max"),
            v.margins.friction_ratio,
        )
        .counter(
            &format!("{prefix}_normal_force_min"),
            v.margins.min_normal_force,
        )
        .counter(
            &format!("{prefix}_joint_limit_distance_min"),
            v.margins.joint_limit_distance,
        )
        .counter(&format!("{prefix}_torque_use_max"), v.margins.torque_use)
        .counter(&format!("{prefix}_wrench_jump_max"), v.margins.wrench_jump)
        .counter(&format!("{prefix}_stops"), v.stops as f64)
        .counter(&format!("{prefix}_segments"), r.segments.len() as f64)
        .counter(&format!("{prefix}_iterations"), r.total_iterations as f64)
        .counter(&format!("{prefix}_cost"), r.total_cost)
        .counter(
            &format!("{prefix}_violation_max"),
            max(&|s| s.constraint_violation),
        )
        .counter(
            &format!("{prefix}_velocity_residual_max"),
            max(&|s| s.velocity_residual),
        )
        .counter(
            &format!("{prefix}_knots"),
            r.segments.iter().map(|s| s.intervals()).sum::<usize>() as f64,
        );
    report
        .metrics
        .insert(format!("{prefix}_seconds"), r.total_time.as_secs_f64());
    report
}

/// The counters `<prefix>_yardstick_*` of a plan's yardstick (`algorithms::trajopt::yardstick`:
/// the single NLP's objective toward the final goal, effort, duration, path length, margins),
/// the same in the `nlp` and the `peers` stage.
pub fn yardstick_counters(mut report: StageReport, prefix: &str, y: &Yardstick) -> StageReport {
    for (name, value) in y.entries() {
        report = report.counter(&format!("{prefix}_{name}"), value);
    }
    report
}

/// Why a plan failed, in one line.
fn failure(prefix: &str, r: &MultiResult) -> Option<String> {
    let bad = r
        .segments
        .iter()
        .position(|s| s.status != NlpStatus::Converged)?;
    let s = &r.segments[bad];
    Some(format!(
        "{prefix}: segment {bad} of {}: {:?} after {} iterations ({})",
        r.segments.len(),
        s.status,
        s.iterations,
        s.message
    ))
}

/// What the plans are solved in: the robot, the output, the obstacles and the start state.
struct Scene<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    output: &'a OutputMap,
    obstacles: &'a [waypoints::Obstacle],
    x0: &'a DVector<f64>,
}

/// The plans that ran, in order, as posed for the peers stage, and the targets they aimed at
/// (the staged plan's waypoints, the last the goal; or the one target).
struct Solved {
    runs: Vec<(&'static str, MultiResult)>,
    posed: Vec<PosedNlp>,
    targets: Vec<DVector<f64>>,
}

/// The staged plan's segment targets: the pomdp stage's waypoint centres after the start,
/// the last replaced by the goal.
fn waypoint_targets(
    plan: Plan,
    goal: Option<&DVector<f64>>,
    waypoints: Option<&Waypoints>,
) -> Result<Vec<DVector<f64>>> {
    let goal = goal.cloned().context("stages.nlp needs a `goal:`")?;
    let centres = waypoints.map_or(&[][..], |w| &w.centres[..]);
    if centres.len() < 2 {
        bail!("stages.nlp: the {plan:?} plan needs the waypoints of the pomdp stage")
    }
    let mut targets: Vec<DVector<f64>> = centres[1..]
        .iter()
        .map(|w| DVector::from_column_slice(w))
        .collect();
    *targets.last_mut().expect("at least one target") = goal;
    Ok(targets)
}

impl NlpStage {
    /// Solves the configured plans. A rejected start is the stage's `infeasible` report
    /// (`Err` inside), not an error.
    fn solve(
        &self,
        scene: &Scene,
        settings: &TrajoptSettings,
        goal: Option<&DVector<f64>>,
        waypoints: Option<&Waypoints>,
    ) -> Result<std::result::Result<Solved, StageReport>> {
        let cfg = &self.settings;
        let Scene {
            model: c,
            contacts: ctc,
            output,
            obstacles: obs,
            x0,
        } = *scene;
        let s = settings;
        let mut solver = solver(cfg.backend, &cfg.trajopt)?;
        let m = solver.as_mut();
        let mut runs = Vec::new();
        let mut push = |name, r: std::result::Result<MultiResult, TrajoptError>| match r {
            Ok(r) => {
                runs.push((name, r));
                Ok(None)
            }
            Err(TrajoptError::Start(why)) => Ok(Some(StageReport::failed(
                StageStatus::Infeasible,
                format!("{name}: {why}"),
            ))),
            Err(e) => Err(anyhow::Error::from(e)),
        };
        let posed = |plan, target: &DVector<f64>, settings: TrajoptSettings| PosedNlp {
            plan,
            start: x0.clone(),
            target: target.clone(),
            settings,
            backend: cfg.backend,
            waypoints: Vec::new(),
            handovers: Vec::new(),
        };
        let mut all_posed = Vec::new();
        let targets = match cfg.plan {
            Plan::Segment => {
                let y0 = output.value(c, &x0.rows(0, c.nv()).into_owned());
                let target = cfg.segment_target(&y0, goal)?;
                let r =
                    solve_segment(c, ctc, output, obs, x0, &target, s, m).map(|seg| MultiResult {
                        converged: seg.status == NlpStatus::Converged,
                        total_time: seg.wall_time,
                        total_iterations: seg.iterations,
                        total_cost: seg.cost,
                        segments: vec![seg],
                    });
                if let Some(rejected) = push("segment", r)? {
                    return Ok(Err(rejected));
                }
                all_posed.push(posed("segment", &target, s.clone()));
                vec![target]
            }
            plan => {
                let targets = waypoint_targets(plan, goal, waypoints)?;
                let last = targets.last().expect("a target");
                if matches!(plan, Plan::Staged | Plan::Compare) {
                    let r = solve_staged(c, ctc, output, obs, x0, &targets, s, m);
                    let handovers = r.as_ref().map_or(Vec::new(), |r| {
                        std::iter::once(x0.clone())
                            .chain(r.segments.iter().map(|seg| seg.final_state()))
                            .take(r.segments.len())
                            .collect()
                    });
                    if let Some(rejected) = push("staged", r)? {
                        return Ok(Err(rejected));
                    }
                    all_posed.push(PosedNlp {
                        waypoints: targets.clone(),
                        handovers,
                        ..posed("staged", last, s.clone())
                    });
                }
                if matches!(plan, Plan::Single | Plan::Compare) {
                    let n_total = s.knots * targets.len();
                    let r = solve_single(c, ctc, output, obs, x0, last, n_total, s, m);
                    if let Some(rejected) = push("single", r)? {
                        return Ok(Err(rejected));
                    }
                    let single = TrajoptSettings {
                        knots: n_total,
                        ..s.clone()
                    };
                    all_posed.push(posed("single", last, single));
                }
                targets
            }
        };
        Ok(Ok(Solved {
            runs,
            posed: all_posed,
            targets,
        }))
    }
}

/// The independent check of every plan against the final target, and the stage's report:
/// failures, each plan's counters and yardstick, and the output errors.
fn judge(scene: &Scene, solved: &Solved, s: &TrajoptSettings) -> StageReport {
    let Scene {
        model, contacts, ..
    } = *scene;
    let (runs, targets) = (&solved.runs, &solved.targets);
    let tolerances = plan_tolerances(s, scene.output.axes.len());
    let goal_of = targets.last();
    let checks: Vec<Verification> = runs
        .iter()
        .map(|(_, r)| {
            verify(
                model,
                contacts,
                scene.output,
                &r.segments,
                scene.obstacles,
                goal_of,
                &tolerances,
            )
        })
        .collect();
    let mut failures: Vec<String> = runs.iter().filter_map(|(p, r)| failure(p, r)).collect();
    for ((p, r), v) in runs.iter().zip(&checks) {
        // A plan that stopped early fails verify on its goal; that is said by `failure`.
        if r.converged && !v.passed() {
            failures.push(format!("{p}: verify failed: {}", v.failures.join(", ")));
        }
    }
    let mut report = if failures.is_empty() {
        StageReport::ok()
    } else {
        StageReport::failed(StageStatus::SolverFailure, failures.join("; "))
    };
    for ((prefix, r), v) in runs.iter().zip(&checks) {
        report = summarise(report, prefix, r, v);
        if let Some(goal) = goal_of {
            let y = yardstick(model, contacts, &r.segments, scene.x0, goal, s);
            report = yardstick_counters(report, prefix, &y);
        }
    }
    report = report.counter("iterations", runs[0].1.total_iterations as f64);
    if let [(_, staged), (_, single)] = runs.as_slice() {
        report.metrics.insert(
            "single_over_staged".into(),
            single.total_time.as_secs_f64() / staged.total_time.as_secs_f64().max(1e-12),
        );
    }
    output_errors(report, runs, targets)
}

/// Per plan, `|f_y(q_N) - y^f|_inf` of its last segment against that segment's target, and
/// against the final target (the goal).
fn output_errors(
    mut report: StageReport,
    runs: &[(&'static str, MultiResult)],
    targets: &[DVector<f64>],
) -> StageReport {
    for (prefix, r) in runs {
        let Some(y) = r.segments.last().and_then(|s| s.outputs.last()) else {
            continue;
        };
        let own = if *prefix == "staged" {
            targets.get(r.segments.len() - 1)
        } else {
            targets.last()
        };
        if let (Some(own), Some(last)) = (own, targets.last()) {
            report = report
                .counter(&format!("{prefix}_final_output_error"), (y - own).amax())
                .counter(&format!("{prefix}_goal_error"), (y - last).amax());
        }
    }
    report
}

impl Stage for NlpStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model, contacts, ..
        } = ctx.products.get::<Robot>()?;
        let output = trajopt_output(&ctx.products.get::<Output>()?.0)?;
        let x0 = ctx.products.get::<StartState>()?.0.clone();
        let goal = ctx
            .experiment
            .goal
            .as_deref()
            .map(DVector::from_column_slice);
        let obstacles: Vec<waypoints::Obstacle> = ctx
            .experiment
            .obstacles
            .iter()
            .map(|o| o.to_algorithms())
            .collect();
        let mut settings = self.settings.trajopt.clone();
        settings.terminal_tolerance.get_or_insert(GOAL_TOLERANCE);
        let waypoints = ctx.products.find::<Waypoints>();
        if let Some(w) = waypoints.filter(|w| w.cell_half_size > 0.0) {
            settings.waypoint_tolerance.get_or_insert(w.cell_half_size);
        }
        let scene = Scene {
            model,
            contacts,
            output: &output,
            obstacles: &obstacles,
            x0: &x0,
        };
        let solved = match self.solve(&scene, &settings, goal.as_ref(), waypoints)? {
            Ok(solved) => solved,
            Err(rejected) => return Ok(rejected),
        };
        let report = judge(&scene, &solved, &settings);
        // The table holds every plan; the recording and the figure show the first (the staged
        // one when both ran), with the targets it aimed at.
        let Solved {
            runs,
            posed,
            targets,
        } = solved;
        let joint_names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
        let tables: Vec<(&str, &MultiResult)> = runs.iter().map(|(p, r)| (*p, r)).collect();
        write_table(ctx, &tables, &joint_names, "trajectory.parquet")?;
        let (plan, shown) = &runs[0];
        let shown_targets = if *plan == "single" {
            targets[targets.len() - 1..].to_vec()
        } else {
            targets
        };
        write_recording(ctx, shown, &joint_names, &shown_targets)?;
        ctx.products.put(Trajectory {
            plan,
            dt: settings.dt,
            segments: shown.segments.clone(),
            others: runs[1..]
                .iter()
                .map(|(p, r)| (*p, r.segments.clone()))
                .collect(),
            targets: shown_targets,
            joint_names,
            posed,
        });
        Ok(report)
    }
}

/// `trajectory.parquet` (or `file`, in the same schema): one row per knot of every plan's
/// segments.
pub fn write_table(
    ctx: &RunContext,
    runs: &[(&str, &MultiResult)],
    joint_names: &[String],
    file: &str,
) -> Result<()> {
    let model = &ctx.products.get::<Robot>()?.model;
    let knots = || {
        runs.iter().flat_map(|(plan, r)| {
            let mut t0 = 0.0;
            r.segments.iter().enumerate().flat_map(move |(i, seg)| {
                let start = t0;
                t0 += (seg.q.len() - 1) as f64 * seg.dt;
                (0..seg.q.len()).map(move |k| (*plan, i, k, start + k as f64 * seg.dt, seg))
            })
        })
    };
    let float = |name: String, f: &dyn Fn(&SegmentResult, usize) -> f64| {
        Column::new(
            name,
            knots().map(|(_, _, k, _, s)| f(s, k)).collect::<Vec<f64>>(),
        )
    };
    let optional = |name: String, f: &dyn Fn(&SegmentResult, usize) -> Option<f64>| {
        let values: Vec<Option<f64>> = knots().map(|(_, _, k, _, s)| f(s, k)).collect();
        Column::new(name, values)
    };
    let mut columns = vec![
        Column::new(
            "plan",
            knots().map(|(p, ..)| p.to_string()).collect::<Vec<_>>(),
        ),
        Column::new(
            "segment",
            knots().map(|(_, i, ..)| i as u32).collect::<Vec<_>>(),
        ),
        Column::new(
            "knot",
            knots().map(|(_, _, k, ..)| k as u32).collect::<Vec<_>>(),
        ),
        Column::new("t", knots().map(|(_, _, _, t, _)| t).collect::<Vec<_>>()),
    ];
    for (j, name) in joint_names.iter().enumerate() {
        columns.push(float(format!("q.{name}"), &|s, k| s.q[k][j]));
    }
    for (j, name) in joint_names.iter().enumerate() {
        columns.push(float(format!("qd.{name}"), &|s, k| s.qd[k][j]));
    }
    for (i, &j) in model.actuated.iter().enumerate() {
        let name = &joint_names[j];
        columns.push(optional(format!("u.{name}"), &|s, k| {
            s.u.get(k).map(|u| u[i])
        }));
    }
    let nc = runs[0]
        .1
        .segments
        .first()
        .and_then(|s| s.f.first())
        .map_or(0, |f| f.len());
    for i in 0..nc {
        columns.push(optional(format!("f.{i}"), &|s, k| s.f.get(k).map(|f| f[i])));
    }
    let ny = runs[0].1.segments.first().map_or(0, |s| s.outputs[0].len());
    for i in 0..ny {
        columns.push(float(format!("y.{i}"), &|s, k| s.outputs[k][i]));
    }
    write_columns(columns, &ctx.run_dir.join(file))
}

/// The recording's `/nlp/*` topics for one plan: a segment's last knot is the next one's first,
/// so it is written once.
fn write_recording(
    ctx: &mut RunContext,
    result: &MultiResult,
    joint_names: &[String],
    targets: &[DVector<f64>],
) -> Result<()> {
    let model = &ctx.products.get::<Robot>()?.model;
    let view = crate::robot_view::RobotView::new(model)?;
    if let Some(view) = &view {
        ctx.recorder.robot_description(&view.urdf)?;
    }
    let mut data = robots::Data::new(model);
    let mut path = Vec::new();
    let mut t0 = 0.0;
    for (i, seg) in result.segments.iter().enumerate() {
        let last = i + 1 == result.segments.len();
        for k in 0..seg.q.len() {
            if k + 1 == seg.q.len() && !last {
                continue;
            }
            let t = t0 + k as f64 * seg.dt;
            if let Some(view) = &view {
                let transforms = view.transforms(model, &mut data, &seg.q[k]);
                ctx.recorder
                    .frame_transforms("/nlp/transforms", t, &transforms)?;
            }
            let effort = seg
                .u
                .get(k)
                .map(|u| robots::discrete::actuation(model, u).as_slice().to_vec())
                .unwrap_or_default();
            ctx.recorder.joint_state(
                "/nlp/joint_states",
                t,
                joint_names,
                seg.q[k].as_slice(),
                seg.qd[k].as_slice(),
                &effort,
            )?;
            if let Some(f) = seg.f.get(k) {
                let names: Vec<String> = (0..f.len()).map(|j| format!("f.{j}")).collect();
                ctx.recorder
                    .wrenches("/nlp/wrenches", t, &names, f.as_slice())?;
            }
            path.push(point3(&seg.outputs[k]));
        }
        t0 += (seg.q.len() - 1) as f64 * seg.dt;
    }
    let boxes: Vec<SceneBox> = targets
        .iter()
        .enumerate()
        .map(|(k, t)| SceneBox {
            id: format!("target_{k}"),
            center: point3(t),
            size: [0.004; 3],
            rgba: [0.1, 0.3, 0.9, 0.8],
        })
        .collect();
    ctx.recorder.scene("/nlp/output_path", 0.0, &boxes, &path)
}
