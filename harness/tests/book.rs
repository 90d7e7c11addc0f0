//! The book against the code (docs/src/).
//!
//! - The settings reference (`settings.md`) lists every setting an experiment file can hold,
//!   and no other. The settings are found by asking the experiment reader itself: every
//!   section denies unknown fields, so a probe key written into a section makes the reader
//!   name the section's fields ("unknown field `__probe__`, expected one of ..."), and a probe
//!   value written into an enum makes it name the variants. Walking the sections that way
//!   finds every field, optional ones included, with no list kept by hand.
//! - Each row's default (its second cell, when it starts with a backticked value) equals the
//!   code's: the value a file gets when it writes the stage's section without that field.
//! - Each row of an enum setting names every variant, in backticks.
//! - The departures chapter (`departures.md`) lists every `provenance:` entry with
//!   `source: chosen` of the shipped experiments.
//!
//! A failure prints the rows to add or remove. `cargo test -p harness --release --test book --
//! --nocapture --ignored print_settings` prints every setting with its default and variants.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use harness::config::{ExperimentFile, Source};
use serde_yaml_ng::{Mapping, Value};

const PROBE: &str = "__probe__";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn chapter(name: &str) -> String {
    let path = repo().join("docs/src").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One step of a path into an experiment file.
#[derive(Clone, Debug)]
enum Seg {
    /// A field of a struct (or a variant name of an externally tagged enum).
    Key(String),
    /// Any element of a list, written `[]`.
    Item,
    /// Any key of a map whose values are structs, written `<field>`.
    AnyKey,
}

fn dotted(path: &[Seg]) -> String {
    let mut out = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Seg::Item => out.push_str("[]"),
            Seg::AnyKey => out.push_str(".<field>"),
        }
    }
    out
}

fn map(entries: &[(&str, Value)]) -> Value {
    let mut m = Mapping::new();
    for (k, v) in entries {
        m.insert(Value::String(k.to_string()), v.clone());
    }
    Value::Mapping(m)
}

fn probe_map() -> Value {
    map(&[(PROBE, Value::from(0))])
}

/// The document that holds `leaf` at `path`.
fn document(path: &[Seg], leaf: Value) -> Value {
    path.iter().rev().fold(leaf, |inner, seg| match seg {
        Seg::Key(k) => map(&[(k.as_str(), inner)]),
        Seg::AnyKey => map(&[("x", inner)]),
        Seg::Item => Value::Sequence(vec![inner]),
    })
}

/// The reader's message for a document (empty when it parses).
fn message(doc: &Value) -> String {
    let text = serde_yaml_ng::to_string(doc).unwrap();
    match ExperimentFile::parse_unchecked("probe.yaml", &text) {
        Ok(_) => String::new(),
        Err(e) => e.message,
    }
}

/// The backticked names after "expected" in a serde message.
fn expected_names(msg: &str) -> Vec<String> {
    let Some((_, rest)) = msg.split_once("expected") else {
        return Vec::new();
    };
    rest.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The variants the reader names when `doc` holds the probe where an enum value goes (none
/// when it is no enum).
fn variants_of(doc: &Value) -> Vec<String> {
    let msg = message(doc);
    if msg.contains(&format!("unknown variant `{PROBE}`")) {
        expected_names(&msg)
    } else {
        Vec::new()
    }
}

/// The fields of the struct at `path`, if it is one.
fn fields(path: &[Seg], leaf: Value) -> Option<Vec<String>> {
    let msg = message(&document(path, leaf));
    let unknown = msg.contains(&format!("unknown field `{PROBE}`"));
    unknown.then(|| expected_names(&msg))
}

/// Every setting below `path` (a struct), with its enum variants.
fn walk_struct(path: &[Seg], names: Vec<String>, out: &mut BTreeMap<String, Vec<String>>) {
    for name in names {
        let mut child = path.to_vec();
        child.push(Seg::Key(name));
        walk_field(&child, out);
    }
}

fn walk_field(path: &[Seg], out: &mut BTreeMap<String, Vec<String>>) {
    let key = dotted(path);
    let with = |seg: Seg| {
        let mut p = path.to_vec();
        p.push(seg);
        p
    };
    // A struct.
    if let Some(names) = fields(path, probe_map()) {
        out.insert(key, Vec::new());
        return walk_struct(path, names, out);
    }
    // An externally tagged enum (its variants, and the fields of its struct variants), written
    // as a YAML tag (`!variant {...}`) or as a one-key map (`{variant: {...}}`).
    let unknown_variant = format!("unknown variant `{PROBE}`");
    for tagged in [true, false] {
        let msg = message(&document(path, variant(PROBE, Value::Null, tagged)));
        if !msg.contains(&unknown_variant) {
            continue;
        }
        let variants = expected_names(&msg);
        out.insert(key, variants.clone());
        for v in variants {
            let doc = document(path, variant(&v, probe_map(), tagged));
            if message(&doc).contains(&format!("unknown field `{PROBE}`")) {
                let names = expected_names(&message(&doc));
                walk_variant(&with(Seg::Key(v.clone())), path, &v, tagged, names, out);
            }
        }
        return;
    }
    // A map whose values are structs (`provenance`).
    let any = with(Seg::AnyKey);
    if let Some(names) = fields(&any, probe_map()) {
        out.insert(key, Vec::new());
        return walk_struct(&any, names, out);
    }
    // A list of structs or of internally tagged enums.
    let item = with(Seg::Item);
    if let Some(names) = fields(&item, probe_map()) {
        out.insert(key, Vec::new());
        return walk_struct(&item, names, out);
    }
    let msg = message(&document(&item, probe_map()));
    if let Some(tag) = msg
        .split_once("missing field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(tag, _)| tag.to_string())
    {
        out.insert(key, Vec::new());
        let variants = variants_of(&document(&item, map(&[(tag.as_str(), Value::from(PROBE))])));
        out.insert(dotted(&with_key(&item, &tag)), variants.clone());
        // The variants' fields: leaves (the obstacles' coordinates), probed with the tag.
        for v in variants {
            let leaf = map(&[(tag.as_str(), Value::from(v.as_str())), (PROBE, 0.into())]);
            for name in fields(&item, leaf).unwrap_or_default() {
                if name == tag {
                    continue;
                }
                let probe = map(&[
                    (tag.as_str(), Value::from(v.as_str())),
                    (name.as_str(), Value::from(PROBE)),
                ]);
                let values = variants_of(&document(&item, probe));
                out.insert(dotted(&with_key(&item, &name)), values);
            }
        }
        return;
    }
    // A leaf: a scalar enum, a list of enum values, or a plain value.
    let mut variants = variants_of(&document(path, PROBE.into()));
    if variants.is_empty() {
        variants = variants_of(&document(&item, PROBE.into()));
    }
    out.insert(key, variants);
}

/// The value of enum variant `name` with content `inner`: `!name inner`, or `{name: inner}`.
fn variant(name: &str, inner: Value, tagged: bool) -> Value {
    if tagged {
        Value::Tagged(Box::new(serde_yaml_ng::value::TaggedValue {
            tag: serde_yaml_ng::value::Tag::new(name),
            value: inner,
        }))
    } else {
        map(&[(name, inner)])
    }
}

/// The fields of a struct variant: leaves, named `enum_path.variant.field` (the settings of
/// the shipped structs' variants hold no nested sections).
fn walk_variant(
    named: &[Seg],
    enum_path: &[Seg],
    name: &str,
    tagged: bool,
    fields: Vec<String>,
    out: &mut BTreeMap<String, Vec<String>>,
) {
    for field in fields {
        let key = dotted(&with_key(named, &field));
        let probe = map(&[(field.as_str(), Value::from(PROBE))]);
        let values = variants_of(&document(enum_path, variant(name, probe, tagged)));
        out.insert(key, values);
    }
}

fn with_key(path: &[Seg], key: &str) -> Vec<Seg> {
    let mut p = path.to_vec();
    p.push(Seg::Key(key.to_string()));
    p
}

/// Every setting of an experiment file, as dotted paths (`contacts[].friction`,
/// `provenance.<field>.source`), with the variants of enum settings.
fn code_settings() -> BTreeMap<String, Vec<String>> {
    let mut out = BTreeMap::new();
    let top = fields(&[], probe_map()).expect("the experiment file denies unknown fields");
    assert!(top.len() > 5, "top-level fields: {top:?}");
    walk_struct(&[], top, &mut out);
    out
}

/// The defaults of every setting that has one: a file with every stage's section written empty,
/// as the reader resolves it.
fn code_defaults() -> BTreeMap<String, Value> {
    let stages = [
        "balance",
        "dynamics_benchmark",
        "srs",
        "ellipsoid",
        "pomdp",
        "reachability",
        "nlp",
        "peers",
    ];
    let mut text = "experiment: x\nrobot: {name: draco_one_leg}\nseeds: [0]\nstages:\n".to_string();
    for s in stages {
        text += &format!("  {s}: {{}}\n");
    }
    let file = ExperimentFile::parse_unchecked("defaults.yaml", &text).unwrap();
    let value = serde_yaml_ng::to_value(&file.base).unwrap();
    let mut out = BTreeMap::new();
    flatten(&value, String::new(), &mut out);
    // The file's own values, not defaults.
    for written in ["experiment", "robot.name", "seeds"] {
        out.remove(written);
    }
    out
}

fn flatten(v: &Value, path: String, out: &mut BTreeMap<String, Value>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match v {
        Value::Mapping(m) => {
            for (k, item) in m {
                flatten(item, join(k.as_str().unwrap()), out);
            }
        }
        // An enum variant with data: the variant is the setting's value, its fields below it.
        Value::Tagged(t) => {
            let variant = t.tag.to_string().trim_start_matches('!').to_string();
            out.insert(path.clone(), Value::String(variant.clone()));
            let inner = if path.is_empty() {
                variant
            } else {
                format!("{path}.{variant}")
            };
            flatten(&t.value, inner, out);
        }
        Value::Null => {}
        other => {
            out.insert(path, other.clone());
        }
    }
}

/// The reference chapter's rows: dotted path -> (default cell, whole row).
fn chapter_rows(text: &str) -> BTreeMap<String, (String, String)> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let Some(rest) = line.strip_prefix("| `") else {
            continue;
        };
        let path = rest.split('`').next().unwrap().to_string();
        let cells: Vec<&str> = line.split(" | ").collect();
        let default = cells.get(1).map_or("", |c| c.trim()).to_string();
        assert!(
            out.insert(path.clone(), (default, line.to_string()))
                .is_none(),
            "settings.md: `{path}` has two rows"
        );
    }
    out
}

fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs())
        }
        (Value::Sequence(x), Value::Sequence(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b))
        }
        _ => a == b,
    }
}

/// Compares the chapter with the code; the problems, one per line.
fn problems(text: &str) -> Vec<String> {
    let code = code_settings();
    let defaults = code_defaults();
    let rows = chapter_rows(text);
    let mut out = Vec::new();
    for (path, variants) in &code {
        let Some((default, row)) = rows.get(path) else {
            out.push(format!(
                "missing from docs/src/settings.md: | `{path}` | {} | ... |",
                defaults
                    .get(path)
                    .map_or("-".into(), |d| format!("`{}`", inline(d)))
            ));
            continue;
        };
        for v in variants {
            if !row.contains(&format!("`{v}`")) {
                out.push(format!(
                    "settings.md: `{path}` does not name its value `{v}`"
                ));
            }
        }
        let stated = default
            .strip_prefix('`')
            .and_then(|d| d.split('`').next())
            .map(|d| serde_yaml_ng::from_str::<Value>(d).unwrap_or(Value::Null));
        match (defaults.get(path), stated) {
            (Some(code), Some(doc)) if !same(code, &doc) => out.push(format!(
                "settings.md: `{path}`: default `{}` in the book, `{}` in the code",
                inline(&doc),
                inline(code)
            )),
            (Some(code), None) if !matches!(code, Value::Sequence(s) if s.is_empty()) => {
                out.push(format!(
                    "settings.md: `{path}`: the default `{}` is not stated (second cell, in backticks)",
                    inline(code)
                ))
            }
            _ => {}
        }
    }
    for path in rows.keys() {
        if !code.contains_key(path) {
            out.push(format!(
                "settings.md: `{path}` is no setting of the code (remove its row)"
            ));
        }
    }
    out
}

fn inline(v: &Value) -> String {
    if let Value::Sequence(items) = v {
        let items: Vec<String> = items.iter().map(inline).collect();
        return format!("[{}]", items.join(", "));
    }
    serde_yaml_ng::to_string(v)
        .unwrap()
        .trim()
        .replace('\n', " ")
}

#[test]
fn the_settings_reference_lists_every_setting_of_the_code_and_no_other() {
    let text = chapter("settings.md");
    let code = code_settings();
    let problems = problems(&text);
    assert!(
        problems.is_empty(),
        "docs/src/settings.md and the code disagree ({} problems):\n{}",
        problems.len(),
        problems.join("\n")
    );
    eprintln!(
        "settings.md: {} settings checked, {} defaults",
        code.len(),
        code_defaults().len()
    );
}

#[test]
fn the_check_fails_on_a_missing_an_extra_or_a_wrong_row() {
    let text = chapter("settings.md");
    let row = |path: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("| `{path}` |")))
            .unwrap_or_else(|| panic!("no row for {path}"))
            .to_string()
    };
    // A setting removed from the book.
    let samples = row("stages.srs.samples");
    let without = text.replace(&format!("{samples}\n"), "");
    assert!(problems(&without)
        .iter()
        .any(|p| p.contains("missing") && p.contains("`stages.srs.samples`")));
    // A setting the code does not have.
    let extra = text.replace(
        &format!("{samples}\n"),
        &format!("{samples}\n| `stages.srs.no_such_setting` | `1` | | | |\n"),
    );
    assert!(problems(&extra)
        .iter()
        .any(|p| p.contains("`stages.srs.no_such_setting` is no setting")));
    // A wrong default, and an enum value left out.
    let wrong = text.replace(&samples, &samples.replacen("`10000`", "`10001`", 1));
    assert!(problems(&wrong)
        .iter()
        .any(|p| p.contains("`stages.srs.samples`: default")));
    let backend = row("stages.nlp.backend");
    let no_ipopt = text.replace(&backend, &backend.replace("`ipopt`", "IPOPT"));
    assert!(problems(&no_ipopt)
        .iter()
        .any(|p| p.contains("does not name its value `ipopt`")));
}

#[test]
fn the_departures_chapter_lists_every_chosen_value_of_the_experiments() {
    let text = chapter("departures.md");
    let mut missing = Vec::new();
    let mut checked = 0;
    for entry in std::fs::read_dir(repo().join("experiments")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "yaml") {
            continue;
        }
        let file = ExperimentFile::load_unchecked(&path).unwrap();
        let name = format!(
            "experiments/{}",
            path.file_name().unwrap().to_string_lossy()
        );
        for (field, p) in &file.base.provenance {
            if p.source != Source::Chosen {
                continue;
            }
            checked += 1;
            let listed = text
                .lines()
                .any(|l| l.starts_with(&format!("| `{name}` | `{field}` |")));
            if !listed {
                missing.push(format!("| `{name}` | `{field}` | {} |", p.note));
            }
        }
    }
    assert!(checked > 0);
    assert!(
        missing.is_empty(),
        "docs/src/departures.md lacks these chosen values:\n{}",
        missing.join("\n")
    );
}

/// `--ignored print_settings`: every setting, its default and its variants (to write rows).
#[test]
#[ignore]
fn print_settings() {
    let defaults = code_defaults();
    for (path, variants) in code_settings() {
        let default = defaults
            .get(&path)
            .map_or("-".into(), |d| format!("`{}`", inline(d)));
        println!("| `{path}` | {default} | {} |", variants.join(", "));
    }
}
