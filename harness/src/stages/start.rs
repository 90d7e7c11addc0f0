//! The `start` stage: the one start state of the planning stages.
//!
//! The pipeline is one whole: the waypoints of the `pomdp` stage are planned from this state's
//! output, the `reachability` stage propagates from it, and the `nlp` stage optimises from it.
//! The experiment's `start:` chooses it:
//!
//! - `q_init`: `[q_init; 0]`, as given;
//! - `balanced`: the statically balanced configuration nearest to `q_init`, at rest
//!   (`algorithms::trajopt::balanced_start`), with its centre of pressure at least the NLP's
//!   CoP margin inside the soles. At the paper's `q_init` Draco's COM is 0.14 m
//!   ahead of its sole centre, beyond `d_x = 0.1` (DESIGN.md 4), so `[q_init; 0]` cannot be held.
//!
//! The state is checked once, before anything expensive runs (`check_start`: limits, contact
//! pose and velocity, an admissible torque and wrench that hold it): a start that fails is the
//! run's `infeasible` status, and every later stage is skipped. The SRS still samples around
//! `[q_init; 0]` (Section 4.1's `mu_x`).
//!
//! The stage runs when a planning stage (`pomdp`, `reachability`, `nlp`) is configured.
//! Counters: `start_q_offset` (`|q_0 - q_init|_inf`) and the start output `start_y.<i>`.

use anyhow::Result;
use nalgebra::DVector;

use super::model::{Output, Robot};
use super::products::{Product, ProductId};
use super::{read_by_another, Need, RunContext, Stage, StageKind, StageReport, StagesConfig};
use crate::config::{Experiment, StartKind};
use crate::records::StageStatus;
use algorithms::trajopt::{balanced_start, check_start, BalanceSettings, StartTolerances};

pub struct StartStage;

/// The start state `x_0 = [q_0; qd_0]` of every planning stage.
pub struct StartState(pub DVector<f64>);

impl Product for StartState {
    const MADE_BY: &'static str = "the start stage";
}

impl StageKind for StartStage {
    const NAME: &'static str = "start";
    type Settings = ();

    fn settings(_stages: &StagesConfig) -> Option<&()> {
        None
    }

    /// Whenever a later stage starts from it.
    fn enabled(experiment: &Experiment) -> bool {
        read_by_another::<StartState>(experiment, Self::NAME)
    }

    fn requires(_experiment: &Experiment) -> Vec<Need> {
        vec![Need::product::<Robot>()]
    }

    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        vec![ProductId::of::<StartState>()]
    }

    fn build(_experiment: &Experiment) -> Self {
        StartStage
    }
}

/// The balanced start keeps its centre of pressure at least the NLP's CoP margin inside the
/// soles (`stages.nlp.trajopt.margins.cop`, as a fraction of the smallest half-size), and at
/// least `BalanceSettings`' default fraction: a plan posed with a margin cannot leave a start
/// that sits closer to the edge without a jump.
fn balance_settings(ctx: &RunContext, robot: &Robot) -> BalanceSettings {
    let defaults = BalanceSettings::default();
    let cop = ctx
        .experiment
        .stages
        .nlp
        .as_ref()
        .map_or(0.0, |n| n.trajopt.margins.cop);
    let smallest = robot
        .contacts
        .iter()
        .flat_map(|c| c.cone.half_sizes())
        .fold(f64::INFINITY, f64::min);
    BalanceSettings {
        margin: defaults.margin.max(cop / smallest),
        ..defaults
    }
}

impl Stage for StartStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let robot = ctx.products.get::<Robot>()?;
        let (model, contacts, q_init) = (&robot.model, &robot.contacts, &robot.q_init);
        let nv = model.nv();
        let q0 = match ctx.experiment.start {
            StartKind::QInit => q_init.clone(),
            StartKind::Balanced => {
                match balanced_start(model, contacts, q_init, &balance_settings(ctx, robot)) {
                    Ok(b) => b.q,
                    Err(status) => {
                        return Ok(StageReport::failed(
                            StageStatus::Infeasible,
                            format!(
                            "start: no statically balanced configuration near q_init ({status:?})"
                        ),
                        ))
                    }
                }
            }
        };
        let mut x0 = DVector::zeros(2 * nv);
        x0.rows_mut(0, nv).copy_from(&q0);
        if let Err(why) = check_start(model, contacts, &x0, &StartTolerances::default()) {
            return Ok(StageReport::failed(
                StageStatus::Infeasible,
                format!("start ({}): {why}", ctx.experiment.start.name()),
            ));
        }
        let mut report = StageReport::ok().counter("start_q_offset", (&q0 - q_init).amax());
        if let Some(Output(output)) = ctx.products.find::<Output>() {
            let y0 = output.eval(model, &mut robots::Data::new(model), &q0);
            for (i, y) in y0.iter().enumerate() {
                report = report.counter(&format!("start_y.{i}"), *y);
            }
        }
        ctx.products.put(StartState(x0));
        Ok(report)
    }
}
