//! The `reachability` stage (paper Section 6): forward reachable sets by full-state or
//! boundary-state propagation (Algorithm 1), or epsilon-RandUP (`stages.reachability.mode`),
//! with the settings of `algorithms::reachability::ReachabilitySettings`.
//!
//! - Without a `pomdp` stage before it, it propagates from the run's start state over its own
//!   `steps` and `dt` (one segment, number 0).
//! - After a `pomdp` stage, it runs the sequential analysis of Section 6.5 between consecutive
//!   waypoint cells (half size `eps_y`); a cell that is not reached ends the run with status
//!   `unreachable`, naming the segment.
//! - Full propagation that would exceed `memory_budget_mib` stops with status `memory_budget`
//!   (a status of its own rather than `out_of_budget`, which is about time and iteration
//!   budgets: here the stop is the expected outcome of Fig. 6, and the counters
//!   `memory_budget_step` and `memory_needed_bytes` record where it stopped).
//!
//! Outputs:
//! - `reachability.parquet`: one row per recorded output: `mode`, `segment`, `step`, `t`
//!   (`step * dt`, within the segment), `y.0`, `y.1` (and `y.2`), `boundary` (the state was
//!   propagated as a boundary state, or is a vertex of the RandUP hull). With
//!   `keep_outputs_per_step` set, the non-boundary outputs of each step are evenly strided.
//! - `reachability.json`: per segment, the per-step arrays (states reached, states propagated,
//!   boundary states, propagations, infeasible, dead states, seconds, bytes), its status and the step that
//!   reached the next cell.
//! - The recording: `/reachability/outputs` (a `foxglove.PointCloud` per segment and step, at
//!   `t` of the step plus the segment's offset) and `/reachability/boundary` (the hull's ring of
//!   each step as a `foxglove.SceneUpdate` line; 2-D outputs only, drawn at z = 0).
//! - Counters: totals over the segments (states, boundary states, propagations, infeasible, dead states (no admissible input),
//!   steps), the acceptance rate (drawn inputs that pass the checks), the peak of the stored
//!   memory, segments and reached segments. Metrics: seconds in all, per step and per
//!   propagation.

use anyhow::Result;
use nalgebra::DVector;

use super::model::{Output, Robot};
use super::pomdp::Waypoints;
use super::products::{Product, ProductId};
use super::srs::point3;
use super::start::StartState;
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::records::StageStatus;
use crate::table::{write_columns, Column};
use algorithms::reachability::{
    propagate, sequential, ReachProblem, ReachStatus, ReachabilitySettings, SegmentReach,
};

/// What the stage leaves for the figures.
#[derive(Clone, Debug)]
pub struct ReachabilityRun {
    pub mode: &'static str,
    pub dt: f64,
    pub segments: Vec<SegmentReach>,
}

impl Product for ReachabilityRun {
    const MADE_BY: &'static str = "the reachability stage";
}

pub struct ReachabilityStage {
    settings: ReachabilitySettings,
}

impl StageKind for ReachabilityStage {
    const NAME: &'static str = "reachability";
    type Settings = ReachabilitySettings;

    fn settings(stages: &StagesConfig) -> Option<&ReachabilitySettings> {
        stages.reachability.as_ref()
    }

    /// Through the pomdp stage's waypoints when it ran, else one segment from the start.
    fn requires(_experiment: &Experiment) -> Vec<Need> {
        vec![
            Need::product::<Robot>(),
            Need::product::<StartState>(),
            Need::product::<Output>(),
        ]
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<ReachabilityRun>()]
    }

    fn validate(settings: &ReachabilitySettings, _experiment: &Experiment) -> Vec<SettingsError> {
        settings.problems()
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.reachability.clone().unwrap_or_default(),
        }
    }
}

/// The most points drawn per step in the recording.
const MAX_RECORDED_POINTS: usize = 5000;

impl Stage for ReachabilityStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model, contacts, ..
        } = ctx.products.get::<Robot>()?;
        let Output(output) = ctx.products.get::<Output>()?.clone();
        let x0 = ctx.products.get::<StartState>()?.0.clone();
        let problem = ReachProblem {
            model,
            contacts,
            output,
        };
        let s = &self.settings;
        let started = std::time::Instant::now();
        let waypoints = ctx.products.find::<Waypoints>();
        let (segments, unreachable) = if let Some(w) = waypoints.filter(|w| w.centres.len() >= 2) {
            let r = sequential(&problem, &x0, &w.centres, w.cell_half_size, s, ctx.seed)?;
            (r.segments, r.unreachable)
        } else {
            let result = propagate(&problem, &[x0], s, ctx.seed, None)?;
            (
                vec![SegmentReach {
                    segment: 0,
                    result,
                    reached_step: None,
                }],
                None,
            )
        };
        let elapsed = started.elapsed().as_secs_f64();
        let mode = s.mode.name();

        let mut report = StageReport::ok();
        let budget = segments.iter().find_map(|g| match g.result.status {
            ReachStatus::MemoryBudget { step, bytes_needed } => {
                Some((g.segment, step, bytes_needed))
            }
            _ => None,
        });
        if let Some((seg, step, bytes)) = budget {
            report = StageReport::failed(
                StageStatus::MemoryBudget,
                format!(
                    "segment {seg}: the memory budget ({} MiB) stops {mode} propagation after step {step}: step {} would need {:.1} MiB",
                    s.memory_budget_mib,
                    step + 1,
                    bytes as f64 / 1048576.0
                ),
            )
            .counter("memory_budget_step", step as f64)
            .counter("memory_needed_bytes", bytes as f64);
        } else if let Some(seg) = unreachable {
            report = StageReport::failed(
                StageStatus::Unreachable,
                format!(
                    "segment {seg} (waypoint {seg} -> {}): the next cell is not reached within {} steps of {} s",
                    seg + 1,
                    s.steps,
                    s.dt
                ),
            )
            .counter("unreachable_segment", seg as f64);
        } else if let Some(g) = segments
            .iter()
            .find(|g| matches!(g.result.status, ReachStatus::Exhausted { .. }))
        {
            report = StageReport::failed(
                StageStatus::Infeasible,
                format!(
                    "segment {}: no feasible propagation ({:?})",
                    g.segment, g.result.status
                ),
            );
        }
        let sum = |f: &dyn Fn(&algorithms::reachability::StepStats) -> f64| -> f64 {
            segments
                .iter()
                .flat_map(|g| g.result.stats.iter())
                .map(f)
                .sum()
        };
        let steps: usize = segments.iter().map(|g| g.result.stats.len()).sum();
        report = report
            .counter("segments", segments.len() as f64)
            .counter(
                "reached_segments",
                segments.iter().filter(|g| g.reached_step.is_some()).count() as f64,
            )
            .counter("steps", steps as f64)
            .counter("states", sum(&|t| t.reached as f64))
            .counter("propagated_states", sum(&|t| t.propagated_from as f64))
            .counter("boundary_states", sum(&|t| t.boundary_states as f64))
            .counter("propagations", sum(&|t| t.propagations as f64))
            .counter("infeasible", sum(&|t| t.infeasible as f64))
            .counter("dead_states", sum(&|t| t.dead_states as f64))
            .counter(
                "peak_bytes",
                segments
                    .iter()
                    .map(|g| g.result.peak_bytes)
                    .max()
                    .unwrap_or(0) as f64,
            )
            .counter(
                "recorded_outputs",
                segments
                    .iter()
                    .map(|g| g.result.reached.len())
                    .sum::<usize>() as f64,
            );
        report
            .metrics
            .insert("propagation_seconds".into(), sum(&|t| t.seconds));
        report.metrics.insert("stage_seconds".into(), elapsed);
        report.metrics.insert(
            "seconds_per_step".into(),
            sum(&|t| t.seconds) / steps.max(1) as f64,
        );
        // Issue 27: the share of drawn inputs that pass the step's checks (deterministic: a
        // counter), and the cost of one propagation (a timing metric).
        let propagations = sum(&|t| t.propagations as f64);
        report = report.counter(
            "acceptance_rate",
            1.0 - sum(&|t| t.infeasible as f64) / propagations.max(1.0),
        );
        report.metrics.insert(
            "seconds_per_propagation".into(),
            sum(&|t| t.seconds) / propagations.max(1.0),
        );

        write_outputs(ctx, mode, s.dt, &segments)?;
        ctx.products.put(ReachabilityRun {
            mode,
            dt: s.dt,
            segments,
        });
        Ok(report)
    }
}

/// `reachability.parquet`, `reachability.json` and the recording.
fn write_outputs(
    ctx: &mut RunContext,
    mode: &str,
    dt: f64,
    segments: &[SegmentReach],
) -> Result<()> {
    let ny = segments.first().map_or(2, |g| g.result.reached.ny);
    let mut seg_col = Vec::new();
    let mut step_col = Vec::new();
    let mut t_col = Vec::new();
    let mut y_cols: Vec<Vec<f64>> = vec![Vec::new(); ny];
    let mut boundary_col = Vec::new();
    for g in segments {
        let r = &g.result.reached;
        for i in 0..r.len() {
            seg_col.push(g.segment as u32);
            step_col.push(r.step[i]);
            t_col.push(r.step[i] as f64 * dt);
            for (k, col) in y_cols.iter_mut().enumerate() {
                col.push(r.output(i)[k]);
            }
            boundary_col.push(r.boundary[i]);
        }
    }
    let n = seg_col.len();
    let mut columns = vec![
        Column::new("mode", vec![mode.to_string(); n]),
        Column::new("segment", seg_col),
        Column::new("step", step_col),
        Column::new("t", t_col),
    ];
    for (k, col) in y_cols.into_iter().enumerate() {
        columns.push(Column::new(format!("y.{k}"), col));
    }
    columns.push(Column::new("boundary", boundary_col));
    write_columns(columns, &ctx.run_dir.join("reachability.parquet"))?;

    let json: Vec<serde_json::Value> = segments
        .iter()
        .map(|g| {
            let st = &g.result.stats;
            let col = |f: &dyn Fn(&algorithms::reachability::StepStats) -> f64| -> Vec<f64> {
                st.iter().map(f).collect()
            };
            let (budget_step, needed) = match g.result.status {
                ReachStatus::MemoryBudget { step, bytes_needed } => {
                    (Some(step), Some(bytes_needed))
                }
                _ => (None, None),
            };
            serde_json::json!({
                "segment": g.segment, "mode": mode, "dt": dt,
                "status": g.result.status.name(), "reached_step": g.reached_step,
                "memory_budget_step": budget_step, "memory_needed_bytes": needed,
                "input_mean": g.result.input_mean.as_slice(),
                "input_std": g.result.input_std.as_slice(),
                "step": col(&|t| t.iteration as f64),
                "states": col(&|t| t.reached as f64),
                "propagated_states": col(&|t| t.propagated_from as f64),
                "inputs_per_state": col(&|t| t.inputs_per_state as f64),
                "boundary_states": col(&|t| t.boundary_states as f64),
                "propagations": col(&|t| t.propagations as f64),
                "infeasible": col(&|t| t.infeasible as f64),
                "dead_states": col(&|t| t.dead_states as f64),
                "seconds": col(&|t| t.seconds),
                "bytes": col(&|t| t.bytes as f64),
                "peak_bytes": g.result.peak_bytes,
            })
        })
        .collect();
    crate::records::write_file(
        &ctx.run_dir.join("reachability.json"),
        serde_json::to_string(&json)?,
    )?;

    // The recording: outputs per step, and the hull's ring per step (2-D).
    let mut offset = 0.0;
    for g in segments {
        let r = &g.result;
        for k in 0..=r.last_step() {
            let pts = r.reached.of_step(k);
            let stride = pts.len().div_ceil(MAX_RECORDED_POINTS).max(1);
            let points: Vec<[f64; 3]> = pts
                .iter()
                .step_by(stride)
                .map(|y| point3(&DVector::from_column_slice(y)))
                .collect();
            let t = offset + k as f64 * dt;
            ctx.recorder
                .point_cloud("/reachability/outputs", t, &points)?;
            if ny == 2 {
                for ring in r.hull(Some(k)).rings() {
                    let line: Vec<[f64; 3]> = ring.iter().map(|p| [p[0], p[1], 0.0]).collect();
                    ctx.recorder
                        .scene("/reachability/boundary", t, &[], &line)?;
                }
            }
        }
        offset += r.last_step() as f64 * dt;
    }
    Ok(())
}
