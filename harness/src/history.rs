//! The benchmark history: every figure `ctbench bench --record DIR` measured, one row per
//! (benchmark, revision, machine), in `DIR/history.parquet` (issue 16).
//!
//! A **benchmark** is one number of the CI suite, named `experiment/run/stage/metric`:
//!
//! | kind | metric | value | noise | verdict |
//! |---|---|---|---|---|
//! | `normalized_cpu` | `cpu_s`, or a timing metric's name | CPU seconds (or the metric) over the calibration time | the calibration's noise (relative) | ratio to the baseline above the threshold |
//! | `counter` | the counter's name; `status_ok` (1 when the stage ended `ok`) | the counter | 0 (deterministic) | differs from the baseline by more than `1e-9` relative |
//! | `peak_heap` | `peak_heap_bytes` | the stage's heap high-water mark (counting allocator, `--jobs 1`) | 0 | none: recorded, not judged |
//! | `calibration` | `calibration/-/-/seconds` | the calibration workload's CPU seconds | its noise | none |
//! | `instructions` | `instructions/-/-/<kernel id>` | instruction count (valgrind, `bench --instructions FILE`) | 0 | none here: the instruction gate judges |
//!
//! The noise of a `normalized_cpu` row is the bench's own: the calibration's relative
//! interquartile spread and its drift over the run; the threshold is
//! `max(--time-threshold, 1 + 4 * noise)` ([`crate::bench`]).
//!
//! # The Parquet schema
//!
//! | column | type | meaning |
//! |---|---|---|
//! | `benchmark` | string | `experiment/run/stage/metric` |
//! | `experiment`, `run`, `stage`, `metric` | string | its parts |
//! | `kind` | string | `counter`, `normalized_cpu`, `calibration`, `peak_heap`, `instructions` |
//! | `value` | float64 | the figure |
//! | `noise` | float64 | relative noise of the value (0 for deterministic figures) |
//! | `baseline` | float64 (null) | the committed baseline's value, where there is one |
//! | `threshold` | float64 (null) | the ratio over the baseline counted as a regression (timings) |
//! | `regressed` | bool | the bench flagged this benchmark in this revision |
//! | `git_rev` | string | the revision the binary was built from (12 hex digits) |
//! | `commit_date` | string | its committer date, ISO 8601 (`git show -s --format=%cI`) |
//! | `machine` | string | one-line description: CPU model, cores, memory, OS |
//! | `cpu_model`, `os` | string | from `/proc/cpuinfo`, `/etc/os-release` and the kernel release |
//! | `cores` | uint64 | logical processors |
//! | `memory_bytes` | uint64 | `MemTotal` |
//! | `toolchain` | string | `rustc -V` of the compiler that built the binary |
//! | `recorded_unix_s` | int64 | when the row was written |
//! | `valgrind` | string (null) | instruction rows: the valgrind version of the count |
//!
//! **Replace, never duplicate.** Appending drops the rows of the same (`git_rev`, `machine`)
//! first, so recording a revision again on the same machine replaces its figures.
//! **Schema evolution.** New benchmarks are new rows. A column that a later version adds (or an
//! older file lacks) is filled with nulls on the other side: the union of both schemas is
//! written, so an older history takes newer rows and no column is ever dropped.
//!
//! The revision is the binary's (`CTBENCH_GIT_REV`, at build time): record from a clean tree.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::table::{read_parquet, write_parquet, Column, ColumnType, Table, Values};

/// The history's file in its directory.
pub const FILE: &str = "history.parquet";

/// What a benchmark measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    Instructions,
    NormalizedCpu,
    Calibration,
    PeakHeap,
    Counter,
}

impl Kind {
    pub const ALL: [Kind; 5] = [
        Kind::Instructions,
        Kind::NormalizedCpu,
        Kind::Calibration,
        Kind::PeakHeap,
        Kind::Counter,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            Kind::Counter => "counter",
            Kind::NormalizedCpu => "normalized_cpu",
            Kind::Calibration => "calibration",
            Kind::PeakHeap => "peak_heap",
            Kind::Instructions => "instructions",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

/// One benchmark's figure in one revision.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub experiment: String,
    pub run: String,
    pub stage: String,
    pub metric: String,
    pub kind: Kind,
    pub value: f64,
    pub noise: f64,
    pub baseline: Option<f64>,
    pub threshold: Option<f64>,
    pub regressed: bool,
    /// Instruction rows: the valgrind version.
    pub valgrind: Option<String>,
}

impl Entry {
    /// `experiment/run/stage/metric`.
    pub fn benchmark(&self) -> String {
        benchmark_id(&self.experiment, &self.run, &self.stage, &self.metric)
    }
}

pub fn benchmark_id(experiment: &str, run: &str, stage: &str, metric: &str) -> String {
    format!("{experiment}/{run}/{stage}/{metric}")
}

/// Where and when: the columns shared by the rows of one recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Revision {
    pub git_rev: String,
    pub commit_date: String,
    pub machine: String,
    pub cpu_model: String,
    pub cores: u64,
    pub memory_bytes: u64,
    pub os: String,
    pub toolchain: String,
    pub recorded_unix_s: i64,
}

fn read_text(path: &str) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The value of `key: value` lines (`/proc/cpuinfo`, `/proc/meminfo`), first match.
fn field<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        (k.trim() == key).then(|| v.trim())
    })
}

impl Revision {
    /// This binary's revision (with its commit date from `git`, empty when git cannot tell) on
    /// this machine.
    pub fn current() -> Revision {
        let git_rev = crate::runner::GIT_REV.to_string();
        let commit_date = std::process::Command::new("git")
            .args(["show", "-s", "--format=%cI", &git_rev])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default();
        let cpuinfo = read_text("/proc/cpuinfo");
        let cpu_model = field(&cpuinfo, "model name")
            .or_else(|| field(&cpuinfo, "Model"))
            .unwrap_or("unknown CPU")
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        let cores = match cpuinfo
            .lines()
            .filter(|l| l.starts_with("processor"))
            .count()
        {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()) as u64,
            n => n as u64,
        };
        let memory_bytes = field(&read_text("/proc/meminfo"), "MemTotal")
            .and_then(|v| v.trim_end_matches("kB").trim().parse::<u64>().ok())
            .map_or(0, |kib| kib * 1024);
        let os_release = read_text("/etc/os-release");
        let distribution = os_release
            .lines()
            .find_map(|l| l.strip_prefix("PRETTY_NAME="))
            .map(|v| v.trim_matches('"').to_string())
            .unwrap_or_else(|| std::env::consts::OS.to_string());
        let kernel = read_text("/proc/sys/kernel/osrelease").trim().to_string();
        let os = if kernel.is_empty() {
            distribution
        } else {
            format!("{distribution}, kernel {kernel}")
        };
        Revision {
            machine: machine_description(&cpu_model, cores, memory_bytes, &os),
            git_rev,
            commit_date,
            cpu_model,
            cores,
            memory_bytes,
            os,
            toolchain: env!("CTBENCH_RUSTC").to_string(),
            recorded_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs() as i64),
        }
    }
}

/// The one-line machine key: `CPU model, N cores, M GiB, OS`.
pub fn machine_description(cpu_model: &str, cores: u64, memory_bytes: u64, os: &str) -> String {
    format!(
        "{cpu_model}, {cores} cores, {:.1} GiB, {os}",
        memory_bytes as f64 / 1073741824.0
    )
}

/// The rows of one recording as a table.
fn frame(revision: &Revision, entries: &[Entry]) -> Result<Table> {
    let n = entries.len();
    let text = |name: &str, f: &dyn Fn(&Entry) -> String| {
        Column::new(name, entries.iter().map(f).collect::<Vec<String>>())
    };
    let same = |name: &str, v: &str| Column::new(name, vec![v.to_string(); n]);
    let columns = vec![
        text("benchmark", &|e| e.benchmark()),
        text("experiment", &|e| e.experiment.clone()),
        text("run", &|e| e.run.clone()),
        text("stage", &|e| e.stage.clone()),
        text("metric", &|e| e.metric.clone()),
        text("kind", &|e| e.kind.as_str().to_string()),
        Column::new(
            "value",
            entries.iter().map(|e| e.value).collect::<Vec<f64>>(),
        ),
        Column::new(
            "noise",
            entries.iter().map(|e| e.noise).collect::<Vec<f64>>(),
        ),
        Column::new(
            "baseline",
            entries
                .iter()
                .map(|e| e.baseline)
                .collect::<Vec<Option<f64>>>(),
        ),
        Column::new(
            "threshold",
            entries
                .iter()
                .map(|e| e.threshold)
                .collect::<Vec<Option<f64>>>(),
        ),
        Column::new(
            "regressed",
            entries.iter().map(|e| e.regressed).collect::<Vec<bool>>(),
        ),
        same("git_rev", &revision.git_rev),
        same("commit_date", &revision.commit_date),
        same("machine", &revision.machine),
        same("cpu_model", &revision.cpu_model),
        Column::new("cores", vec![revision.cores; n]),
        Column::new("memory_bytes", vec![revision.memory_bytes; n]),
        same("os", &revision.os),
        same("toolchain", &revision.toolchain),
        Column::new("recorded_unix_s", vec![revision.recorded_unix_s; n]),
        Column::new(
            "valgrind",
            entries
                .iter()
                .map(|e| e.valgrind.clone())
                .collect::<Vec<Option<String>>>(),
        ),
    ];
    Table::new(columns).context("building the history rows")
}

/// Both tables over the union of their columns (in `a`'s order, then `b`'s new ones), the
/// missing ones null; a column of two types takes float64 when both are numeric, else string.
fn union(a: &Table, b: &Table) -> Result<Table> {
    let mut schema: Vec<(&str, ColumnType)> = Vec::new();
    for c in a.columns().iter().chain(b.columns()) {
        let kind = c.values.kind();
        match schema.iter_mut().find(|(n, _)| *n == c.name) {
            None => schema.push((&c.name, kind)),
            Some((_, t)) if *t == kind => {}
            // Two numeric types (an older file's integers, say): float64 holds both.
            Some((_, t)) if *t != ColumnType::Str && kind != ColumnType::Str => {
                *t = ColumnType::F64
            }
            Some((_, t)) => *t = ColumnType::Str,
        }
    }
    let aligned = |t: &Table, name: &str, kind: ColumnType| -> Result<Values> {
        match t.column(name) {
            Some(v) => v
                .cast(kind)
                .with_context(|| format!("history column {name}")),
            None => Ok(Values::nulls(kind, t.height())),
        }
    };
    let columns = schema
        .iter()
        .map(|&(name, kind)| {
            let mut values = aligned(a, name, kind)?;
            values.append(&aligned(b, name, kind)?)?;
            Ok(Column::new(name, values))
        })
        .collect::<Result<Vec<_>>>()?;
    Table::new(columns).context("appending to the history")
}

/// What an append did.
#[derive(Debug, PartialEq)]
pub struct Appended {
    pub path: PathBuf,
    pub rows: usize,
    pub replaced: usize,
    pub total: usize,
}

/// Appends one recording to `dir/history.parquet`, replacing the rows of the same revision and
/// machine.
pub fn append(dir: &Path, revision: &Revision, entries: &[Entry]) -> Result<Appended> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(FILE);
    let new = frame(revision, entries)?;
    let (merged, replaced) = if path.exists() {
        let old = read_parquet(&path)?;
        let (Some(Values::Str(revs)), Some(Values::Str(machines))) =
            (old.column("git_rev"), old.column("machine"))
        else {
            bail!(
                "{}: not a benchmark history (no git_rev or machine column)",
                path.display()
            );
        };
        let keep: Vec<bool> = revs
            .iter()
            .zip(machines)
            .map(|(rev, machine)| {
                rev.as_deref() != Some(revision.git_rev.as_str())
                    || machine.as_deref() != Some(revision.machine.as_str())
            })
            .collect();
        let kept = old.filter(&keep);
        let replaced = old.height() - kept.height();
        (union(&kept, &new)?, replaced)
    } else {
        (new, 0)
    };
    let total = merged.height();
    write_parquet(&merged, &path)?;
    Ok(Appended {
        path,
        rows: entries.len(),
        replaced,
        total,
    })
}

/// One row of a history, as read back (columns a file lacks are empty).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub benchmark: String,
    pub kind: String,
    pub value: f64,
    pub noise: f64,
    pub baseline: Option<f64>,
    pub threshold: Option<f64>,
    pub regressed: bool,
    pub git_rev: String,
    pub commit_date: String,
    pub machine: String,
    pub toolchain: String,
}

/// Reads `dir/history.parquet` (or a Parquet file given directly).
pub fn read(dir: &Path) -> Result<Vec<Row>> {
    let path = if dir.is_dir() {
        dir.join(FILE)
    } else {
        dir.to_path_buf()
    };
    if !path.exists() {
        bail!(
            "{}: no benchmark history (record one with `ctbench bench --record DIR`)",
            path.display()
        );
    }
    let table = read_parquet(&path)?;
    let n = table.height();
    let column = |name: &str, required: bool| -> Result<Option<&Values>> {
        match table.column(name) {
            None if required => bail!("{}: no column {name}", path.display()),
            column => Ok(column),
        }
    };
    let strings = |name: &str, required: bool| -> Result<Vec<Option<String>>> {
        Ok(column(name, required)?.map_or(vec![None; n], Values::to_strings))
    };
    let floats = |name: &str, required: bool| -> Result<Vec<Option<f64>>> {
        match column(name, required)? {
            None => Ok(vec![None; n]),
            Some(v) => v
                .to_f64()
                .with_context(|| format!("{}: column {name} is not numeric", path.display())),
        }
    };
    let benchmark = strings("benchmark", true)?;
    let kind = strings("kind", true)?;
    let value = floats("value", true)?;
    let noise = floats("noise", false)?;
    let baseline = floats("baseline", false)?;
    let threshold = floats("threshold", false)?;
    let regressed: Vec<Option<bool>> = match column("regressed", false)? {
        Some(Values::Bool(v)) => v.clone(),
        Some(v) => v
            .to_f64()
            .map(|v| v.iter().map(|x| x.map(|x| x != 0.0)).collect())
            .with_context(|| format!("{}: column regressed is not boolean", path.display()))?,
        None => vec![None; n],
    };
    let git_rev = strings("git_rev", true)?;
    let commit_date = strings("commit_date", false)?;
    let machine = strings("machine", false)?;
    let toolchain = strings("toolchain", false)?;
    let text = |v: &Option<String>| v.clone().unwrap_or_default();
    Ok((0..n)
        .filter_map(|i| {
            Some(Row {
                benchmark: benchmark[i].clone()?,
                kind: text(&kind[i]),
                value: value[i]?,
                noise: noise[i].unwrap_or(0.0),
                baseline: baseline[i],
                threshold: threshold[i],
                regressed: regressed[i].unwrap_or(false),
                git_rev: text(&git_rev[i]),
                commit_date: text(&commit_date[i]),
                machine: text(&machine[i]),
                toolchain: text(&toolchain[i]),
            })
        })
        .collect())
}

/// Seconds since 1970 of an ISO 8601 date with a UTC offset (`2026-12-16T12:40:43+01:00`,
/// `...Z`), as `git show --format=%cI` writes it; `None` for anything else.
pub fn unix_seconds(iso: &str) -> Option<i64> {
    let b = iso.as_bytes();
    if b.len() < 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' {
        return None;
    }
    let n = |r: std::ops::Range<usize>| iso.get(r)?.parse::<i64>().ok();
    let (y, m, d) = (n(0..4)?, n(5..7)?, n(8..10)?);
    let (hh, mm, ss) = (n(11..13)?, n(14..16)?, n(17..19)?);
    let mut rest = &iso[19..];
    if let Some(r) = rest.strip_prefix('.') {
        rest = r.trim_start_matches(|c: char| c.is_ascii_digit());
    }
    let offset = match rest {
        "Z" => 0,
        _ if rest.len() == 6 && (rest.starts_with('+') || rest.starts_with('-')) => {
            let sign = if rest.starts_with('-') { -1 } else { 1 };
            sign * (rest[1..3].parse::<i64>().ok()? * 3600 + rest[4..6].parse::<i64>().ok()? * 60)
        }
        _ => return None,
    };
    // Days from the civil date (the proleptic Gregorian calendar), March-based years.
    let (y, m) = if m <= 2 { (y - 1, m + 9) } else { (y, m - 3) };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * m + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146097 + doe - 719468;
    Some(days * 86400 + hh * 3600 + mm * 60 + ss - offset)
}

/// The revisions of a history ordered by commit date (the instant, whatever the offset; dates
/// that do not parse last), then by revision: `(git_rev, commit_date)`.
pub fn revisions(rows: &[Row]) -> Vec<(String, String)> {
    let set: BTreeSet<(bool, i64, String, String)> = rows
        .iter()
        .map(|r| {
            let t = unix_seconds(&r.commit_date);
            (
                t.is_none(),
                t.unwrap_or(0),
                r.commit_date.clone(),
                r.git_rev.clone(),
            )
        })
        .collect();
    set.into_iter().map(|(_, _, d, r)| (r, d)).collect()
}

/// The instruction counts of `FILE` (`{"rustc", "valgrind", "kernels": {"<id>":
/// {"instructions": N, ...}}}`) as entries, against `baseline` (the same shape) where it has the
/// kernel.
pub fn instruction_entries(file: &Path, baseline: Option<&Path>) -> Result<Vec<Entry>> {
    #[derive(serde::Deserialize)]
    struct Kernel {
        instructions: u64,
    }
    #[derive(serde::Deserialize)]
    struct Counts {
        #[serde(default)]
        valgrind: Option<String>,
        kernels: BTreeMap<String, Kernel>,
    }
    let load = |path: &Path| -> Result<Counts> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not an instruction-count file ({{\"kernels\": {{id: {{\"instructions\": N}}}}}})",
                path.display()
            )
        })
    };
    let current = load(file)?;
    let base = match baseline.filter(|p| p.exists()) {
        Some(p) => Some(load(p)?),
        None => None,
    };
    Ok(current
        .kernels
        .iter()
        .map(|(id, k)| Entry {
            experiment: "instructions".into(),
            run: "-".into(),
            stage: "-".into(),
            metric: id.clone(),
            kind: Kind::Instructions,
            value: k.instructions as f64,
            noise: 0.0,
            baseline: base
                .as_ref()
                .and_then(|b| b.kernels.get(id))
                .map(|b| b.instructions as f64),
            threshold: None,
            regressed: false,
            valgrind: current.valgrind.clone(),
        })
        .collect())
}

/// Why a flagged benchmark regressed, from the history.
#[derive(Clone, Debug, PartialEq)]
pub struct Attribution {
    pub benchmark: String,
    /// This run's value.
    pub value: f64,
    /// `current / baseline - 1`.
    pub change: f64,
    /// Its uncertainty (in the units of `change`): `ratio * sqrt(2) * sigma`, the current value
    /// and the baseline each carrying the relative noise `sigma`; and where `sigma` comes from.
    pub uncertainty: f64,
    pub uncertainty_source: String,
    /// The latest earlier revision (by commit date) where it was not flagged, with its date and
    /// value.
    pub last_good: Option<(String, String, f64)>,
}

impl Attribution {
    pub fn describe(&self) -> String {
        let mut s = format!(
            "{}: {:+.1} % ± {:.1} % against the baseline ({})",
            self.benchmark,
            100.0 * self.change,
            100.0 * self.uncertainty,
            self.uncertainty_source
        );
        match &self.last_good {
            Some((rev, date, value)) => s.push_str(&format!(
                "; last good revision {rev} ({date}, value {}: {:+.1} % since)",
                crate::numbers::num(*value),
                100.0 * (self.value / value - 1.0)
            )),
            None => s.push_str("; no good revision in the history"),
        }
        s
    }
}

/// The relative interquartile spread of `values` (`(q3 - q1) / median`), as the bench's
/// calibration noise.
fn relative_iqr(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let q = |p: f64| values[((values.len() - 1) as f64 * p).round() as usize];
    let median = q(0.5);
    if median == 0.0 {
        0.0
    } else {
        (q(0.75) - q(0.25)).abs() / median.abs()
    }
}

/// The most history values the noise estimate uses (the latest good ones).
const NOISE_WINDOW: usize = 20;
/// The fewest history values from which their spread is taken as the noise.
const MIN_NOISE_VALUES: usize = 4;

/// Attributes a regression of `benchmark` (`kind`) in revision `current_rev` on `machine`,
/// of `value` against `baseline`, with `noise` (the run's own, relative) as fallback: the
/// change with its uncertainty (`sigma`: the relative interquartile spread of its latest 20
/// earlier good values on the same machine, at least the run's noise; the run's noise alone when
/// the history holds fewer than 4; zero for deterministic figures), and the last good revision.
#[allow(clippy::too_many_arguments)]
pub fn attribute(
    rows: &[Row],
    benchmark: &str,
    kind: Kind,
    current_rev: &str,
    machine: &str,
    value: f64,
    baseline: f64,
    noise: f64,
) -> Attribution {
    let mut earlier: Vec<&Row> = rows
        .iter()
        .filter(|r| r.benchmark == benchmark && r.kind == kind.as_str() && r.git_rev != current_rev)
        .collect();
    if earlier.iter().any(|r| r.machine == machine) {
        earlier.retain(|r| r.machine == machine);
    }
    let order = revisions(rows);
    let rank = |r: &Row| {
        order
            .iter()
            .position(|(rev, d)| rev == &r.git_rev && d == &r.commit_date)
    };
    earlier.sort_by_key(|r| rank(r));
    let good: Vec<&&Row> = earlier.iter().filter(|r| !r.regressed).collect();
    let last_good = good
        .last()
        .map(|r| (r.git_rev.clone(), r.commit_date.clone(), r.value));
    let mut window: Vec<f64> = good
        .iter()
        .rev()
        .take(NOISE_WINDOW)
        .map(|r| r.value)
        .collect();
    let (sigma, uncertainty_source) = if kind != Kind::NormalizedCpu {
        (0.0, "deterministic".to_string())
    } else if window.len() >= MIN_NOISE_VALUES {
        let n = window.len();
        (
            relative_iqr(&mut window).max(noise),
            format!(
                "noise: the larger of the spread of {n} earlier good revisions and this run's calibration"
            ),
        )
    } else {
        (noise, "noise: this run's calibration spread".to_string())
    };
    let ratio = value / baseline;
    Attribution {
        benchmark: benchmark.to_string(),
        value,
        change: ratio - 1.0,
        uncertainty: ratio * std::f64::consts::SQRT_2 * sigma,
        uncertainty_source,
        last_good,
    }
}
