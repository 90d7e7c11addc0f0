//! Issue 14: validation before a run, exit codes, the output lock, I/O errors that name their
//! path, interrupts. Each finding of the issue has its test here, through the real binary.

use std::path::{Path, PathBuf};
use std::process::{Child, Output};
use std::time::{Duration, Instant};

mod common;
use common::{ctbench, run, stderr, write};
use fixtures::draco::Q_INIT;

/// A Draco experiment: `robot` and `rest` replace the robot name and the lines after it.
fn draco(robot: &str, rest: &str) -> String {
    format!(
        "experiment: checks
robot:
  name: {robot}
{rest}seeds: [0]
"
    )
}

/// Draco's `q_init` with joint `index` moved to `value`.
fn q_init_with(index: usize, value: f64) -> [f64; 6] {
    let mut q = Q_INIT;
    q[index] = value;
    q
}

/// The lines after the robot's name of a valid Draco dynamics experiment.
fn good_tail() -> String {
    use fixtures::draco::{yaml_contacts, yaml_q_init};
    yaml_q_init()
        + &yaml_contacts()
        + "output: {kind: frame_position, frame: body, axes: [x, z]}
stages:
  dynamics_benchmark:
    states: 10
"
}

/// Asserts that `o` failed with exit 2 and that its stderr has exactly these problem lines
/// (each `file:line:col: field: message`, by prefix), and that nothing was written to `out`.
fn assert_invalid(o: &Output, file: &Path, expected: &[(&str, &str)], out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let problems: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with(file.to_str().unwrap()))
        .collect();
    assert_eq!(problems.len(), expected.len(), "{err}");
    for ((at, words), line) in expected.iter().zip(&problems) {
        let prefix = format!("{}:{at}", file.display());
        assert!(line.starts_with(&prefix), "expected {prefix}: {line}");
        assert!(line.contains(words), "expected '{words}': {line}");
    }
    if expected.len() > 1 {
        assert!(
            err.contains(&format!(
                "error: {} problems; nothing was run",
                expected.len()
            )),
            "{err}"
        );
    } else {
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    assert!(!out.exists(), "{} was written", out.display());
}

/// The first finding: each of these said `ok (1 runs)`. Now every problem is reported, with
/// its line, column and field, by `validate` and by `run` (which writes nothing).
#[test]
fn validate_and_run_report_every_problem_with_its_location_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let bad = write(
        dir.path(),
        "bad.yaml",
        &draco(
            "draco_one_leg",
            "  q_init: [0.3, 0.3]
contacts:
  - frame: no_sole
    cone: planar
    friction: 0.4
    half_length: 0.1
output: {kind: frame_position, frame: no_body, axes: [x, z]}
goal: [.nan, 0.52]
stages:
  dynamics_benchmark:
    states: 10
    frames: [foot_sole, nowhere]
",
        ),
    );
    let expected = [
        ("4:3:", "robot.q_init: expected 6 values (nq"),
        (
            "6:5:",
            "contacts[0].frame: robot 'draco_one_leg' has no frame 'no_sole'",
        ),
        (
            "10:1:",
            "output.frame: robot 'draco_one_leg' has no frame 'no_body'",
        ),
        ("11:8:", "goal[0]: expected a finite number, found NaN"),
        (
            "15:25:",
            "stages.dynamics_benchmark.frames[1]: robot 'draco_one_leg' has no frame 'nowhere'",
        ),
    ];
    for command in ["validate", "run"] {
        let o = run(&[
            command,
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ][..if command == "run" { 4 } else { 2 }]);
        assert_invalid(&o, &bad, &expected, &out);
    }

    // An unknown robot, an unknown locked joint, values outside the joint limits, and a
    // problem set by a `vary` entry (located at the entry).
    let unknown = write(
        dir.path(),
        "unknown.yaml",
        &draco("no_such_robot", &good_tail()),
    );
    let o = run(&["validate", unknown.to_str().unwrap()]);
    assert_invalid(
        &o,
        &unknown,
        &[("3:3:", "robot.name: unknown robot 'no_such_robot'")],
        &out,
    );
    let locked = write(
        dir.path(),
        "locked.yaml",
        &draco(
            "valkyrie",
            "  locked: {elbow_of_nobody: 0.0, torsoYaw: 9.0}\n",
        ),
    );
    let o = run(&["validate", locked.to_str().unwrap()]);
    assert_invalid(
        &o,
        &locked,
        &[
            (
                "4:3:",
                "robot.locked.elbow_of_nobody: robot 'valkyrie' has no joint",
            ),
            ("4:3:", "robot.locked.torsoYaw: 9 is outside the limits"),
        ],
        &out,
    );
    let varied = write(
        dir.path(),
        "varied.yaml",
        &(draco("draco_one_leg", &good_tail())
            + &format!(
                "vary:\n  robot.q_init: [{:?}, {:?}]\n",
                Q_INIT,
                q_init_with(3, -3.0)
            )),
    );
    let o = run(&["validate", varied.to_str().unwrap()]);
    assert_invalid(
        &o,
        &varied,
        &[("16:3:", "vary.robot.q_init: robot.q_init[3]: -3 is outside the limits [-1.2, -0.2] of joint 'bodyPitch'")],
        &out,
    );
    // Several files: each valid one says ok, every problem of the others is listed.
    let good = write(
        dir.path(),
        "good.yaml",
        &draco("draco_one_leg", &good_tail()),
    );
    let o = run(&[
        "validate",
        good.to_str().unwrap(),
        unknown.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stdout).contains("good.yaml: ok (1 runs)"));
    assert!(stderr(&o).contains("unknown.yaml:3:3: robot.name"));
}

/// The last finding: a negative inertia diagonal loaded without a word.
#[test]
fn an_unphysical_urdf_inertia_is_an_invalid_file_naming_the_link() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = write(
        dir.path(),
        "arm.urdf",
        r#"<robot name="arm">
  <link name="base"/>
  <link name="upper"><inertial><mass value="1"/><inertia ixx="-5" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="0" velocity="3"/></joint>
</robot>"#,
    );
    let file = write(
        dir.path(),
        "arm.yaml",
        &draco(
            urdf.to_str().unwrap(),
            "stages:\n  dynamics_benchmark: {states: 10}\n",
        ),
    );
    let o = run(&["validate", file.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("arm.yaml:3:3: robot.name: cannot load the robot:")
            && err.contains("link 'upper': the inertia matrix is not positive semi-definite"),
        "{err}"
    );
    // A physical inertia loads; the zero effort limit is a warning, not an error.
    std::fs::write(
        &urdf,
        std::fs::read_to_string(&urdf)
            .unwrap()
            .replace("ixx=\"-5\"", "ixx=\"1\""),
    )
    .unwrap();
    let o = run(&["validate", file.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("warning: ")
            && err.contains(
                "arm.yaml:3:3: robot.name: robot 'arm': joint 'shoulder' has a zero effort limit"
            ),
        "{err}"
    );
}

/// A sweep whose runs end `unholdable` at the `balance` stage for `fatal` and go on for
/// `warn` (the paper's literal goal, which this model cannot hold).
fn half_failing(dir: &Path) -> PathBuf {
    write(
        dir,
        "half.yaml",
        &(draco("draco_one_leg", &good_tail())
            + "goal: [0.51, 0.52]\nvary:\n  stages.balance.unholdable_goal: [fatal, warn]\n"),
    )
}

/// The second finding: `run` exited 0 when every run failed.
#[test]
fn exit_codes_tell_success_failed_runs_and_invalid_input_apart() {
    let dir = tempfile::tempdir().unwrap();
    let file = half_failing(dir.path());
    let f = file.to_str().unwrap();
    let out = dir.path().join("out");
    let o = run(&["run", f, "--out", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("1 of 2 runs ended with a failed stage"),
        "{err}"
    );
    // Every record and the table are written before the exit.
    let records = harness::report::collect_records(std::slice::from_ref(&out)).unwrap();
    let statuses: Vec<&str> = records
        .iter()
        .map(|(_, r)| r.stages[1].status.as_str())
        .collect();
    assert_eq!(records.len(), 2);
    assert!(
        statuses.contains(&"unholdable") && statuses.contains(&"ok"),
        "{statuses:?}"
    );
    assert!(out.join("checks/stages.parquet").exists());
    // --allow-failures: exit 0 for the same sweep.
    let out2 = dir.path().join("out2");
    let o = run(&[
        "run",
        f,
        "--out",
        out2.to_str().unwrap(),
        "--allow-failures",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Only the passing configuration: 0.
    let o = run(&[
        "run",
        f,
        "--out",
        dir.path().join("out3").to_str().unwrap(),
        "--filter",
        "stages.balance.unholdable_goal=warn",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Usage errors and invalid files: 2, nothing written.
    for args in [
        vec!["run", f, "--seeds", "3..1"],
        vec!["run", f, "--shard", "3/2"],
        vec!["run", "/nonexistent.yaml"],
        vec![
            "run",
            f,
            "--filter",
            "stages.balance.unholdable_goal=neither",
        ],
        vec!["frobnicate"],
    ] {
        let out4 = dir.path().join("out4");
        let mut a = args.clone();
        a.extend(["--out", out4.to_str().unwrap()]);
        let o = run(if args[0] == "run" { &a } else { &args });
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!out4.exists(), "{args:?}");
    }
    // --help documents the codes.
    let help = String::from_utf8_lossy(&run(&["--help"]).stdout).into_owned();
    assert!(
        help.contains("Exit codes:") && help.contains("3  some run ended with a failed stage"),
        "{help}"
    );
}

/// The fourth finding: `pomdp solve /nonexistent.pomdp` printed its OS error twice.
#[test]
fn a_missing_pomdp_file_is_reported_once_with_its_path() {
    let o = run(&["pomdp", "solve", "/nonexistent.pomdp"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(err.contains("/nonexistent.pomdp"), "{err}");
}

/// Every I/O error names its path: an output directory that cannot be created.
#[test]
fn an_output_directory_that_cannot_be_created_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(
        dir.path(),
        "good.yaml",
        &draco("draco_one_leg", &good_tail()),
    );
    let blocker = write(dir.path(), "a_file", "");
    let out = blocker.join("out");
    let o = run(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&out.join("checks").display().to_string()),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// A sweep of four runs of about half a second each.
fn slow_sweep(dir: &Path) -> PathBuf {
    write(
        dir,
        "slow.yaml",
        &draco(
            "draco_one_leg",
            &good_tail().replace("states: 10", "states: 150000"),
        )
        .replace("seeds: [0]", "seeds: [0, 1, 2, 3]")
        .replace("experiment: checks", "experiment: slow"),
    )
}

fn wait_for(what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn spawn(args: &[&str]) -> Child {
    ctbench()
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// The third finding: two writers on one `--out` raced, and one died naming no path.
#[test]
fn a_second_writer_fails_at_once_naming_the_directory_and_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let file = slow_sweep(dir.path());
    let (f, out) = (file.to_str().unwrap(), dir.path().join("out"));
    let o = out.to_str().unwrap();
    let lock = out.join("slow/.ctbench.lock");
    let first = spawn(&["run", f, "--out", o]);
    wait_for("the lock", || {
        std::fs::read_to_string(&lock).is_ok_and(|t| t.contains("pid"))
    });
    let started = Instant::now();
    for args in [
        vec!["run", f, "--out", o],
        vec!["run", f, "--out", o, "--resume"],
        vec!["run", f, "--out", o, "--shard", "1/2"],
    ] {
        let second = run(&args);
        let err = stderr(&second);
        assert_eq!(second.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains(&format!(
                "{}: another ctbench run is writing",
                out.join("slow").display()
            )) && err.contains(&format!("held by pid {}", first.id())),
            "{err}"
        );
    }
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "the second writer waited"
    );
    let done = first.wait_with_output().unwrap();
    assert_eq!(
        done.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    // The winner wrote every run; the lock is free again and records no holder.
    assert_eq!(
        harness::report::collect_records(std::slice::from_ref(&out))
            .unwrap()
            .len(),
        4
    );
    assert_eq!(std::fs::read_to_string(&lock).unwrap(), "");
    let again = run(&["run", f, "--out", o, "--resume"]);
    assert_eq!(again.status.code(), Some(0), "{}", stderr(&again));
    // Shards of one sweep may write side by side.
    let sharded = dir.path().join("sharded");
    let s = sharded.to_str().unwrap();
    let one = spawn(&["run", f, "--out", s, "--shard", "1/2"]);
    let two = spawn(&["run", f, "--out", s, "--shard", "2/2"]);
    for child in [one, two] {
        let done = child.wait_with_output().unwrap();
        assert_eq!(
            done.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
    }
}

/// Complete run directories (not `.tmp-*`) and whether each holds its record.
fn complete_runs(runs: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(runs)
        .map(|it| {
            it.flatten()
                .map(|e| e.path())
                .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
                .collect()
        })
        .unwrap_or_default()
}

type Outcome = Vec<(String, String, Vec<(String, String)>)>;

/// The deterministic outcome of a sweep: run id, stage, status and counters.
fn outcome(out: &Path) -> Outcome {
    let mut v: Outcome = harness::report::collect_records(&[out.to_path_buf()])
        .unwrap()
        .into_iter()
        .flat_map(|(_, r)| {
            r.stages
                .into_iter()
                .map(|s| {
                    let counters = s
                        .counters
                        .iter()
                        .map(|(k, v)| (k.clone(), format!("{v:?}")))
                        .collect();
                    (
                        r.run_id.clone(),
                        format!("{}:{}", s.stage, s.status.as_str()),
                        counters,
                    )
                })
                .collect::<Vec<_>>()
        })
        .collect();
    v.sort();
    v
}

/// Finding 6 of the issue's list: SIGINT and SIGTERM finish the run in progress, write the
/// table of the finished runs, exit 128 + signal; `--resume` completes the sweep with the
/// counters of an uninterrupted one.
#[test]
fn sigint_and_sigterm_stop_cleanly_and_resume_matches_an_uninterrupted_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let file = slow_sweep(dir.path());
    let f = file.to_str().unwrap();
    let reference = dir.path().join("reference");
    assert_eq!(
        run(&["run", f, "--out", reference.to_str().unwrap()])
            .status
            .code(),
        Some(0)
    );
    let expected = outcome(&reference);
    for (signal, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        let out = dir.path().join(name);
        let o = out.to_str().unwrap();
        let runs = out.join("slow/runs");
        let child = spawn(&["run", f, "--out", o]);
        // Signal while the second run is in progress.
        wait_for("a complete run", || !complete_runs(&runs).is_empty());
        assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
        let done = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(128 + signal), "{name}: {err}");
        assert!(
            err.contains(&format!("interrupted by {name}")) && err.contains("--resume"),
            "{err}"
        );
        let complete = complete_runs(&runs);
        assert!(
            !complete.is_empty() && complete.len() < 4,
            "{name}: {} runs",
            complete.len()
        );
        // No half-written run outside .tmp-*: every run directory is whole.
        for d in &complete {
            for part in ["record.json", "resolved.yaml", "recording.mcap"] {
                assert!(d.join(part).exists(), "{}: no {part}", d.display());
            }
        }
        // The table of the finished runs (two stages each).
        let table = harness::table::read_parquet(&out.join("slow/stages.parquet")).unwrap();
        assert_eq!(table.height(), 2 * complete.len(), "{name}");
        let resumed = run(&["run", f, "--out", o, "--resume"]);
        assert_eq!(resumed.status.code(), Some(0), "{}", stderr(&resumed));
        assert!(
            stderr(&resumed).contains(&format!("{} of 4 runs already complete", complete.len()))
        );
        assert_eq!(outcome(&out), expected, "{name}");
    }
}

/// Issue 21: margins that leave no sole, or no torque, are found by `validate` before anything
/// runs, each naming its field.
#[test]
fn validate_finds_margins_that_leave_no_sole_and_out_of_range_margins() {
    let dir = tempfile::tempdir().unwrap();
    let nlp = |margins: &str| {
        draco(
            "draco_one_leg",
            &format!(
                "{}{}output: {{kind: frame_position, frame: body, axes: [x, z]}}
start: balanced
stages:
  nlp:
    plan: segment
    target_offset: [0.0, 0.03]
    trajopt:
      margins: {margins}
",
                fixtures::draco::yaml_q_init(),
                fixtures::draco::yaml_contacts()
            ),
        )
    };
    for (name, margins, words) in [
        (
            "sole",
            "{cop: 0.1}",
            "stages.nlp.trajopt.margins.cop: 0.1 m leaves no sole of contacts[0]",
        ),
        (
            "torque",
            "{torque_use: 1.5}",
            "margins.torque_use: must be in (0, 1], got 1.5",
        ),
        (
            "friction",
            "{friction_scale: 0.0}",
            "margins.friction_scale: must be in (0, 1], got 0",
        ),
        ("unknown", "{corner: 1.0}", "unknown field `corner`"),
    ] {
        let file = write(dir.path(), &format!("{name}.yaml"), &nlp(margins));
        let o = run(&["validate", file.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(words), "{name}: expected '{words}': {err}");
    }
}

/// Issue 25's two holes: a stage whose input stage is missing, and reachability settings out
/// of range, passed `validate` and failed in the middle of the run. Both are found now.
#[test]
fn validate_finds_a_missing_input_stage_and_reachability_settings_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let ci = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/ci");
    let pomdp = std::fs::read_to_string(ci.join("pomdp_draco.yaml")).unwrap();
    let start = pomdp.find("\n  srs:\n").expect("an srs stage");
    let end = pomdp[start + 1..]
        .find("\n  ellipsoid:")
        .expect("an ellipsoid stage")
        + start
        + 1;
    let no_srs = write(
        dir.path(),
        "no_srs.yaml",
        &format!("{}{}", &pomdp[..start], &pomdp[end..]),
    );
    let fig6 = std::fs::read_to_string(ci.join("draco_fig6.yaml")).unwrap();
    let zero_dt = write(
        dir.path(),
        "zero_dt.yaml",
        &fig6.replacen("    dt: 0.01\n", "    dt: 0.0\n", 1),
    );
    for (file, words) in [
        (
            &no_srs,
            "stages.ellipsoid: stages.ellipsoid needs the srs stage",
        ),
        (&no_srs, "stages.pomdp: stages.pomdp needs the srs stage"),
        (&zero_dt, "stages.reachability.dt"),
    ] {
        let o = run(&["validate", file.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(words), "expected '{words}': {err}");
    }
}

/// Issue 25: a stage's settings report every problem, not only the first (the SRS, waypoint
/// and PBVI settings used to stop at one).
/// The text of `experiments/ci/pomdp_draco.yaml` (SRS, POMDP and PBVI settings, two obstacles).
fn pomdp_ci_text() -> String {
    let ci = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/pomdp_draco.yaml"
    );
    std::fs::read_to_string(ci).unwrap()
}

#[test]
fn validate_reports_every_bad_setting_of_a_stage() {
    let dir = tempfile::tempdir().unwrap();
    let text = pomdp_ci_text();
    let bad_text = text
        .replace(
            "    eps: 1.0e-7\n    max_iterations: 100\n",
            "    eps: -1.0\n    max_iterations: 0\n",
        )
        .replace(
            "    eps_y: 0.019\n",
            "    eps_y: 0.0\n    discount: 2.0\n    pbvi: {max_beliefs: 0}\n",
        );
    assert_ne!(bad_text, text);
    let bad = write(dir.path(), "bad.yaml", &bad_text);
    let o = run(&["validate", bad.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let problems: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with(bad.to_str().unwrap()))
        .collect();
    let fields = [
        "stages.srs.eps:",
        "stages.srs.max_iterations:",
        "stages.pomdp.eps_y:",
        "stages.pomdp.discount:",
        "stages.pomdp.pbvi.max_beliefs:",
    ];
    assert_eq!(problems.len(), fields.len(), "{err}");
    for field in fields {
        assert!(problems.iter().any(|l| l.contains(field)), "{field}: {err}");
    }
}

/// Two obstacles with one name are rejected by `validate` (the Crocoddyl peers and the
/// recordings key obstacles by name), naming the second.
#[test]
fn validate_rejects_a_repeated_obstacle_name() {
    let dir = tempfile::tempdir().unwrap();
    let text = pomdp_ci_text();
    let bad_text = text.replace("    name: chair\n", "    name: table\n");
    assert_ne!(bad_text, text);
    let bad = write(dir.path(), "twice.yaml", &bad_text);
    let o = run(&["validate", bad.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("obstacles[1].name: 'table' names an earlier obstacle too"),
        "{err}"
    );
}
