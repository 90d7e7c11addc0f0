//! The runner: executes resolved runs, measures every stage, and writes each run's directory
//! whole or not at all.
//!
//! Output layout under `--out DIR`:
//!
//! ```text
//! DIR/<experiment>/runs/<run_id>/resolved.yaml    the resolved configuration (re-runnable)
//! DIR/<experiment>/runs/<run_id>/record.json      the run's stage records
//! DIR/<experiment>/runs/<run_id>/recording.mcap   trajectories, point sets, the configuration
//! DIR/<experiment>/stages.parquet                 one row per (run, stage) of this sweep
//! DIR/<experiment>/stages-shard-I-of-N.parquet    the same, for one shard
//! ```
//!
//! A run is written under `runs/.tmp-<run_id>` and renamed when complete, so a run directory
//! exists only for complete runs; `--resume` skips them. A stage's failure is a status in its
//! record, the following stages are `skipped`, and the sweep goes on.
//!
//! The sweep holds the lock of its experiment directory ([`crate::lock`]) from before it looks
//! for complete runs until its Parquet table is written.
//!
//! **Interrupts.** On the first SIGINT or SIGTERM no new run starts; the runs in progress
//! finish and are written, then the Parquet table of every complete run, and the sweep returns
//! with [`SweepSummary::interrupted`] set (`ctbench` exits `128 + signal`); `--resume` runs the
//! rest. A second signal ends the process at once (the signal's default action): the run in
//! progress is abandoned in its `.tmp-*` directory, which the next run of that id removes.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};

use crate::matrix::{value_text, ResolvedRun};
use crate::measure::Meter;
use crate::recorder::Recorder;
use crate::records::{write_file, write_parquet, RunRecord, StageRecord, StageStatus};
use crate::stages::{pipeline, RunContext, StageReport};

/// The revision the binary was built from.
pub const GIT_REV: &str = env!("CTBENCH_GIT_REV");

#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out: PathBuf,
    pub jobs: usize,
    pub resume: bool,
    pub progress: bool,
    pub shard: Option<(usize, usize)>,
}

/// What a sweep did.
#[derive(Debug)]
pub struct SweepSummary {
    /// Every run of the sweep, executed now or found complete.
    pub records: Vec<RunRecord>,
    pub executed: usize,
    pub resumed: usize,
    /// Runs with a stage that did not succeed.
    pub failed: usize,
    pub parquet: PathBuf,
    /// The signal (SIGINT or SIGTERM) that stopped the sweep early; `records` then holds the
    /// complete runs only.
    pub interrupted: Option<i32>,
}

/// The first interrupting signal received (0: none).
static INTERRUPTED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe calls here: an atomic swap, signal(2), raise(3).
    if INTERRUPTED.swap(signal, Ordering::SeqCst) != 0 {
        unsafe {
            libc::signal(signal, libc::SIG_DFL);
            libc::raise(signal);
        }
    }
}

/// Installs the SIGINT and SIGTERM handlers of the sweep (idempotent).
fn install_signal_handlers() {
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

/// The signal received, if any.
fn interrupted() -> Option<i32> {
    match INTERRUPTED.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// `SIGINT`, `SIGTERM` or the number.
pub fn signal_name(signal: i32) -> String {
    match signal {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}

pub fn experiment_dir(out: &Path, experiment: &str) -> PathBuf {
    out.join(experiment)
}

/// Runs every run of the sweep (all from one experiment file).
pub fn run_sweep(runs: &[ResolvedRun], options: &RunOptions) -> Result<SweepSummary> {
    let Some(first) = runs.first() else {
        bail!("the selection leaves no run to execute")
    };
    let experiment = first.experiment.experiment.clone();
    install_signal_handlers();
    let _lock =
        crate::lock::lock_output(&experiment_dir(&options.out, &experiment), options.shard)?;
    let runs_dir = experiment_dir(&options.out, &experiment).join("runs");
    let mut pending = Vec::new();
    let mut records: Vec<Option<RunRecord>> = vec![None; runs.len()];
    for (i, run) in runs.iter().enumerate() {
        let dir = runs_dir.join(&run.run_id);
        if dir.exists() {
            if !options.resume {
                bail!(
                    "{} exists: pass --resume to skip complete runs, or choose another --out",
                    dir.display()
                );
            }
            records[i] = Some(RunRecord::read(&dir.join("record.json"))?);
        } else {
            pending.push(i);
        }
    }
    let resumed = runs.len() - pending.len();
    if resumed > 0 {
        eprintln!(
            "{experiment}: {resumed} of {} runs already complete, skipped",
            runs.len()
        );
    }
    std::fs::create_dir_all(&runs_dir)
        .with_context(|| format!("creating {}", runs_dir.display()))?;
    let jobs = options.jobs.max(1);
    if jobs > 1 {
        eprintln!("{experiment}: {jobs} runs at a time: peak heap and RSS are not measured (they are process-wide)");
    }
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let worker = || -> Result<()> {
        loop {
            if interrupted().is_some() {
                return Ok(());
            }
            let k = next.fetch_add(1, Ordering::SeqCst);
            let Some(&i) = pending.get(k) else {
                return Ok(());
            };
            let run = &runs[i];
            let record = execute_run(run, &runs_dir, jobs == 1, options.progress && jobs == 1)?;
            let n = done.fetch_add(1, Ordering::SeqCst) + 1;
            eprintln!(
                "[{n}/{}] {} {}: {}",
                pending.len(),
                run.run_id,
                run.param_label(),
                summary_line(&record)
            );
            results
                .lock()
                .expect("no worker panicked holding the lock")
                .push((i, record));
        }
    };
    std::thread::scope(|scope| -> Result<()> {
        let handles: Vec<_> = (0..jobs).map(|_| scope.spawn(worker)).collect();
        for h in handles {
            h.join()
                .map_err(|_| anyhow::anyhow!("a worker thread panicked"))??;
        }
        Ok(())
    })?;
    for (i, record) in results.into_inner().expect("workers finished") {
        records[i] = Some(record);
    }
    let interrupted = interrupted();
    // Every run has a record, unless a signal stopped the sweep before it started.
    let records: Vec<RunRecord> = records.into_iter().flatten().collect();
    let executed = records.len() - resumed;
    let failed = records
        .iter()
        .filter(|r| r.stages.iter().any(|s| s.status != StageStatus::Ok))
        .count();
    let parquet_name = match options.shard {
        Some((i, n)) => format!("stages-shard-{i}-of-{n}.parquet"),
        None => "stages.parquet".to_string(),
    };
    let parquet = experiment_dir(&options.out, &experiment).join(parquet_name);
    write_parquet(&records, &parquet)?;
    Ok(SweepSummary {
        records,
        executed,
        resumed,
        failed,
        parquet,
        interrupted,
    })
}

fn summary_line(record: &RunRecord) -> String {
    let total: f64 = record.stages.iter().map(|s| s.wall_s).sum();
    match record.stages.iter().find(|s| s.status != StageStatus::Ok) {
        None => format!("ok ({total:.3} s)"),
        Some(s) => format!(
            "{} at stage {} ({})",
            s.status.as_str(),
            s.stage,
            s.message.as_deref().unwrap_or("")
        ),
    }
}

/// Executes one run into `runs_dir/.tmp-<run_id>`, then renames it to `runs_dir/<run_id>`.
fn execute_run(
    run: &ResolvedRun,
    runs_dir: &Path,
    exclusive: bool,
    progress: bool,
) -> Result<RunRecord> {
    let tmp = runs_dir.join(format!(".tmp-{}", run.run_id));
    if tmp.exists() {
        // Left by an interrupted run of this same run id: incomplete by construction.
        std::fs::remove_dir_all(&tmp).with_context(|| format!("removing {}", tmp.display()))?;
    }
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let resolved = run.resolved_yaml();
    write_file(&tmp.join("resolved.yaml"), &resolved)?;
    let mut recorder = Recorder::create(&tmp.join("recording.mcap"))?;
    let stages = {
        let mut ctx = RunContext::new(&run.experiment, run.seed, &mut recorder, &tmp, progress);
        let stages = run_stages(&mut ctx, exclusive);
        // Figures of whatever the stages produced, failed runs included; a figure that cannot
        // be drawn is reported and loses nothing else.
        if let Err(e) = crate::figures::draw(&ctx) {
            eprintln!("warning: run {}: figures: {e:#}", run.run_id);
        }
        stages
    };
    let metadata = BTreeMap::from([
        ("git_rev".to_string(), GIT_REV.to_string()),
        ("experiment".to_string(), run.experiment.experiment.clone()),
        ("config_id".to_string(), run.config_id.clone()),
        ("run_id".to_string(), run.run_id.clone()),
        ("seed".to_string(), run.seed.to_string()),
    ]);
    let mcap = tmp.join("recording.mcap");
    recorder
        .finish(&resolved, metadata)
        .with_context(|| format!("writing {}", mcap.display()))?;
    let record = RunRecord {
        experiment: run.experiment.experiment.clone(),
        config_id: run.config_id.clone(),
        run_id: run.run_id.clone(),
        seed: run.seed,
        params: run
            .params
            .iter()
            .map(|(k, v)| (k.clone(), value_text(v)))
            .collect(),
        git_rev: GIT_REV.to_string(),
        stages,
    };
    write_file(
        &tmp.join("record.json"),
        serde_json::to_string_pretty(&record)?,
    )?;
    let dir = runs_dir.join(&run.run_id);
    std::fs::rename(&tmp, &dir)
        .with_context(|| format!("renaming {} to {}", tmp.display(), dir.display()))?;
    Ok(record)
}

fn run_stages(ctx: &mut RunContext, exclusive: bool) -> Vec<StageRecord> {
    let mut records = Vec::new();
    let mut failed = false;
    for (name, mut stage) in pipeline(ctx.experiment) {
        if failed {
            records.push(StageRecord {
                stage: name.to_string(),
                status: StageStatus::Skipped,
                message: Some("an earlier stage did not succeed".into()),
                wall_s: 0.0,
                cpu_s: 0.0,
                peak_heap_bytes: None,
                rss_hwm_bytes: None,
                counters: BTreeMap::new(),
                metrics: BTreeMap::new(),
            });
            continue;
        }
        let meter = Meter::start(exclusive);
        let outcome = catch_unwind(AssertUnwindSafe(|| stage.run(ctx)));
        let m = meter.stop();
        let report = match outcome {
            Ok(Ok(report)) => report,
            Ok(Err(e)) => StageReport::failed(StageStatus::Error, format!("{e:#}")),
            Err(panic) => {
                let text = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "panic".into());
                StageReport::failed(StageStatus::Error, format!("panicked: {text}"))
            }
        };
        failed = report.status != StageStatus::Ok;
        records.push(StageRecord {
            stage: name.to_string(),
            status: report.status,
            message: report.message,
            wall_s: m.wall_s,
            cpu_s: m.cpu_s,
            peak_heap_bytes: m.peak_heap_bytes,
            rss_hwm_bytes: m.rss_hwm_bytes,
            counters: report.counters,
            metrics: report.metrics,
        });
    }
    records
}
