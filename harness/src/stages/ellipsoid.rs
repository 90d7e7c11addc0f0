//! The `ellipsoid` stage (paper Section 4.2, eqs. 15-17): the SRS states' mean and covariance
//! propagated through `f_y` to second order (with the factor 1/2 that eq. 15a lacks), `kappa`
//! from the chi-square quantile of `probability`, the goal-inside test, and the fraction of SRS
//! outputs inside `E_kappa` (how Gaussian the outputs are). A goal outside the ellipsoid ends
//! the run with status `unreachable`, as the paper's pipeline stops there.
//!
//! `ellipsoid.json` beside the recording holds the mean, covariance and `kappa` (Fig. 4).

use anyhow::{bail, Context, Result};
use nalgebra::DVector;
use robots::Data;
use serde::{Deserialize, Serialize};

use super::{RunContext, Stage, StageReport};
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

pub struct EllipsoidStage {
    settings: EllipsoidConfig,
}

impl EllipsoidStage {
    pub fn new(settings: EllipsoidConfig) -> Self {
        Self { settings }
    }
}

impl Stage for EllipsoidStage {
    fn name(&self) -> &'static str {
        "ellipsoid"
    }

    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let model = ctx
            .model
            .as_ref()
            .context("no model: the model stage did not run")?;
        let srs = ctx
            .srs
            .as_ref()
            .context("stages.ellipsoid needs the srs stage")?;
        let output = ctx
            .output
            .clone()
            .context("stages.ellipsoid needs an `output:` section")?;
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
        ctx.ellipsoid = Some(ellipsoid);
        Ok(report)
    }
}
