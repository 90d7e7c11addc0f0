//! `ctbench verify RUN_DIR...`: replays each run's optimised trajectory in MuJoCo with real
//! contact and adds a `verify` stage to the run's records.
//!
//! The replay itself is `scripts/replay_mujoco.py` (its module doc states the model, the
//! controllers and every measured figure), run with the project's Python venv: `--python`,
//! else `$CTBENCH_PYTHON`, else the venv of `scripts/setup_venv.sh` (made on first use). It
//! reads `resolved.yaml` and `trajectory.parquet`, writes `verify.json` (the stage's counters
//! and metrics) and the figures into the run directory. This command then replaces any earlier
//! `verify` stage of the run's `record.json` by the new one and rewrites every
//! `stages*.parquet` of the experiment that holds the run, so that `report`, `bench` and the
//! scripts see the stage like any other.
//!
//! A missing directory, a directory without `record.json` or without `trajectory.parquet`
//! (a run with no `nlp` stage) is one clear line and a non-zero exit, before anything runs.
//!
//! **The verdict.** A plan that misses a replay goal (see the script's module doc: it falls,
//! slips or lifts more than 1 mm, or misses its output by more than 1 cm at the knots or after
//! the hold) gets one line naming the plan and the failed goals, and the run's `verify` stage
//! the status `replay_failed`; the command then exits 3. Exit 0 means that every plan of every
//! run met every goal.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use harness::records::{write_parquet, RunRecord, StageRecord, StageStatus};
use harness::table::{read_parquet, Values};
use serde::Deserialize;

#[derive(Args, Debug)]
pub struct VerifyArgs {
    /// Run directories (`OUT/<experiment>/runs/<run_id>`) with a `trajectory.parquet`.
    #[arg(required = true)]
    run_dirs: Vec<PathBuf>,
    /// The Python interpreter with mujoco (default: $CTBENCH_PYTHON, else the project venv).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Further arguments for scripts/replay_mujoco.py (after `--`), e.g. `-- --timestep 0.0005`.
    #[arg(last = true)]
    script_args: Vec<String>,
}

/// The repository root this binary was built from (the scripts live there).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// What `replay_mujoco.py --json FILE` writes.
#[derive(Deserialize)]
struct ReplayOutput {
    status: StageStatus,
    #[serde(default)]
    message: Option<String>,
    cpu_s: f64,
    counters: BTreeMap<String, f64>,
    metrics: BTreeMap<String, f64>,
    /// One per plan (older scripts wrote only the `<plan>_goals_met` counters).
    #[serde(default)]
    verdicts: Vec<Verdict>,
}

/// Whether one plan met the replay goals, and the goals it missed.
#[derive(Deserialize)]
struct Verdict {
    plan: String,
    goals_met: bool,
    #[serde(default)]
    failed: Vec<String>,
}

impl ReplayOutput {
    /// The verdicts, from the counters `<plan>_goals_met` where the script wrote none.
    fn verdicts(&self) -> Vec<Verdict> {
        if !self.verdicts.is_empty() {
            return self
                .verdicts
                .iter()
                .map(|v| Verdict {
                    plan: v.plan.clone(),
                    goals_met: v.goals_met,
                    failed: v.failed.clone(),
                })
                .collect();
        }
        self.counters
            .iter()
            .filter_map(|(name, value)| {
                let plan = name.strip_suffix("_goals_met")?;
                Some(Verdict {
                    plan: plan.to_string(),
                    goals_met: *value == 1.0,
                    failed: Vec::new(),
                })
            })
            .collect()
    }
}

fn check_run_dir(dir: &Path) -> Result<()> {
    if !dir.is_dir() {
        bail!("{}: no such run directory", dir.display());
    }
    if !dir.join("record.json").is_file() {
        bail!("{}: not a run directory (no record.json)", dir.display());
    }
    if !dir.join("trajectory.parquet").is_file() {
        bail!(
            "{}: no trajectory.parquet: this run optimised no trajectory (no nlp stage output)",
            dir.display()
        );
    }
    Ok(())
}

fn python(args: &VerifyArgs, repo: &Path) -> Result<PathBuf> {
    if let Some(p) = &args.python {
        return Ok(p.clone());
    }
    if let Some(p) = std::env::var_os("CTBENCH_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let setup = repo.join("scripts/setup_venv.sh");
    let out = Command::new("bash")
        .arg(&setup)
        .output()
        .with_context(|| format!("running {}", setup.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            setup.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    match stdout.lines().last() {
        Some(line) if !line.trim().is_empty() => Ok(PathBuf::from(line.trim())),
        _ => bail!("{} printed no interpreter", setup.display()),
    }
}

/// The project venv's interpreter when it exists: `$CTBENCH_PYTHON`, else `<repo>/.venv`
/// (`scripts/setup_venv.sh`'s default), without making it; `None` when neither is a file.
pub fn project_python() -> Option<PathBuf> {
    let python = std::env::var_os("CTBENCH_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    python.is_file().then_some(python)
}

pub fn run(args: &VerifyArgs) -> Result<bool> {
    for dir in &args.run_dirs {
        check_run_dir(dir)?;
    }
    let python = python(args, &repo_root())?;
    replay(&args.run_dirs, &python, &args.script_args)
}

/// Replays every run of `run_dirs` with `python` (see the module docs); whether every plan met
/// every goal.
pub fn replay(run_dirs: &[PathBuf], python: &Path, script_args: &[String]) -> Result<bool> {
    let repo = repo_root();
    let script = repo.join("scripts/replay_mujoco.py");
    if !script.is_file() {
        bail!(
            "{}: not found (ctbench verify needs the source checkout it was built from)",
            script.display()
        );
    }
    let exe = std::env::current_exe().context("locating the ctbench binary")?;
    let mut all_ok = true;
    for dir in run_dirs {
        let json = dir.join("verify.json");
        let _ = std::fs::remove_file(&json);
        let start = Instant::now();
        let status = Command::new(python)
            .arg(&script)
            .arg(dir)
            .arg("--ctbench")
            .arg(&exe)
            .arg("--json")
            .arg(&json)
            .args(script_args)
            .status()
            .with_context(|| format!("running {} {}", python.display(), script.display()))?;
        let wall_s = start.elapsed().as_secs_f64();
        let stage = if status.success() {
            let text = std::fs::read_to_string(&json)
                .with_context(|| format!("reading {}", json.display()))?;
            let out: ReplayOutput = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a replay report", json.display()))?;
            let missed: Vec<Verdict> = out
                .verdicts()
                .into_iter()
                .filter(|v| !v.goals_met)
                .collect();
            for v in &missed {
                let goals = if v.failed.is_empty() {
                    "see verify.json".to_string()
                } else {
                    v.failed.join("; ")
                };
                eprintln!(
                    "{}: plan {}: replay goals missed: {goals}",
                    dir.display(),
                    v.plan
                );
            }
            let (status, message) = if missed.is_empty() || out.status != StageStatus::Ok {
                (out.status, out.message.clone())
            } else {
                let plans: Vec<&str> = missed.iter().map(|v| v.plan.as_str()).collect();
                (
                    StageStatus::ReplayFailed,
                    Some(format!("replay goals missed by {}", plans.join(", "))),
                )
            };
            StageRecord {
                stage: "verify".into(),
                status,
                message,
                wall_s,
                cpu_s: out.cpu_s,
                peak_heap_bytes: None,
                rss_hwm_bytes: None,
                counters: out.counters,
                metrics: out.metrics,
            }
        } else {
            StageRecord {
                stage: "verify".into(),
                status: StageStatus::Error,
                message: Some(format!("replay_mujoco.py exited with {status}")),
                wall_s,
                // Not measured (JSON has no NaN: the record must read back).
                cpu_s: 0.0,
                peak_heap_bytes: None,
                rss_hwm_bytes: None,
                counters: BTreeMap::new(),
                metrics: BTreeMap::new(),
            }
        };
        all_ok &= stage.status == StageStatus::Ok;
        eprintln!(
            "{}: verify {}{}",
            dir.display(),
            stage.status.as_str(),
            stage
                .message
                .as_ref()
                .map(|m| format!(": {m}"))
                .unwrap_or_default()
        );
        add_stage(dir, stage)?;
    }
    Ok(all_ok)
}

/// Replaces the run's `verify` stage in `record.json` and in the experiment's Parquet tables.
fn add_stage(dir: &Path, stage: StageRecord) -> Result<()> {
    let path = dir.join("record.json");
    let mut record = RunRecord::read(&path)?;
    record.stages.retain(|s| s.stage != "verify");
    record.stages.push(stage);
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&record)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming to {}", path.display()))?;
    // DIR/<experiment>/runs/<run_id>: the tables are in DIR/<experiment>.
    let Some(runs) = dir.parent() else {
        return Ok(());
    };
    let Some(experiment) = runs.parent() else {
        return Ok(());
    };
    let Ok(entries) = std::fs::read_dir(experiment) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let table = entry.path();
        let name = entry.file_name().to_string_lossy().to_string();
        if !(name.starts_with("stages") && name.ends_with(".parquet")) {
            continue;
        }
        let frame = read_parquet(&table)?;
        let Some(Values::Str(ids)) = frame.column("run_id") else {
            bail!("{}: no run_id column", table.display());
        };
        let mut order: Vec<String> = Vec::new();
        for id in ids.iter().flatten() {
            if !order.iter().any(|o| o == id) {
                order.push(id.to_string());
            }
        }
        if !order.contains(&record.run_id) {
            continue;
        }
        let records = order
            .iter()
            .map(|id| RunRecord::read(&runs.join(id).join("record.json")))
            .collect::<Result<Vec<_>>>()?;
        write_parquet(&records, &table)?;
    }
    Ok(())
}
