//! Experiment files: the YAML schema, its validation, and error locations.
//!
//! An experiment file names the experiment, the robot and its base, the contacts, the output
//! map `f_y`, the goal and obstacles, the settings of each stage, the `seeds`, a `vary:` section
//! (dotted paths mapped to lists of values, expanded into a cartesian product by
//! [`crate::matrix`]) and a `provenance:` ledger that says which values are the paper's and
//! which were chosen here. Every struct denies unknown fields. Errors name the file, line,
//! column and field path: `experiments/draco.yaml:12:5: stages.srs.samples: expected a positive
//! integer`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};
use serde_yaml_ng::Value;

/// An error in an experiment file, located as precisely as the parser allows.
#[derive(Debug, thiserror::Error)]
pub struct ConfigError {
    pub file: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub path: String,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut text = self.file.clone();
        if let Some(line) = self.line {
            text += &format!(":{line}");
            if let Some(col) = self.column {
                text += &format!(":{col}");
            }
        }
        if !self.path.is_empty() {
            text += &format!(": {}", self.path);
        }
        text += &format!(": {}", self.message);
        // One line whatever the field or the message quotes from the file.
        write!(f, "{}", text.replace('\r', "\\r").replace('\n', "\\n"))
    }
}

/// A count that YAML may write as `10000` or `1e4`: a positive integer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct Count(pub usize);

impl<'de> Deserialize<'de> for Count {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        let n = match &v {
            Value::Number(n) => n.as_u64().or_else(|| {
                n.as_f64()
                    .filter(|x| x.fract() == 0.0 && *x >= 0.0 && *x < 1e18)
                    .map(|x| x as u64)
            }),
            _ => None,
        };
        match n {
            Some(n) if n > 0 => Ok(Count(n as usize)),
            _ => Err(serde::de::Error::custom(format!(
                "expected a positive integer, found {}",
                show(&v)
            ))),
        }
    }
}

fn show(v: &Value) -> String {
    serde_yaml_ng::to_string(v)
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The whole experiment file. After [`crate::matrix`] resolution, `vary` is empty and `seeds`
/// holds the run's one seed.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Name of the experiment; the output folder is named after it.
    pub experiment: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    pub robot: RobotConfig,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub contacts: Vec<ContactConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<OutputConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<Obstacle>,
    /// The start state that every planning stage uses (POMDP, reachability, NLP).
    #[serde(default)]
    pub start: StartKind,
    /// The sampling distribution of the SRS: `mu_x = [q_init; 0]`, `Sigma_x` diagonal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling: Option<SamplingConfig>,
    #[serde(default)]
    pub stages: StagesConfig,
    pub seeds: Vec<u64>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub vary: BTreeMap<String, Vec<Value>>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub provenance: BTreeMap<String, Provenance>,
}

/// The start state of the planning stages (`start:`): one state, computed once by the `start`
/// stage, from which the waypoints are planned, reachability propagates and the NLPs start.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// `q_init` at rest, as given (the start check accepts or rejects it).
    #[default]
    QInit,
    /// The statically balanced configuration nearest to `q_init`, at rest
    /// (`algorithms::trajopt::balanced_start`).
    Balanced,
}

impl StartKind {
    /// The name as written in an experiment file.
    pub fn name(self) -> &'static str {
        match self {
            StartKind::QInit => "q_init",
            StartKind::Balanced => "balanced",
        }
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// A catalogue name (`draco_one_leg`, `valkyrie`, an example-robot-data robot) or a URDF path.
    pub name: String,
    /// `none`, `planar` or `spatial`; default: the catalogue's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Joints held at fixed positions (a reduced model).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub locked: BTreeMap<String, f64>,
    /// The nominal configuration (sampling mean, contact poses), in q order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_init: Option<Vec<f64>>,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ConeKind {
    /// The 2-D surface contact of eq. 37.
    Planar,
    /// A rectangular foot (Caron et al. 2015).
    Rectangle,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// The frame at the sole centre.
    pub frame: String,
    pub cone: ConeKind,
    pub friction: f64,
    /// Half-length of the sole along its x axis.
    pub half_length: f64,
    /// Half-width along y (rectangle only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_width: Option<f64>,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// The position of a frame's origin.
    FramePosition,
    /// The whole-body centre of mass.
    Com,
}

/// The output map `f_y`: chosen axes of a frame position or of the COM.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    pub kind: OutputKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    pub axes: Vec<Axis>,
}

/// An obstacle in the output space.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    Box {
        name: String,
        min: Vec<f64>,
        max: Vec<f64>,
    },
    Ball {
        name: String,
        center: Vec<f64>,
        radius: f64,
    },
}

impl Obstacle {
    pub fn name(&self) -> &str {
        match self {
            Obstacle::Box { name, .. } | Obstacle::Ball { name, .. } => name,
        }
    }

    /// The obstacle as the algorithms take it (`algorithms::waypoints::Obstacle`, used by the
    /// waypoint POMDP and by the trajectory optimiser's rows and checks).
    pub fn to_algorithms(&self) -> algorithms::waypoints::Obstacle {
        match self {
            Obstacle::Box { name, min, max } => algorithms::waypoints::Obstacle::Box {
                name: name.clone(),
                min: min.clone(),
                max: max.clone(),
            },
            Obstacle::Ball {
                name,
                center,
                radius,
            } => algorithms::waypoints::Obstacle::Ball {
                name: name.clone(),
                centre: center.clone(),
                radius: *radius,
            },
        }
    }
}

/// `Sigma_x = diag(variance_q 1, variance_qd 1)` (the paper: `pi` and `2 pi`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SamplingConfig {
    pub variance_q: f64,
    pub variance_qd: f64,
}

/// Where a value comes from.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Stated by the paper.
    Paper,
    /// Chosen by this project (the paper is silent or ill-posed).
    Chosen,
    /// Computed from other values.
    Derived,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    pub source: Source,
    /// Where in the paper, or why this value.
    pub note: String,
}

/// The `stages:` section: one optional section per stage, written by the stage registry.
pub use crate::stages::StagesConfig;

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    Rnea,
    Crba,
    FrameJacobian,
    ComJacobian,
}

fn default_states() -> Count {
    Count(1000)
}

fn default_kernels() -> Vec<Kernel> {
    vec![
        Kernel::Rnea,
        Kernel::Crba,
        Kernel::FrameJacobian,
        Kernel::ComJacobian,
    ]
}

/// A dynamics benchmark: the kernels over `states` random states.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DynamicsBenchmarkConfig {
    #[serde(default = "default_states")]
    pub states: Count,
    #[serde(default = "default_kernels")]
    pub kernels: Vec<Kernel>,
    /// Frames for the frame-Jacobian kernel (default: the contact frames).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frames: Vec<String>,
}

impl Default for DynamicsBenchmarkConfig {
    fn default() -> Self {
        Self {
            states: default_states(),
            kernels: default_kernels(),
            frames: Vec::new(),
        }
    }
}

impl Experiment {
    /// Semantic checks that serde cannot express: the first problem, as (field path, message).
    pub fn validate(&self) -> Result<(), (String, String)> {
        match self.problems().into_iter().next() {
            Some(p) => Err(p),
            None => Ok(()),
        }
    }

    /// Every semantic problem that needs no robot model, as (field path, message), in field
    /// order. The checks that need the model are in [`crate::validate`].
    pub fn problems(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = Vec::new();
        let mut err = |p: &str, m: &str| out.push((p.to_string(), m.to_string()));
        if self.experiment.trim().is_empty()
            || !self
                .experiment
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            err(
                "experiment",
                "expected a name of letters, digits, '_' or '-'",
            );
        }
        if self.seeds.is_empty() {
            err("seeds", "expected at least one seed");
        }
        if let Some(base) = &self.robot.base {
            if robots::BaseKind::parse(base).is_none() {
                err("robot.base", "expected none, planar or spatial");
            }
        }
        for (i, c) in self.contacts.iter().enumerate() {
            let p = |f: &str| format!("contacts[{i}].{f}");
            if !(c.friction.is_finite() && c.friction > 0.0) {
                err(&p("friction"), "expected a positive number");
            }
            if !(c.half_length.is_finite() && c.half_length > 0.0) {
                err(&p("half_length"), "expected a positive number (metres)");
            }
            match (c.cone, c.half_width) {
                (ConeKind::Rectangle, Some(w)) if w.is_finite() && w > 0.0 => {}
                (ConeKind::Rectangle, _) => err(
                    &p("half_width"),
                    "a rectangle needs a positive half_width (metres)",
                ),
                (ConeKind::Planar, Some(_)) => {
                    err(&p("half_width"), "a planar contact has no half_width")
                }
                (ConeKind::Planar, None) => {}
            }
        }
        let output_dim = self.output.as_ref().map(|o| o.axes.len());
        if let Some(out) = &self.output {
            if out.axes.is_empty() || out.axes.len() > 3 {
                err("output.axes", "expected 1 to 3 axes");
            }
            if out.kind == OutputKind::FramePosition && out.frame.is_none() {
                err("output.frame", "a frame_position output needs a frame");
            }
            if let Some(goal) = &self.goal {
                if goal.len() != out.axes.len() {
                    err(
                        "goal",
                        &format!("expected {} values, one per output axis", out.axes.len()),
                    );
                }
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if self.obstacles[..i].iter().any(|p| p.name() == o.name()) {
                err(
                    &format!("obstacles[{i}].name"),
                    &format!("'{}' names an earlier obstacle too", o.name()),
                );
            }
            let (ok, dim) = match o {
                Obstacle::Box { min, max, .. } => (
                    min.len() == max.len() && min.iter().zip(max).all(|(a, b)| a < b),
                    min.len(),
                ),
                Obstacle::Ball { radius, center, .. } => (*radius > 0.0, center.len()),
            };
            if !ok {
                err(
                    &format!("obstacles[{i}]"),
                    "expected min < max (box) or a positive radius (ball)",
                );
            }
            if let Some(d) = output_dim.filter(|&d| d != dim) {
                err(
                    &format!("obstacles[{i}]"),
                    &format!("expected {d} coordinates, one per output axis, found {dim}"),
                );
            }
        }
        if let Some(s) = &self.sampling {
            if !(s.variance_q > 0.0
                && s.variance_qd >= 0.0
                && s.variance_q.is_finite()
                && s.variance_qd.is_finite())
            {
                err("sampling", "expected variance_q > 0 and variance_qd >= 0");
            }
        }
        out.extend(crate::stages::settings_problems(self));
        out.extend(crate::stages::dependency_problems(self));
        out
    }
}

/// The experiment file as text and as a YAML tree, before the run matrix is expanded.
#[derive(Clone, Debug)]
pub struct ExperimentFile {
    pub path: String,
    pub text: String,
    pub tree: Value,
    /// The file's own configuration (before `vary`), typed and validated.
    pub base: Experiment,
}

impl ExperimentFile {
    /// Reads and parses a file, stopping at the first problem.
    pub fn load(path: &Path) -> Result<ExperimentFile, ConfigError> {
        let (name, text) = Self::read(path)?;
        Self::parse(&name, &text)
    }

    /// Reads and parses a file without semantic checks ([`Self::parse_unchecked`]).
    pub fn load_unchecked(path: &Path) -> Result<ExperimentFile, ConfigError> {
        let (name, text) = Self::read(path)?;
        Self::parse_unchecked(&name, &text)
    }

    fn read(path: &Path) -> Result<(String, String), ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: name.clone(),
            line: None,
            column: None,
            path: String::new(),
            message: e.to_string(),
        })?;
        Ok((name, text))
    }

    /// Parses and checks a file, stopping at the first problem (see [`crate::validate`] for
    /// every problem, with the robot's model).
    pub fn parse(name: &str, text: &str) -> Result<ExperimentFile, ConfigError> {
        let file = Self::parse_unchecked(name, text)?;
        match file.problems().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(file),
        }
    }

    /// Parses a file into its typed configuration and YAML tree: the syntax and the schema
    /// only, no semantic checks.
    pub fn parse_unchecked(name: &str, text: &str) -> Result<ExperimentFile, ConfigError> {
        let de = serde_yaml_ng::Deserializer::from_str(text);
        let base: Experiment = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = clean_path(&e.path().to_string());
            let inner = e.into_inner();
            let located = inner.location().map(|l| (l.line(), l.column()));
            let (line, column) = located.or_else(|| locate_nearest(text, &path)).unzip();
            ConfigError {
                file: name.to_string(),
                line,
                column,
                message: one_line(&strip_path_prefix(
                    &strip_location(&inner.to_string()),
                    &path,
                )),
                path,
            }
        })?;
        // The typed reader tolerates some documents that the untyped one rejects (a key given
        // twice in a map, a tag on a key): those are errors too, located.
        let tree: Value = serde_yaml_ng::from_str(text).map_err(|e| {
            let (line, column) = e.location().map(|l| (l.line(), l.column())).unzip();
            ConfigError {
                file: name.to_string(),
                line,
                column,
                path: String::new(),
                message: one_line(&strip_location(&e.to_string())),
            }
        })?;
        Ok(ExperimentFile {
            path: name.to_string(),
            text: text.to_string(),
            tree,
            base,
        })
    }

    /// The problems of the file's own configuration (before `vary`) that need no model:
    /// semantic checks, non-finite numbers anywhere, provenance keys that name no field.
    pub fn problems(&self) -> Vec<ConfigError> {
        let mut out: Vec<ConfigError> = self
            .base
            .problems()
            .into_iter()
            .map(|(p, m)| self.error_at(&p, m))
            .collect();
        let mut non_finite = Vec::new();
        non_finite_numbers(&self.tree, String::new(), &mut non_finite);
        out.extend(non_finite.into_iter().map(|(p, m)| self.error_at(&p, m)));
        for field in self.base.provenance.keys() {
            if locate(&self.text, field).is_none() {
                let message = format!("'{field}' names no field of this file");
                out.push(self.error_at(&format!("provenance.{field}"), message));
            }
        }
        out
    }

    /// An error located at a field path of this file (at its nearest written ancestor when the
    /// field itself cannot be located, for example an element of a flow list `[a, b]`).
    pub fn error_at(&self, path: &str, message: String) -> ConfigError {
        let (line, column) = locate_nearest(&self.text, path).unzip();
        ConfigError {
            file: self.path.clone(),
            line,
            column,
            path: path.to_string(),
            message,
        }
    }
}

/// Every number of the tree that is NaN or infinite, as (field path, message). Values under
/// `vary` are reported at their `vary.PATH` entry.
fn non_finite_numbers(v: &Value, path: String, out: &mut Vec<(String, String)>) {
    match v {
        Value::Number(n) => {
            if let Some(x) = n.as_f64().filter(|x| !x.is_finite()) {
                out.push((path, format!("expected a finite number, found {x}")));
            }
        }
        Value::Sequence(items) => {
            for (i, item) in items.iter().enumerate() {
                non_finite_numbers(item, format!("{path}[{i}]"), out);
            }
        }
        Value::Mapping(m) => {
            for (k, item) in m {
                let key = match k {
                    Value::String(s) => s.clone(),
                    other => show(other),
                };
                let child = if path.is_empty() {
                    key
                } else {
                    format!("{path}.{key}")
                };
                if path == "vary" {
                    // A vary key is a dotted path: locate it whole.
                    let mut inner = Vec::new();
                    non_finite_numbers(item, String::new(), &mut inner);
                    out.extend(inner.into_iter().map(|(p, m)| (format!("{child}{p}"), m)));
                } else {
                    non_finite_numbers(item, child, out);
                }
            }
        }
        Value::Tagged(t) => non_finite_numbers(&t.value, path, out),
        _ => {}
    }
}

/// A message on one line (YAML parser messages may span several).
fn one_line(m: &str) -> String {
    m.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// [`locate`], falling back to the nearest ancestor of the path that can be located; an
/// element `[i]` of a one-line flow list (`goal: [.nan, 0.52]`) is located at its column.
pub fn locate_nearest(text: &str, path: &str) -> Option<(usize, usize)> {
    let mut p = path;
    loop {
        if let Some(found) = locate(text, p) {
            return Some(found);
        }
        if let Some((parent, index)) = p
            .strip_suffix(']')
            .and_then(|q| q.rsplit_once('['))
            .and_then(|(a, i)| Some((a, i.parse::<usize>().ok()?)))
        {
            if let Some(found) = locate(text, parent).and_then(|at| flow_item(text, at, index)) {
                return Some(found);
            }
        }
        let cut = p.rfind(['.', '['])?;
        p = &p[..cut];
        if p.is_empty() {
            return None;
        }
    }
}

/// serde_path_to_error writes `?` for the root and `.` separators; keep the readable part.
fn clean_path(p: &str) -> String {
    if p == "." || p == "?" {
        String::new()
    } else {
        p.to_string()
    }
}

/// serde_yaml_ng appends " at line L column C"; the location is printed separately.
fn strip_location(m: &str) -> String {
    match m.find(" at line ") {
        Some(i) => m[..i].to_string(),
        None => m.to_string(),
    }
}

/// serde_yaml_ng prefixes the path of the enclosing mapping ("a.b: ..."); the full path is
/// printed separately.
fn strip_path_prefix(m: &str, path: &str) -> String {
    match m.split_once(": ") {
        Some((prefix, rest)) if !prefix.contains(' ') && path.starts_with(prefix) => {
            rest.to_string()
        }
        _ => m.to_string(),
    }
}

/// Finds the line and column (1-based) of a field path such as `stages.srs.samples`,
/// `contacts[1].friction` or `vary.stages.srs.samples` in block-style YAML. `vary` and
/// `provenance` keys are dotted paths themselves and are matched whole.
pub fn locate(text: &str, path: &str) -> Option<(usize, usize)> {
    let segments = path_segments(path)?;
    // One entry per content line: (line index, column of the content, content, starts an item).
    // A list item's first key sits on the dash line, at the column after "- ".
    let mut entries = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let mut col = line.len() - trimmed.len();
        let mut content = trimmed;
        let mut item = false;
        while let Some(after) = content.strip_prefix("- ") {
            let after_trim = after.trim_start();
            col += content.len() - after_trim.len();
            content = after_trim;
            item = true;
        }
        entries.push((i, col, content, item));
    }
    let (mut start, mut parent_col, mut found) = (0usize, -1i64, None);
    for (s, seg) in segments.iter().enumerate() {
        // Inside a list item, the next dash at the same column starts the next item.
        let in_item = s > 0 && matches!(segments[s - 1], Segment::Index(_));
        let mut child_col = None;
        let mut item_count = 0usize;
        let mut hit = None;
        for (k, &(line, col, content, item)) in entries.iter().enumerate().skip(start) {
            let c = col as i64;
            if c <= parent_col || (in_item && k > start && item && Some(c) == child_col) {
                break;
            }
            let cc = *child_col.get_or_insert(c);
            if c != cc {
                continue;
            }
            match seg {
                Segment::Key(key) => {
                    let keyed = [
                        format!("{key}:"),
                        format!("\"{key}\":"),
                        format!("'{key}':"),
                    ];
                    if keyed.iter().any(|p| content.starts_with(p.as_str())) {
                        hit = Some((k + 1, line, col, c));
                        break;
                    }
                }
                Segment::Index(n) if item => {
                    if item_count == *n {
                        // The item's keys start on this entry and share its column.
                        hit = Some((k, line, col, c - 1));
                        break;
                    }
                    item_count += 1;
                }
                Segment::Index(_) => {}
            }
        }
        let (next, line, col, scope) = hit?;
        found = Some((line + 1, col + 1));
        start = next;
        parent_col = scope;
    }
    found
}

/// The (line, column) of item `index` of a flow list `[a, b, ...]` written on the line of the
/// key at `at` (no nested lists).
fn flow_item(text: &str, at: (usize, usize), index: usize) -> Option<(usize, usize)> {
    let line = text.lines().nth(at.0 - 1)?;
    let after_key = at.1 - 1 + line.get(at.1 - 1..)?.find(':')? + 1;
    let open = after_key + line.get(after_key..)?.find('[')?;
    if !line[after_key..open].trim().is_empty() {
        return None;
    }
    let mut start = open + 1;
    for (k, item) in line[open + 1..].split(',').enumerate() {
        if item.contains('[') {
            return None;
        }
        if k == index {
            let lead = item.len() - item.trim_start().len();
            return Some((at.0, start + lead + 1));
        }
        start += item.len() + 1;
    }
    None
}

fn path_segments(path: &str) -> Option<Vec<Segment>> {
    for top in ["vary", "provenance"] {
        if let Some(key) = path.strip_prefix(top).and_then(|k| k.strip_prefix('.')) {
            return Some(vec![
                Segment::Key(top.to_string()),
                Segment::Key(key.to_string()),
            ]);
        }
    }
    let mut segments = Vec::new();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            segments.push(Segment::Key(key.to_string()));
        }
        for idx in indices.split(']').filter_map(|s| s.strip_prefix('[')) {
            segments.push(Segment::Index(idx.parse().ok()?));
        }
    }
    Some(segments)
}

enum Segment {
    Key(String),
    Index(usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "experiment: x
robot:
  name: draco_one_leg
contacts:
  - frame: foot_sole
    cone: planar
    friction: 0.4
  - frame: other
    cone: rectangle
    friction: 0.7
stages:
  dynamics_benchmark:
    states: 10
seeds: [0]
vary:
  stages.dynamics_benchmark.states: [1, 2]
";

    #[test]
    fn locate_finds_nested_keys_list_items_and_vary_entries() {
        assert_eq!(locate(DOC, "robot.name"), Some((3, 3)));
        assert_eq!(
            locate(DOC, "stages.dynamics_benchmark.states"),
            Some((13, 5))
        );
        assert_eq!(locate(DOC, "contacts[1].friction"), Some((10, 5)));
        assert_eq!(locate(DOC, "contacts[1].frame"), Some((8, 5)));
        assert_eq!(locate(DOC, "contacts[0].cone"), Some((6, 5)));
        assert_eq!(
            locate(DOC, "vary.stages.dynamics_benchmark.states"),
            Some((16, 3))
        );
        assert_eq!(locate(DOC, "stages.nothing"), None);
    }

    #[test]
    fn counts_accept_integral_floats_and_reject_the_rest() {
        let ok: Vec<Count> = serde_yaml_ng::from_str("[10, 1e4, 2.0]").unwrap();
        assert_eq!(ok, vec![Count(10), Count(10000), Count(2)]);
        for bad in ["0", "-3", "1.5", "abc"] {
            let r: Result<Count, _> = serde_yaml_ng::from_str(bad);
            assert!(
                r.unwrap_err()
                    .to_string()
                    .contains("expected a positive integer"),
                "{bad}"
            );
        }
    }
}
