//! The harness driven through the real `ctbench` binary.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

use harness::records::RunRecord;
use harness::table::read_parquet;

mod common;
use common::{ctbench, run, write};

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A small Draco dynamics experiment with `states` states and an optional extra section.
fn experiment(name: &str, states: usize, seeds: &str, extra: &str) -> String {
    format!(
        "experiment: {name}
{}stages:
  dynamics_benchmark:
    states: {states}
seeds: {seeds}
{extra}",
        fixtures::draco::yaml_robot_and_contacts()
    )
}

/// `ctbench run FILE --out OUT` with `flags`.
fn run_experiment(file: &Path, out: &Path, flags: &[&str]) -> Output {
    let mut args = vec![
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    run(&args)
}

/// Run records below `out`, by run id.
fn records(out: &Path) -> BTreeMap<String, RunRecord> {
    harness::report::collect_records(&[out.to_path_buf()])
        .unwrap()
        .into_iter()
        .map(|(_, r)| (r.run_id.clone(), r))
        .collect()
}

/// A stage's deterministic outcome: (stage, status, counters).
type StageOutcome = (String, String, BTreeMap<String, f64>);

/// The deterministic part of the records: run id -> stages.
fn deterministic(records: &BTreeMap<String, RunRecord>) -> BTreeMap<String, Vec<StageOutcome>> {
    records
        .iter()
        .map(|(id, r)| {
            let stages = r
                .stages
                .iter()
                .map(|s| {
                    (
                        s.stage.clone(),
                        s.status.as_str().to_string(),
                        s.counters.clone(),
                    )
                })
                .collect();
            (id.clone(), stages)
        })
        .collect()
}

const MATRIX: &str = "vary:
  stages.dynamics_benchmark.states: [40, 80]
  stages.dynamics_benchmark.kernels: [[rnea], [crba, com_jacobian]]
";

#[test]
fn a_two_by_two_matrix_with_two_seeds_gives_eight_runs_and_their_rows() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(
        dir.path(),
        "m.yaml",
        &experiment("matrix", 10, "[0, 1]", MATRIX),
    );
    let out = dir.path().join("out");
    let o = run_experiment(&file, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let recs = records(&out);
    assert_eq!(recs.len(), 8);
    let configs: std::collections::BTreeSet<_> =
        recs.values().map(|r| r.config_id.clone()).collect();
    assert_eq!(configs.len(), 4);
    let frame = read_parquet(&out.join("matrix/stages.parquet")).unwrap();
    // Two stages per run: model and dynamics_benchmark.
    assert_eq!(frame.height(), 16);
    let names: Vec<String> = frame.columns().iter().map(|c| c.name.clone()).collect();
    for column in [
        "experiment",
        "config_id",
        "run_id",
        "seed",
        "stage",
        "status",
        "wall_s",
        "cpu_s",
        "peak_heap_bytes",
        "param.stages.dynamics_benchmark.states",
        "param.stages.dynamics_benchmark.kernels",
        "counter.states",
        "counter.rnea_checksum",
        "metric.crba_ns_per_call",
    ] {
        assert!(
            names.contains(&column.to_string()),
            "missing column {column} in {names:?}"
        );
    }
    // Each run's resolved configuration is saved and validates on its own.
    for r in recs.values() {
        let resolved = out
            .join("matrix/runs")
            .join(&r.run_id)
            .join("resolved.yaml");
        let o = run(&["validate", resolved.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(out
            .join("matrix/runs")
            .join(&r.run_id)
            .join("recording.mcap")
            .exists());
    }
    // The report lists every configuration with a total row.
    let o = run(&["report", out.to_str().unwrap(), "--format", "csv"]);
    assert!(o.status.success(), "{}", text(&o));
    let csv = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        csv.lines().filter(|l| l.contains(",total,")).count(),
        4,
        "{csv}"
    );
}

#[test]
fn broken_files_name_the_line_and_field_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = experiment("broken", 10, "[0]", "");
    let cases = [
        (
            "unknown.yaml",
            good.replace("    states: 10", "    states: 10\n    stats: 3"),
            "unknown.yaml:13:5",
            "stats",
        ),
        (
            "type.yaml",
            good.replace("states: 10", "states: many"),
            "type.yaml:12:5",
            "expected a positive integer",
        ),
        (
            "indent.yaml",
            good.replace(
                "  name: draco_one_leg",
                "  name: draco_one_leg\n   base: none",
            ),
            "indent.yaml:4",
            "",
        ),
        (
            "vary.yaml",
            experiment(
                "broken",
                10,
                "[0]",
                "vary:\n  stages.dynamics_benchmark.states: [10, -1]\n",
            ),
            "vary.yaml:15:3",
            "expected a positive integer",
        ),
        (
            "friction.yaml",
            good.replace("friction: 0.4", "friction: -1"),
            "friction.yaml:8:5",
            "contacts[0].friction",
        ),
    ];
    for (name, body, location, detail) in cases {
        let file = write(dir.path(), name, &body);
        let out = dir.path().join(format!("out-{name}"));
        for cmd in [
            vec!["validate", file.to_str().unwrap()],
            vec![
                "run",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        ] {
            let o = run(&cmd);
            let msg = text(&o);
            assert!(!o.status.success(), "{name}: {msg}");
            assert!(
                msg.contains(location),
                "{name}: expected '{location}' in: {msg}"
            );
            assert!(
                msg.contains(detail),
                "{name}: expected '{detail}' in: {msg}"
            );
            assert_eq!(msg.trim().lines().count(), 1, "{name}: one line: {msg}");
        }
        assert!(!out.exists(), "{name}: output written for an invalid file");
    }
}

#[test]
fn a_failed_stage_is_recorded_and_the_sweep_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    // The paper's literal goal cannot be held with this model: `fatal` ends the run at the
    // balance stage, `warn` goes on.
    let extra = "output: {kind: frame_position, frame: body, axes: [x, z]}
goal: [0.51, 0.52]
vary:
  stages.balance.unholdable_goal: [fatal, warn]
";
    let file = write(
        dir.path(),
        "f.yaml",
        &experiment("failing", 10, "[0]", extra),
    );
    let out = dir.path().join("out");
    let o = run_experiment(&file, &out, &["--allow-failures"]);
    assert!(o.status.success(), "{}", text(&o));
    let recs = records(&out);
    let statuses: Vec<&str> = recs.values().map(|r| r.stages[1].status.as_str()).collect();
    assert_eq!(statuses.len(), 2);
    assert!(
        statuses.contains(&"ok") && statuses.contains(&"unholdable"),
        "{statuses:?}"
    );
    let failed = recs
        .values()
        .find(|r| r.stages[1].status.as_str() == "unholdable")
        .unwrap();
    assert_eq!(failed.stages[2].status.as_str(), "skipped");
    assert!(failed.stages[1]
        .message
        .as_deref()
        .unwrap()
        .contains("(0.51, 0.52)"));
}

#[test]
fn a_killed_sweep_resumes_without_redoing_complete_runs() {
    let dir = tempfile::tempdir().unwrap();
    // Four runs of about half a second each.
    let file = write(
        dir.path(),
        "k.yaml",
        &experiment("killed", 150_000, "[0, 1, 2, 3]", ""),
    );
    let out = dir.path().join("out");
    let runs_dir = out.join("killed/runs");
    let mut child = ctbench()
        .args([
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .spawn()
        .unwrap();
    let start = Instant::now();
    let complete = |d: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(d)
            .map(|it| {
                it.flatten()
                    .map(|e| e.path())
                    .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                    .collect()
            })
            .unwrap_or_default()
    };
    while complete(&runs_dir).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no run completed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = complete(&runs_dir);
    assert!(
        !before.is_empty() && before.len() < 4,
        "killed after {} runs",
        before.len()
    );
    let stamps: Vec<_> = before
        .iter()
        .map(|d| {
            std::fs::metadata(d.join("record.json"))
                .unwrap()
                .modified()
                .unwrap()
        })
        .collect();
    // Without --resume the existing runs are an error, with it they are skipped.
    let o = run_experiment(&file, &out, &[]);
    assert!(
        !o.status.success() && text(&o).contains("--resume"),
        "{}",
        text(&o)
    );
    let o = run_experiment(&file, &out, &["--resume"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("{} of 4 runs already complete", before.len())),
        "{}",
        text(&o)
    );
    assert_eq!(complete(&runs_dir).len(), 4);
    for (d, stamp) in before.iter().zip(stamps) {
        assert_eq!(
            std::fs::metadata(d.join("record.json"))
                .unwrap()
                .modified()
                .unwrap(),
            stamp,
            "{} was redone",
            d.display()
        );
    }
    assert_eq!(
        read_parquet(&out.join("killed/stages.parquet"))
            .unwrap()
            .height(),
        8
    );
}

#[test]
fn shards_merge_into_the_unsharded_sweep_and_jobs_do_not_change_counters() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(
        dir.path(),
        "s.yaml",
        &experiment("sharded", 10, "[0, 1, 2]", MATRIX),
    );
    let f = file.to_str().unwrap();
    let whole = dir.path().join("whole");
    let sharded = dir.path().join("sharded");
    let parallel = dir.path().join("parallel");
    assert!(run(&["run", f, "--out", whole.to_str().unwrap()])
        .status
        .success());
    for shard in ["1/2", "2/2"] {
        let o = run(&[
            "run",
            f,
            "--out",
            sharded.to_str().unwrap(),
            "--shard",
            shard,
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    assert!(sharded.join("sharded/stages-shard-1-of-2.parquet").exists());
    let o = run(&["run", f, "--out", parallel.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let reference = deterministic(&records(&whole));
    assert_eq!(reference.len(), 12);
    assert_eq!(deterministic(&records(&sharded)), reference);
    assert_eq!(deterministic(&records(&parallel)), reference);
    // The report merges the shards' directories.
    let merged = run(&["report", sharded.to_str().unwrap(), "--format", "csv"]);
    let single = run(&["report", whole.to_str().unwrap(), "--format", "csv"]);
    let configs = |o: &Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.contains(",total,"))
            .map(|l| l.split(',').nth(1).unwrap().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(configs(&merged), configs(&single));
}

#[test]
fn bench_flags_a_deliberately_slowed_kernel() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    std::fs::create_dir(&suite).unwrap();
    write(&suite, "b.yaml", &experiment("benched", 20_000, "[0]", ""));
    let baselines = dir.path().join("baselines");
    let (s, b) = (suite.to_str().unwrap(), baselines.to_str().unwrap());
    let o = run(&["bench", "--suite", s, "--baselines", b, "--update-baseline"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(baselines.join("benched.json").exists());
    let o = run(&[
        "bench",
        "--suite",
        s,
        "--baselines",
        b,
        "--time-threshold",
        "2.5",
    ]);
    assert!(
        o.status.success(),
        "an unchanged kernel was flagged: {}",
        text(&o)
    );
    let o = ctbench()
        .args([
            "bench",
            "--suite",
            s,
            "--baselines",
            b,
            "--time-threshold",
            "2.5",
        ])
        .env("CTBENCH_INJECT_SLOWDOWN", "32")
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "a 32x slower kernel was not flagged: {}",
        text(&o)
    );
    assert!(text(&o).contains("REGRESSION"), "{}", text(&o));
}

#[test]
fn inspect_reports_bad_input_in_one_line() {
    for (args, expected) in [
        (vec!["inspect", "--robot", "no_such_robot"], "no_such_robot"),
        (
            vec!["inspect", "--robot", "valkyrie", "--q", "1,2"],
            "expected 34 values, got 2",
        ),
        (
            vec![
                "inspect",
                "--robot",
                "draco_one_leg",
                "--q=-1,2,3,4,5,6",
                "--frame",
                "nope",
            ],
            "no frame 'nope'",
        ),
    ] {
        let o = run(&args);
        assert!(!o.status.success());
        let msg = text(&o);
        assert!(
            msg.contains(expected) && msg.trim().lines().count() == 1,
            "{msg}"
        );
    }
    let o = run(&[
        "inspect",
        "--robot",
        "draco_one_leg",
        "--q=0.35,0.35,0,-0.95,2.2,-1.25",
        "--qd=-0.1,0,0,0.2,0,0",
        "--frame",
        "foot_sole",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "joints",
        "frames",
        "mass",
        "mass_matrix",
        "bias",
        "gravity",
        "com",
    ] {
        assert!(!v[key].is_null(), "missing {key}");
    }
    let sole = v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["name"] == "foot_sole")
        .unwrap();
    for key in ["position", "rotation", "jacobian", "jdot_qd"] {
        assert!(!sole[key].is_null(), "foot_sole lacks {key}");
    }
}

#[test]
fn pomdp_solve_matches_the_tiger_value_and_reports_parse_lines() {
    let data = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../algorithms/tests/data/pomdp"
    );
    let o = run(&["pomdp", "solve", &format!("{data}/tiger.pomdp"), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Tiger, discount 0.95, uniform start: 19.37 (the value the algorithms tests derive exactly).
    let value = v["initial_value"].as_f64().unwrap();
    assert!((value - 19.3714).abs() < 0.01 * 19.3714, "{value}");
    assert_eq!(v["first_action"], "listen");
    let o = run(&["pomdp", "solve", &format!("{data}/malformed_tiger.pomdp")]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("malformed_tiger.pomdp:25:"),
        "{}",
        text(&o)
    );
}

/// The CI Valkyrie reach (23-DoF reduced model, two rectangular feet, 3-D hand output, 26
/// actions): every stage succeeds, its start configuration stands flat on the floor with the
/// left palm at the paper's start, the staged plan reaches the goal through the waypoints with
/// the COM inside the support polygon, and Figs. 7-9 are drawn.
#[test]
fn valkyrie_reach_ci_plans_from_a_flat_footed_start_to_the_goal() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/valkyrie_reach.yaml"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(&["run", file, "--out", out.to_str().unwrap(), "--no-progress"]);
    assert!(o.status.success(), "{}", text(&o));
    let recs = records(&out);
    assert_eq!(recs.len(), 1);
    let rec = recs.values().next().unwrap();
    let run_dir = out.join("valkyrie_reach_ci/runs").join(&rec.run_id);
    for figure in ["fig7.png", "fig8.png", "fig9.png"] {
        assert!(run_dir.join(figure).is_file(), "{figure} missing");
    }
    let stage = |name: &str| rec.stages.iter().find(|s| s.stage == name).unwrap();
    for name in ["model", "srs", "ellipsoid", "pomdp", "nlp"] {
        let s = stage(name);
        assert_eq!(s.status.as_str(), "ok", "{name}: {:?}", s.message);
    }
    let c = |name: &str, key: &str| stage(name).counters[key];
    assert_eq!(c("model", "nv"), 23.0);
    assert_eq!(c("model", "contact_dim"), 12.0);
    // The six virtual base joints have no limits: three stand-ins each.
    assert_eq!(c("srs", "placeholder_limits"), 18.0);
    assert!(c("srs", "kept") > 0.0 && c("srs", "kept") <= c("srs", "samples"));
    let rejected: f64 = [
        "rejected_no_convergence",
        "rejected_projection_infeasible",
        "rejected_inequality",
        "rejected_eq14_infeasible",
        "rejected_numerical",
    ]
    .iter()
    .map(|k| c("srs", k))
    .sum();
    assert_eq!(c("srs", "kept") + rejected, c("srs", "samples"));
    assert_eq!(c("ellipsoid", "goal_inside"), 1.0);
    assert_eq!(c("pomdp", "actions"), 26.0);
    assert!(c("pomdp", "nodes") > 0.0);
    assert!(c("pomdp", "waypoints") >= 2.0);
    assert_eq!(c("pomdp", "max_waypoint_step"), 1.0);
    assert_eq!(c("pomdp", "obstacle_waypoints"), 0.0);
    // One staged segment per waypoint step, each verified; the hand ends at the goal, within
    // the 1 mm box (and the solver's constraint tolerance); the COM stays inside the soles' hull.
    assert_eq!(c("nlp", "staged_segments"), c("pomdp", "waypoints") - 1.0);
    assert_eq!(c("nlp", "staged_verified"), 1.0);
    assert!(c("nlp", "staged_goal_error") <= 1e-3 + 1e-8);
    assert!(c("nlp", "staged_com_margin") > 0.05);

    // The start: the full 34-joint configuration (locked joints put back), through `inspect`.
    let exp = harness::config::ExperimentFile::load(Path::new(file))
        .unwrap()
        .base;
    let o = run(&["inspect", "--robot", "valkyrie", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let model: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mut reduced = exp.robot.q_init.as_ref().unwrap().iter();
    let full: Vec<String> = model["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let name = j["name"].as_str().unwrap();
            let v = match exp.robot.locked.get(name) {
                Some(v) => *v,
                None => *reduced.next().unwrap(),
            };
            v.to_string()
        })
        .collect();
    assert_eq!(full.len(), 34);
    assert!(reduced.next().is_none());
    let q = format!("--q={}", full.join(","));
    let frames = ["leftSole", "rightSole", "leftPalm"];
    let mut args = vec!["inspect", "--robot", "valkyrie", &q, "--json"];
    for f in &frames {
        args.extend(["--frame", f]);
    }
    let o = run(&args);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let frame = |name: &str| {
        let f = v["frames"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["name"] == name)
            .unwrap();
        let p: Vec<f64> = serde_json::from_value(f["position"].clone()).unwrap();
        let r: Vec<Vec<f64>> = serde_json::from_value(f["rotation"].clone()).unwrap();
        (p, r)
    };
    for sole in ["leftSole", "rightSole"] {
        let (p, r) = frame(sole);
        assert!(p[2].abs() < 1e-8, "{sole} height {}", p[2]);
        // Level: the sole's z axis is the world's.
        assert!((r[2][2] - 1.0).abs() < 1e-8, "{sole} tilted: {r:?}");
    }
    let (palm, _) = frame("leftPalm");
    for (k, start) in [-0.0009, 0.3455, 1.3433].iter().enumerate() {
        assert!((palm[k] - start).abs() < 1e-8, "palm {palm:?}");
    }
    // The COM lies between the soles.
    let com: Vec<f64> = serde_json::from_value(v["com"].clone()).unwrap();
    let (l, _) = frame("leftSole");
    let (r, _) = frame("rightSole");
    assert!((com[0] - l[0]).abs() < 0.0675 && com[1] < l[1] && com[1] > r[1]);
}

#[test]
fn the_ci_segment_is_optimised_recorded_and_drawn() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/draco_segment.yaml"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(&["run", file, "--out", out.to_str().unwrap(), "--no-progress"]);
    assert!(o.status.success(), "{}", text(&o));
    let recs = records(&out);
    let rec = recs.values().next().unwrap();
    let nlp = rec.stages.iter().find(|s| s.stage == "nlp").unwrap();
    assert_eq!(nlp.status.as_str(), "ok", "{:?}", nlp.message);
    let c = |k: &str| nlp.counters[k];
    assert_eq!(c("segment_converged"), 1.0);
    assert_eq!(c("segment_verified"), 1.0);
    // It ends at rest (the default end), held by its final wrench.
    assert_eq!(c("segment_end_speed"), 0.0);
    assert!(c("segment_hold_residual") <= 1e-6);
    assert!(c("segment_defect_max") <= 1e-6 && c("segment_cone_max") <= 1e-6);
    assert_eq!(c("segment_knots"), 20.0);
    // The solver's tolerance (1e-8) is on its scaled rows; unscaled, above it: 9.6e-7 with the
    // segment's margins (2026-12-20), within verify's 1e-6 on the defects and the cone.
    assert!(c("segment_violation_max") <= 1e-6);
    // The terminal ball of 1 mm (its max-norm error is no larger).
    assert!(c("segment_final_output_error") <= 1e-3 + 1e-8);
    assert!(c("iterations") > 0.0);
    let run_dir = out.join("draco_segment_ci/runs").join(&rec.run_id);
    let table = read_parquet(&run_dir.join("trajectory.parquet")).unwrap();
    assert_eq!(table.height(), 21, "N + 1 knots");
    for column in [
        "t",
        "q.kneePitch",
        "qd.kneePitch",
        "u.kneePitch",
        "f.0",
        "y.1",
    ] {
        assert!(table.column(column).is_some(), "column {column}");
    }
    // The final knot has its holding torque and wrench.
    for column in ["u.kneePitch", "f.1"] {
        let values = table.column(column).unwrap().to_strings();
        assert!(values.iter().all(Option::is_some), "{column}");
    }
    let png = std::fs::read(run_dir.join("fig5cd.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let mcap = std::fs::read(run_dir.join("recording.mcap")).unwrap();
    let topics: Vec<String> = mcap::MessageStream::new(&mcap)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert_eq!(
        topics.iter().filter(|t| *t == "/nlp/joint_states").count(),
        21
    );
    assert_eq!(topics.iter().filter(|t| *t == "/nlp/wrenches").count(), 21);
    assert!(topics.iter().any(|t| t == "/nlp/output_path"));
    // Foxglove's robot: the URDF once, every link's transforms at every knot.
    assert_eq!(
        topics.iter().filter(|t| *t == "/nlp/transforms").count(),
        21
    );
    assert_eq!(
        topics.iter().filter(|t| *t == "/robot_description").count(),
        1
    );
}

#[test]
fn bad_nlp_settings_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/draco_segment.yaml"
    ))
    .unwrap();
    let cases = [
        (
            "offset.yaml",
            good.replace("target_offset: [0.0, 0.03]", "target_offset: [0.03]"),
            "stages.nlp.target_offset",
        ),
        (
            "plan.yaml",
            good.replace("plan: segment", "plan: staged")
                .replace("    target_offset: [0.0, 0.03]\n", ""),
            "stages.nlp.plan",
        ),
        (
            "target.yaml",
            good.replace("plan: segment", "plan: staged"),
            "stages.nlp.target_offset",
        ),
        ("knots.yaml", good.replace("knots: 20", "knots: 0"), "knots"),
        (
            "field.yaml",
            good.replace("dt: 0.01", "dt: 0.01\n      dtt: 0.02"),
            "dtt",
        ),
    ];
    for (name, body, detail) in cases {
        assert_ne!(body, good, "{name}: the replacement did not apply");
        let file = write(dir.path(), name, &body);
        let o = run(&["validate", file.to_str().unwrap()]);
        let msg = text(&o);
        assert!(!o.status.success(), "{name}: {msg}");
        assert!(
            msg.contains(detail),
            "{name}: expected '{detail}' in: {msg}"
        );
    }
}

/// The pipeline is one whole: the waypoints are planned from the `start` stage's state (here the
/// balanced start, not `q_init`), and a start that cannot be held ends the run before the SRS.
#[test]
fn the_planning_stages_share_the_checked_start_state() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/pomdp_draco.yaml"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(&["run", file, "--out", out.to_str().unwrap(), "--no-progress"]);
    assert!(o.status.success(), "{}", text(&o));
    let recs = records(&out);
    let rec = recs.values().next().unwrap();
    let start = rec.stages.iter().find(|s| s.stage == "start").unwrap();
    assert_eq!(start.status.as_str(), "ok", "{:?}", start.message);
    // The balanced start moved away from q_init.
    assert!(start.counters["start_q_offset"] > 1e-3);
    let pomdp: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            out.join("pomdp_draco_ci/runs")
                .join(&rec.run_id)
                .join("pomdp.json"),
        )
        .unwrap(),
    )
    .unwrap();
    for i in 0..2 {
        let planned = pomdp["start"][i].as_f64().unwrap();
        assert_eq!(planned, start.counters[&format!("start_y.{i}")], "axis {i}");
    }

    // `start: q_init` at the paper's q_init: the COM is 0.14 m ahead of the sole centre.
    let body = std::fs::read_to_string(file)
        .unwrap()
        .replace("start: balanced", "start: q_init");
    let at_q_init = write(dir.path(), "q_init.yaml", &body);
    let out2 = dir.path().join("out2");
    let o = run_experiment(&at_q_init, &out2, &["--no-progress"]);
    // An infeasible start is a failed run: exit 3.
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let rec = records(&out2).into_values().next().unwrap();
    let status: Vec<(&str, &str)> = rec
        .stages
        .iter()
        .map(|s| (s.stage.as_str(), s.status.as_str()))
        .collect();
    assert_eq!(
        status,
        [
            ("model", "ok"),
            ("start", "infeasible"),
            ("balance", "skipped"),
            ("srs", "skipped"),
            ("ellipsoid", "skipped"),
            ("pomdp", "skipped")
        ]
    );
    let message = rec.stages[1].message.as_deref().unwrap();
    assert!(
        message.contains("q_init") && message.contains("at rest"),
        "{message}"
    );
}

/// The paper's literal Draco scene stops at the `balance` check, before the SRS, with status
/// `unholdable` and the margin; no expensive stage runs.
#[test]
fn the_papers_literal_scene_stops_early_as_unholdable_with_its_margin() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/draco_paper_scene.yaml"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(&["run", file, "--out", out.to_str().unwrap(), "--no-progress"]);
    // A run that ends early is a failed run: exit 3, with its records written.
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        text(&o).contains("unholdable"),
        "the summary names the status: {}",
        text(&o)
    );
    let recs = records(&out);
    assert_eq!(recs.len(), 1);
    let rec = recs.values().next().unwrap();
    let names: Vec<&str> = rec.stages.iter().map(|s| s.stage.as_str()).collect();
    let at = names
        .iter()
        .position(|&n| n == "balance")
        .expect("a balance stage");
    let balance = &rec.stages[at];
    assert_eq!(
        balance.status.as_str(),
        "unholdable",
        "{:?}",
        balance.message
    );
    let message = balance.message.as_deref().unwrap();
    assert!(
        message.contains("(0.51, 0.52)") && message.contains("margin -0.1"),
        "{message}"
    );
    let c = &balance.counters;
    assert_eq!(c["goal_checked"], 1.0);
    assert_eq!(c["goal_holdable"], 0.0);
    assert_eq!(c["goal_certified_unholdable"], 1.0);
    assert!(c["goal_margin"] < -0.1, "{c:?}");
    assert!(c["goal_margin_upper_bound"] < -0.1, "{c:?}");
    // Everything expensive comes after the check, and none of it ran.
    for name in ["srs", "ellipsoid", "pomdp", "nlp"] {
        let i = names.iter().position(|&n| n == name).unwrap();
        assert!(i > at, "{name} runs before the check: {names:?}");
        let s = &rec.stages[i];
        assert_eq!(s.status.as_str(), "skipped", "{name}");
        assert!(s.counters.is_empty(), "{name}: {:?}", s.counters);
    }
    assert!(out
        .join("draco_paper_scene")
        .join("stages.parquet")
        .exists());
}

/// The peers stage (issue 15): bad settings name their field; an interpreter that cannot be
/// run is the stage's error with a one-line reason, after the nlp stage has run.
#[test]
fn bad_peers_settings_name_the_field_and_a_missing_python_is_a_stage_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/peers.yaml"
    ))
    .unwrap();
    let nlp_start = good.find("  nlp:\n").unwrap();
    let peers_start = good.find("  peers:\n").unwrap();
    let cases = [
        (
            "repeats.yaml",
            good.replace("repeats: 1", "repeats: 0"),
            "stages.peers.repeats",
        ),
        (
            "solver.yaml",
            good.replace("[casadi, csqp, crocoddyl]", "[casadi, acados]"),
            "acados",
        ),
        (
            "no_nlp.yaml",
            format!("{}{}", &good[..nlp_start], &good[peers_start..]),
            "stages.peers",
        ),
        (
            "zero_cap.yaml",
            good.replace(
                "timeout_s: 120",
                "timeout_s: 120\n    max_iterations:\n      csqp: 0",
            ),
            "csqp: expected 1..=10000",
        ),
        (
            "casadi_cap.yaml",
            good.replace(
                "timeout_s: 120",
                "timeout_s: 120\n    max_iterations:\n      casadi: 5",
            ),
            "casadi: this peer takes ctbench's nlp max_iterations",
        ),
        (
            "cap_of_an_absent_peer.yaml",
            good.replace("[casadi, csqp, crocoddyl]", "[casadi, csqp]")
                .replace(
                    "timeout_s: 120",
                    "timeout_s: 120\n    max_iterations:\n      crocoddyl: 5",
                ),
            "crocoddyl: not one of this file's solvers",
        ),
    ];
    for (name, body, detail) in cases {
        assert_ne!(body, good, "{name}: the replacement did not apply");
        let file = write(dir.path(), name, &body);
        let o = run(&["validate", file.to_str().unwrap()]);
        let msg = text(&o);
        assert!(!o.status.success(), "{name}: {msg}");
        assert!(
            msg.contains(detail),
            "{name}: expected '{detail}' in: {msg}"
        );
    }
    let body = good.replace(
        "    repeats: 1\n",
        "    repeats: 1\n    python: /nonexistent/python\n",
    );
    let file = write(dir.path(), "python.yaml", &body);
    let out = dir.path().join("out");
    let o = run_experiment(&file, &out, &["--no-progress"]);
    // A failed stage: every record is written, and the exit code says so (3).
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let record = records(&out).into_values().next().unwrap();
    let nlp = record.stages.iter().find(|s| s.stage == "nlp").unwrap();
    assert_eq!(nlp.counters["segment_converged"], 1.0);
    let peers = record.stages.iter().find(|s| s.stage == "peers").unwrap();
    assert_eq!(peers.status.as_str(), "error");
    let msg = peers.message.as_deref().unwrap();
    assert!(
        msg.contains("/nonexistent/python") && !msg.contains('\n'),
        "{msg}"
    );
    // A peer of the Crocoddyl family whose process ends without a result (here an interpreter
    // that exits 1 at once) is a failed row, stated, and the stage goes on (issue 26).
    let body = good.replace("[casadi, csqp, crocoddyl]", "[csqp]").replace(
        "    repeats: 1\n",
        "    repeats: 1\n    crocoddyl_python: /bin/false\n",
    );
    let file = write(dir.path(), "crashed.yaml", &body);
    let out = dir.path().join("crashed");
    let o = run_experiment(&file, &out, &["--no-progress"]);
    assert!(o.status.success(), "{}", text(&o));
    let record = records(&out).into_values().next().unwrap();
    let peers = record.stages.iter().find(|s| s.stage == "peers").unwrap();
    assert_eq!(peers.status.as_str(), "ok");
    assert_eq!(peers.counters["csqp_segment_failed"], 1.0);
    assert_eq!(peers.counters["csqp_segment_converged"], 0.0);
    assert_eq!(peers.counters["ctbench_segment_converged"], 1.0);
    let msg = peers.message.as_deref().unwrap();
    assert!(
        msg.contains("csqp/segment: crocoddyl_csqp.py ended with"),
        "{msg}"
    );
}

/// A stand-in for the Crocoddyl peers' interpreter (issue 26): called as `python SCRIPT PROBLEM
/// --plan staged --out OUT`, it returns ctbench's initial guess of each staged segment (its
/// kept knots `0..=m`) as the segment's trajectory, the first segment converged and every
/// other not, as a Crocoddyl chain that went on past unconverged segments.
const FAKE_STAGED_PEER: &str = r#"#!/usr/bin/env python3
import json, sys
problem, out = sys.argv[2], sys.argv[sys.argv.index("--out") + 1]
p = json.load(open(problem))
nv, nu = len(p["robot"]["joints"]), len(p["robot"]["actuated"])
nc = sum(3 if c["cone"] == "planar" else 6 for c in p["contacts"])
stride = 2 * nv + nu + nc
plan = next(q for q in p["problems"] if q["plan"] == "staged")
segments = []
for i, s in enumerate(plan["segments"]):
    m = s["window"]["knot"] if s["window"] else s["settings"]["knots"]
    g = s["guess"]
    at = lambda k, a, n: g[k * stride + a:k * stride + a + n]
    knots = {"q": [at(k, 0, nv) for k in range(m + 1)], "qd": [at(k, nv, nv) for k in range(m + 1)],
             "u": [at(k, 2 * nv, nu) for k in range(m)], "f": [at(k, 2 * nv + nu, nc) for k in range(m)]}
    segments.append({"status": "converged" if i == 0 else "capped", "converged": i == 0, "iterations": 3,
                     "cost": 1.0, "constraint_violation": 0.0, "solve_seconds": [0.01], "knots": knots})
json.dump({"status": "fake", "converged": False, "iterations": 3 * len(segments), "cost": 1.0,
           "constraint_violation": 0.0, "solve_seconds": [0.01], "dt": plan["settings"]["dt"],
           "segments": segments}, open(out, "w"))
"#;

/// A Crocoddyl peer's staged chain with unconverged segments (issue 26) is a row with its
/// segment counts, never counted as converged, and named in the stage's message; ctbench's
/// own staged row is unchanged and converged.
#[test]
fn a_staged_peer_chain_with_unconverged_segments_is_counted_not_converged() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let fake = write(dir.path(), "fake_python", FAKE_STAGED_PEER);
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/peers_staged.yaml"
    ))
    .unwrap();
    let body = good
        .replace("[casadi, csqp, crocoddyl]", "[csqp]")
        .replace("      csqp: 5\n      crocoddyl: 20\n", "      csqp: 5\n")
        .replace(
            "    repeats: 1\n",
            &format!("    repeats: 1\n    crocoddyl_python: {}\n", fake.display()),
        );
    assert!(body.contains("[csqp]") && body.contains("crocoddyl_python"));
    let file = write(dir.path(), "staged.yaml", &body);
    let out = dir.path().join("out");
    let o = run_experiment(&file, &out, &["--no-progress", "--no-verify"]);
    assert!(o.status.success(), "{}", text(&o));
    let record = records(&out).into_values().next().unwrap();
    let peers = record.stages.iter().find(|s| s.stage == "peers").unwrap();
    assert_eq!(peers.status.as_str(), "ok");
    let c = &peers.counters;
    let segments = c["ctbench_staged_segments"];
    assert!(segments > 1.0, "{c:?}");
    assert_eq!(c["ctbench_staged_converged_segments"], segments);
    assert_eq!(c["ctbench_staged_converged"], 1.0);
    assert_eq!(c["csqp_staged_segments"], segments);
    assert_eq!(c["csqp_staged_converged_segments"], 1.0);
    assert_eq!(c["csqp_staged_solver_converged"], 0.0);
    assert_eq!(c["csqp_staged_converged"], 0.0);
    assert_eq!(c["csqp_staged_iterations"], 3.0 * segments);
    let msg = peers.message.as_deref().unwrap();
    assert!(
        msg.contains(&format!(
            "csqp/staged: 1 of {segments} segments converged; the chain went on"
        )),
        "{msg}"
    );
}
