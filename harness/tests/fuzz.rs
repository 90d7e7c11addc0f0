//! Fuzzed parsers (issue 14): a seeded mutation loop over the three readers of user files,
//!
//! - the YAML experiment reader (`ExperimentFile::parse` and the run-matrix expansion),
//! - the Cassandra `.pomdp` reader (`algorithms::pomdp::parse_pomdp`),
//! - the URDF loader (`robots::Model::from_urdf_str`),
//!
//! starting from the project's own valid files. Each mutated input must be accepted or
//! rejected with a one-line error: no panic, no hang (each input under [`PER_INPUT_LIMIT`], a
//! watchdog thread fails the test if one input takes longer). CI runs 10^4 inputs per parser
//! (`CTBENCH_FUZZ_INPUTS` overrides); the ignored test runs 10^6 (`cargo test --release --test
//! fuzz -- --ignored`). Every input that ever failed is kept in `tests/fuzz_regressions/<parser>/`
//! and replayed first; a new failure is written to `<target>/tmp/fuzz-failures/<parser>/` to be
//! copied there. The statistics (inputs, rejections, time) are printed (`--nocapture`).
//!
//! The mutations: replace a byte, delete or duplicate a span, insert a token of the format's
//! dictionary, swap two lines, truncate; one to four of them per input.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The time one input may take (a debug-free release build parses any of them in well under
/// a millisecond; the limit leaves room for a loaded 2-core machine).
const PER_INPUT_LIMIT: Duration = Duration::from_secs(5);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap()
}

/// A reader under test: the valid inputs to start from, the dictionary, and the reader itself
/// (`Ok(())` when accepted, the error's text when rejected).
struct Target {
    name: &'static str,
    seeds: Vec<String>,
    dictionary: &'static [&'static str],
    read: fn(&str) -> Result<(), String>,
}

fn yaml_reader(text: &str) -> Result<(), String> {
    let file =
        harness::config::ExperimentFile::parse("fuzz.yaml", text).map_err(|e| e.to_string())?;
    harness::matrix::expand(&file, &Default::default()).map_err(|e| e.to_string())?;
    Ok(())
}

fn pomdp_reader(text: &str) -> Result<(), String> {
    algorithms::pomdp::parse_pomdp(text, "fuzz.pomdp")
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn urdf_reader(text: &str) -> Result<(), String> {
    robots::Model::from_urdf_str(text, "fuzz.urdf", &robots::ModelOptions::default())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn targets() -> Vec<Target> {
    let mut yaml: Vec<String> = std::fs::read_dir(root().join("experiments/ci"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    yaml.sort();
    vec![
        Target {
            name: "yaml",
            seeds: yaml,
            dictionary: &[
                ": ",
                "- ",
                "[",
                "]",
                "{",
                "}",
                ", ",
                ".nan",
                ".inf",
                "-.inf",
                "1e999",
                "~",
                "null",
                "&a ",
                "*a",
                "!!str ",
                "!!float ",
                "\n",
                "  ",
                "#",
                "'",
                "\"",
                "vary:\n",
                "seeds: ",
                "0",
                "-1",
                "1e4",
                "99999999999999999999",
                "<<: ",
                "---\n",
                "\t",
                "stages.srs.samples: [1, 2]\n  ",
                "robot.q_init: [[0], [1, 2]]\n  ",
                "?",
            ],
            read: yaml_reader,
        },
        Target {
            name: "pomdp",
            seeds: ["tiger", "tiger_explicit", "4x3"]
                .iter()
                .map(|n| read(&format!("algorithms/tests/data/pomdp/{n}.pomdp")))
                .collect(),
            dictionary: &[
                "states: ",
                "actions: ",
                "observations: ",
                "T: ",
                "O: ",
                "R: ",
                "discount: ",
                "values: ",
                "start: ",
                "start include: ",
                "start exclude: ",
                "uniform",
                "identity",
                "reset",
                "* ",
                ": ",
                "0.5 ",
                "-1 ",
                "1e308 ",
                "nan ",
                "inf ",
                "\n",
                "#",
                "cost",
                "reward",
                "999999 ",
                "1000 ",
                "0 ",
            ],
            read: pomdp_reader,
        },
        Target {
            name: "urdf",
            seeds: vec![read("robots/urdf/draco_one_leg.urdf")],
            dictionary: &[
                "<link name=\"x\"/>",
                "<joint ",
                "</robot>",
                "<inertia ixx=\"-5\" ",
                "\"nan\"",
                "\"1e999\"",
                "<",
                ">",
                "/>",
                "=\"",
                "&amp;",
                "<!--",
                "-->",
                "type=\"revolute\"",
                "type=\"floating\"",
                "<limit ",
                "<origin rpy=\"0 0 0\" xyz=\"1 2\"/>",
                "<mass value=\"-1\"/>",
                "<axis xyz=\"0 0 0\"/>",
                "<parent link=\"base\"/>",
                "<child link=\"body\"/>",
                "\"",
                " ",
                "<![CDATA[",
                "]]>",
            ],
            read: urdf_reader,
        },
    ]
}

/// One to four mutations of `input`.
fn mutate(input: &[u8], dictionary: &[&str], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let n = v.len();
        let at = if n == 0 { 0 } else { rng.random_range(0..n) };
        match rng.random_range(0..7) {
            0 if n > 0 => v[at] = rng.random(),
            1 if n > 0 => {
                let len = rng.random_range(1..=16).min(n - at);
                v.drain(at..at + len);
            }
            2 if n > 0 => {
                let len = rng.random_range(1..=64).min(n - at);
                let span: Vec<u8> = v[at..at + len].to_vec();
                let to = rng.random_range(0..=v.len());
                v.splice(to..to, span);
            }
            3 | 4 => {
                let token = dictionary[rng.random_range(0..dictionary.len())].as_bytes();
                // At a line start half the time, where YAML keys and .pomdp sections begin.
                let to = if rng.random_bool(0.5) {
                    v[..at]
                        .iter()
                        .rposition(|&b| b == b'\n')
                        .map_or(0, |i| i + 1)
                } else {
                    at
                };
                v.splice(to..to, token.iter().copied());
            }
            5 => {
                let text = String::from_utf8_lossy(&v).into_owned();
                let mut lines: Vec<&str> = text.split('\n').collect();
                if lines.len() > 1 {
                    let (a, b) = (
                        rng.random_range(0..lines.len()),
                        rng.random_range(0..lines.len()),
                    );
                    lines.swap(a, b);
                }
                v = lines.join("\n").into_bytes();
            }
            6 if n > 0 => v.truncate(at),
            _ => {}
        }
    }
    v
}

#[derive(Debug, Default)]
struct Stats {
    inputs: u64,
    rejected: u64,
    regressions: u64,
    seconds: f64,
    slowest_ms: f64,
    /// Each failing input's reason and where it was saved.
    failures: Vec<String>,
}

/// Reads one input: whether it was rejected, or what went wrong.
fn outcome(target: &Target, text: &str) -> Result<bool, String> {
    IN_READER.with(|r| r.set(true));
    let result = catch_unwind(AssertUnwindSafe(|| (target.read)(text)));
    IN_READER.with(|r| r.set(false));
    match result {
        Err(panic) => Err(format!(
            "panicked: {}",
            panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        )),
        Ok(Err(e)) if e.trim().is_empty() || e.trim().contains('\n') => {
            Err(format!("a rejection that is not one line: {e:?}"))
        }
        Ok(r) => Ok(r.is_err()),
    }
}

fn save(target: &Target, text: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("fuzz-failures")
        .join(target.name);
    std::fs::create_dir_all(&dir).unwrap();
    // FNV-1a: a stable name for the input.
    let hash = text.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    });
    let path = dir.join(format!("{hash:016x}.txt"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Replays the kept regressions, then `inputs` mutated inputs from seed `seed`.
fn fuzz(target: &Target, inputs: u64, seed: u64) -> Stats {
    let mut stats = Stats::default();
    let mut failures = Vec::new();
    let regressions = root()
        .join("harness/tests/fuzz_regressions")
        .join(target.name);
    let mut kept: Vec<PathBuf> = std::fs::read_dir(&regressions)
        .map(|it| it.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    kept.sort();
    // The watchdog: the input in progress and when it started (ms since `epoch`).
    let epoch = Instant::now();
    let current = Arc::new(Mutex::new(String::new()));
    let started_ms = Arc::new(AtomicU64::new(u64::MAX));
    let done = Arc::new(AtomicBool::new(false));
    let watchdog = {
        let (current, started_ms, done) = (current.clone(), started_ms.clone(), done.clone());
        let name = target.name;
        std::thread::spawn(move || {
            while !done.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(50));
                let s = started_ms.load(Ordering::SeqCst);
                let now = epoch.elapsed().as_millis() as u64;
                if s != u64::MAX && now.saturating_sub(s) > PER_INPUT_LIMIT.as_millis() as u64 {
                    let text = current.lock().unwrap().clone();
                    let path = save(
                        &Target {
                            name,
                            seeds: Vec::new(),
                            dictionary: &[],
                            read: |_| Ok(()),
                        },
                        &text,
                    );
                    eprintln!(
                        "{name}: an input took more than {PER_INPUT_LIMIT:?}: {}",
                        path.display()
                    );
                    std::process::exit(101);
                }
            }
        })
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = Instant::now();
    let total = kept.len() as u64 + inputs;
    for k in 0..total {
        let text = if let Some(path) = kept.get(k as usize) {
            stats.regressions += 1;
            std::fs::read_to_string(path).unwrap()
        } else {
            let base = &target.seeds[rng.random_range(0..target.seeds.len())];
            String::from_utf8_lossy(&mutate(base.as_bytes(), target.dictionary, &mut rng))
                .into_owned()
        };
        *current.lock().unwrap() = text.clone();
        let t0 = Instant::now();
        started_ms.store(epoch.elapsed().as_millis() as u64, Ordering::SeqCst);
        match outcome(target, &text) {
            Err(why) => failures.push(format!("{why}: {}", save(target, &text).display())),
            Ok(rejected) => stats.rejected += rejected as u64,
        }
        started_ms.store(u64::MAX, Ordering::SeqCst);
        stats.slowest_ms = stats.slowest_ms.max(t0.elapsed().as_secs_f64() * 1e3);
        stats.inputs += 1;
    }
    stats.seconds = start.elapsed().as_secs_f64();
    done.store(true, Ordering::SeqCst);
    watchdog.join().unwrap();
    eprintln!(
        "fuzz {}: {} inputs ({} kept regressions), {} rejected, {} accepted, {:.2} s, slowest {:.2} ms",
        target.name,
        stats.inputs,
        stats.regressions,
        stats.rejected,
        stats.inputs - stats.rejected,
        stats.seconds,
        stats.slowest_ms
    );
    stats.failures = failures;
    stats
}

fn inputs(default: u64) -> u64 {
    std::env::var("CTBENCH_FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

thread_local! {
    static IN_READER: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn quiet_panics() {
    // The readers' panics are caught and reported with their input: no message for them; any
    // other panic (the test's own assertions) prints as usual.
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_READER.with(|r| r.get()) {
                default(info)
            }
        }));
    });
}

fn check_all(n: u64, seed: u64) {
    quiet_panics();
    // Every parser runs whatever the others found; then the failures, all of them.
    let mut failures = Vec::new();
    for target in targets() {
        let stats = fuzz(&target, n, seed);
        // The mutations reach both sides: some inputs are rejected, some still accepted.
        assert!(
            stats.rejected > 0 && stats.rejected < stats.inputs,
            "{}: {stats:?}",
            target.name
        );
        failures.extend(stats.failures.iter().map(|f| {
            format!(
                "{}: {f} (copy it to harness/tests/fuzz_regressions/{}/)",
                target.name, target.name
            )
        }));
    }
    assert!(
        failures.is_empty(),
        "{} failing inputs:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn mutated_experiment_pomdp_and_urdf_files_are_accepted_or_rejected_in_one_line() {
    check_all(inputs(10_000), 14);
}

#[test]
#[ignore = "10^6 inputs per parser: minutes; run with --ignored"]
fn a_million_mutated_inputs_per_parser() {
    check_all(inputs(1_000_000), 1_000_014);
}

#[test]
fn the_mutations_are_seeded() {
    let t = &targets()[1];
    let a = mutate(
        t.seeds[0].as_bytes(),
        t.dictionary,
        &mut ChaCha8Rng::seed_from_u64(3),
    );
    let b = mutate(
        t.seeds[0].as_bytes(),
        t.dictionary,
        &mut ChaCha8Rng::seed_from_u64(3),
    );
    assert_eq!(a, b);
    let changed = (0..100)
        .filter(|&s| {
            mutate(
                t.seeds[0].as_bytes(),
                t.dictionary,
                &mut ChaCha8Rng::seed_from_u64(s),
            ) != t.seeds[0].as_bytes()
        })
        .count();
    assert!(changed > 90, "{changed}");
}
