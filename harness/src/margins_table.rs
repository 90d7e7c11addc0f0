//! The margins each plan achieved (issue 21), beside Table 1: the `nlp` stage's counters from
//! `algorithms::trajopt::verify` (the smallest CoP distance to a sole edge, the largest friction
//! ratio, the smallest normal force, the smallest distance to a joint limit, the largest torque
//! use, the largest wrench jump between consecutive wrenches, the stops before the goal), and
//! the one-line verdict of the MuJoCo replay when `ctbench verify` has added its stage.
//!
//! One row per run and plan (`segment`, `staged`, `single`), for every run whose `nlp` stage
//! recorded the margins.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::records::{RunRecord, StageStatus};

/// The plans of the `nlp` stage, in the order they are shown.
const PLANS: [&str; 3] = ["segment", "staged", "single"];

/// `(column, counter suffix, scale, digits)`.
const COLUMNS: [(&str, &str, f64, usize); 7] = [
    ("CoP to edge, min (mm)", "cop_edge_min", 1e3, 1),
    ("friction ratio, max", "friction_ratio_max", 1.0, 3),
    ("normal force, min (N)", "normal_force_min", 1.0, 1),
    (
        "to joint limit, min (rad)",
        "joint_limit_distance_min",
        1.0,
        3,
    ),
    ("torque use, max", "torque_use_max", 1.0, 3),
    ("wrench jump, max (N)", "wrench_jump_max", 1.0, 1),
    ("stops", "stops", 1.0, 0),
];

/// The markdown table, or `None` when no run recorded margins.
pub fn render(records: &[(PathBuf, RunRecord)]) -> Option<String> {
    let mut rows = String::new();
    for (_, r) in records {
        let Some(nlp) = r.stages.iter().find(|s| s.stage == "nlp") else {
            continue;
        };
        let verify = r.stages.iter().find(|s| s.stage == "verify");
        for plan in PLANS {
            if !nlp.counters.contains_key(&format!("{plan}_cop_edge_min")) {
                continue;
            }
            let _ = write!(rows, "| {} | {plan} |", r.run_id);
            for (_, suffix, scale, digits) in COLUMNS {
                match nlp.counters.get(&format!("{plan}_{suffix}")) {
                    Some(v) => {
                        let _ = write!(rows, " {:.*} |", digits, v * scale);
                    }
                    None => rows.push_str(" - |"),
                }
            }
            let _ = writeln!(
                rows,
                " {} | {} |",
                verdict(verify, plan),
                pd_baseline(verify, plan)
            );
        }
    }
    if rows.is_empty() {
        return None;
    }
    let mut out = String::from("\n### Plan margins (verify) and the MuJoCo replay\n\n");
    out.push_str("| run | plan |");
    for (name, ..) in COLUMNS {
        let _ = write!(out, " {name} |");
    }
    out.push_str(" replay goals | joint PD, nominal |\n|---|---|");
    out.push_str(&"---|".repeat(COLUMNS.len() + 2));
    out.push('\n');
    out.push_str(&rows);
    out.push_str(
        "\nMeasured on each plan with the true cones and limits (the NLP is posed with the \
         margins of `stages.nlp.trajopt.margins`). Replay goals: `ctbench verify` in MuJoCo \
         (no fall, slip and lift <= 1 mm, output error <= 1 cm at the knots and after a 0.5 s \
         hold) with the controllers it judges (by default the QP tracker), nominal and at +-10 % \
         mass and friction; the joint PD is the baseline, reported (scripts/replay_mujoco.py).\n",
    );
    Some(out)
}

/// The joint PD baseline's nominal replay of `plan`: stood or fell (and when).
fn pd_baseline(verify: Option<&crate::records::StageRecord>, plan: &str) -> String {
    let counter =
        |name: &str| verify.and_then(|v| v.counters.get(&format!("{plan}_tracking_{name}")));
    match (counter("fell"), counter("replayed_s")) {
        (Some(&1.0), Some(t)) => format!("fell at {t:.2} s"),
        (Some(_), _) => match counter("output_error_m") {
            Some(e) => format!("stood (output error {:.1} mm)", e * 1e3),
            None => "stood".into(),
        },
        _ => "-".into(),
    }
}

/// The replay's verdict for `plan`: met, missed, or not replayed.
fn verdict(verify: Option<&crate::records::StageRecord>, plan: &str) -> String {
    let Some(v) = verify else {
        return "not replayed (`ctbench verify <run dir>`)".into();
    };
    match v.counters.get(&format!("{plan}_goals_met")) {
        Some(&1.0) => "goals met".into(),
        Some(_) => "**goals missed**".into(),
        None if v.status != StageStatus::Ok => format!("verify {}", v.status.as_str()),
        None => "-".into(),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::records::StageRecord;

    fn stage(name: &str, counters: &[(&str, f64)]) -> StageRecord {
        StageRecord {
            stage: name.into(),
            status: StageStatus::Ok,
            message: None,
            wall_s: 0.0,
            cpu_s: 0.0,
            peak_heap_bytes: None,
            rss_hwm_bytes: None,
            counters: counters.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            metrics: BTreeMap::new(),
        }
    }

    fn record(stages: Vec<StageRecord>) -> (PathBuf, RunRecord) {
        let r = RunRecord {
            experiment: "e".into(),
            config_id: "c".into(),
            run_id: "c-s0".into(),
            seed: 0,
            params: BTreeMap::new(),
            git_rev: String::new(),
            stages,
        };
        (PathBuf::from("runs/c-s0"), r)
    }

    #[test]
    fn a_row_per_plan_with_its_margins_and_replay_verdicts() {
        let nlp = stage(
            "nlp",
            &[
                ("staged_cop_edge_min", 0.0366),
                ("staged_stops", 0.0),
                ("single_cop_edge_min", 0.0),
            ],
        );
        let table = render(&[record(vec![nlp.clone()])]).expect("a table");
        assert!(table.contains("| c-s0 | staged | 36.6 |"), "{table}");
        assert!(table.contains("| c-s0 | single | 0.0 |"), "{table}");
        assert!(table.contains("not replayed"), "{table}");
        let verify = stage(
            "verify",
            &[
                ("staged_goals_met", 1.0),
                ("single_goals_met", 0.0),
                ("staged_tracking_fell", 1.0),
                ("staged_tracking_replayed_s", 2.08),
                ("single_tracking_fell", 0.0),
                ("single_tracking_output_error_m", 0.0042),
            ],
        );
        let table = render(&[record(vec![nlp, verify])]).expect("a table");
        assert!(table.contains("| goals met | fell at 2.08 s |"), "{table}");
        assert!(
            table.contains("| **goals missed** | stood (output error 4.2 mm) |"),
            "{table}"
        );
        assert!(render(&[record(vec![stage("srs", &[])])]).is_none());
    }
}
