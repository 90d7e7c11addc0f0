//! `ctbench bench`: regression tracking against committed baselines, for a noisy 2-core CI.
//!
//! It runs every experiment of a suite (`experiments/ci/`, one run at a time) and compares each
//! (run, stage) with `results/baselines/<experiment>.json`:
//!
//! - **Deterministic values** (status and counters: counts, iterations, checksums, objective
//!   values) must match tightly: relative difference at most `1e-9`.
//! - **Timings** (CPU time) are compared as ratios to a calibration workload measured in the
//!   same process (also in CPU time),
//!   before and after the suite, so that a machine that is uniformly slower or busier does not
//!   look like a regression. A stage regresses when its normalised CPU time (and each of its
//!   normalised timing metrics) exceeds the baseline's by more than the threshold, which is
//!   `max(--time-threshold, 1 + 4 * noise)`, `noise` being the calibration's relative
//!   interquartile spread and its drift over this run. A rate (`*_per_second`) is normalised by
//!   multiplying, and regresses when it falls by that factor. Stages under 2 ms are not timed: at that
//!   size the noise dominates. The `peers` stage's metrics (the timings of other programs) are
//!   not compared; its own CPU time (ctbench's solves) is.
//!
//! `--update-baseline` rewrites the baselines from this run instead of comparing.
//!
//! `--record DIR` then appends every benchmark's figures, with the verdicts, to the history in
//! `DIR` ([`crate::history`]; `--instructions FILE` adds instruction counts). With `--history
//! DIR`, each regression is attributed: the benchmark (`experiment/run/stage/metric`: the
//! kernel or stage and the figure), the change against the baseline with its uncertainty, and
//! the last revision of the history where it was not flagged ([`crate::history::attribute`]).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::config::ExperimentFile;
use crate::history::{benchmark_id, Entry, Kind, Revision};
use crate::matrix::{expand, Selection};
use crate::measure::process_cpu_seconds;
use crate::records::RunRecord;
use crate::runner::{run_sweep, RunOptions, GIT_REV};

/// Stages faster than this are not compared on time.
const MIN_TIMED_SECONDS: f64 = 2e-3;

/// A stage's CPU time regresses when it exceeds `threshold x baseline` plus this allowance
/// (seconds of CPU, converted to calibration units with the current run's calibration): the
/// usual relative-plus-absolute tolerance. A stage of a few milliseconds pays one-off costs
/// that do not scale with its work (the first read of a robot model into the page cache,
/// the first touch of fresh heap pages); on a fresh clone in CI, 2026-12-21, Valkyrie's
/// 6.4 ms `model` stage took 20.7 ms of CPU (ratio 3.23), while every stage over 50 ms
/// stayed below 1.8.
const CPU_ALLOWANCE_SECONDS: f64 = 0.025;

/// A stage's timing metrics (`*_seconds`, `*_per_second`: wall clock, normalised by the CPU
/// calibration) regress beyond this multiple of the CPU-time threshold. Wall time also counts
/// the time a shared machine takes a core away, which process CPU time does not: measured on
/// this 2-core VM, idle, 2026-12-20, 3 of 9 runs of the CI suite had a wall metric at ratio
/// 3.05-3.41 against its baseline (SRS samples per second, a 30 ms NLP solve) while every CPU
/// time ratio stayed below 1.9.
const WALL_FACTOR: f64 = 2.0;
const COUNTER_TOLERANCE: f64 = 1e-9;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct StageBaseline {
    pub status: String,
    pub counters: BTreeMap<String, f64>,
    pub cpu_s: f64,
    /// `cpu_s` divided by the calibration time.
    pub normalized_cpu: f64,
    /// Timing metrics divided by the calibration time.
    pub normalized_metrics: BTreeMap<String, f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Baseline {
    pub experiment: String,
    pub git_rev: String,
    pub calibration_s: f64,
    /// run id -> stage -> baseline.
    pub runs: BTreeMap<String, BTreeMap<String, StageBaseline>>,
}

/// A fixed scalar workload (independent of the code under test), timed in process CPU time so
/// that being descheduled on a busy machine does not count: the median seconds and the
/// relative interquartile spread.
pub fn calibrate() -> (f64, f64) {
    let mut times = Vec::new();
    for _ in 0..9 {
        let start = process_cpu_seconds();
        let (mut x, mut acc) = (0x9E3779B97F4A7C15u64, 0.0f64);
        for _ in 0..4_000_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            acc = acc.mul_add(0.999_999, (x >> 11) as f64 * 1e-16);
        }
        std::hint::black_box(acc);
        times.push(process_cpu_seconds() - start);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    let median = times[times.len() / 2];
    (median, (times[6] - times[2]) / median)
}

/// A metric that is a rate (`*_per_second`, such as the SRS's `samples_per_second`) rather than
/// a time: it is normalised by multiplying by the calibration time, and a slowdown makes it
/// fall, so its slowdown ratio is baseline over current.
fn is_rate(metric: &str) -> bool {
    metric.ends_with("_per_second")
}

fn baseline_of(records: &[RunRecord], calibration_s: f64) -> Baseline {
    let mut runs = BTreeMap::new();
    for r in records {
        let stages = r
            .stages
            .iter()
            .map(|s| {
                let entry = StageBaseline {
                    status: s.status.as_str().to_string(),
                    counters: s.counters.clone(),
                    cpu_s: s.cpu_s,
                    normalized_cpu: s.cpu_s / calibration_s,
                    // The peers stage times other programs (Python processes) on a shared
                    // machine: its rows are checked for presence and convergence (its
                    // counters), not for timing (issue 15).
                    normalized_metrics: if s.stage == "peers" {
                        BTreeMap::new()
                    } else {
                        s.metrics
                            .iter()
                            .map(|(k, v)| {
                                let normalized = if is_rate(k) {
                                    v * calibration_s
                                } else {
                                    v / calibration_s
                                };
                                (k.clone(), normalized)
                            })
                            .collect()
                    },
                };
                (s.stage.clone(), entry)
            })
            .collect();
        runs.insert(r.run_id.clone(), stages);
    }
    Baseline {
        experiment: records
            .first()
            .map(|r| r.experiment.clone())
            .unwrap_or_default(),
        git_rev: GIT_REV.into(),
        calibration_s,
        runs,
    }
}

/// One finding of a comparison.
#[derive(Debug)]
pub struct Finding {
    pub location: String,
    pub what: String,
    pub regression: bool,
    /// The benchmark it is about (`experiment/run/stage/metric`, [`crate::history`]), with
    /// its kind, current and baseline values where it compared two numbers.
    pub benchmark: String,
    pub compared: Option<(Kind, f64, f64)>,
}

/// Compares a run of the suite against its baseline.
pub fn compare(current: &Baseline, baseline: &Baseline, threshold: f64) -> Vec<Finding> {
    let mut findings = Vec::new();
    let experiment = &baseline.experiment;
    let mut push = |location: String,
                    what: String,
                    regression: bool,
                    benchmark: String,
                    compared: Option<(Kind, f64, f64)>| {
        findings.push(Finding {
            location,
            what,
            regression,
            benchmark,
            compared,
        })
    };
    for (run_id, stages) in &baseline.runs {
        let Some(cur_stages) = current.runs.get(run_id) else {
            push(
                run_id.clone(),
                "run missing from this suite run".into(),
                true,
                format!("{experiment}/{run_id}"),
                None,
            );
            continue;
        };
        for (stage, base) in stages {
            let loc = format!("{experiment}/{run_id}/{stage}");
            let id = |metric: &str| benchmark_id(experiment, run_id, stage, metric);
            let Some(cur) = cur_stages.get(stage) else {
                push(loc.clone(), "stage missing".into(), true, loc, None);
                continue;
            };
            if cur.status != base.status {
                push(
                    loc.clone(),
                    format!("status {} (baseline {})", cur.status, base.status),
                    true,
                    id(STATUS_OK),
                    Some((
                        Kind::Counter,
                        status_ok(&cur.status),
                        status_ok(&base.status),
                    )),
                );
            }
            for (name, b) in &base.counters {
                match cur.counters.get(name) {
                    None => push(
                        loc.clone(),
                        format!("counter {name} missing"),
                        true,
                        id(name),
                        None,
                    ),
                    Some(c) => {
                        let rel = (c - b).abs() / b.abs().max(1e-300);
                        if rel > COUNTER_TOLERANCE && (c - b).abs() > 1e-12 {
                            push(
                                loc.clone(),
                                format!("counter {name} = {c} (baseline {b}, rel diff {rel:.2e})"),
                                true,
                                id(name),
                                Some((Kind::Counter, *c, *b)),
                            );
                        }
                    }
                }
            }
            if base.cpu_s >= MIN_TIMED_SECONDS {
                let ratio = cur.normalized_cpu / base.normalized_cpu;
                let allowance = CPU_ALLOWANCE_SECONDS / current.calibration_s;
                push(
                    loc.clone(),
                    format!("cpu time ratio {ratio:.2} (threshold {threshold:.2})"),
                    cur.normalized_cpu > threshold * base.normalized_cpu + allowance,
                    id(CPU),
                    Some((Kind::NormalizedCpu, cur.normalized_cpu, base.normalized_cpu)),
                );
                let wall_threshold = threshold * WALL_FACTOR;
                for (name, b) in &base.normalized_metrics {
                    if let Some(c) = cur.normalized_metrics.get(name) {
                        // A slowdown: a time that grows, or a rate that falls.
                        let ratio = if is_rate(name) { b / c } else { c / b };
                        push(
                            loc.clone(),
                            format!("{name} ratio {ratio:.2} (threshold {wall_threshold:.2})"),
                            ratio > wall_threshold,
                            id(name),
                            Some((Kind::NormalizedCpu, *c, *b)),
                        );
                    }
                }
            }
        }
    }
    for run_id in current
        .runs
        .keys()
        .filter(|k| !baseline.runs.contains_key(*k))
    {
        push(
            run_id.clone(),
            "new run without a baseline (run --update-baseline)".into(),
            false,
            format!("{experiment}/{run_id}"),
            None,
        );
    }
    findings
}

/// The metric of a stage's normalised CPU time in the history.
const CPU: &str = "cpu_s";
/// The metric of a stage's status in the history: 1 when `ok`.
const STATUS_OK: &str = "status_ok";

fn status_ok(status: &str) -> f64 {
    f64::from(u8::from(status == "ok"))
}

/// The history rows of one experiment's run of the suite: per stage its status, counters,
/// normalised CPU time and metrics, and peak heap, with the comparison's verdicts.
fn history_entries(
    current: &Baseline,
    records: &[RunRecord],
    baseline: Option<&Baseline>,
    findings: &[Finding],
    noise: f64,
    threshold: f64,
) -> Vec<Entry> {
    let flagged: BTreeSet<&str> = findings
        .iter()
        .filter(|f| f.regression)
        .map(|f| f.benchmark.as_str())
        .collect();
    let experiment = &current.experiment;
    let mut entries = Vec::new();
    for (run_id, stages) in &current.runs {
        let record = records.iter().find(|r| &r.run_id == run_id);
        for (stage, cur) in stages {
            let base = baseline.and_then(|b| b.runs.get(run_id)?.get(stage));
            let timed = base.is_some_and(|b| b.cpu_s >= MIN_TIMED_SECONDS);
            let mut push = |metric: &str, kind: Kind, value: f64, base_value: Option<f64>| {
                let timing = kind == Kind::NormalizedCpu;
                let id = benchmark_id(experiment, run_id, stage, metric);
                entries.push(Entry {
                    experiment: experiment.clone(),
                    run: run_id.clone(),
                    stage: stage.clone(),
                    metric: metric.to_string(),
                    kind,
                    value,
                    noise: if timing { noise } else { 0.0 },
                    baseline: base_value,
                    threshold: (timing && timed).then_some(if metric == CPU {
                        threshold
                    } else {
                        threshold * WALL_FACTOR
                    }),
                    regressed: flagged.contains(id.as_str()),
                    valgrind: None,
                });
            };
            push(
                STATUS_OK,
                Kind::Counter,
                status_ok(&cur.status),
                base.map(|b| status_ok(&b.status)),
            );
            for (name, v) in &cur.counters {
                push(
                    name,
                    Kind::Counter,
                    *v,
                    base.and_then(|b| b.counters.get(name).copied()),
                );
            }
            push(
                CPU,
                Kind::NormalizedCpu,
                cur.normalized_cpu,
                base.map(|b| b.normalized_cpu),
            );
            for (name, v) in &cur.normalized_metrics {
                push(
                    name,
                    Kind::NormalizedCpu,
                    *v,
                    base.and_then(|b| b.normalized_metrics.get(name).copied()),
                );
            }
            let heap = record
                .and_then(|r| r.stages.iter().find(|s| &s.stage == stage))
                .and_then(|s| s.peak_heap_bytes);
            if let Some(h) = heap {
                push("peak_heap_bytes", Kind::PeakHeap, h as f64, None);
            }
        }
    }
    entries
}

pub struct BenchOptions {
    pub suite: PathBuf,
    pub baselines: PathBuf,
    pub update: bool,
    pub time_threshold: f64,
    pub out: Option<PathBuf>,
    /// Append every benchmark's figures to the history in this directory.
    pub record: Option<PathBuf>,
    /// Attribute regressions with the history in this directory.
    pub history: Option<PathBuf>,
    /// Instruction counts to record (`target/instructions/current.json`), when present.
    pub instructions: Option<PathBuf>,
}

/// The suite's experiment files, sorted.
fn suite_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the suite {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml" || e == "yml"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no experiment files (*.yaml)", dir.display());
    }
    Ok(files)
}

/// Runs the suite and compares (or updates) the baselines. Returns whether it regressed.
pub fn bench(options: &BenchOptions) -> Result<bool> {
    let files = suite_files(&options.suite)?;
    let parsed: Vec<ExperimentFile> = files
        .iter()
        .map(|f| ExperimentFile::load(f))
        .collect::<Result<_, _>>()?;
    let (out, temporary) = match &options.out {
        Some(dir) => (dir.clone(), false),
        None => (
            std::env::temp_dir().join(format!("ctbench-bench-{}", std::process::id())),
            true,
        ),
    };
    let (calib_before, noise_before) = calibrate();
    let summaries = run_suite(&parsed, &out)?;
    let (calib_after, noise_after) = calibrate();
    let calibration_s = 0.5 * (calib_before + calib_after);
    let drift = (calib_before - calib_after).abs() / calibration_s;
    let noise = noise_before.max(noise_after).max(drift);
    let threshold = options.time_threshold.max(1.0 + 4.0 * noise);
    eprintln!(
        "calibration {:.4} s (noise {:.1} %): timing threshold {threshold:.2}",
        calibration_s,
        100.0 * noise
    );
    let mut regressed = false;
    std::fs::create_dir_all(&options.baselines)
        .with_context(|| format!("creating {}", options.baselines.display()))?;
    let revision = Revision::current();
    // Read before this run is recorded, so that a history in the same directory as --record
    // attributes against earlier revisions only.
    let history = read_history(options.history.as_deref())?;
    let mut entries = vec![Entry {
        experiment: "calibration".into(),
        run: "-".into(),
        stage: "-".into(),
        metric: "seconds".into(),
        kind: Kind::Calibration,
        value: calibration_s,
        noise,
        baseline: None,
        threshold: None,
        regressed: false,
        valgrind: None,
    }];
    let mut attributions = Vec::new();
    for summary in &summaries {
        let current = baseline_of(&summary.records, calibration_s);
        let path = options
            .baselines
            .join(format!("{}.json", current.experiment));
        if options.update {
            crate::records::write_file(&path, serde_json::to_string_pretty(&current)? + "\n")?;
            eprintln!("wrote {}", path.display());
            // The new baseline is this run.
            entries.extend(history_entries(
                &current,
                &summary.records,
                Some(&current),
                &[],
                noise,
                threshold,
            ));
            continue;
        }
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{}: no baseline (create it with --update-baseline)",
                path.display()
            )
        })?;
        let baseline: Baseline = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a baseline", path.display()))?;
        let findings = compare(&current, &baseline, threshold);
        for f in &findings {
            let mark = if f.regression { "REGRESSION" } else { "ok" };
            println!("{mark:>10}  {}  {}", f.location, f.what);
            regressed |= f.regression;
            if let (true, Some(_), Some((kind, value, base))) =
                (f.regression, &options.history, f.compared)
            {
                attributions.push(
                    crate::history::attribute(
                        &history,
                        &f.benchmark,
                        kind,
                        &revision.git_rev,
                        &revision.machine,
                        value,
                        base,
                        noise,
                    )
                    .describe(),
                );
            }
        }
        entries.extend(history_entries(
            &current,
            &summary.records,
            Some(&baseline),
            &findings,
            noise,
            threshold,
        ));
    }
    for a in &attributions {
        println!("attribution  {a}");
    }
    if let Some(dir) = &options.record {
        record_history(dir, options, &revision, entries)?;
    }
    if temporary {
        let _ = std::fs::remove_dir_all(&out);
    }
    Ok(regressed)
}

/// Runs every experiment of the suite, one job at a time, into `out`.
fn run_suite(parsed: &[ExperimentFile], out: &Path) -> Result<Vec<crate::runner::SweepSummary>> {
    let mut summaries = Vec::new();
    for file in parsed {
        let runs = expand(file, &Selection::default())?;
        let run_options = RunOptions {
            out: out.to_path_buf(),
            jobs: 1,
            resume: false,
            progress: false,
            shard: None,
        };
        let summary = run_sweep(&runs, &run_options)?;
        if let Some(signal) = summary.interrupted {
            bail!(
                "interrupted by {}: no comparison",
                crate::runner::signal_name(signal)
            );
        }
        summaries.push(summary);
    }
    Ok(summaries)
}

/// The history that regressions are attributed against (empty without one).
fn read_history(dir: Option<&Path>) -> Result<Vec<crate::history::Row>> {
    Ok(match dir {
        Some(dir) if dir.join(crate::history::FILE).exists() || dir.is_file() => {
            crate::history::read(dir)?
        }
        Some(dir) => {
            eprintln!(
                "{}: no history yet: regressions are attributed from this run's noise only",
                dir.display()
            );
            Vec::new()
        }
        None => Vec::new(),
    })
}

/// Appends this run's entries, with the instruction counts when there are some, to the
/// history in `dir`.
fn record_history(
    dir: &Path,
    options: &BenchOptions,
    revision: &Revision,
    mut entries: Vec<Entry>,
) -> Result<()> {
    if let Some(file) = &options.instructions {
        if file.exists() {
            entries.extend(crate::history::instruction_entries(
                file,
                Some(&options.baselines.join("instructions.json")),
            )?);
        } else {
            eprintln!("{}: no instruction counts to record", file.display());
        }
    }
    let appended = crate::history::append(dir, revision, &entries)?;
    eprintln!(
        "history {}: {} rows of {} on {} ({} replaced), {} in all",
        appended.path.display(),
        appended.rows,
        revision.git_rev,
        revision.machine,
        appended.replaced,
        appended.total
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{StageRecord, StageStatus};

    fn srs_record(cpu_s: f64, samples_per_second: f64) -> RunRecord {
        RunRecord {
            experiment: "e".into(),
            config_id: "c".into(),
            run_id: "r".into(),
            seed: 0,
            params: BTreeMap::new(),
            git_rev: "rev".into(),
            stages: vec![StageRecord {
                stage: "srs".into(),
                status: StageStatus::Ok,
                message: None,
                wall_s: cpu_s,
                cpu_s,
                peak_heap_bytes: None,
                rss_hwm_bytes: None,
                counters: BTreeMap::new(),
                metrics: BTreeMap::from([("samples_per_second".to_string(), samples_per_second)]),
            }],
        }
    }

    fn flagged(current: &Baseline, baseline: &Baseline) -> Vec<String> {
        compare(current, baseline, 1.5)
            .into_iter()
            .filter(|f| f.regression)
            .map(|f| f.what)
            .collect()
    }

    /// A faster SRS (more samples per second in less CPU time) is no regression, and a slower
    /// one is flagged on both its time and its rate; a uniformly slower machine (calibration
    /// twice as long) flags neither (regression test: rates were divided like times).
    #[test]
    fn a_rate_regresses_when_it_falls() {
        let baseline = baseline_of(&[srs_record(1.0, 1000.0)], 0.01);
        let faster = baseline_of(&[srs_record(0.5, 2000.0)], 0.01);
        assert!(flagged(&faster, &baseline).is_empty());
        // CPU time 4x: flagged at 1.5; the rate 4x lower: flagged at 1.5 x WALL_FACTOR.
        let slower = baseline_of(&[srs_record(4.0, 250.0)], 0.01);
        let what = flagged(&slower, &baseline);
        assert_eq!(what.len(), 2, "{what:?}");
        assert!(what
            .iter()
            .any(|w| w.starts_with("samples_per_second ratio 4.00")));
        // A rate 2x lower with the CPU time 2x: the CPU time alone is flagged (wall noise).
        let what = flagged(&baseline_of(&[srs_record(2.0, 500.0)], 0.01), &baseline);
        assert_eq!(what.len(), 1, "{what:?}");
        assert!(what[0].starts_with("cpu time ratio 2.00"), "{what:?}");
        let slow_machine = baseline_of(&[srs_record(2.0, 500.0)], 0.02);
        assert!(flagged(&slow_machine, &baseline).is_empty());
    }

    /// A stage of a few milliseconds at 3.3x its baseline is within the CPU allowance; the
    /// same ratio on a 50 ms stage is flagged (regression test: Valkyrie's 6.4 ms model stage
    /// failed CI at ratio 3.23 on a fresh clone).
    #[test]
    fn a_millisecond_stage_is_judged_with_an_allowance() {
        let flagged_at_3_3x = |cpu_s: f64| {
            let mut before = srs_record(cpu_s, 1000.0);
            before.stages[0].metrics.clear();
            let mut after = before.clone();
            after.stages[0].cpu_s = 3.3 * cpu_s;
            flagged(&baseline_of(&[after], 0.01), &baseline_of(&[before], 0.01))
        };
        assert!(flagged_at_3_3x(0.0064).is_empty());
        let what = flagged_at_3_3x(0.05);
        assert_eq!(what.len(), 1, "{what:?}");
        assert!(what[0].starts_with("cpu time ratio 3.30"), "{what:?}");
    }
}
