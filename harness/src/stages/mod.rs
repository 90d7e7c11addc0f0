//! Pipeline stages and their registry.
//!
//! A run is a sequence of stages taken from [`REGISTRY`], in its order: `model` (load the
//! robot), `start` (the planning stages' start state, whenever one of them reads it),
//! `balance` (can the goal be held at rest? whenever the experiment has contacts and a goal),
//! then every stage whose section is present under `stages:`. Each stage is one file
//! implementing [`StageKind`]: its name, its settings, whether it runs, what it reads
//! ([`Need`]), what it makes ([`products`]), its settings' validation and its `run`. The
//! registry builds the pipeline, the `stages:` section of the schema ([`StagesConfig`]), the
//! settings validation ([`settings_problems`]) and the dependency check
//! ([`dependency_problems`]). Adding a stage is its file plus one line of the registry.
//!
//! A stage reports a status and its counters; the runner measures it.

use std::collections::BTreeMap;

pub use algorithms::settings::SettingsError;
use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::config::Experiment;
use crate::recorder::Recorder;
use crate::records::StageStatus;
use products::{Product, ProductId, Products};

pub mod balance;
pub mod dynamics_benchmark;
pub mod ellipsoid;
pub mod model;
pub mod nlp;
pub mod peers;
pub mod pomdp;
pub mod products;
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

/// What stages share within one run: the experiment, the seed, the recording, and the
/// products of the stages that ran.
pub struct RunContext<'a> {
    pub experiment: &'a Experiment,
    pub seed: u64,
    pub recorder: &'a mut Recorder,
    /// The run's (temporary) directory, for stage outputs beside the recording.
    pub run_dir: &'a std::path::Path,
    /// Whether progress bars may be drawn.
    pub progress: bool,
    /// What the stages that ran have made, by type.
    pub products: Products,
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
            products: Products::default(),
        }
    }
}

/// A stage as the runner drives it.
pub trait Stage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport>;
}

/// A stage as the registry knows it: everything about it that is known before it runs.
pub trait StageKind: Stage + Sized + 'static {
    /// Its name in records, and its section's key under `stages:`.
    const NAME: &'static str;
    /// Its section's settings (`()` for a stage without a section).
    type Settings;
    /// Its section of an experiment's `stages:`, if written.
    fn settings(stages: &StagesConfig) -> Option<&Self::Settings>;
    /// Whether it runs in this experiment: by default, when its section is written.
    fn enabled(experiment: &Experiment) -> bool {
        Self::settings(&experiment.stages).is_some()
    }
    /// What it reads: experiment sections and earlier stages' products.
    fn requires(_experiment: &Experiment) -> Vec<Need> {
        Vec::new()
    }
    /// What it makes for the later stages.
    fn produces(_experiment: &Experiment) -> Vec<ProductId> {
        Vec::new()
    }
    /// The problems of its settings, each with its field path inside the section.
    fn validate(_settings: &Self::Settings, _experiment: &Experiment) -> Vec<SettingsError> {
        Vec::new()
    }
    /// The stage, ready to run this experiment.
    fn build(experiment: &Experiment) -> Self;
}

/// One input a stage reads: an earlier stage's product, or a section of the experiment.
#[derive(Clone, Debug)]
pub struct Need {
    /// The field of the stage's section that asks for it (empty: the stage itself).
    field: &'static str,
    what: &'static str,
    source: NeedSource,
}

#[derive(Clone, Debug)]
enum NeedSource {
    Product(ProductId),
    Given(bool),
}

impl Need {
    /// An earlier stage's product.
    pub fn product<P: Product>() -> Need {
        let id = ProductId::of::<P>();
        Need {
            field: "",
            what: id.made_by,
            source: NeedSource::Product(id),
        }
    }

    /// A section of the experiment (`what`, as the error says it), and whether it is written.
    pub fn given(present: bool, what: &'static str) -> Need {
        Need {
            field: "",
            what,
            source: NeedSource::Given(present),
        }
    }

    /// The need, asked for by one field of the section.
    pub fn by(self, field: &'static str) -> Need {
        Need { field, ..self }
    }

    /// Whether it is the product `P`.
    pub fn is<P: Product>(&self) -> bool {
        matches!(&self.source, NeedSource::Product(id) if *id == ProductId::of::<P>())
    }

    fn met(&self, made: &[ProductId]) -> bool {
        match &self.source {
            NeedSource::Product(id) => made.contains(id),
            NeedSource::Given(present) => *present,
        }
    }
}

/// A registry line: a [`StageKind`]'s functions, without its type.
pub struct Entry {
    pub name: &'static str,
    pub enabled: fn(&Experiment) -> bool,
    pub requires: fn(&Experiment) -> Vec<Need>,
    pub produces: fn(&Experiment) -> Vec<ProductId>,
    /// Its settings' problems as (field path, message), the path from the file's root.
    pub validate: fn(&Experiment) -> Vec<(String, String)>,
    pub build: fn(&Experiment) -> Box<dyn Stage>,
}

impl Entry {
    pub const fn of<S: StageKind>() -> Entry {
        Entry {
            name: S::NAME,
            enabled: S::enabled,
            requires: S::requires,
            produces: S::produces,
            validate: section_problems::<S>,
            build: |experiment| Box::new(S::build(experiment)),
        }
    }
}

fn section_problems<S: StageKind>(experiment: &Experiment) -> Vec<(String, String)> {
    let Some(settings) = S::settings(&experiment.stages) else {
        return Vec::new();
    };
    let section = format!("stages.{}", S::NAME);
    S::validate(settings, experiment)
        .into_iter()
        .map(|e| (field_path(&section, e.field), e.reason))
        .collect()
}

/// `section.field` (the section itself for an empty field).
fn field_path(section: &str, field: &str) -> String {
    if field.is_empty() {
        section.to_string()
    } else {
        format!("{section}.{field}")
    }
}

/// Whether two names are equal, at compile time (the registry's check that each section is
/// named as its stage).
const fn same_name(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// The registry: the stages without a section, then the stages with one, in pipeline order.
/// It writes [`StagesConfig`] (one optional field per section, named as its stage) and
/// [`REGISTRY`].
macro_rules! registry {
    (
        without_section: [$($bare:ty),* $(,)?],
        sections: { $( $(#[$doc:meta])* $field:ident: $stage:ty ),* $(,)? }
    ) => {
        /// Settings of each stage; a stage runs when its section is present, in pipeline order.
        #[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub struct StagesConfig {
            $(
                $(#[$doc])*
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $field: Option<<$stage as StageKind>::Settings>,
            )*
        }

        /// Every stage, in pipeline order.
        pub const REGISTRY: &[Entry] = &[$(Entry::of::<$bare>(),)* $(Entry::of::<$stage>(),)*];

        const _: () = {
            $(assert!(
                same_name(stringify!($field), <$stage as StageKind>::NAME),
                "a section is named as its stage"
            );)*
        };
    };
}

registry! {
    without_section: [model::ModelStage, start::StartStage],
    sections: {
        /// The static-balance check of the goal and the start (runs after `model` whenever the
        /// experiment has contacts and a goal; this section only changes its settings).
        balance: balance::BalanceStage,
        dynamics_benchmark: dynamics_benchmark::DynamicsBenchmark,
        /// The samplewise reachable set (Section 4.1).
        srs: srs::SrsStage,
        /// The output ellipsoid (Section 4.2).
        ellipsoid: ellipsoid::EllipsoidStage,
        /// The waypoint POMDP (Section 5).
        pomdp: pomdp::PomdpStage,
        /// Reachability (Section 6): full or boundary propagation, or epsilon-RandUP.
        reachability: reachability::ReachabilityStage,
        /// Trajectory optimisation (Section 7).
        nlp: nlp::NlpStage,
        /// Peer baselines on the nlp stage's problems.
        peers: peers::PeersStage,
    }
}

/// The stages of an experiment, in pipeline order, with their names.
pub fn pipeline(experiment: &Experiment) -> Vec<(&'static str, Box<dyn Stage>)> {
    pipeline_of(REGISTRY, experiment)
}

/// [`pipeline`] over any registry.
pub fn pipeline_of(
    registry: &[Entry],
    experiment: &Experiment,
) -> Vec<(&'static str, Box<dyn Stage>)> {
    registry
        .iter()
        .filter(|e| (e.enabled)(experiment))
        .map(|e| (e.name, (e.build)(experiment)))
        .collect()
}

/// Every stage's settings problems, as (field path, message), in pipeline order.
pub fn settings_problems(experiment: &Experiment) -> Vec<(String, String)> {
    REGISTRY
        .iter()
        .flat_map(|e| (e.validate)(experiment))
        .collect()
}

/// Every input that a stage of the pipeline reads and no earlier stage or section gives, as
/// (field path, message): `stages.ellipsoid: stages.ellipsoid needs the srs stage`.
pub fn dependency_problems(experiment: &Experiment) -> Vec<(String, String)> {
    dependency_problems_of(REGISTRY, experiment)
}

/// [`dependency_problems`] over any registry.
pub fn dependency_problems_of(
    registry: &[Entry],
    experiment: &Experiment,
) -> Vec<(String, String)> {
    let mut made: Vec<ProductId> = Vec::new();
    let mut problems = Vec::new();
    for entry in registry.iter().filter(|e| (e.enabled)(experiment)) {
        let section = format!("stages.{}", entry.name);
        for need in (entry.requires)(experiment) {
            if !need.met(&made) {
                let path = field_path(&section, need.field);
                problems.push((path.clone(), format!("{path} needs {}", need.what)));
            }
        }
        made.extend((entry.produces)(experiment));
    }
    problems
}

/// Whether an enabled stage other than `name` reads the product `P` (a stage that makes
/// `P` runs only then).
pub fn read_by_another<P: Product>(experiment: &Experiment, name: &str) -> bool {
    REGISTRY.iter().any(|e| {
        e.name != name
            && (e.enabled)(experiment)
            && (e.requires)(experiment).iter().any(Need::is::<P>)
    })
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

#[cfg(test)]
mod tests {
    //! A new stage is one file (here, this module) plus one registry line (here, the local
    //! registry `WITH_EXAMPLE`): the example stage counts the model's joints, and a second
    //! one reads that count.
    use super::model::Robot;
    use super::*;
    use crate::config::ExperimentFile;

    struct JointCount(usize);
    impl Product for JointCount {
        const MADE_BY: &'static str = "the joint_count stage";
    }

    struct JointCountStage;
    impl StageKind for JointCountStage {
        const NAME: &'static str = "joint_count";
        type Settings = ();
        fn settings(_stages: &StagesConfig) -> Option<&()> {
            Some(&())
        }
        fn requires(_experiment: &Experiment) -> Vec<Need> {
            vec![Need::product::<Robot>()]
        }
        fn produces(_experiment: &Experiment) -> Vec<ProductId> {
            vec![ProductId::of::<JointCount>()]
        }
        fn build(_experiment: &Experiment) -> Self {
            JointCountStage
        }
    }
    impl Stage for JointCountStage {
        fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
            let n = ctx.products.get::<Robot>()?.model.joints.len();
            ctx.products.put(JointCount(n));
            Ok(StageReport::ok().counter("joints", n as f64))
        }
    }

    struct ReportStage;
    impl StageKind for ReportStage {
        const NAME: &'static str = "report_joints";
        type Settings = ();
        fn settings(_stages: &StagesConfig) -> Option<&()> {
            Some(&())
        }
        fn requires(_experiment: &Experiment) -> Vec<Need> {
            vec![Need::product::<JointCount>()]
        }
        fn build(_experiment: &Experiment) -> Self {
            ReportStage
        }
    }
    impl Stage for ReportStage {
        fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
            let JointCount(n) = ctx.products.get::<JointCount>()?;
            Ok(StageReport::ok().counter("twice", 2.0 * *n as f64))
        }
    }

    const WITH_EXAMPLE: &[Entry] = &[
        Entry::of::<model::ModelStage>(),
        Entry::of::<JointCountStage>(),
        Entry::of::<ReportStage>(),
    ];
    const OUT_OF_ORDER: &[Entry] = &[
        Entry::of::<model::ModelStage>(),
        Entry::of::<ReportStage>(),
        Entry::of::<JointCountStage>(),
    ];

    fn draco() -> Experiment {
        let text = "experiment: example\nrobot:\n  name: draco_one_leg\nseeds: [0]\n";
        ExperimentFile::parse("example.yaml", text).unwrap().base
    }

    #[test]
    fn an_example_stage_runs_from_its_registry_line_and_its_input_is_checked() {
        let experiment = draco();
        assert!(dependency_problems_of(WITH_EXAMPLE, &experiment).is_empty());
        assert_eq!(
            dependency_problems_of(OUT_OF_ORDER, &experiment),
            vec![(
                "stages.report_joints".to_string(),
                "stages.report_joints needs the joint_count stage".to_string()
            )]
        );
        let dir = tempfile::tempdir().unwrap();
        let mut recorder = Recorder::create(&dir.path().join("r.mcap")).unwrap();
        let mut ctx = RunContext::new(&experiment, 0, &mut recorder, dir.path(), false);
        let mut counters = Vec::new();
        for (name, mut stage) in pipeline_of(WITH_EXAMPLE, &experiment) {
            counters.push((name, stage.run(&mut ctx).unwrap().counters));
        }
        let joints = counters[1].1["joints"];
        assert!(joints >= 3.0, "Draco has joints: {joints}");
        assert_eq!(
            counters[2],
            (
                "report_joints",
                [("twice".to_string(), 2.0 * joints)].into()
            )
        );
    }

    #[test]
    fn the_registry_runs_model_first_and_the_start_only_for_planning_stages() {
        let names: Vec<&str> = REGISTRY.iter().map(|e| e.name).collect();
        assert_eq!(names[..2], ["model", "start"]);
        let experiment = draco();
        let planned: Vec<&str> = pipeline(&experiment).iter().map(|(n, _)| *n).collect();
        assert_eq!(planned, ["model"]);
    }
}
