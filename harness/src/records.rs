//! Run records: one JSON file per run (`record.json`), and the Parquet table of a sweep.
//!
//! # The Parquet schema (`stages.parquet`), one row per (run, stage)
//!
//! Every column is nullable; strings are Parquet UTF-8 columns (pyarrow `string`, pandas `str`);
//! the mapping of types is [`crate::table`]'s.
//!
//! | column | type | meaning |
//! |---|---|---|
//! | `experiment` | string | the experiment's name |
//! | `config_id` | string | hash of the resolved configuration without the seed |
//! | `run_id` | string | `<config_id>-s<seed>` |
//! | `seed` | uint64 | the run's seed |
//! | `stage` | string | stage name, in pipeline order |
//! | `stage_index` | uint32 | position of the stage in the run |
//! | `status` | string | `ok`, `infeasible`, `unreachable`, `unholdable`, `solver_failure`, `out_of_budget`, `memory_budget`, `error`, `skipped` |
//! | `message` | string (null) | why a stage did not succeed |
//! | `wall_s`, `cpu_s` | float64 | wall-clock and process CPU seconds |
//! | `peak_heap_bytes` | uint64 (null) | heap high-water mark above the stage's start (null with `--jobs > 1`) |
//! | `rss_hwm_bytes` | uint64 (null) | the process RSS high-water mark during the stage |
//! | `git_rev` | string | the revision the binary was built from |
//! | `param.<path>` | string | one column per varied parameter (`vary:` path), as written |
//! | `counter.<name>` | float64 (null) | deterministic counters of the stage (counts, iterations, checksums) |
//! | `metric.<name>` | float64 (null) | timing-like measurements of the stage (ns per call, ...) |

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::table::{write_columns, Column};

/// How a stage ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageStatus {
    Ok,
    Infeasible,
    Unreachable,
    /// The goal (or the start) cannot be held at rest with this model: the static-balance check
    /// ended the run before the expensive stages (`algorithms::balance`).
    Unholdable,
    SolverFailure,
    /// A time or iteration budget ran out.
    OutOfBudget,
    /// A memory budget stopped the stage cleanly (full reachability propagation, Fig. 6).
    MemoryBudget,
    /// A plan missed a goal of its physics replay (it fell, slipped, or missed its output;
    /// `ctbench verify`).
    ReplayFailed,
    /// The stage returned an error or panicked.
    Error,
    /// A previous stage did not succeed.
    Skipped,
}

impl StageStatus {
    pub fn as_str(&self) -> &'static str {
        match self {
            StageStatus::Ok => "ok",
            StageStatus::Infeasible => "infeasible",
            StageStatus::Unreachable => "unreachable",
            StageStatus::Unholdable => "unholdable",
            StageStatus::SolverFailure => "solver_failure",
            StageStatus::OutOfBudget => "out_of_budget",
            StageStatus::MemoryBudget => "memory_budget",
            StageStatus::ReplayFailed => "replay_failed",
            StageStatus::Error => "error",
            StageStatus::Skipped => "skipped",
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct StageRecord {
    pub stage: String,
    pub status: StageStatus,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    pub wall_s: f64,
    pub cpu_s: f64,
    pub peak_heap_bytes: Option<u64>,
    pub rss_hwm_bytes: Option<u64>,
    /// Deterministic: the same config and seed give the same values on any thread count.
    pub counters: BTreeMap<String, f64>,
    /// Timing-like: compared as ratios.
    pub metrics: BTreeMap<String, f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunRecord {
    pub experiment: String,
    pub config_id: String,
    pub run_id: String,
    pub seed: u64,
    /// Varied parameters, `path -> value as written`.
    pub params: BTreeMap<String, String>,
    pub git_rev: String,
    pub stages: Vec<StageRecord>,
}

impl RunRecord {
    pub fn read(path: &Path) -> Result<RunRecord> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not a run record", path.display()))
    }
}

/// Writes the rows of `records` to a Parquet file.
/// Writes a file; an error names the path.
pub fn write_file(path: &Path, contents: impl AsRef<[u8]>) -> Result<()> {
    std::fs::write(path, contents).with_context(|| format!("writing {}", path.display()))
}

pub fn write_parquet(records: &[RunRecord], path: &Path) -> Result<()> {
    let rows: Vec<(&RunRecord, usize, &StageRecord)> = records
        .iter()
        .flat_map(|r| r.stages.iter().enumerate().map(move |(i, s)| (r, i, s)))
        .collect();
    let text = |f: &dyn Fn(&RunRecord, &StageRecord) -> String| -> Vec<String> {
        rows.iter().map(|(r, _, s)| f(r, s)).collect()
    };
    let mut columns: Vec<Column> = vec![
        Column::new("experiment", text(&|r, _| r.experiment.clone())),
        Column::new("config_id", text(&|r, _| r.config_id.clone())),
        Column::new("run_id", text(&|r, _| r.run_id.clone())),
        Column::new(
            "seed",
            rows.iter().map(|(r, _, _)| r.seed).collect::<Vec<u64>>(),
        ),
        Column::new("stage", text(&|_, s| s.stage.clone())),
        Column::new(
            "stage_index",
            rows.iter().map(|(_, i, _)| *i as u32).collect::<Vec<u32>>(),
        ),
        Column::new("status", text(&|_, s| s.status.as_str().to_string())),
        Column::new(
            "message",
            rows.iter()
                .map(|(_, _, s)| s.message.clone())
                .collect::<Vec<Option<String>>>(),
        ),
        Column::new(
            "wall_s",
            rows.iter().map(|(_, _, s)| s.wall_s).collect::<Vec<f64>>(),
        ),
        Column::new(
            "cpu_s",
            rows.iter().map(|(_, _, s)| s.cpu_s).collect::<Vec<f64>>(),
        ),
        Column::new(
            "peak_heap_bytes",
            rows.iter()
                .map(|(_, _, s)| s.peak_heap_bytes)
                .collect::<Vec<Option<u64>>>(),
        ),
        Column::new(
            "rss_hwm_bytes",
            rows.iter()
                .map(|(_, _, s)| s.rss_hwm_bytes)
                .collect::<Vec<Option<u64>>>(),
        ),
        Column::new("git_rev", text(&|r, _| r.git_rev.clone())),
    ];
    let params: BTreeSet<&String> = records.iter().flat_map(|r| r.params.keys()).collect();
    for p in params {
        let values: Vec<Option<String>> = rows
            .iter()
            .map(|(r, _, _)| r.params.get(p).cloned())
            .collect();
        columns.push(Column::new(format!("param.{p}"), values));
    }
    let counters: BTreeSet<&String> = rows
        .iter()
        .flat_map(|(_, _, s)| s.counters.keys())
        .collect();
    for c in counters {
        let values: Vec<Option<f64>> = rows
            .iter()
            .map(|(_, _, s)| s.counters.get(c).copied())
            .collect();
        columns.push(Column::new(format!("counter.{c}"), values));
    }
    let metrics: BTreeSet<&String> = rows.iter().flat_map(|(_, _, s)| s.metrics.keys()).collect();
    for m in metrics {
        let values: Vec<Option<f64>> = rows
            .iter()
            .map(|(_, _, s)| s.metrics.get(m).copied())
            .collect();
        columns.push(Column::new(format!("metric.{m}"), values));
    }
    write_columns(columns, path)
}
