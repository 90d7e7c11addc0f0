//! Pipeline stages. A run is a sequence of [`Stage`]s: `model` (load the robot), `balance` (can
//! the goal be held at rest? whenever the experiment has contacts and a goal), then every
//! stage whose section is present under `stages:`, in pipeline order. A stage reports a status
//! and its counters; the runner measures it.

use std::collections::BTreeMap;

use anyhow::Result;
use robots::{Contact, Model};

use crate::config::Experiment;
use crate::recorder::Recorder;
use crate::records::StageStatus;

pub mod balance;
pub mod dynamics_benchmark;
pub mod ellipsoid;
pub mod model;
pub mod nlp;
pub mod peers;
pub mod pomdp;
pub mod reachability;
pub mod srs;
pub mod start;

/// What a stage says about itself.
#[derive(Clone, Debug)]
pub struct StageReport {
    pub status: StageStatus,
    pub message: Option<String>,
    /// Deterministic values: counts, iterations, checksums, objective values.
    pub counters: BTreeMap<String, f64>,
    /// Timing-like values, compared as ratios.
    pub metrics: BTreeMap<String, f64>,
}

impl StageReport {
    pub fn ok() -> Self {
        Self {
            status: StageStatus::Ok,
            message: None,
            counters: BTreeMap::new(),
            metrics: BTreeMap::new(),
        }
    }

    pub fn failed(status: StageStatus, message: impl Into<String>) -> Self {
        Self {
            status,
            message: Some(message.into()),
            ..Self::ok()
        }
    }

    pub fn counter(mut self, name: &str, value: f64) -> Self {
        self.counters.insert(name.to_string(), value);
        self
    }
}

/// What stages share within one run.
pub struct RunContext<'a> {
    pub experiment: &'a Experiment,
    pub seed: u64,
    pub recorder: &'a mut Recorder,
    /// The run's (temporary) directory, for stage outputs beside the recording.
    pub run_dir: &'a std::path::Path,
    /// Whether progress bars may be drawn.
    pub progress: bool,
    /// Set by the `model` stage: the model, its contacts, the nominal configuration and `f_y`.
    pub model: Option<Model>,
    pub contacts: Vec<Contact>,
    pub q_init: nalgebra::DVector<f64>,
    pub output: Option<algorithms::srs::OutputMap>,
    /// Set by the `start` stage: the start state `x_0 = [q_0; qd_0]` of every planning stage.
    pub start: Option<nalgebra::DVector<f64>>,
    /// Set by the `srs` stage.
    pub srs: Option<algorithms::srs::SrsResult>,
    /// Set by the `ellipsoid` stage.
    pub ellipsoid: Option<algorithms::ellipsoid::Ellipsoid>,
    /// Set by the `pomdp` stage: the waypoint cells' centres, start first.
    pub waypoints: Vec<Vec<f64>>,
    /// Set by the `pomdp` stage: every node's cell centre, and the cell half-size `eps_y`.
    pub pomdp_nodes: Vec<Vec<f64>>,
    pub cell_half_size: f64,
    /// Set by the `reachability` stage.
    pub reachability: Option<reachability::ReachabilityRun>,
    /// Set by the `nlp` stage.
    pub trajectory: Option<nlp::Trajectory>,
}

impl<'a> RunContext<'a> {
    /// A run's context before any stage has run.
    pub fn new(
        experiment: &'a Experiment,
        seed: u64,
        recorder: &'a mut Recorder,
        run_dir: &'a std::path::Path,
        progress: bool,
    ) -> RunContext<'a> {
        RunContext {
            experiment,
            seed,
            recorder,
            run_dir,
            progress,
            model: None,
            contacts: Vec::new(),
            q_init: nalgebra::DVector::zeros(0),
            output: None,
            start: None,
            srs: None,
            ellipsoid: None,
            waypoints: Vec::new(),
            pomdp_nodes: Vec::new(),
            cell_half_size: 0.0,
            reachability: None,
            trajectory: None,
        }
    }

    /// The start state of the planning stages (set by the `start` stage).
    pub fn start_state(&self) -> Result<&nalgebra::DVector<f64>> {
        self.start
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("no start state: the start stage did not run"))
    }
}

pub trait Stage {
    fn name(&self) -> &'static str;
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport>;
}

/// The stages of an experiment, in pipeline order.
pub fn pipeline(experiment: &Experiment) -> Vec<Box<dyn Stage>> {
    let mut stages: Vec<Box<dyn Stage>> = vec![Box::new(model::ModelStage)];
    let s = &experiment.stages;
    if s.plans() {
        stages.push(Box::new(start::StartStage));
    }
    // The goal's static balance, before anything expensive.
    if !experiment.contacts.is_empty() && experiment.goal.is_some() {
        stages.push(Box::new(balance::BalanceStage::new(
            s.balance.clone().unwrap_or_default(),
        )));
    }
    if let Some(settings) = &s.dynamics_benchmark {
        stages.push(Box::new(dynamics_benchmark::DynamicsBenchmark::new(
            settings.clone(),
        )));
    }
    if let Some(settings) = &s.srs {
        stages.push(Box::new(srs::SrsStage::new(settings.clone())));
    }
    if let Some(settings) = &s.ellipsoid {
        stages.push(Box::new(ellipsoid::EllipsoidStage::new(settings.clone())));
    }
    if let Some(settings) = &s.pomdp {
        stages.push(Box::new(pomdp::PomdpStage::new(settings.clone())));
    }
    if let Some(settings) = &s.reachability {
        stages.push(Box::new(reachability::ReachabilityStage::new(
            settings.clone(),
        )));
    }
    if let Some(settings) = &s.nlp {
        stages.push(Box::new(nlp::NlpStage::new(settings.clone())));
    }
    if let Some(settings) = &s.peers {
        stages.push(Box::new(peers::PeersStage::new(settings.clone())));
    }
    stages
}

/// A progress bar on stderr when `enabled` and stderr is a terminal; hidden otherwise.
pub fn progress_bar(enabled: bool, len: u64, label: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    let style =
        indicatif::ProgressStyle::with_template("{prefix:>20} [{bar:30}] {pos}/{len} {eta}")
            .expect("a valid template")
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(label.to_string());
    bar
}
