//! The paper's Table 1 beside ours: the stage times of the staged pipeline (SRS, POMDP,
//! reachability, one optimal control problem per waypoint segment) against one single NLP over
//! the whole horizon.
//!
//! The paper's numbers are quoted as printed (CPU seconds on its machine). Its own totals do not
//! add up: the single NLP's total, 7887.154 s, exceeds the single NLP's 7867.151 s by 20.003 s,
//! while SRS + POMDP alone take 44.351 s; the staged total, 839.024 s, is exactly SRS + POMDP +
//! 11 reachability segments + 11 optimal control segments (44.351 + 232.001 + 562.672). Ours: wall seconds of each stage (2 threads), median [min, max]
//! over the seeds of one configuration; the staged total is SRS + POMDP + reachability + the
//! staged NLPs, the single NLP's total is its own solve. Each NLP row carries its plan's cost and
//! whether it converged *and* passed the independent feasibility check. Below the table, both
//! plans on one yardstick (issue 26, `crate::yardstick_table`): their own costs are not on one
//! scale (each staged segment tracks its waypoint, the single NLP pays `Q_y |y - goal|^2` over
//! the whole horizon), the single NLP's objective evaluated on each whole trajectory is.
//!
//! Table 1 is the paper's Draco experiment (Section 8.1). For another robot (Valkyrie, Section
//! 8.2, whose times the paper does not report) the same rows are printed without the paper's
//! columns, so that no Draco figure stands beside them.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::numbers::stats;
use crate::records::{RunRecord, StageRecord};

/// One of the paper's rows: label, CPU seconds, iterations, total.
const PAPER: [(&str, &str, &str, &str); 5] = [
    ("Obtaining SRS", "14.133", "1", ""),
    ("POMDP", "30.218", "1", ""),
    ("Reachability", "21.091 (average)", "11", "839.024"),
    ("Optimal Control", "51.152 (average)", "11", ""),
    ("Single NLP", "7867.151", "1", "7887.154"),
];

fn stage<'a>(run: &'a RunRecord, name: &str) -> Option<&'a StageRecord> {
    run.stages.iter().find(|s| s.stage == name)
}

fn counter(run: &RunRecord, stage_name: &str, key: &str) -> Option<f64> {
    stage(run, stage_name).and_then(|s| s.counters.get(key).copied())
}

fn metric(run: &RunRecord, stage_name: &str, key: &str) -> Option<f64> {
    stage(run, stage_name).and_then(|s| s.metrics.get(key).copied())
}

/// `median [min, max]` of the values that exist, or `-`.
fn spread(values: impl IntoIterator<Item = Option<f64>>, digits: usize) -> String {
    let mut v: Vec<f64> = values.into_iter().flatten().collect();
    match stats(&mut v) {
        None => "-".into(),
        Some((median, ..)) if v.len() == 1 => format!("{median:.digits$}"),
        Some((median, lo, hi)) => format!("{median:.digits$} [{lo:.digits$}, {hi:.digits$}]"),
    }
}

/// Per run, the values of the Table 1 rows.
struct Table1Run {
    srs: Option<f64>,
    pomdp: Option<f64>,
    reach_total: Option<f64>,
    reach_segments: Option<f64>,
    staged_total: Option<f64>,
    staged_segments: Option<f64>,
    staged_cost: Option<f64>,
    staged_ok: Option<f64>,
    single: Option<f64>,
    single_cost: Option<f64>,
    single_ok: Option<f64>,
}

impl Table1Run {
    fn of(run: &RunRecord) -> Self {
        let wall = |name: &str| stage(run, name).map(|s| s.wall_s);
        Self {
            srs: wall("srs"),
            pomdp: wall("pomdp"),
            reach_total: wall("reachability"),
            reach_segments: stage(run, "reachability")
                .map(|_| counter(run, "reachability", "segments").unwrap_or(1.0)),
            staged_total: metric(run, "nlp", "staged_seconds"),
            staged_segments: counter(run, "nlp", "staged_segments"),
            staged_cost: counter(run, "nlp", "staged_cost"),
            staged_ok: counter(run, "nlp", "staged_converged"),
            single: metric(run, "nlp", "single_seconds"),
            single_cost: counter(run, "nlp", "single_cost"),
            single_ok: counter(run, "nlp", "single_converged"),
        }
    }

    fn per_segment(total: Option<f64>, segments: Option<f64>) -> Option<f64> {
        Some(total? / segments?.max(1.0))
    }

    /// SRS + POMDP + reachability + the staged NLPs (the stages that ran).
    fn pipeline(&self) -> Option<f64> {
        let nlp = self.staged_total?;
        Some(
            nlp + self.srs.unwrap_or(0.0)
                + self.pomdp.unwrap_or(0.0)
                + self.reach_total.unwrap_or(0.0),
        )
    }
}

/// The robot of Table 1 (Section 8.1).
const PAPER_ROBOT: &str = "draco_one_leg";

/// The robot name of a run, from its resolved configuration (only `robot.name` is read).
fn robot_of(run_dir: &Path) -> Option<String> {
    #[derive(serde::Deserialize)]
    struct Robot {
        name: String,
    }
    #[derive(serde::Deserialize)]
    struct Resolved {
        robot: Robot,
    }
    let text = std::fs::read_to_string(run_dir.join("resolved.yaml")).ok()?;
    let resolved: Resolved = serde_yaml_ng::from_str(&text).ok()?;
    Some(resolved.robot.name)
}

/// The Table 1 view of every configuration whose runs compared a staged and a single plan
/// (`stages.nlp.plan: compare`); `None` when there is none.
pub fn render(records: &[(PathBuf, RunRecord)]) -> Option<String> {
    let mut groups: BTreeMap<(String, String), (bool, Vec<&RunRecord>)> = BTreeMap::new();
    for (dir, r) in records {
        if counter(r, "nlp", "staged_segments").is_some()
            && counter(r, "nlp", "single_segments").is_some()
        {
            groups
                .entry((r.experiment.clone(), r.config_id.clone()))
                .or_insert_with(|| (robot_of(dir).as_deref() == Some(PAPER_ROBOT), Vec::new()))
                .1
                .push(r);
        }
    }
    if groups.is_empty() {
        return None;
    }
    let mut out = String::new();
    for ((experiment, config), (papers_robot, runs)) in groups {
        config_table(&mut out, &experiment, &config, papers_robot, &runs);
    }
    Some(out)
}

/// A column over the runs: median [min, max] of `f`, or `-`.
fn column(rows: &[Table1Run], f: &dyn Fn(&Table1Run) -> Option<f64>, digits: usize) -> String {
    spread(rows.iter().map(f), digits)
}

/// One configuration's Table 1 (beside the paper's when the robot is the paper's), its
/// yardstick rows and the single-over-staged ratios.
fn config_table(
    out: &mut String,
    experiment: &str,
    config: &str,
    papers_robot: bool,
    runs: &[&RunRecord],
) {
    let rows: Vec<Table1Run> = runs.iter().map(|r| Table1Run::of(r)).collect();
    let seeds = format!(
        "config {config}, {} seed{}",
        rows.len(),
        if rows.len() == 1 { "" } else { "s" }
    );
    if papers_robot {
        let _ = writeln!(out, "\n## Table 1: {experiment} ({seeds})\n");
        out.push_str("| row | paper: CPU s | paper: iter. | paper: total s | ours: wall s | ours: iter. | ours: total s | cost | converged and verified |\n");
        out.push_str("|---|---|---|---|---|---|---|---|---|\n");
    } else {
        let _ = writeln!(
            out,
            "\n## Stage times as in Table 1: {experiment} ({seeds}); the paper reports no times \
             for this robot, so its Table 1 (Draco) is not quoted\n"
        );
        out.push_str(
            "| row | ours: wall s | ours: iter. | ours: total s | cost | converged and verified |\n",
        );
        out.push_str("|---|---|---|---|---|---|\n");
    }
    for ((label, cpu, iter, total), (wall, n, our_total, cost, conv)) in
        PAPER.iter().zip(&our_cells(&rows))
    {
        let paper = if papers_robot {
            format!(" {cpu} | {iter} | {total} |")
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "| {label} |{paper} {wall} | {n} | {our_total} | {cost} | {conv} |"
        );
    }
    yardstick_rows(out, runs);
    let pipeline_ratio = column(&rows, &|r| Some(r.single? / r.pipeline()?), 3);
    let nlp_ratio = column(&rows, &|r| Some(r.single? / r.staged_total?), 3);
    if !papers_robot {
        let _ = writeln!(
            out,
            "\nSingle over staged: whole pipeline {pipeline_ratio}, NLPs alone {nlp_ratio}."
        );
        return;
    }
    let _ = writeln!(
        out,
        "\nSingle over staged: paper 7887.154 / 839.024 = 9.40 (its caption: 10.66 %); ours: whole \
         pipeline {pipeline_ratio}, NLPs alone {nlp_ratio}."
    );
    out.push_str(
        "The paper's totals do not add up: 7887.154 - 7867.151 = 20.0 s for the single NLP's \
         other stages, while SRS + POMDP = 44.35 s. Paper: CPU seconds on its machine; ours: \
         wall seconds on this one.\n",
    );
}

/// Our cells of the five rows of [`PAPER`]: wall s, iterations, total s, cost and
/// converged-and-verified.
fn our_cells(rows: &[Table1Run]) -> [(String, String, String, String, String); 5] {
    let col = |f: &dyn Fn(&Table1Run) -> Option<f64>, digits| column(rows, f, digits);
    let ok = |f: &dyn Fn(&Table1Run) -> Option<f64>| {
        let n = rows.iter().filter(|r| f(r) == Some(1.0)).count();
        format!("{n}/{}", rows.len())
    };
    let average = |total: &dyn Fn(&Table1Run) -> Option<f64>,
                   segments: &dyn Fn(&Table1Run) -> Option<f64>| {
        format!(
            "{} (average)",
            col(&|r| Table1Run::per_segment(total(r), segments(r)), 3)
        )
    };
    [
        (
            col(&|r| r.srs, 3),
            "1".into(),
            String::new(),
            "-".into(),
            "-".into(),
        ),
        (
            col(&|r| r.pomdp, 3),
            "1".into(),
            String::new(),
            "-".into(),
            "-".into(),
        ),
        (
            average(&|r| r.reach_total, &|r| r.reach_segments),
            col(&|r| r.reach_segments, 0),
            col(&|r| r.pipeline(), 3),
            "-".into(),
            "-".into(),
        ),
        (
            average(&|r| r.staged_total, &|r| r.staged_segments),
            col(&|r| r.staged_segments, 0),
            String::new(),
            col(&|r| r.staged_cost, 4),
            ok(&|r| r.staged_ok),
        ),
        (
            col(&|r| r.single, 3),
            "1".into(),
            col(&|r| r.single, 3),
            col(&|r| r.single_cost, 4),
            ok(&|r| r.single_ok),
        ),
    ]
}

/// The staged plan and the single NLP on one yardstick (issue 26): the single NLP's objective
/// toward the goal on each whole trajectory, effort, duration, path length and margins (the
/// `cost` column above is each plan's own objective: the staged segments' track their
/// waypoints).
fn yardstick_rows(out: &mut String, runs: &[&RunRecord]) {
    let (header, rule) = crate::yardstick_table::header();
    let _ = writeln!(
        out,
        "\nOne yardstick for both plans:\n\n| plan | {header} |\n|---|{rule}|"
    );
    for plan in ["staged", "single"] {
        let values = |suffix: &str| -> Vec<f64> {
            runs.iter()
                .filter_map(|r| counter(r, "nlp", &format!("{plan}_{suffix}")))
                .collect()
        };
        let _ = writeln!(
            out,
            "| {plan} | {} |",
            crate::yardstick_table::cells(&values)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::StageStatus;

    /// A run directory of `robot` whose record compared a staged and a single plan.
    fn compared_run(root: &Path, robot: &str) -> (PathBuf, RunRecord) {
        let dir = root.join(robot);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("resolved.yaml"),
            format!("experiment: e\nrobot:\n  name: {robot}\n"),
        )
        .unwrap();
        let counters = BTreeMap::from([
            ("staged_segments".to_string(), 4.0),
            ("single_segments".to_string(), 1.0),
            ("staged_cost".to_string(), 100.0),
            ("single_cost".to_string(), 120.0),
            ("staged_yardstick_objective".to_string(), 1500.0),
            ("single_yardstick_objective".to_string(), 1166.25),
        ]);
        let metrics = BTreeMap::from([
            ("staged_seconds".to_string(), 2.0),
            ("single_seconds".to_string(), 10.0),
        ]);
        let nlp = StageRecord {
            stage: "nlp".into(),
            status: StageStatus::Ok,
            message: None,
            wall_s: 12.0,
            cpu_s: 12.0,
            peak_heap_bytes: None,
            rss_hwm_bytes: None,
            counters,
            metrics,
        };
        let record = RunRecord {
            experiment: format!("{robot}_experiment"),
            config_id: "c0".into(),
            run_id: "r0".into(),
            seed: 0,
            params: BTreeMap::new(),
            git_rev: "rev".into(),
            stages: vec![nlp],
        };
        (dir, record)
    }

    #[test]
    fn the_papers_numbers_stand_only_beside_draco() {
        let root = tempfile::tempdir().unwrap();
        let draco = render(&[compared_run(root.path(), PAPER_ROBOT)]).unwrap();
        assert!(draco.contains("## Table 1: draco_one_leg_experiment"));
        assert!(draco.contains("7867.151"), "{draco}");
        let valkyrie = render(&[compared_run(root.path(), "valkyrie")]).unwrap();
        assert!(valkyrie.contains("the paper reports no times for this robot"));
        for paper_figure in ["7867.151", "14.133", "paper: CPU s"] {
            assert!(!valkyrie.contains(paper_figure), "{valkyrie}");
        }
        // The rows are ours all the same: the single NLP's time and cost, and the ratio 10 / 2.
        assert!(valkyrie.contains("| Single NLP | 10.000 |"), "{valkyrie}");
        assert!(valkyrie.contains("NLPs alone 5.000"), "{valkyrie}");
        // Both plans on the yardstick, the figures absent from the record as `-`.
        assert!(draco.contains("| staged | 1500.0000 | - |"), "{draco}");
        assert!(draco.contains("| single | 1166.2500 | - |"), "{draco}");
    }
}
