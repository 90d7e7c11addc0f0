//! `ctbench report`: a Table-1-style summary of run records, and the provenance ledger.
//!
//! Records are read from every `runs/<run_id>/record.json` below the given directories, so the
//! outputs of several shards (or machines) merge by listing their directories. Per
//! configuration and stage it gives the median, min and max over seeds of CPU time, wall time,
//! iterations (the `iterations` counter, where a stage reports one) and peak heap, and per
//! configuration the totals over stages (without `verify`, the replay check of `ctbench verify`). Where the runs compared a staged and a single plan, the
//! Markdown report adds the paper's Table 1 beside ours ([`crate::table1`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::config::{Experiment, Source};
use crate::numbers::stats;
use crate::records::{RunRecord, StageStatus};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Markdown,
    Csv,
}

/// Every run record below `dirs`, deduplicated by run id (a run found twice is the same run).
pub fn collect_records(dirs: &[PathBuf]) -> Result<Vec<(PathBuf, RunRecord)>> {
    let mut found = BTreeMap::new();
    for dir in dirs {
        if !dir.exists() {
            bail!("{}: no such directory", dir.display());
        }
        let mut stack = vec![dir.clone()];
        while let Some(d) = stack.pop() {
            for entry in std::fs::read_dir(&d)
                .with_context(|| format!("reading {}", d.display()))?
                .flatten()
            {
                let path = entry.path();
                let name = entry.file_name();
                if path.is_dir() {
                    if !name.to_string_lossy().starts_with(".tmp-") {
                        stack.push(path);
                    }
                } else if name == "record.json" {
                    let record = RunRecord::read(&path)?;
                    found
                        .entry((record.experiment.clone(), record.run_id.clone()))
                        .or_insert((path.parent().unwrap().to_path_buf(), record));
                }
            }
        }
    }
    Ok(found.into_values().collect())
}

struct Row {
    experiment: String,
    config: String,
    params: String,
    stage: String,
    ok: usize,
    runs: usize,
    cpu: Option<(f64, f64, f64)>,
    wall: Option<(f64, f64, f64)>,
    iterations: Option<(f64, f64, f64)>,
    heap: Option<(f64, f64, f64)>,
}

/// The summary table and, per experiment, the provenance ledger.
pub fn render(records: &[(PathBuf, RunRecord)], format: Format) -> Result<String> {
    let mut groups: BTreeMap<(String, String), Vec<&RunRecord>> = BTreeMap::new();
    for (_, r) in records {
        groups
            .entry((r.experiment.clone(), r.config_id.clone()))
            .or_default()
            .push(r);
    }
    let rows: Vec<Row> = groups
        .iter()
        .flat_map(|((experiment, config), runs)| config_rows(experiment, config, runs))
        .collect();
    Ok(match format {
        Format::Csv => csv_table(&rows),
        Format::Markdown => {
            let mut out = markdown_table(&rows);
            if let Some(table) = crate::table1::render(records) {
                out.push_str(&table);
            }
            if let Some(table) = crate::margins_table::render(records) {
                out.push_str(&table);
            }
            if let Some(table) = crate::peers_table::render(records) {
                out.push_str(&table);
            }
            out.push_str(&provenance_ledger(records)?);
            out
        }
    })
}

/// One configuration's rows: each stage over its runs (median, min, max), then the total.
fn config_rows(experiment: &str, config: &str, runs: &[&RunRecord]) -> Vec<Row> {
    let stage_names: Vec<String> = runs[0].stages.iter().map(|s| s.stage.clone()).collect();
    let params = runs[0]
        .params
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ");
    let mut rows = Vec::new();
    let mut totals: Vec<(f64, f64, Option<f64>)> = vec![(0.0, 0.0, Some(0.0)); runs.len()];
    for name in stage_names.iter() {
        let mut cpu = Vec::new();
        let mut wall = Vec::new();
        let mut iterations = Vec::new();
        let mut heap = Vec::new();
        let mut ok = 0;
        for (k, run) in runs.iter().enumerate() {
            let Some(s) = run.stages.iter().find(|s| &s.stage == name) else {
                continue;
            };
            ok += usize::from(s.status == StageStatus::Ok);
            cpu.push(s.cpu_s);
            wall.push(s.wall_s);
            // `verify` (added by `ctbench verify`) checks the pipeline: not part of its total.
            let in_total = name != "verify";
            if in_total {
                totals[k].0 += s.cpu_s;
                totals[k].1 += s.wall_s;
            }
            if let Some(it) = s.counters.get("iterations") {
                iterations.push(*it);
            }
            match s.peak_heap_bytes {
                Some(h) => {
                    heap.push(h as f64);
                    totals[k].2 = totals[k].2.map(|t: f64| t.max(h as f64));
                }
                None if in_total => totals[k].2 = None,
                None => {}
            }
        }
        rows.push(Row {
            experiment: experiment.to_string(),
            config: config.to_string(),
            params: params.clone(),
            stage: name.clone(),
            ok,
            runs: runs.len(),
            cpu: stats(&mut cpu),
            wall: stats(&mut wall),
            iterations: stats(&mut iterations),
            heap: stats(&mut heap),
        });
    }
    let all_ok = runs
        .iter()
        .filter(|r| r.stages.iter().all(|s| s.status == StageStatus::Ok))
        .count();
    let mut cpu: Vec<f64> = totals.iter().map(|t| t.0).collect();
    let mut wall: Vec<f64> = totals.iter().map(|t| t.1).collect();
    let mut heap: Vec<f64> = totals.iter().filter_map(|t| t.2).collect();
    rows.push(Row {
        experiment: experiment.to_string(),
        config: config.to_string(),
        params,
        stage: "total".into(),
        ok: all_ok,
        runs: runs.len(),
        cpu: stats(&mut cpu),
        wall: stats(&mut wall),
        iterations: None,
        heap: stats(&mut heap),
    });
    rows
}

/// The rows as CSV, one line per stage and configuration.
fn csv_table(rows: &[Row]) -> String {
    let mut out = String::new();
    out.push_str("experiment,config_id,params,stage,ok,runs,cpu_s_median,cpu_s_min,cpu_s_max,wall_s_median,wall_s_min,wall_s_max,iterations_median,iterations_min,iterations_max,peak_heap_mib_median,peak_heap_mib_min,peak_heap_mib_max\n");
    let cells = |s: Option<(f64, f64, f64)>, scale: f64| match s {
        Some((m, lo, hi)) => format!("{},{},{}", m * scale, lo * scale, hi * scale),
        None => ",,".into(),
    };
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},\"{}\",{},{},{},{},{},{},{}",
            r.experiment,
            r.config,
            r.params,
            r.stage,
            r.ok,
            r.runs,
            cells(r.cpu, 1.0),
            cells(r.wall, 1.0),
            cells(r.iterations, 1.0),
            cells(r.heap, 1.0 / 1048576.0)
        );
    }
    out
}

/// The rows as one Markdown table per experiment.
fn markdown_table(rows: &[Row]) -> String {
    let cell = |s: Option<(f64, f64, f64)>, scale: f64, digits: usize| match s {
        Some((m, lo, hi)) => format!(
            "{:.*} [{:.*}, {:.*}]",
            digits,
            m * scale,
            digits,
            lo * scale,
            digits,
            hi * scale
        ),
        None => "-".into(),
    };
    let mut out = String::new();
    let mut current = String::new();
    for r in rows {
        if r.experiment != current {
            current = r.experiment.clone();
            let _ = writeln!(out, "\n## {current}\n");
            out.push_str("| config | params | stage | ok/runs | CPU s: median [min, max] | wall s: median [min, max] | iterations | peak heap MiB |\n");
            out.push_str("|---|---|---|---|---|---|---|---|\n");
        }
        let _ = writeln!(
            out,
            "| {} | {} | {} | {}/{} | {} | {} | {} | {} |",
            r.config,
            if r.params.is_empty() { "-" } else { &r.params },
            if r.stage == "total" {
                "**total**"
            } else {
                &r.stage
            },
            r.ok,
            r.runs,
            cell(r.cpu, 1.0, 4),
            cell(r.wall, 1.0, 4),
            cell(r.iterations, 1.0, 0),
            cell(r.heap, 1.0 / 1048576.0, 2)
        );
    }
    out
}

/// Per experiment, the provenance of its values, read from a run's resolved configuration.
fn provenance_ledger(records: &[(PathBuf, RunRecord)]) -> Result<String> {
    let mut seen = BTreeMap::new();
    for (dir, r) in records {
        seen.entry(r.experiment.clone())
            .or_insert_with(|| dir.join("resolved.yaml"));
    }
    let mut out = String::new();
    for (experiment, path) in seen {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let Ok(exp) = serde_yaml_ng::from_str::<Experiment>(&text) else {
            continue;
        };
        let _ = writeln!(out, "\n### Provenance of {experiment}\n");
        if exp.provenance.is_empty() {
            out.push_str("No provenance is declared: treat every value as chosen here.\n");
            continue;
        }
        out.push_str("| field | source | note |\n|---|---|---|\n");
        for (field, p) in &exp.provenance {
            let source = match p.source {
                Source::Paper => "paper",
                Source::Chosen => "**chosen here**",
                Source::Derived => "derived",
            };
            let _ = writeln!(
                out,
                "| `{field}` | {source} | {} |",
                p.note.replace('|', "\\|")
            );
        }
    }
    Ok(out)
}
