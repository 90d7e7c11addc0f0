//! Semantic validation of an experiment file, before anything runs.
//!
//! `ctbench validate` and `ctbench run` (before its first run, before anything is written)
//! check the whole run matrix and report **every** problem, one per line, as
//! `file:line:col: field: message`:
//!
//! - the schema (serde; one error, the parser stops there);
//! - the checks of [`crate::config::Experiment::problems`] for the file and for every
//!   configuration of its `vary:` matrix (a problem set by a `vary` entry is located there);
//! - no NaN or infinity anywhere in the file;
//! - against the robot's model, loaded once per distinct `robot:` section of the matrix
//!   through the public API of the `robots` crate: the robot loads, locked joints exist and
//!   hold values inside their limits, `q_init` has `nq` values inside the joint limits, every
//!   contact frame, the output frame and the benchmark frames exist.
//!
//! The model's own warnings (link inertias that break the triangle inequality, joints with
//! zero effort or velocity limits: `robots::Model::warnings`) are returned apart, located at
//! `robot.name`; they do not make the file invalid.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use robots::{load_robot, BaseKind, Model, ModelError, RobotRequest};

use crate::config::{ConfigError, Experiment, ExperimentFile, OutputKind, RobotConfig};
use crate::matrix::{expand_unchecked, ResolvedRun, Selection};

/// Every problem of an invalid file (one line each), and its warnings.
#[derive(Debug)]
pub struct Invalid {
    pub errors: Vec<ConfigError>,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let lines: Vec<String> = self.errors.iter().map(|e| e.to_string()).collect();
        write!(f, "{}", lines.join("\n"))
    }
}

impl std::error::Error for Invalid {}

/// An error on one line, as `ctbench` prints it: its causes appended, each unless the text
/// already holds it.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if !text.contains(&c) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&c);
        }
    }
    text
}

impl From<ConfigError> for Invalid {
    fn from(e: ConfigError) -> Self {
        Invalid { errors: vec![e] }
    }
}

/// A checked file: its runs (for `selection`) and the warnings found on the way.
pub struct Checked {
    pub file: ExperimentFile,
    pub runs: Vec<ResolvedRun>,
    pub warnings: Vec<ConfigError>,
}

/// Parses and checks an experiment (path, text) and expands its runs for `selection`. The
/// whole matrix is checked whatever the selection.
pub fn check(name: &str, text: &str, selection: &Selection) -> Result<Checked, Invalid> {
    let file = ExperimentFile::parse_unchecked(name, text)?;
    let mut errors = file.problems();
    let all = expand_unchecked(&file, &Selection::default())?;
    let mut warnings = Vec::new();
    let mut models: BTreeMap<String, Result<Model, String>> = BTreeMap::new();
    let mut configs = BTreeSet::new();
    for run in &all {
        if !configs.insert(run.config_id.clone()) {
            continue;
        }
        let mut problems = if run.params.is_empty() {
            Vec::new() // the file's own configuration: already checked above
        } else {
            run.experiment.problems()
        };
        let key = serde_json::to_string(&run.experiment.robot).expect("a robot serializes");
        if !models.contains_key(&key) {
            let loaded = load_checked(&run.experiment.robot, &mut problems);
            if let Ok(model) = &loaded {
                for w in model.warnings() {
                    warnings.push(run.error_at(&file, "robot.name", w));
                }
            }
            models.insert(key.clone(), loaded);
        }
        if let Ok(model) = &models[&key] {
            model_problems(&run.experiment, model, &mut problems);
        }
        for (field, message) in problems {
            errors.push(run.error_at(&file, &field, message));
        }
    }
    // One line per distinct problem (configurations of a matrix share most of theirs).
    let mut seen = BTreeSet::new();
    errors.retain(|e| seen.insert(e.to_string()));
    let mut seen = BTreeSet::new();
    warnings.retain(|e| seen.insert(e.to_string()));
    if !errors.is_empty() {
        errors.sort_by_key(|e| (e.line, e.column));
        return Err(Invalid { errors });
    }
    let runs =
        if selection.seeds.is_none() && selection.filters.is_empty() && selection.shard.is_none() {
            all
        } else {
            expand_unchecked(&file, selection)?
        };
    Ok(Checked {
        file,
        runs,
        warnings,
    })
}

/// Reads a file and [`check`]s it.
pub fn check_path(path: &std::path::Path, selection: &Selection) -> Result<Checked, Invalid> {
    let file = ExperimentFile::load_unchecked(path)?;
    check(&file.path, &file.text, selection)
}

/// Loads the robot of a `robot:` section; a failure becomes a problem of the field at fault.
fn load_checked(
    robot: &RobotConfig,
    problems: &mut Vec<(String, String)>,
) -> Result<Model, String> {
    let request = RobotRequest {
        name_or_path: robot.name.clone(),
        base: robot.base.as_deref().and_then(BaseKind::parse),
        locked: Vec::new(),
    };
    // The model without locks names the joints that may be locked and their limits.
    let free = match load_robot(&request) {
        Ok(m) => m,
        Err(e) => {
            let message = match &e {
                ModelError::UnknownRobot { .. } | ModelError::RobotDataNotFound { .. } => {
                    e.to_string()
                }
                _ => format!("cannot load the robot: {e}"),
            };
            problems.push(("robot.name".into(), message.clone()));
            return Err(message);
        }
    };
    if robot.locked.is_empty() {
        return Ok(free);
    }
    let mut bad = false;
    for (joint, &value) in &robot.locked {
        let field = format!("robot.locked.{joint}");
        match free.joint_index(joint) {
            Err(e) => {
                problems.push((field, e.to_string()));
                bad = true;
            }
            Ok(j) => {
                if let Some(m) = outside_limits(&free, j, value) {
                    problems.push((field, m));
                    bad = true;
                }
            }
        }
    }
    if bad {
        return Err("locked joints".into());
    }
    let request = RobotRequest {
        locked: robot.locked.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        ..request
    };
    load_robot(&request).map_err(|e| {
        problems.push(("robot.locked".into(), e.to_string()));
        e.to_string()
    })
}

/// Whether `value` is outside joint `j`'s position limits: the message, if so.
fn outside_limits(model: &Model, j: usize, value: f64) -> Option<String> {
    let joint = &model.joints[j];
    (value < joint.lower || value > joint.upper).then(|| {
        format!(
            "{value} is outside the limits [{}, {}] of joint '{}'",
            joint.lower, joint.upper, joint.name
        )
    })
}

/// The problems of a configuration against its robot's model.
fn model_problems(e: &Experiment, model: &Model, problems: &mut Vec<(String, String)>) {
    if let Some(q) = &e.robot.q_init {
        if model.check_len("q_init", q.len()).is_err() {
            let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
            problems.push((
                "robot.q_init".into(),
                format!(
                    "expected {} values (nq, in q order: {}), found {}",
                    model.nq(),
                    names.join(", "),
                    q.len()
                ),
            ));
        } else {
            for (j, &v) in q.iter().enumerate() {
                if let Some(m) = outside_limits(model, j, v) {
                    problems.push((format!("robot.q_init[{j}]"), m));
                }
            }
        }
    }
    let mut frame = |field: String, name: &str| {
        if let Err(err) = model.frame_id(name) {
            problems.push((field, err.to_string()));
        }
    };
    for (i, c) in e.contacts.iter().enumerate() {
        frame(format!("contacts[{i}].frame"), &c.frame);
    }
    if let Some(out) = &e.output {
        if let (OutputKind::FramePosition, Some(f)) = (out.kind, &out.frame) {
            frame("output.frame".into(), f);
        }
    }
    if let Some(stage) = &e.stages.dynamics_benchmark {
        for (i, f) in stage.frames.iter().enumerate() {
            frame(format!("stages.dynamics_benchmark.frames[{i}]"), f);
        }
    }
}
