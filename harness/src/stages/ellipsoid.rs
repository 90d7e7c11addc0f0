//! The `ellipsoid` stage (paper Section 4.2, eqs. 15-17): the SRS states' mean and covariance
//! propagated through `f_y` to second order (with the factor 1/2 that eq. 15a lacks), `kappa`
//! from the chi-square quantile of `probability`, the goal-inside test, and the fraction of SRS
//! outputs inside `E_kappa` (how Gaussian the outputs are). A goal outside the ellipsoid ends
//! the run with status `unreachable`, as the paper's pipeline stops there.
//!
//! `ellipsoid.json` beside the recording holds the mean, covariance and `kappa` (Fig. 4).

use anyhow::{bail, Result};
use nalgebra::DVector;
use robots::Data;
use serde::{Deserialize, Serialize};

use super::model::{Output, Robot};
use super::products::{Product, ProductId};
use super::srs::Samples;
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::records::StageStatus;
use algorithms::ellipsoid::{propagate_second_order, Ellipsoid};

fn default_probability() -> f64 {
    0.95
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EllipsoidConfig {
    /// The probability mass of `E_kappa` (the paper: 0.95).
    #[serde(default = "default_probability")]
    pub probability: f64,
}

impl Default for EllipsoidConfig {
    fn default() -> Self {
        Self {
            probability: default_probability(),
        }
    }
}

pub struct EllipsoidStage {
    settings: EllipsoidConfig,
}

/// The output ellipsoid `E_kappa` (eq. 17).
pub struct OutputEllipsoid(pub Ellipsoid);

impl Product for OutputEllipsoid {
    const MADE_BY: &'static str = "the ellipsoid stage";
}

impl StageKind for EllipsoidStage {
    const NAME: &'static str = "ellipsoid";
    type Settings = EllipsoidConfig;

    fn settings(stages: &StagesConfig) -> Option<&EllipsoidConfig> {
        stages.ellipsoid.as_ref()
    }

    fn requires(experiment: &Experiment) -> Vec<Need> {
        vec![
            Need::product::<Robot>(),
            Need::product::<Samples>(),
            Need::product::<Output>(),
            Need::given(experiment.goal.is_some(), "a `goal:`"),
        ]
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<OutputEllipsoid>()]
    }

    fn validate(settings: &EllipsoidConfig, _experiment: &Experiment) -> Vec<SettingsError> {
        let p = settings.probability;
        let mut problems = Vec::new();
        if !(p > 0.0 && p < 1.0) {
            problems.push(SettingsError::new(
                "probability",
                "expected a probability in (0, 1)",
            ));
        }
        problems
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.ellipsoid.clone().unwrap_or_default(),
        }
    }
}

impl Stage for EllipsoidStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let model = &ctx.products.get::<Robot>()?.model;
        let Samples(srs) = ctx.products.get::<Samples>()?;
        let Output(output) = ctx.products.get::<Output>()?;
        let Some(goal) = &ctx.experiment.goal else {
            bail!("stages.ellipsoid needs a `goal:`")
        };
        let mut data = Data::new(model);
        let gaussian = propagate_second_order(&srs.mean, &srs.covariance, |x| {
            output.eval_state(model, &mut data, x)
        })?;
        let ellipsoid = Ellipsoid::from_gaussian(&gaussian, self.settings.probability)?;
        let goal = DVector::from_column_slice(goal);
        let inside = ellipsoid.contains(&goal);
        let fraction = ellipsoid.fraction_inside(&srs.outputs);
        let mut report = if inside {
            StageReport::ok()
        } else {
            StageReport::failed(
                StageStatus::Unreachable,
                "the goal lies outside the output ellipsoid E_kappa",
            )
        };
        report = report
            .counter("kappa", ellipsoid.kappa)
            .counter("goal_inside", f64::from(u8::from(inside)))
            .counter("goal_mahalanobis_sq", ellipsoid.mahalanobis_sq(&goal))
            .counter("srs_fraction_inside", fraction);
        let json = serde_json::json!({
            "mean": ellipsoid.mean.as_slice(),
            "covariance": (0..ellipsoid.covariance.nrows()).map(|r| ellipsoid.covariance.row(r).iter().copied().collect::<Vec<_>>()).collect::<Vec<_>>(),
            "kappa": ellipsoid.kappa, "probability": ellipsoid.probability,
            "goal": goal.as_slice(), "goal_inside": inside, "srs_fraction_inside": fraction,
        });
        crate::records::write_file(
            &ctx.run_dir.join("ellipsoid.json"),
            serde_json::to_string(&json)?,
        )?;
        ctx.products.put(OutputEllipsoid(ellipsoid));
        Ok(report)
    }
}
