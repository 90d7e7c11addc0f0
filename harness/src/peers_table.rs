//! The peer comparison of `ctbench report` (issue 15): per problem (experiment and plan) one
//! row per solver of the `peers` stage, ctbench first, measured in the same run.
//!
//! Columns: setup seconds (CasADi's one-time expression and solver construction; `-` where
//! there is none to report apart), solve seconds (median over the stage's repeats, then median
//! [min, max] over seeds), iterations, seconds per iteration, cost (for Crocoddyl, ctbench's
//! eqs. 34-35 evaluated on its trajectory), the solver's own NLP violation (Crocoddyl: its
//! dynamics gaps), the independent check's largest hard residual (`check_max`: dynamics defect,
//! contact pose, CWC, limits, obstacle depth, and with a rest end the end speed and hold
//! residual), whether the solver converged and the check passed (`ok/runs`), the solve time
//! over ctbench's, the slowest solve (`worst s`), and the yardstick of issue 26
//! (`crate::yardstick_table`): every trajectory on one scale.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::numbers::stats;
use crate::records::RunRecord;

const SOLVERS: [&str; 4] = ["ctbench", "casadi", "csqp", "crocoddyl"];

fn spread(mut v: Vec<f64>, fmt: &dyn Fn(f64) -> String) -> String {
    v.retain(|x| x.is_finite());
    match stats(&mut v) {
        None => "-".into(),
        Some((median, lo, hi)) if lo == hi => fmt(median),
        Some((median, lo, hi)) => format!("{} [{}, {}]", fmt(median), fmt(lo), fmt(hi)),
    }
}

/// The Markdown table, or `None` when no run has a `peers` stage.
pub fn render(records: &[(PathBuf, RunRecord)]) -> Option<String> {
    // (experiment, plan) -> the peers stages of its runs.
    let mut groups: BTreeMap<(String, String), Vec<&crate::records::StageRecord>> = BTreeMap::new();
    for (_, run) in records {
        let Some(stage) = run.stages.iter().find(|s| s.stage == "peers") else {
            continue;
        };
        let plans: std::collections::BTreeSet<String> = stage
            .counters
            .keys()
            .filter_map(|k| k.strip_prefix("ctbench_"))
            .filter_map(|k| k.strip_suffix("_converged"))
            .filter(|k| !k.ends_with("_solver"))
            .map(str::to_string)
            .collect();
        for plan in plans {
            groups
                .entry((run.experiment.clone(), plan))
                .or_default()
                .push(stage);
        }
    }
    if groups.is_empty() {
        return None;
    }
    let (yard, yard_rule) = crate::yardstick_table::header();
    let mut out = format!(
        "\n### Peers: the same problems solved by other tools, in the same runs\n\n\
         | problem | solver | setup s | solve s | worst s | iterations | s / iteration | own cost | NLP violation | check max | ok/runs | solve / ctbench | {yard} |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|{yard_rule}|\n",
    );
    for ((experiment, plan), stages) in &groups {
        for solver in SOLVERS {
            let key = |k: &str| format!("{solver}_{plan}_{k}");
            let counter = |k: &str| -> Vec<f64> {
                stages
                    .iter()
                    .filter_map(|s| s.counters.get(&key(k)).copied())
                    .collect()
            };
            let metric = |k: &str| -> Vec<f64> {
                stages
                    .iter()
                    .filter_map(|s| s.metrics.get(&key(k)).copied())
                    .collect()
            };
            let converged = counter("converged");
            if converged.is_empty() {
                continue;
            }
            let ok = converged.iter().filter(|&&c| c == 1.0).count();
            let sci = |x: f64| format!("{x:.2e}");
            let secs = |x: f64| format!("{x:.4}");
            let _ = writeln!(
                out,
                "| {experiment} / {plan} | {solver} | {} | {} | {} | {} | {} | {} | {} | {} | {ok}/{} | {} | {} |",
                spread(metric("setup_seconds"), &secs),
                spread(metric("seconds"), &secs),
                spread(metric("worst_seconds"), &secs),
                spread(counter("iterations"), &|x| format!("{x:.0}")),
                spread(metric("per_iteration_seconds"), &|x| format!("{x:.5}")),
                spread(counter("cost"), &|x| format!("{x:.9}")),
                spread(counter("violation"), &sci),
                spread(counter("check_max"), &sci),
                converged.len(),
                if solver == "ctbench" {
                    "1".to_string()
                } else {
                    spread(metric("over_ctbench"), &|x| format!("{x:.2}"))
                },
                crate::yardstick_table::cells(&counter),
            );
        }
    }
    out.push_str(
        "\nSolve seconds: median over the stage's interleaved repeats (ctbench's includes its \
         problem setup and start check). CasADi's setup (expressions and solver, paid once per \
         problem) is apart. check max: the independent feasibility check \
         (`algorithms::trajopt::verify`) on each solver's trajectory. own cost: the solver's \
         own objective (Crocoddyl's and CSQP's: ctbench's eqs. 34-35 evaluated on their \
         trajectory); the yardstick columns (eq. 34 to goal ... joint-limit dist.) score every \
         trajectory alike (`algorithms::trajopt::yardstick`). crocoddyl: Box-FDDP; csqp: \
         mim-solvers' SolverCSQP; a peer that returned no trajectory counts as a failed run.\n",
    );
    Some(out)
}
