//! The benchmark history (`bench --record`), regression attribution and the HTML report
//! (issue 16): the library directly, and `ctbench bench` end to end.

use std::collections::BTreeMap;
use std::path::Path;

use harness::history::{self, Entry, Kind, Revision};
use harness::html::{escape, markdown_to_html, render, HtmlOptions};
use harness::records::{RunRecord, StageRecord, StageStatus};
use harness::table::{read_parquet, write_columns, Column, Values};

fn revision(rev: &str, date: &str, machine: &str) -> Revision {
    Revision {
        git_rev: rev.into(),
        commit_date: date.into(),
        machine: machine.into(),
        cpu_model: "Test CPU".into(),
        cores: 2,
        memory_bytes: 1 << 30,
        os: "Test OS".into(),
        toolchain: "rustc 1.0.0".into(),
        recorded_unix_s: 0,
    }
}

fn entry(experiment: &str, metric: &str, kind: Kind, value: f64, regressed: bool) -> Entry {
    Entry {
        experiment: experiment.into(),
        run: "abc-s0".into(),
        stage: "dynamics_benchmark".into(),
        metric: metric.into(),
        kind,
        value,
        noise: if kind == Kind::NormalizedCpu {
            0.05
        } else {
            0.0
        },
        baseline: Some(1.0),
        threshold: (kind == Kind::NormalizedCpu).then_some(1.5),
        regressed,
        valgrind: None,
    }
}

fn two_entries(v: f64) -> Vec<Entry> {
    vec![
        entry("e", "cpu_s", Kind::NormalizedCpu, v, false),
        entry("e", "iterations", Kind::Counter, 7.0, false),
    ]
}

#[test]
fn append_adds_revisions_and_replaces_the_same_revision_and_machine() {
    let dir = tempfile::tempdir().unwrap();
    let a = history::append(
        dir.path(),
        &revision("r1", "2026-01-01T00:00:00+00:00", "m1"),
        &two_entries(1.0),
    )
    .unwrap();
    assert_eq!((a.rows, a.replaced, a.total), (2, 0, 2));
    // The same revision on another machine: kept beside.
    let a = history::append(
        dir.path(),
        &revision("r1", "2026-01-01T00:00:00+00:00", "m2"),
        &two_entries(1.1),
    )
    .unwrap();
    assert_eq!((a.replaced, a.total), (0, 4));
    // Another revision.
    let a = history::append(
        dir.path(),
        &revision("r2", "2026-01-02T00:00:00+00:00", "m1"),
        &two_entries(1.2),
    )
    .unwrap();
    assert_eq!((a.replaced, a.total), (0, 6));
    // r1 on m1 again, with a new value: replaces its two rows, never duplicates.
    let a = history::append(
        dir.path(),
        &revision("r1", "2026-01-01T00:00:00+00:00", "m1"),
        &two_entries(3.0),
    )
    .unwrap();
    assert_eq!((a.replaced, a.total), (2, 6));
    let rows = history::read(dir.path()).unwrap();
    assert_eq!(rows.len(), 6);
    let r1m1: Vec<_> = rows
        .iter()
        .filter(|r| r.git_rev == "r1" && r.machine == "m1" && r.kind == "normalized_cpu")
        .collect();
    assert_eq!(r1m1.len(), 1);
    assert_eq!(r1m1[0].value, 3.0);
    assert_eq!(r1m1[0].benchmark, "e/abc-s0/dynamics_benchmark/cpu_s");
    assert_eq!(r1m1[0].threshold, Some(1.5));
    // Ordered by commit date.
    let revs: Vec<String> = history::revisions(&rows).into_iter().map(|r| r.0).collect();
    assert_eq!(revs, ["r1", "r2"]);
}

#[test]
fn schema_evolution_older_and_newer_files_append_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(history::FILE);
    // An "older" history: fewer columns than this version writes (no threshold, noise,
    // valgrind, machine details), integers where we write floats, and a column that this
    // version does not know (as a newer version would have added).
    let n = 3;
    let col = |name: &str, v: Vec<&str>| {
        Column::new(name, v.into_iter().map(String::from).collect::<Vec<_>>())
    };
    write_columns(
        vec![
            col(
                "benchmark",
                vec!["old/r/s/cpu_s", "old/r/s/cpu_s", "old/r/s/count"],
            ),
            col("kind", vec!["normalized_cpu", "normalized_cpu", "counter"]),
            Column::new("value", vec![1i64, 2, 5]),
            col("git_rev", vec!["o1", "o2", "o2"]),
            col(
                "commit_date",
                vec![
                    "2025-01-01T00:00:00Z",
                    "2025-01-02T00:00:00Z",
                    "2025-01-02T00:00:00Z",
                ],
            ),
            col("machine", vec!["m1"; n]),
            col("future_column", vec!["x", "y", "z"]),
        ],
        &path,
    )
    .unwrap();
    // A new counter appears in the new revision (a new benchmark: new rows).
    let mut entries = two_entries(1.0);
    entries.push(entry("e", "brand_new_counter", Kind::Counter, 42.0, false));
    let a = history::append(
        dir.path(),
        &revision("n1", "2026-01-01T00:00:00+00:00", "m1"),
        &entries,
    )
    .unwrap();
    assert_eq!((a.replaced, a.total), (0, 6));
    let df = read_parquet(&path).unwrap();
    assert_eq!(df.height(), 6);
    // No column lost: the unknown one kept (null in the new rows), the new ones null in the old.
    let Some(Values::Str(future)) = df.column("future_column") else {
        panic!("no string column future_column")
    };
    assert_eq!(future[0].as_deref(), Some("x"));
    assert_eq!(future[5], None);
    let valgrind = df.column("valgrind").unwrap().to_strings();
    assert!(valgrind.iter().all(Option::is_none));
    let Some(Values::F64(threshold)) = df.column("threshold") else {
        panic!("no float column threshold")
    };
    assert_eq!(threshold[0], None);
    assert_eq!(threshold[3], Some(1.5));
    // The old integer values and the new floats: float64 holds both.
    assert!(matches!(df.column("value"), Some(Values::F64(_))));
    let rows = history::read(dir.path()).unwrap();
    assert_eq!(rows.len(), 6);
    assert!(rows.iter().any(
        |r| r.benchmark == "e/abc-s0/dynamics_benchmark/brand_new_counter" && r.value == 42.0
    ));
    assert!(rows
        .iter()
        .any(|r| r.benchmark == "old/r/s/count" && r.value == 5.0 && r.noise == 0.0));
    // Appending once more onto the merged (mixed) file still works and replaces.
    let a = history::append(
        dir.path(),
        &revision("n1", "2026-01-01T00:00:00+00:00", "m1"),
        &entries,
    )
    .unwrap();
    assert_eq!((a.replaced, a.total), (3, 6));
}

#[test]
fn instruction_counts_become_instruction_rows() {
    let dir = tempfile::tempdir().unwrap();
    let current = dir.path().join("current.json");
    let baseline = dir.path().join("instructions.json");
    std::fs::write(
        &current,
        r#"{"rustc": "rustc 1.90.0", "valgrind": "valgrind-3.19.0",
            "kernels": {"rnea/draco": {"instructions": 12345, "extra": 1},
                        "qp/gi_12": {"instructions": 999}}}"#,
    )
    .unwrap();
    std::fs::write(
        &baseline,
        r#"{"rustc": "rustc 1.90.0", "valgrind": "valgrind-3.19.0", "kernels": {"rnea/draco": {"instructions": 12000}}}"#,
    )
    .unwrap();
    let entries = history::instruction_entries(&current, Some(&baseline)).unwrap();
    assert_eq!(entries.len(), 2);
    let rnea = entries.iter().find(|e| e.metric == "rnea/draco").unwrap();
    assert_eq!(rnea.kind, Kind::Instructions);
    assert_eq!(rnea.value, 12345.0);
    assert_eq!(rnea.baseline, Some(12000.0));
    assert_eq!(rnea.benchmark(), "instructions/-/-/rnea/draco");
    assert_eq!(rnea.valgrind.as_deref(), Some("valgrind-3.19.0"));
    let qp = entries.iter().find(|e| e.metric == "qp/gi_12").unwrap();
    assert_eq!(qp.baseline, None);
    history::append(
        dir.path(),
        &revision("r", "2026-01-01T00:00:00Z", "m"),
        &entries,
    )
    .unwrap();
    let rows = history::read(dir.path()).unwrap();
    assert!(rows.iter().all(|r| r.kind == "instructions"));
    // A file of the wrong shape is rejected, naming it.
    std::fs::write(&current, r#"{"kernels": {"x": {"count": 1}}}"#).unwrap();
    let e = history::instruction_entries(&current, None).unwrap_err();
    assert!(format!("{e:#}").contains("current.json"), "{e:#}");
}

/// A history of `n` revisions of two benchmarks, the timing regressed from `regress_at` on.
fn synthetic(dir: &Path, n: usize, regress_at: usize, name: &str) {
    for i in 0..n {
        let date = format!("2026-03-{:02}T{:02}:00:00+00:00", 1 + i / 24, i % 24);
        let slow = i >= regress_at;
        // Deterministic noise of +-3 %.
        let v = 1.0 + 0.03 * ((i * 7919 % 13) as f64 / 6.0 - 1.0) + if slow { 0.9 } else { 0.0 };
        let entries = vec![
            entry(name, "cpu_s", Kind::NormalizedCpu, v, slow),
            entry("e", "iterations", Kind::Counter, 7.0, false),
        ];
        history::append(dir, &revision(&format!("rev{i:03}"), &date, "m1"), &entries).unwrap();
    }
}

#[test]
fn attribution_names_the_change_its_noise_and_the_last_good_revision() {
    let dir = tempfile::tempdir().unwrap();
    synthetic(dir.path(), 30, 25, "e");
    let rows = history::read(dir.path()).unwrap();
    let a = history::attribute(
        &rows,
        "e/abc-s0/dynamics_benchmark/cpu_s",
        Kind::NormalizedCpu,
        "rev029",
        "m1",
        1.9,
        1.0,
        0.01,
    );
    assert!((a.change - 0.9).abs() < 1e-12);
    // The last unflagged revision before the regression, not a flagged one after it.
    assert_eq!(a.last_good.as_ref().map(|g| g.0.as_str()), Some("rev024"));
    // sigma: the history's relative spread (about 3-6 %), larger than the run's 1 %.
    let sigma = a.uncertainty / (1.9 * std::f64::consts::SQRT_2);
    assert!(sigma > 0.02 && sigma < 0.07, "{sigma}");
    assert!(
        a.describe().contains("last good revision rev024"),
        "{}",
        a.describe()
    );
    // Without history: the run's own noise.
    let a = history::attribute(
        &[],
        "e/x/y/cpu_s",
        Kind::NormalizedCpu,
        "r",
        "m",
        2.0,
        1.0,
        0.01,
    );
    assert!((a.uncertainty - 2.0 * std::f64::consts::SQRT_2 * 0.01).abs() < 1e-12);
    assert!(a.last_good.is_none());
    assert!(a.describe().contains("no good revision"));
}

#[test]
fn html_has_a_plot_per_benchmark_marks_regressions_and_escapes_text() {
    let dir = tempfile::tempdir().unwrap();
    let hist = dir.path().join("history");
    let nasty = "x<script>alert(1)</script>&\"'";
    synthetic(&hist, 40, 33, nasty);
    // A run directory with a record and a figure.
    let run_dir = dir.path().join("out/exp/runs/cfg-s0");
    std::fs::create_dir_all(&run_dir).unwrap();
    let record = RunRecord {
        experiment: "exp<b>".into(),
        config_id: "cfg".into(),
        run_id: "cfg-s0".into(),
        seed: 0,
        params: BTreeMap::new(),
        git_rev: "r".into(),
        stages: vec![
            StageRecord {
                stage: "model".into(),
                status: StageStatus::Ok,
                message: None,
                wall_s: 0.5,
                cpu_s: 0.25,
                peak_heap_bytes: Some(1 << 20),
                rss_hwm_bytes: None,
                counters: BTreeMap::new(),
                metrics: BTreeMap::new(),
            },
            StageRecord {
                stage: "nlp".into(),
                status: StageStatus::Ok,
                message: None,
                wall_s: 2.0,
                cpu_s: 3.0,
                peak_heap_bytes: None,
                rss_hwm_bytes: None,
                counters: [
                    ("staged_segments", 4.0),
                    ("single_segments", 1.0),
                    ("staged_cost", 9.5),
                    ("staged_converged", 1.0),
                ]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
                metrics: [("staged_seconds", 1.2), ("single_seconds", 0.75)]
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v))
                    .collect(),
            },
        ],
    };
    std::fs::write(
        run_dir.join("record.json"),
        serde_json::to_string(&record).unwrap(),
    )
    .unwrap();
    std::fs::write(run_dir.join("fig4.png"), b"\x89PNG not really").unwrap();
    // Table 1 quotes the paper beside the paper's robot only (harness::table1).
    std::fs::write(
        run_dir.join("resolved.yaml"),
        "experiment: exp\nrobot:\n  name: draco_one_leg\n",
    )
    .unwrap();
    let page = render(&HtmlOptions {
        dirs: vec![dir.path().join("out")],
        history: Some(hist.clone()),
        repo_url: None,
    })
    .unwrap();
    // Every benchmark has its plot element.
    let benches: Vec<&str> = page.split("<div class=\"bench").skip(1).collect();
    assert_eq!(benches.len(), 2);
    for b in &benches {
        let body = &b[..b.find("</div>").unwrap()];
        assert!(body.contains("<svg class=\"plot\""), "{body}");
        assert!(body.contains("class=\"series\""), "{body}");
    }
    assert!(page.contains("data-benchmarks=\"2\" data-revisions=\"40\""));
    // The planted regression: marked at each of its 7 revisions, linked to their anchors,
    // which exist; the counter is not marked.
    assert_eq!(page.matches("<circle class=\"regression\"").count(), 7);
    assert!(
        page.contains("<a href=\"#rev-rev033\"><circle class=\"regression\" data-rev=\"rev033\"")
    );
    assert!(page.contains("<tr id=\"rev-rev033\">"));
    assert!(!page.contains("data-rev=\"rev032\""));
    assert!(page.contains("class=\"bench regressed\""));
    // The noise band, baseline and threshold are drawn.
    for class in ["band", "baseline", "threshold"] {
        assert!(page.contains(&format!("class=\"{class}\"")), "{class}");
    }
    // Escaped everywhere: the benchmark name, the experiment name; no script at all.
    assert!(!page.contains("<script"), "unescaped text");
    assert!(!page.contains("<b>"));
    assert!(page.contains("x&lt;script&gt;alert(1)&lt;/script&gt;&amp;&quot;&#39;"));
    assert!(page.contains("exp&lt;b&gt;"));
    // The run tables, with Table 1 (the runs compared staged and single plans) from the
    // Markdown report's data: its per-segment time 1.2 / 4.
    assert!(
        page.contains("<h3>Table 1: exp&lt;b&gt; (config cfg, 1 seed)</h3>"),
        "no Table 1"
    );
    assert!(
        page.contains("<td>0.300 (average)</td>"),
        "no staged per-segment time"
    );
    assert!(page.contains("<td><strong>total</strong></td>"));
    // The figure, embedded.
    assert!(page.contains("src=\"data:image/png;base64,iVBORyBub3QgcmVhbGx5\""));
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "a network reference"
    );
    // With a repository URL the markers link to its commits.
    let page = render(&HtmlOptions {
        dirs: vec![],
        history: Some(hist),
        repo_url: Some("https://example.org/a/b/".into()),
    })
    .unwrap();
    assert!(page.contains(
        "<a href=\"https://example.org/a/b/commit/rev039\"><circle class=\"regression\""
    ));
}

#[test]
fn commit_dates_order_by_instant_whatever_their_offset() {
    assert_eq!(history::unix_seconds("1970-01-01T00:00:00Z"), Some(0));
    assert_eq!(
        history::unix_seconds("2026-12-16T12:40:43+00:00"),
        Some(1797424843)
    );
    assert_eq!(
        history::unix_seconds("2026-12-16T13:40:43+01:00"),
        Some(1797424843)
    );
    assert_eq!(
        history::unix_seconds("2000-02-29T23:59:59.5-05:30"),
        Some(951888599)
    );
    assert_eq!(history::unix_seconds("yesterday"), None);
    let dir = tempfile::tempdir().unwrap();
    // b is committed 30 minutes after a, but its local date string sorts first.
    for (rev, date) in [
        ("a", "2026-01-01T10:00:00+00:00"),
        ("b", "2026-01-01T08:30:00-02:00"),
        ("c", ""),
    ] {
        history::append(dir.path(), &revision(rev, date, "m"), &two_entries(1.0)).unwrap();
    }
    let order: Vec<String> = history::revisions(&history::read(dir.path()).unwrap())
        .into_iter()
        .map(|r| r.0)
        .collect();
    assert_eq!(order, ["a", "b", "c"]);
}

#[test]
fn markdown_conversion_keeps_tables_and_escapes() {
    let html = markdown_to_html(
        "\n## T <1>\n\n| a | b \\| c |\n|---|---|\n| **x** | `y<z` |\n\nsome & text\n",
    );
    assert!(html.contains("<h3>T &lt;1&gt;</h3>"));
    assert!(html.contains("<tr><th>a</th><th>b | c</th></tr>"));
    assert!(html.contains("<tr><td><strong>x</strong></td><td><code>y&lt;z</code></td></tr>"));
    assert!(!html.contains("---"));
    assert!(html.contains("<p>some &amp; text</p>"));
    assert_eq!(
        escape("<a href='x'>&</a>"),
        "&lt;a href=&#39;x&#39;&gt;&amp;&lt;/a&gt;"
    );
}

mod common;
use common::ctbench;

#[test]
fn bench_records_replaces_and_attributes_a_slowed_kernel() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    std::fs::create_dir(&suite).unwrap();
    std::fs::write(
        suite.join("b.yaml"),
        format!(
            "experiment: hist
{}stages:
  dynamics_benchmark: {{states: 20000}}
seeds: [0]
",
            fixtures::draco::yaml_robot_and_contacts()
        ),
    )
    .unwrap();
    let (baselines, hist) = (dir.path().join("baselines"), dir.path().join("history"));
    let instructions = dir.path().join("current.json");
    std::fs::write(
        &instructions,
        r#"{"rustc": "r", "valgrind": "v", "kernels": {"rnea": {"instructions": 100}}}"#,
    )
    .unwrap();
    let args = |extra: &[&str]| {
        let mut a = vec![
            "bench",
            "--suite",
            suite.to_str().unwrap(),
            "--baselines",
            baselines.to_str().unwrap(),
            "--record",
            hist.to_str().unwrap(),
            "--time-threshold",
            "2.5",
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let out = |o: &std::process::Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    let o = ctbench()
        .args(args(&[
            "--update-baseline",
            "--instructions",
            instructions.to_str().unwrap(),
        ]))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let first = history::read(&hist).unwrap();
    let kinds: std::collections::BTreeSet<&str> = first.iter().map(|r| r.kind.as_str()).collect();
    assert_eq!(
        kinds.into_iter().collect::<Vec<_>>(),
        [
            "calibration",
            "counter",
            "instructions",
            "normalized_cpu",
            "peak_heap"
        ]
    );
    assert!(first.iter().all(|r| !r.regressed));
    assert!(first
        .iter()
        .any(|r| r.benchmark.starts_with("hist/")
            && r.benchmark.ends_with("/dynamics_benchmark/cpu_s")));
    // Recording the same revision on the same machine again replaces its rows.
    let o = ctbench().args(args(&[])).output().unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let second = history::read(&hist).unwrap();
    assert_eq!(
        second.len(),
        first.len() - 1,
        "the instruction row is not in the second recording"
    );
    // Make the recorded revision an earlier one, so that the history has a good revision.
    let path = hist.join(history::FILE);
    let df = read_parquet(&path).unwrap();
    let n = df.height();
    let mut columns: Vec<Column> = df
        .columns()
        .iter()
        .filter(|c| c.name != "git_rev" && c.name != "commit_date")
        .cloned()
        .collect();
    columns.push(Column::new("git_rev", vec!["feedc0ffee00".to_string(); n]));
    columns.push(Column::new(
        "commit_date",
        vec!["2000-01-01T00:00:00+00:00".to_string(); n],
    ));
    write_columns(columns, &path).unwrap();
    let o = ctbench()
        .args(args(&["--history", hist.to_str().unwrap()]))
        .env("CTBENCH_INJECT_SLOWDOWN", "32")
        .output()
        .unwrap();
    let text = out(&o);
    assert_eq!(o.status.code(), Some(3), "{text}");
    let attribution = text
        .lines()
        .find(|l| l.starts_with("attribution") && l.contains("/dynamics_benchmark/"))
        .unwrap_or_else(|| panic!("no attribution: {text}"));
    assert!(
        attribution.contains("last good revision feedc0ffee00"),
        "{attribution}"
    );
    assert!(attribution.contains("% ±"), "{attribution}");
    let rows = history::read(&hist).unwrap();
    assert!(rows
        .iter()
        .any(|r| r.regressed && r.git_rev != "feedc0ffee00"));
    assert!(rows
        .iter()
        .filter(|r| r.git_rev == "feedc0ffee00")
        .all(|r| !r.regressed));
}
