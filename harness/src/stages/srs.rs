//! The `srs` stage: the samplewise reachable set (paper Section 4.1) from `sampling:`
//! (`mu_x = [q_init; 0]`, `Sigma_x` diagonal) with the `stages.srs` solver settings.
//!
//! Counters: samples, kept, rejections by reason, QPs solved, projection iterations (total as
//! `iterations`, mean, max), and with `holdability: true` (the default) the kept states whose
//! configuration can be held at rest (`holdable`, `holdable_fraction` of the kept;
//! `algorithms::holdability`). Metric: samples per second. The recording holds the kept outputs
//! (`/srs/outputs`, a point cloud; 2-D outputs at z = 0) and the holdable ones
//! (`/srs/holdable_outputs`); `srs_histograms.json` beside it holds
//! the per-coordinate histograms before and after projection (Fig. 4).
//!
//! Unbounded joint limits (the virtual joints of a `spatial` or `planar` base carry none) are
//! given finite stand-ins for the SRS only ([`with_finite_limits`]: +-10 m, +-pi rad, +-100 per
//! second, the placeholders of the Draco URDF's virtual joints), since every limit is a row of
//! the eq. 11 and eq. 14 QPs, which need finite data; counter `placeholder_limits` (only when
//! some were replaced).

use anyhow::{bail, Result};
use nalgebra::DVector;
use robots::Model;

use super::model::{Output, Robot};
use super::products::{Product, ProductId};
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::records::StageStatus;
use algorithms::srs::{run_srs, SrsProblem, SrsResult, SrsSettings};

pub struct SrsStage {
    settings: SrsSettings,
}

/// The SRS's kept states, their outputs and counts.
pub struct Samples(pub SrsResult);

impl Product for Samples {
    const MADE_BY: &'static str = "the srs stage";
}

impl StageKind for SrsStage {
    const NAME: &'static str = "srs";
    type Settings = SrsSettings;

    fn settings(stages: &StagesConfig) -> Option<&SrsSettings> {
        stages.srs.as_ref()
    }

    fn requires(experiment: &Experiment) -> Vec<Need> {
        vec![
            Need::product::<Robot>(),
            Need::given(experiment.sampling.is_some(), "a `sampling:` section"),
            Need::product::<Output>(),
        ]
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<Samples>()]
    }

    fn validate(settings: &SrsSettings, _experiment: &Experiment) -> Vec<SettingsError> {
        settings.problems()
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.srs.clone().unwrap_or_default(),
        }
    }
}

/// Stand-in position limit of an unbounded prismatic joint (m).
pub const PLACEHOLDER_POSITION_LIMIT: f64 = 10.0;
/// Stand-in position limit of an unbounded rotational joint (rad).
pub const PLACEHOLDER_ANGLE_LIMIT: f64 = std::f64::consts::PI;
/// Stand-in velocity limit of a joint without one (m/s or rad/s).
pub const PLACEHOLDER_VELOCITY_LIMIT: f64 = 100.0;

/// `model` with finite stand-ins for its non-finite joint limits, and how many limits were
/// replaced (`None` when all are finite).
pub fn with_finite_limits(model: &Model) -> Option<(Model, usize)> {
    let mut out = model.clone();
    let mut replaced = 0;
    for j in &mut out.joints {
        let p = if j.kind.is_prismatic() {
            PLACEHOLDER_POSITION_LIMIT
        } else {
            PLACEHOLDER_ANGLE_LIMIT
        };
        if !j.lower.is_finite() {
            j.lower = -p;
            replaced += 1;
        }
        if !j.upper.is_finite() {
            j.upper = p;
            replaced += 1;
        }
        if !j.velocity_limit.is_finite() {
            j.velocity_limit = PLACEHOLDER_VELOCITY_LIMIT;
            replaced += 1;
        }
    }
    (replaced > 0).then_some((out, replaced))
}

/// An output vector as a 3-D point (missing coordinates are 0).
pub fn point3(y: &DVector<f64>) -> [f64; 3] {
    [0, 1, 2].map(|i| y.get(i).copied().unwrap_or(0.0))
}

impl Stage for SrsStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model,
            contacts,
            q_init,
        } = ctx.products.get::<Robot>()?;
        let Some(sampling) = &ctx.experiment.sampling else {
            bail!("stages.srs needs a `sampling:` section")
        };
        let Output(output) = ctx.products.get::<Output>()?.clone();
        let bounded = with_finite_limits(model);
        let placeholders = bounded.as_ref().map_or(0, |(_, n)| *n);
        let model = bounded.as_ref().map_or(model, |(m, _)| m);
        let (nq, nv) = (model.nq(), model.nv());
        let mut mean = DVector::zeros(nq + nv);
        mean.rows_mut(0, nq).copy_from(q_init);
        let variance = DVector::from_fn(nq + nv, |i, _| {
            if i < nq {
                sampling.variance_q
            } else {
                sampling.variance_qd
            }
        });
        let problem = SrsProblem {
            model,
            contacts,
            mean,
            variance,
            output,
        };
        let start = std::time::Instant::now();
        let result = run_srs(&problem, &self.settings, ctx.seed)?;
        let elapsed = start.elapsed().as_secs_f64();
        let c = &result.counts;
        let mut report = if c.kept == 0 {
            StageReport::failed(
                StageStatus::Infeasible,
                format!("no sample of {} was kept", c.samples),
            )
        } else {
            StageReport::ok()
        };
        for (name, value) in [
            ("samples", c.samples as f64),
            ("kept", c.kept as f64),
            ("rejected_no_convergence", c.no_convergence as f64),
            (
                "rejected_projection_infeasible",
                c.projection_infeasible as f64,
            ),
            ("rejected_inequality", c.inequality_violated as f64),
            ("rejected_eq14_infeasible", c.infeasible as f64),
            ("rejected_numerical", c.numerical as f64),
            ("projection_qps", c.projection_qps as f64),
            ("feasibility_qps", c.feasibility_qps as f64),
            ("iterations", result.iterations.total as f64),
            ("iterations_mean", result.iterations.mean),
            ("iterations_max", result.iterations.max as f64),
            ("kept_fraction", c.kept as f64 / c.samples.max(1) as f64),
        ] {
            report = report.counter(name, value);
        }
        if self.settings.holdability {
            report = report.counter("holdable", c.holdable as f64).counter(
                "holdable_fraction",
                c.holdable as f64 / c.kept.max(1) as f64,
            );
        }
        if placeholders > 0 {
            report = report.counter("placeholder_limits", placeholders as f64);
        }
        report.metrics.insert(
            "samples_per_second".into(),
            c.samples as f64 / elapsed.max(1e-12),
        );
        let points: Vec<[f64; 3]> = result.outputs.iter().map(point3).collect();
        ctx.recorder.point_cloud("/srs/outputs", 0.0, &points)?;
        if self.settings.holdability {
            let held: Vec<[f64; 3]> = points
                .iter()
                .zip(&result.holdable)
                .filter(|(_, &h)| h)
                .map(|(p, _)| *p)
                .collect();
            ctx.recorder
                .point_cloud("/srs/holdable_outputs", 0.0, &held)?;
        }
        let histograms: Vec<serde_json::Value> = result
            .histograms
            .iter()
            .map(|h| {
                serde_json::json!({
                    "name": h.name, "edges": h.edges, "before": h.before, "after": h.after,
                    "below_before": h.below_before, "above_before": h.above_before,
                    "below_after": h.below_after, "above_after": h.above_after,
                })
            })
            .collect();
        crate::records::write_file(
            &ctx.run_dir.join("srs_histograms.json"),
            serde_json::to_string(&histograms)?,
        )?;
        ctx.products.put(Samples(result));
        Ok(report)
    }
}
