//! The `balance` check, run after `model` (and `start`) and before anything expensive: can the
//! robot be held at rest at the goal, and at the start?
//!
//! - **The goal** (when the experiment has a `goal:`, an `output:` and contacts): the best
//!   static-balance margin over the configurations whose output is the goal
//!   (`algorithms::balance::static_balance`: `phi(q) = 0`, `f_y(q) = goal`, joint and torque
//!   limits; the margin is the centre of pressure's distance inside the sole edge), with its
//!   certificate when that set is a curve (the one-leg Draco). A goal that cannot be held ends
//!   the run with status `unholdable` and the margin in the message (`unholdable_goal: fatal`,
//!   the default), or is recorded and the run goes on (`warn`: a plan that passes through the
//!   goal while falling). A set of dimension other than 1 (more freedom than Draco's) has no
//!   sweep certificate: the goal is then not checked (`goal_checked = 0`).
//! - **The start**: whether the start configuration (the start stage's state when it ran,
//!   else `robot.q_init`) is holdable (`algorithms::holdability`); recorded, never fatal (the
//!   start check of the nlp stage decides what a start must satisfy).
//!
//! Counters: `goal_checked`, `goal_holdable`, `goal_margin` (m; `-1e9` standing for "no
//! configuration within the limits"), `goal_margin_upper_bound` (m, the certificate's bound),
//! `goal_certified_unholdable`, `goal_curve_points`, `goal_within_limits`; `start_holdable`,
//! `start_cop_margin` (m).

use anyhow::{Context, Result};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::model::{Output, Robot};
use super::srs::with_finite_limits;
use super::start::StartState;
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::records::StageStatus;
use algorithms::balance::{static_balance, BalanceError, CurveSettings};
use algorithms::holdability::{holdability, HoldSettings};

/// What an unholdable goal does.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// End the run with status `unholdable`.
    #[default]
    Fatal,
    /// Record it and go on.
    Warn,
}

fn default_points() -> usize {
    CurveSettings::default().points
}

/// `stages.balance` (optional: the check runs with these defaults when the section is absent).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BalanceCheckConfig {
    #[serde(default)]
    pub unholdable_goal: Severity,
    /// Sweep points along the free coordinate (`algorithms::balance::CurveSettings::points`).
    #[serde(default = "default_points")]
    pub points: usize,
}

impl Default for BalanceCheckConfig {
    fn default() -> Self {
        Self {
            unholdable_goal: Severity::Fatal,
            points: default_points(),
        }
    }
}

/// Stand-in for "no configuration within the limits" in a counter (counters are finite).
pub const NO_CONFIGURATION: f64 = -1e9;

pub struct BalanceStage {
    settings: BalanceCheckConfig,
}

impl StageKind for BalanceStage {
    const NAME: &'static str = "balance";
    type Settings = BalanceCheckConfig;

    fn settings(stages: &StagesConfig) -> Option<&BalanceCheckConfig> {
        stages.balance.as_ref()
    }

    /// Whenever the experiment has contacts and a goal, with or without its section.
    fn enabled(experiment: &Experiment) -> bool {
        !experiment.contacts.is_empty() && experiment.goal.is_some()
    }

    fn requires(_experiment: &Experiment) -> Vec<Need> {
        vec![Need::product::<Robot>()]
    }

    fn validate(settings: &BalanceCheckConfig, _experiment: &Experiment) -> Vec<SettingsError> {
        let mut problems = Vec::new();
        if settings.points < 2 {
            problems.push(SettingsError::new("points", "expected at least 2"));
        }
        problems
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.balance.clone().unwrap_or_default(),
        }
    }
}

fn fmt_point(y: &[f64]) -> String {
    let parts: Vec<String> = y.iter().map(|v| format!("{v}")).collect();
    format!("({})", parts.join(", "))
}

impl Stage for BalanceStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        check(ctx, &self.settings)
    }
}

/// The check (module docs).
pub fn check(ctx: &RunContext, settings: &BalanceCheckConfig) -> Result<StageReport> {
    let Robot {
        model,
        contacts,
        q_init,
    } = ctx.products.get::<Robot>()?;
    let mut report = StageReport::ok();
    if contacts.is_empty() {
        return Ok(report.counter("goal_checked", 0.0));
    }
    let bounded = with_finite_limits(model);
    let model = bounded.as_ref().map_or(model, |(m, _)| m);
    let nq = model.nq();
    let start_q: DVector<f64> = match ctx.products.find::<StartState>() {
        Some(StartState(x0)) => x0.rows(0, nq).into_owned(),
        None => q_init.rows(0, nq).into_owned(),
    };
    let hold = holdability(model, contacts, &start_q, HoldSettings::default());
    report = report
        .counter(
            "start_holdable",
            f64::from(u8::from(hold.verdict.holdable())),
        )
        .counter("start_cop_margin", hold.verdict.cop_margin);
    let (Some(goal), Some(output)) = (&ctx.experiment.goal, ctx.products.find::<Output>()) else {
        return Ok(report.counter("goal_checked", 0.0));
    };
    let curve = CurveSettings {
        points: settings.points,
        ..CurveSettings::default()
    };
    let m = match static_balance(model, contacts, &output.0, goal, q_init, &curve) {
        Ok(m) => m,
        Err(BalanceError::NotOneDimensional { dim }) => {
            report.message = Some(format!(
                "goal not checked: the set {{phi = 0, f_y = goal}} has dimension {dim}, so a sweep is no certificate"
            ));
            return Ok(report.counter("goal_checked", 0.0));
        }
        Err(e) => return Err(e).context("the goal's static-balance check"),
    };
    let finite = |v: f64| if v.is_finite() { v } else { NO_CONFIGURATION };
    report = report
        .counter("goal_checked", 1.0)
        .counter("goal_holdable", f64::from(u8::from(m.holdable())))
        .counter("goal_margin", finite(m.margin))
        .counter("goal_margin_upper_bound", finite(m.upper_bound))
        .counter(
            "goal_certified_unholdable",
            f64::from(u8::from(m.certainly_unholdable())),
        )
        .counter("goal_curve_points", m.certificate.curve_points as f64)
        .counter("goal_within_limits", m.certificate.within_limits as f64);
    if m.holdable() {
        return Ok(report);
    }
    let c = &m.certificate;
    let why = if m.margin.is_finite() {
        format!(
            "best static-balance margin {:.3} m (the centre of pressure {:.3} m beyond the sole edge)",
            m.margin, -m.margin
        )
    } else {
        "no configuration within the joint and torque limits has that output".to_string()
    };
    let proof = if m.certainly_unholdable() {
        format!(
            "; certified: margin <= {:.3} m over the curve {{phi = 0, f_y = goal}} swept along `{}` \
             ({} points, spacing {:.1e}, Lipschitz bound {:.3} m per unit)",
            m.upper_bound, c.free_joint, c.points, c.spacing, c.lipschitz_margin
        )
    } else {
        format!("; not certified (upper bound {:.3} m)", m.upper_bound)
    };
    let message = format!(
        "the goal {} cannot be held at rest with this model: {why}{proof}",
        fmt_point(goal)
    );
    match settings.unholdable_goal {
        Severity::Fatal => {
            report.status = StageStatus::Unholdable;
            report.message = Some(message);
        }
        Severity::Warn => report.message = Some(format!("warning: {message}")),
    }
    Ok(report)
}
