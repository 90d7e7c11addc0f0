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
//! The start is the statically balanced configuration nearest to `robot.q_init` at rest
//! (`start: balanced`, the default: at the paper's `q_init` Draco's COM is 0.14 m ahead of its
//! sole centre, so a start at rest there is infeasible, DESIGN.md 4), or `q_init` at rest
//! (`start: q_init`), which the start check then accepts or rejects with status `infeasible`.
//!
//! Counters: status per plan (`*_converged`), segments, iterations, costs, constraint
//! violations, the velocity-level contact residual, the final output error against the last
//! segment's target (`*_final_output_error`) and against the goal (`*_goal_error`); metrics: solve
//! seconds per plan and `single_over_staged`. Outputs beside the recording:
//! `trajectory.parquet` (one row per knot of the executed plan: `plan`, `segment`, `knot`, `t`,
//! `q.<joint>`, `qd.<joint>`, `u.<joint>`, `f.<i>`, `y.<i>`; `u` and `f` are null at a
//! segment's last knot). The recording holds the joint states (`/nlp/joint_states`), the
//! contact wrenches (`/nlp/wrenches`) and the output path with the targets (`/nlp/output_path`).

use anyhow::{bail, Context, Result};
use nalgebra::DVector;
use polars::prelude::Column;
use serde::{Deserialize, Serialize};

use super::srs::point3;
use super::{RunContext, Stage, StageReport};
use crate::recorder::SceneBox;
use crate::records::{write_columns, StageStatus};
use algorithms::nlp::{InteriorPoint, NlpSolver, NlpStatus};
use algorithms::srs;
use algorithms::trajopt::{
    balanced_start, solve_segment, solve_single, solve_staged, BalanceSettings, MultiResult,
    OutputMap, TrajoptError, TrajoptSettings,
};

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

/// The start state of the optimisation.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// The statically balanced configuration nearest to `q_init`, at rest.
    #[default]
    Balanced,
    /// `q_init` at rest, as given.
    QInit,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NlpStageConfig {
    #[serde(default)]
    pub backend: Backend,
    #[serde(default)]
    pub plan: Plan,
    #[serde(default)]
    pub start: StartKind,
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
    /// Checks the settings that do not need the model; returns `(field, reason)`.
    pub fn validate(&self, output_dim: Option<usize>) -> Result<(), (String, String)> {
        if let Err(e) = self.trajopt.validate() {
            return Err(("stages.nlp.trajopt".into(), e.to_string()));
        }
        if self.target.is_some() && self.target_offset.is_some() {
            return Err((
                "stages.nlp.target_offset".into(),
                "give either target or target_offset, not both".into(),
            ));
        }
        if self.plan != Plan::Segment && (self.target.is_some() || self.target_offset.is_some()) {
            return Err((
                "stages.nlp.target".into(),
                "only the segment plan takes a target; the others aim at the goal".into(),
            ));
        }
        for (field, v) in [
            ("target", &self.target),
            ("target_offset", &self.target_offset),
        ] {
            if let (Some(v), Some(dim)) = (v, output_dim) {
                if v.len() != dim || v.iter().any(|x| !x.is_finite()) {
                    return Err((
                        format!("stages.nlp.{field}"),
                        format!("expected {dim} finite values, one per output axis"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The optimised trajectory of the executed plan, for the figures.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub plan: &'static str,
    pub dt: f64,
    /// Per segment: `q_k` and `f_y(q_k)` for `k = 0..=N`.
    pub segments: Vec<(Vec<DVector<f64>>, Vec<DVector<f64>>)>,
    /// The segments' targets.
    pub targets: Vec<DVector<f64>>,
    pub joint_names: Vec<String>,
}

pub struct NlpStage {
    settings: NlpStageConfig,
}

impl NlpStage {
    pub fn new(settings: NlpStageConfig) -> Self {
        Self { settings }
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

/// Adds the counters and metric of one plan's result under `prefix`.
fn summarise(mut report: StageReport, prefix: &str, r: &MultiResult) -> StageReport {
    let max = |f: &dyn Fn(&algorithms::trajopt::SegmentResult) -> f64| {
        r.segments.iter().map(f).fold(0.0, f64::max)
    };
    report = report
        .counter(
            &format!("{prefix}_converged"),
            f64::from(u8::from(r.converged)),
        )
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
            r.segments.iter().map(|s| s.u.len()).sum::<usize>() as f64,
        );
    report
        .metrics
        .insert(format!("{prefix}_seconds"), r.total_time.as_secs_f64());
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

impl Stage for NlpStage {
    fn name(&self) -> &'static str {
        "nlp"
    }

    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let model = ctx
            .model
            .as_ref()
            .context("no model: the model stage did not run")?;
        let output = match &ctx.output {
            Some(srs::OutputMap::FramePosition { frame, axes }) => OutputMap {
                frame: *frame,
                axes: axes.clone(),
            },
            Some(srs::OutputMap::Com { .. }) => {
                bail!("stages.nlp: the trajectory optimiser supports frame_position outputs only")
            }
            None => bail!("stages.nlp needs an `output:` section"),
        };
        let cfg = &self.settings;
        let nv = model.nv();
        let q0 = match cfg.start {
            StartKind::QInit => ctx.q_init.clone(),
            StartKind::Balanced => {
                match balanced_start(
                    model,
                    &ctx.contacts,
                    &ctx.q_init,
                    &BalanceSettings::default(),
                ) {
                    Ok(b) => b.q,
                    Err(status) => {
                        return Ok(StageReport::failed(
                            StageStatus::Infeasible,
                            format!("no statically balanced start near q_init ({status:?})"),
                        ))
                    }
                }
            }
        };
        let mut x0 = DVector::zeros(2 * nv);
        x0.rows_mut(0, nv).copy_from(&q0);
        let y0 = output.value(model, &q0);
        let goal = ctx
            .experiment
            .goal
            .as_deref()
            .map(DVector::from_column_slice);
        let mut solver = solver(cfg.backend, &cfg.trajopt)?;
        let waypoint_targets = || -> Result<Vec<DVector<f64>>> {
            let goal = goal.clone().context("stages.nlp needs a `goal:`")?;
            if ctx.waypoints.len() < 2 {
                bail!(
                    "stages.nlp: the {:?} plan needs the waypoints of the pomdp stage",
                    cfg.plan
                )
            }
            let mut targets: Vec<DVector<f64>> = ctx.waypoints[1..]
                .iter()
                .map(|w| DVector::from_column_slice(w))
                .collect();
            *targets.last_mut().expect("at least one target") = goal;
            Ok(targets)
        };
        let s = &cfg.trajopt;
        let attempt = |r: std::result::Result<MultiResult, TrajoptError>| match r {
            Ok(r) => Ok(Ok(r)),
            Err(TrajoptError::Start(why)) => Ok(Err(why.to_string())),
            Err(e) => Err(anyhow::Error::from(e)),
        };
        let m = solver.as_mut();
        let (c, ctc) = (model, &ctx.contacts);
        let (runs, targets): (Vec<(&'static str, MultiResult)>, Vec<DVector<f64>>) = {
            let mut runs = Vec::new();
            let targets = match cfg.plan {
                Plan::Segment => {
                    let target = match (&cfg.target, &cfg.target_offset, &goal) {
                        (Some(t), _, _) => DVector::from_column_slice(t),
                        (None, Some(d), _) => &y0 + DVector::from_column_slice(d),
                        (None, None, Some(g)) => g.clone(),
                        (None, None, None) => {
                            bail!("stages.nlp: give a target, a target_offset or a goal")
                        }
                    };
                    let r =
                        solve_segment(c, ctc, &output, &x0, &target, s, m).map(|seg| MultiResult {
                            converged: seg.status == NlpStatus::Converged,
                            total_time: seg.wall_time,
                            total_iterations: seg.iterations,
                            total_cost: seg.cost,
                            segments: vec![seg],
                        });
                    match attempt(r)? {
                        Ok(r) => runs.push(("segment", r)),
                        Err(why) => return Ok(StageReport::failed(StageStatus::Infeasible, why)),
                    }
                    vec![target]
                }
                plan => {
                    let targets = waypoint_targets()?;
                    if matches!(plan, Plan::Staged | Plan::Compare) {
                        match attempt(solve_staged(c, ctc, &output, &x0, &targets, s, m))? {
                            Ok(r) => runs.push(("staged", r)),
                            Err(why) => {
                                return Ok(StageReport::failed(StageStatus::Infeasible, why))
                            }
                        }
                    }
                    if matches!(plan, Plan::Single | Plan::Compare) {
                        let goal = targets.last().expect("a target").clone();
                        let n_total = s.knots * targets.len();
                        match attempt(solve_single(c, ctc, &output, &x0, &goal, n_total, s, m))? {
                            Ok(r) => runs.push(("single", r)),
                            Err(why) => {
                                return Ok(StageReport::failed(StageStatus::Infeasible, why))
                            }
                        }
                    }
                    if plan == Plan::Single {
                        vec![targets.last().expect("a target").clone()]
                    } else {
                        targets
                    }
                }
            };
            (runs, targets)
        };
        let failures: Vec<String> = runs.iter().filter_map(|(p, r)| failure(p, r)).collect();
        let mut report = if failures.is_empty() {
            StageReport::ok()
        } else {
            StageReport::failed(StageStatus::SolverFailure, failures.join("; "))
        };
        for (prefix, r) in &runs {
            report = summarise(report, prefix, r);
        }
        report = report.counter("iterations", runs[0].1.total_iterations as f64);
        if let [(_, staged), (_, single)] = runs.as_slice() {
            report.metrics.insert(
                "single_over_staged".into(),
                single.total_time.as_secs_f64() / staged.total_time.as_secs_f64().max(1e-12),
            );
        }
        // Per plan, `|f_y(q_N) - y^f|_inf` of its last segment against that segment's target,
        // and against the final target (the goal).
        for (prefix, r) in &runs {
            let Some(y) = r.segments.last().and_then(|s| s.outputs.last()) else {
                continue;
            };
            let own = if *prefix == "single" {
                targets.last()
            } else {
                targets.get(r.segments.len() - 1)
            };
            if let (Some(own), Some(last)) = (own, targets.last()) {
                report = report
                    .counter(&format!("{prefix}_final_output_error"), (y - own).amax())
                    .counter(&format!("{prefix}_goal_error"), (y - last).amax());
            }
        }
        // The figures, the table and the recording show the first plan (the staged one when
        // both ran).
        let (plan, shown) = &runs[0];
        let joint_names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
        write_trajectory(ctx, plan, shown, &joint_names, &targets)?;
        ctx.trajectory = Some(Trajectory {
            plan,
            dt: s.dt,
            segments: shown
                .segments
                .iter()
                .map(|seg| (seg.q.clone(), seg.outputs.clone()))
                .collect(),
            targets,
            joint_names,
        });
        Ok(report)
    }
}

/// `trajectory.parquet` and the recording's `/nlp/*` topics.
fn write_trajectory(
    ctx: &mut RunContext,
    plan: &str,
    result: &MultiResult,
    joint_names: &[String],
    targets: &[DVector<f64>],
) -> Result<()> {
    let model = ctx.model.as_ref().context("no model")?;
    let (nv, nu) = (model.nv(), model.nu());
    let nc = result
        .segments
        .first()
        .and_then(|s| s.f.first())
        .map_or(0, |f| f.len());
    let ny = targets.first().map_or(0, |t| t.len());
    let actuated: Vec<String> = model
        .actuated
        .iter()
        .map(|&j| joint_names[j].clone())
        .collect();
    let mut segment_col = Vec::new();
    let mut knot_col = Vec::new();
    let mut time = Vec::new();
    let mut q_cols = vec![Vec::new(); nv];
    let mut qd_cols = vec![Vec::new(); nv];
    let mut u_cols: Vec<Vec<Option<f64>>> = vec![Vec::new(); nu];
    let mut f_cols: Vec<Vec<Option<f64>>> = vec![Vec::new(); nc];
    let mut y_cols = vec![Vec::new(); ny];
    let mut path = Vec::new();
    let mut t0 = 0.0;
    for (i, seg) in result.segments.iter().enumerate() {
        for k in 0..seg.q.len() {
            let t = t0 + k as f64 * seg.dt;
            segment_col.push(i as u32);
            knot_col.push(k as u32);
            time.push(t);
            for j in 0..nv {
                q_cols[j].push(seg.q[k][j]);
                qd_cols[j].push(seg.qd[k][j]);
            }
            for (j, col) in u_cols.iter_mut().enumerate() {
                col.push(seg.u.get(k).map(|u| u[j]));
            }
            for (j, col) in f_cols.iter_mut().enumerate() {
                col.push(seg.f.get(k).map(|f| f[j]));
            }
            for (j, col) in y_cols.iter_mut().enumerate() {
                col.push(seg.outputs[k][j]);
            }
            // The recording: a segment's last knot is the next one's first, so skip it there.
            if k + 1 < seg.q.len() || i + 1 == result.segments.len() {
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
                    let names: Vec<String> = (0..nc).map(|j| format!("f.{j}")).collect();
                    ctx.recorder
                        .wrenches("/nlp/wrenches", t, &names, f.as_slice())?;
                }
                path.push(point3(&seg.outputs[k]));
            }
        }
        t0 += (seg.q.len() - 1) as f64 * seg.dt;
    }
    let side = 0.004;
    let boxes: Vec<SceneBox> = targets
        .iter()
        .enumerate()
        .map(|(k, t)| SceneBox {
            id: format!("target_{k}"),
            center: point3(t),
            size: [side; 3],
            rgba: [0.1, 0.3, 0.9, 0.8],
        })
        .collect();
    ctx.recorder.scene("/nlp/output_path", 0.0, &boxes, &path)?;
    let mut columns = vec![
        Column::new("plan".into(), vec![plan.to_string(); time.len()]),
        Column::new("segment".into(), segment_col),
        Column::new("knot".into(), knot_col),
        Column::new("t".into(), time),
    ];
    for (j, name) in joint_names.iter().enumerate() {
        columns.push(Column::new(format!("q.{name}").into(), q_cols[j].clone()));
    }
    for (j, name) in joint_names.iter().enumerate() {
        columns.push(Column::new(format!("qd.{name}").into(), qd_cols[j].clone()));
    }
    for (j, name) in actuated.iter().enumerate() {
        columns.push(Column::new(format!("u.{name}").into(), u_cols[j].clone()));
    }
    for (j, col) in f_cols.into_iter().enumerate() {
        columns.push(Column::new(format!("f.{j}").into(), col));
    }
    for (j, col) in y_cols.into_iter().enumerate() {
        columns.push(Column::new(format!("y.{j}").into(), col));
    }
    write_columns(columns, &ctx.run_dir.join("trajectory.parquet"))
}
