//! Every documented bound is enforced before anything runs.
//!
//! The settings reference (`docs/src/settings.md`) states each numeric setting's bound in its
//! validation column (`> 0`, `finite and >= 0`, `in (0, 1]`, `in 1..=100`, `even, in 2..=64`,
//! `at least one`, ...). For every such row this test writes, from a shipped CI experiment that
//! has the setting's section, one file per value just outside the bound, and asserts that
//!
//! - `ctbench validate` rejects it (exit 2), naming the setting's field;
//! - `ctbench run` rejects it too and writes nothing in its output directory.
//!
//! A row whose validation column holds a comparison this test cannot read fails the test, so a
//! new bound is covered when it is documented.

use std::path::{Path, PathBuf};

use serde_yaml_ng::{Mapping, Value};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

mod common;
use common::run as ctbench;

/// One settings row with a bound: its dotted path and the values that break it.
struct Bound {
    path: String,
    rule: String,
    breaking: Vec<Value>,
}

/// The values just outside a documented rule; `None` when the rule states no bound this test
/// reads, `Some(empty)` never.
fn breaking_values(rule: &str) -> Option<Vec<Value>> {
    let f = |x: f64| Value::from(x);
    let i = |x: i64| Value::from(x);
    // The rule's first clause that states a bound.
    for clause in rule.split(';').map(str::trim) {
        let clause = clause
            .trim_start_matches("required")
            .trim_start_matches(", ")
            .trim()
            .trim_start_matches("finite and ")
            .trim();
        let values = match clause {
            "> 0" => vec![f(0.0), f(-1.0)],
            ">= 0" => vec![f(-1.0)],
            ">= 1" => vec![i(0)],
            ">= 2" => vec![i(1)],
            "< 0" => vec![f(0.0), f(1.0)],
            "in (0, 1)" => vec![f(0.0), f(1.0)],
            "in (0, 1]" => vec![f(0.0), f(1.5)],
            "in [0, 1]" => vec![f(-0.1), f(1.1)],
            "at least one" => vec![Value::Sequence(Vec::new())],
            "even, in 2..=64" => vec![i(3), i(0), i(66)],
            other => match other.strip_prefix("in ").and_then(|r| r.split_once("..=")) {
                Some((lo, hi)) => {
                    let (lo, hi): (i64, i64) = (lo.parse().ok()?, hi.parse().ok()?);
                    vec![i(lo - 1), i(hi + 1)]
                }
                None => continue,
            },
        };
        return Some(values);
    }
    None
}

/// Whether a rule compares a number (so that it must be one this test reads).
fn states_a_bound(rule: &str) -> bool {
    ["> ", ">= ", "< ", "in (", "in [", "..=", "at least one"]
        .iter()
        .any(|p| rule.contains(p))
}

/// The bounded rows of the settings reference.
fn bounds() -> Vec<Bound> {
    let text = std::fs::read_to_string(repo().join("docs/src/settings.md")).unwrap();
    let mut out = Vec::new();
    let mut unread = Vec::new();
    for line in text.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (path, rule) = (cells[1].trim_matches('`'), cells[5]);
        if !states_a_bound(rule) {
            continue;
        }
        match breaking_values(rule) {
            Some(breaking) => out.push(Bound {
                path: path.to_string(),
                rule: rule.to_string(),
                breaking,
            }),
            None => unread.push(format!("{path}: {rule}")),
        }
    }
    // Rules that name another setting (`a rectangle needs one > 0`, `min < max`) are checked
    // by their own tests in reliable.rs; everything else must be read here.
    unread.retain(|r| !r.contains("needs one") && !r.contains("min < max"));
    assert!(
        unread.is_empty(),
        "bounds this test cannot read: {unread:#?}"
    );
    out
}

/// The CI experiment to break for a setting: one that writes the setting's section.
fn base_file(path: &str) -> &'static str {
    let stage = path
        .strip_prefix("stages.")
        .and_then(|p| p.split('.').next());
    match stage {
        Some("dynamics_benchmark") => "dynamics_draco.yaml",
        Some("reachability") => "draco_fig6.yaml",
        Some("peers") => "peers.yaml",
        Some("balance") => "pomdp_draco.yaml",
        Some(_) => "draco_staged.yaml",
        None => "draco_staged.yaml",
    }
}

/// The document with `value` written at `path` (`a.b[].c`: the first list element). A path
/// segment that names an enum variant is written as a YAML tag on its parent
/// (`window: !around_start_goal {margin: ...}`) when `tag_at` is that segment's index.
fn with_value(doc: &Value, path: &str, value: Value, tag_at: Option<usize>) -> Value {
    let segments: Vec<&str> = path.split('.').collect();
    let mut root = doc.clone();
    set(&mut root, &segments, 0, value, tag_at);
    root
}

fn set(node: &mut Value, segments: &[&str], depth: usize, value: Value, tag_at: Option<usize>) {
    let Some((seg, rest)) = segments.split_first() else {
        *node = value;
        return;
    };
    let (key, item) = match seg.strip_suffix("[]") {
        Some(k) => (k, true),
        None => (*seg, false),
    };
    if tag_at == Some(depth + 1) {
        // `key: !variant {rest...}`
        let variant = rest[0];
        let mut inner = Value::Mapping(Mapping::new());
        set(&mut inner, &rest[1..], depth + 2, value, None);
        let tagged = Value::Tagged(Box::new(serde_yaml_ng::value::TaggedValue {
            tag: serde_yaml_ng::value::Tag::new(variant),
            value: inner,
        }));
        mapping(node).insert(Value::from(key), tagged);
        return;
    }
    let map = mapping(node);
    let child = map
        .entry(Value::from(key))
        .or_insert_with(|| Value::Mapping(Mapping::new()));
    let child = if item {
        match child {
            Value::Sequence(items) if !items.is_empty() => &mut items[0],
            other => {
                *other = Value::Sequence(vec![Value::Mapping(Mapping::new())]);
                let Value::Sequence(items) = other else {
                    unreachable!()
                };
                &mut items[0]
            }
        }
    } else {
        child
    };
    set(child, rest, depth + 1, value, tag_at);
}

fn mapping(node: &mut Value) -> &mut Mapping {
    if !matches!(node, Value::Mapping(_)) {
        *node = Value::Mapping(Mapping::new());
    }
    let Value::Mapping(m) = node else {
        unreachable!()
    };
    m
}

/// How the setting is written: where an enum variant's tag goes (if any) and whether the
/// value is a list; found by asking the schema to read a valid value in each way.
fn placed(doc: &Value, path: &str, valid: Value) -> Option<(Option<usize>, bool)> {
    let n = path.split('.').count();
    let reads = |tag_at: Option<usize>, v: &Value| {
        let text = serde_yaml_ng::to_string(&with_value(doc, path, v.clone(), tag_at)).unwrap();
        harness::config::ExperimentFile::parse_unchecked("probe.yaml", &text).is_ok()
    };
    let list = Value::Sequence(vec![valid.clone()]);
    let tags = || std::iter::once(None).chain((1..n).map(Some));
    tags()
        .find(|&t| reads(t, &valid))
        .map(|t| (t, false))
        .or_else(|| tags().find(|&t| reads(t, &list)).map(|t| (t, true)))
}

/// The base document, made to hold the setting's section where the CI file has another kind
/// (a ball obstacle for `obstacles[].radius`; the CI files have boxes).
fn prepared(mut doc: Value, path: &str) -> Value {
    if path == "obstacles[].radius" {
        let ball: Value =
            serde_yaml_ng::from_str("{shape: ball, name: probe, center: [0.5, 0.5], radius: 0.01}")
                .unwrap();
        doc["obstacles"] = Value::Sequence(vec![ball]);
    }
    doc
}

/// A value inside every bound this test reads, of the setting's type (to find how the
/// setting is written).
fn inside(rule: &str) -> Value {
    if rule.contains("at least one") {
        return Value::Null;
    }
    if rule.contains("< 0") {
        return Value::from(-0.5);
    }
    if rule.contains("..=")
        || rule.contains(">= 1")
        || rule.contains(">= 2")
        || rule.contains("even")
    {
        return Value::from(2);
    }
    Value::from(0.5)
}

#[test]
fn validate_rejects_every_value_outside_a_documented_bound_and_run_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut rejected = 0;
    let mut failures = Vec::new();
    for bound in bounds() {
        let base = base_file(&bound.path);
        let text = std::fs::read_to_string(repo().join("experiments/ci").join(base)).unwrap();
        let doc = prepared(serde_yaml_ng::from_str(&text).unwrap(), &bound.path);
        // A list setting (`at least one`) keeps its own list; others take a probe value.
        let (tag_at, as_list) = if bound.rule.contains("at least one") {
            (None, false)
        } else {
            match placed(&doc, &bound.path, inside(&bound.rule)) {
                Some(found) => found,
                None => {
                    failures.push(format!("{}: cannot be written into {base}", bound.path));
                    continue;
                }
            }
        };
        let leaf = bound
            .path
            .rsplit('.')
            .next()
            .unwrap()
            .trim_end_matches("[]");
        for (k, value) in bound.breaking.iter().enumerate() {
            let value = match as_list {
                true => Value::Sequence(vec![value.clone()]),
                false => value.clone(),
            };
            let broken = with_value(&doc, &bound.path, value.clone(), tag_at);
            let file = dir.path().join(format!(
                "{}-{k}.yaml",
                bound.path.replace(['.', '[', ']'], "_")
            ));
            std::fs::write(&file, serde_yaml_ng::to_string(&broken).unwrap()).unwrap();
            let file = file.to_str().unwrap();
            let shown = serde_yaml_ng::to_string(&value).unwrap();
            let label = format!(
                "{} = {} ({}, from {base})",
                bound.path,
                shown.trim(),
                bound.rule
            );
            let check = ctbench(&["validate", file]);
            let err = String::from_utf8_lossy(&check.stderr);
            if check.status.code() != Some(2) || !err.contains(leaf) {
                failures.push(format!(
                    "{label}: validate exit {:?}: {err}",
                    check.status.code()
                ));
                continue;
            }
            let out = dir.path().join(format!("out-{}-{k}", bound.path));
            let run = ctbench(&["run", file, "--out", out.to_str().unwrap(), "--no-verify"]);
            let written = std::fs::read_dir(&out).map_or(0, |d| d.count());
            if run.status.code() != Some(2) || written != 0 {
                failures.push(format!(
                    "{label}: run exit {:?} with {written} entries written",
                    run.status.code()
                ));
                continue;
            }
            rejected += 1;
        }
    }
    assert!(
        failures.is_empty(),
        "{} not rejected:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The reference documents about seventy bounds; a parse that finds few has gone wrong.
    assert!(rejected >= 80, "only {rejected} files generated");
    println!("{rejected} files outside a documented bound, each rejected by validate and run");
}
