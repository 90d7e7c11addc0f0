//! The run matrix: `vary:` lists expand into the cartesian product of configurations, each
//! crossed with every seed. A run is resolved before it starts: no randomness is left but its
//! seed, and its id is a hash of the resolved configuration.
//!
//! - `config_id`: the first 12 hex digits of SHA-256 over the canonical JSON of the resolved
//!   configuration with `seeds` emptied; equal configurations from different files or orders
//!   of `vary` get equal ids.
//! - `run_id`: `<config_id>-s<seed>`.

use std::collections::BTreeMap;

use serde_yaml_ng::Value;
use sha2::{Digest, Sha256};

use crate::config::{ConfigError, Experiment, ExperimentFile};

/// One configuration with one seed, fully resolved.
#[derive(Clone, Debug)]
pub struct ResolvedRun {
    pub experiment: Experiment,
    pub seed: u64,
    pub config_id: String,
    pub run_id: String,
    /// The varied parameters of this configuration: dotted path -> value.
    pub params: BTreeMap<String, Value>,
}

impl ResolvedRun {
    /// The resolved configuration as YAML, saved next to the run's outputs.
    pub fn resolved_yaml(&self) -> String {
        let header = format!(
            "# Resolved configuration of run {} (config {}, seed {}).\n# Re-running this file reproduces the run.\n",
            self.run_id, self.config_id, self.seed
        );
        header
            + &serde_yaml_ng::to_string(&self.experiment).expect("a resolved experiment serializes")
    }

    /// `key=value` pairs of the varied parameters, for display and filters.
    pub fn param_label(&self) -> String {
        self.params
            .iter()
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// A YAML scalar as plain text.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => serde_yaml_ng::to_string(other)
            .map(|s| s.trim().to_string())
            .unwrap_or_default(),
    }
}

/// Selections of the run matrix from the command line.
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// Replaces the file's seeds.
    pub seeds: Option<Vec<u64>>,
    /// `path=value` pairs a configuration's parameters must match.
    pub filters: Vec<(String, String)>,
    /// `(index, count)`: keep every run whose position in the matrix is `index - 1` modulo `count`.
    pub shard: Option<(usize, usize)>,
}

/// Expands the file's `vary:` section and seeds into resolved runs, in a fixed order: the
/// configurations in lexicographic order of the `vary` paths (last path fastest), then seeds.
/// Stops at the first configuration with a semantic problem.
pub fn expand(
    file: &ExperimentFile,
    selection: &Selection,
) -> Result<Vec<ResolvedRun>, ConfigError> {
    let runs = expand_unchecked(file, selection)?;
    let mut checked = std::collections::BTreeSet::new();
    for run in &runs {
        if !checked.insert(run.config_id.clone()) {
            continue;
        }
        if let Err((field, message)) = run.experiment.validate() {
            return Err(run.error_at(file, &field, message));
        }
    }
    Ok(runs)
}

/// [`expand`] without the semantic checks of each configuration: only the `vary` paths and
/// the schema of each combination are checked.
pub fn expand_unchecked(
    file: &ExperimentFile,
    selection: &Selection,
) -> Result<Vec<ResolvedRun>, ConfigError> {
    let vary = &file.base.vary;
    for (path, values) in vary {
        if values.is_empty() {
            return Err(file.error_at(
                &format!("vary.{path}"),
                "expected a non-empty list of values".into(),
            ));
        }
        if lookup(&file.tree, path).is_none() && !parent_exists(&file.tree, path) {
            return Err(file.error_at(
                &format!("vary.{path}"),
                format!("'{path}' is not a field of this experiment"),
            ));
        }
    }
    let seeds = selection
        .seeds
        .clone()
        .unwrap_or_else(|| file.base.seeds.clone());
    let mut runs = Vec::new();
    let mut position = 0usize;
    for combination in cartesian(vary) {
        let mut tree = file.tree.clone();
        if let Value::Mapping(m) = &mut tree {
            m.remove("vary");
        }
        for (path, value) in &combination {
            set(&mut tree, path, value.clone());
        }
        let experiment: Experiment =
            serde_path_to_error::deserialize(tree.clone()).map_err(|e| {
                let field = e.path().to_string();
                let at = varied_entry(&combination, &field).unwrap_or(field.clone());
                file.error_at(&at, format!("{field}: {}", e.into_inner()))
            })?;
        let config_id = config_hash(&experiment);
        let keep = selection
            .filters
            .iter()
            .all(|(k, v)| combination.get(k).is_some_and(|x| value_text(x) == *v));
        for &seed in &seeds {
            position += 1;
            let in_shard = selection
                .shard
                .is_none_or(|(i, n)| (position - 1) % n == i - 1);
            if !(keep && in_shard) {
                continue;
            }
            let mut resolved = experiment.clone();
            resolved.seeds = vec![seed];
            runs.push(ResolvedRun {
                experiment: resolved,
                seed,
                run_id: format!("{config_id}-s{seed}"),
                config_id: config_id.clone(),
                params: combination.clone(),
            });
        }
    }
    Ok(runs)
}

/// The `vary.PATH` entry that sets `field` (or a field inside it), if any.
fn varied_entry(combination: &BTreeMap<String, Value>, field: &str) -> Option<String> {
    combination
        .keys()
        .find(|k| {
            field == k.as_str()
                || field
                    .strip_prefix(k.as_str())
                    .is_some_and(|rest| rest.starts_with(['.', '[']))
        })
        .map(|k| format!("vary.{k}"))
}

impl ResolvedRun {
    /// A problem of this run's configuration at `field`, located in the file: at the `vary`
    /// entry that set the field, else at the field itself. The message names the field when
    /// the location is a `vary` entry.
    pub fn error_at(&self, file: &ExperimentFile, field: &str, message: String) -> ConfigError {
        match varied_entry(&self.params, field) {
            Some(at) => {
                let mut e = file.error_at(&at, message);
                e.message = format!("{field}: {}", e.message);
                e
            }
            None => file.error_at(field, message),
        }
    }
}

fn config_hash(experiment: &Experiment) -> String {
    let mut canonical = experiment.clone();
    canonical.seeds.clear();
    let json = serde_json::to_string(&canonical).expect("an experiment serializes to JSON");
    let digest = Sha256::digest(json.as_bytes());
    digest.iter().take(6).map(|b| format!("{b:02x}")).collect()
}

fn cartesian(vary: &BTreeMap<String, Vec<Value>>) -> Vec<BTreeMap<String, Value>> {
    let mut out = vec![BTreeMap::new()];
    for (path, values) in vary {
        out = out
            .into_iter()
            .flat_map(|partial| {
                values.iter().map(move |v| {
                    let mut next = partial.clone();
                    next.insert(path.clone(), v.clone());
                    next
                })
            })
            .collect();
    }
    out
}

fn lookup<'a>(tree: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.')
        .try_fold(tree, |node, key| node.as_mapping()?.get(key))
}

/// The parent mapping exists (so a `vary` entry may add an optional field), or the path starts
/// at `stages` (whose sections are optional).
fn parent_exists(tree: &Value, path: &str) -> bool {
    match path.rsplit_once('.') {
        Some((parent, _)) => {
            lookup(tree, parent).is_some_and(Value::is_mapping) || path.starts_with("stages.")
        }
        None => false,
    }
}

fn set(tree: &mut Value, path: &str, value: Value) {
    let mut node = tree;
    let keys: Vec<&str> = path.split('.').collect();
    for key in &keys[..keys.len() - 1] {
        let map = match node {
            Value::Mapping(m) => m,
            _ => return,
        };
        node = map
            .entry(Value::String(key.to_string()))
            .or_insert_with(|| Value::Mapping(Default::default()));
    }
    if let Value::Mapping(m) = node {
        m.insert(Value::String(keys[keys.len() - 1].to_string()), value);
    }
}
