//! `ctbench`: the experiment harness's command-line program.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use harness::config::ConfigError;
use harness::matrix::Selection;
use harness::measure::CountingAllocator;
use harness::runner::{run_sweep, RunOptions};
use harness::validate::{check, check_path, one_line, Invalid};

mod commands;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Exit statuses of every subcommand (the book: docs/src/commands.md), then examples.
const AFTER_HELP: &str = "Exit codes:
  0  success: every stage of every selected run is ok
  1  the command could not complete (I/O error, output directory locked by another run, ...)
  2  invalid input or usage: an experiment file, a .pomdp or URDF file, or an argument;
     nothing was written
  3  some run ended with a failed stage (all records and the Parquet table are written);
     `run --allow-failures` exits 0 instead; `bench`: a regression; `verify`: a plan
     missed a replay goal (it fell, slipped or missed its output)
  130, 143  interrupted by SIGINT, SIGTERM (finished runs are written; resume with --resume)

Every setting, output and command: the book, docs/src/ (bash scripts/test_book.sh builds it).

Examples:
  ctbench run                                     # the main job: experiments/draco.yaml, embedded
  ctbench run experiments/ci/draco_segment.yaml --out /tmp/out
  ctbench report /tmp/out/draco_segment_ci        # the stage table and Table 1 of those runs";

// The examples at the end of each command's help (harness/tests/help.rs checks that every
// command has them and that the files they name exist).
const RUN_EXAMPLES: &str = "Examples:
  ctbench run                                     # the main job (replays its plans when the venv exists)
  ctbench run experiments/draco_table1.yaml --seeds 0..10 --out results
  ctbench run experiments/draco_fig6.yaml --shard 2/4 --out results/cluster --allow-failures";
const VALIDATE_EXAMPLES: &str = "Examples:
  ctbench validate experiments/draco.yaml
  ctbench validate experiments/*.yaml experiments/ci/*.yaml";
const REPORT_EXAMPLES: &str = "Examples:
  ctbench report results/draco
  ctbench report results/cluster --format csv > cluster.csv
  ctbench report --format html results/draco --history results/history --output report.html";
const BENCH_EXAMPLES: &str = "Examples:
  ctbench bench                                   # the CI suite against results/baselines
  ctbench bench --time-threshold 3 --record results/history --out results/ci
  ctbench bench --update-baseline                 # accept an intended change, then commit it";
const INSPECT_EXAMPLES: &str = "Examples:
  ctbench inspect --robot valkyrie
  ctbench inspect --robot draco_one_leg --q=0.352,0.348,0,-0.95,2.2,-1.25 --frame foot_sole --json
  ctbench inspect --robot draco_one_leg --q=0.352,0.348,0,-0.95,2.2,-1.25 --contact foot_sole:planar --json";
const VERIFY_EXAMPLES: &str = "Examples:
  ctbench verify results/draco/runs/*/
  ctbench verify results/draco_segment_ci/runs/*/ -- --judge tracking,qp
  ctbench verify results/draco_segment_ci/runs/*/ -- --study     # the settings grid too";
const POMDP_EXAMPLES: &str = "Examples:
  ctbench pomdp solve algorithms/tests/data/pomdp/tiger.pomdp
  ctbench pomdp solve algorithms/tests/data/pomdp/4x3.pomdp --horizon 20 --method qmdp --json";

const EXIT_ERROR: u8 = 1;
const EXIT_INVALID: u8 = 2;
const EXIT_RUN_FAILED: u8 = 3;

#[derive(Parser)]
#[command(
    name = "ctbench",
    version,
    about = "Contact-constrained trajectory optimization: experiment harness and benchmarks",
    after_help = AFTER_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment: every configuration of its run matrix with every seed.
    #[command(after_help = RUN_EXAMPLES)]
    Run(RunArgs),
    /// Check experiment files without running them (errors give file:line:column: field).
    #[command(after_help = VALIDATE_EXAMPLES)]
    Validate {
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Summarise run records (Table-1 style) and print the provenance ledger.
    #[command(after_help = REPORT_EXAMPLES)]
    Report {
        /// Output directories (of `run --out`); shards merge by listing them all.
        /// (With --format html and --history, none is needed.)
        dirs: Vec<PathBuf>,
        #[arg(long, default_value = "markdown", value_parser = ["markdown", "csv", "html"])]
        format: String,
        /// html: the benchmark history (`bench --record DIR`) to plot over commits.
        #[arg(long)]
        history: Option<PathBuf>,
        /// html: write the page here (default: standard output).
        #[arg(long)]
        output: Option<PathBuf>,
        /// html: link revisions to URL/commit/<rev> (default: to the page's list of revisions).
        #[arg(long)]
        repo_url: Option<String>,
    },
    /// Run the CI suite and compare with the committed baselines (non-zero exit on regression).
    #[command(after_help = BENCH_EXAMPLES)]
    Bench {
        #[arg(long, default_value = "experiments/ci")]
        suite: PathBuf,
        #[arg(long, default_value = "results/baselines")]
        baselines: PathBuf,
        /// Rewrite the baselines from this run instead of comparing.
        #[arg(long)]
        update_baseline: bool,
        /// Smallest CPU-time ratio (current / baseline, both calibrated) counted as a regression.
        #[arg(long, default_value_t = 1.5)]
        time_threshold: f64,
        /// Keep the suite's outputs here (default: a temporary folder, removed afterwards).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Append every benchmark's figures to the Parquet history in DIR (replacing this
        /// revision's rows on this machine).
        #[arg(long, value_name = "DIR")]
        record: Option<PathBuf>,
        /// Attribute regressions with the history in DIR (last good revision, noise).
        #[arg(long, value_name = "DIR")]
        history: Option<PathBuf>,
        /// With --record: also record the instruction counts of FILE when it exists.
        #[arg(long, value_name = "FILE")]
        instructions: Option<PathBuf>,
    },
    /// Print a robot model, and its dynamics at a state (machine-readable with --json).
    #[command(after_help = INSPECT_EXAMPLES)]
    Inspect(commands::inspect::InspectArgs),
    /// Replay run directories' optimised trajectories in MuJoCo with real contact.
    #[command(after_help = VERIFY_EXAMPLES)]
    Verify(commands::verify::VerifyArgs),
    /// POMDP tools: solve a Cassandra `.pomdp` file.
    #[command(subcommand, after_help = POMDP_EXAMPLES)]
    Pomdp(commands::pomdp::PomdpCommand),
}

/// The flagship experiment, embedded so that `ctbench run` works without any file.
const FLAGSHIP: (&str, &str) = (
    "experiments/draco.yaml (embedded)",
    include_str!("../../experiments/draco.yaml"),
);

#[derive(clap::Args)]
struct RunArgs {
    /// The experiment file (default: the flagship Draco experiment, embedded in the binary).
    file: Option<PathBuf>,
    /// Output directory; runs go to DIR/<experiment>/runs/<run_id>.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Runs executed at the same time (memory is measured only with 1).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Seeds replacing the file's: a list `0,1,2` or a range `0..10`.
    #[arg(long, value_parser = parse_seeds)]
    seeds: Option<SeedList>,
    /// Keep only configurations whose varied parameter PATH equals VALUE (repeatable).
    #[arg(long = "filter", value_name = "PATH=VALUE", value_parser = parse_filter)]
    filters: Vec<(String, String)>,
    /// Skip runs that are already complete in the output directory.
    #[arg(long)]
    resume: bool,
    /// Run the I-th of N interleaved parts of the matrix (1-based), e.g. 2/4.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// No progress bars (they are off anyway when stderr is not a terminal).
    #[arg(long)]
    no_progress: bool,
    /// Do not count heap bytes (to measure the counting allocator's overhead).
    #[arg(long)]
    no_heap_tracking: bool,
    /// Exit 0 even when some run ends with a failed stage (for sweeps that expect some).
    #[arg(long)]
    allow_failures: bool,
    /// Replay the plans in MuJoCo afterwards (`ctbench verify`); the default for the main job
    /// (no FILE) when the project's Python venv exists.
    #[arg(long, conflicts_with = "no_verify")]
    verify: bool,
    /// Do not replay the plans, not even the main job's.
    #[arg(long)]
    no_verify: bool,
}

/// Seeds from the command line.
#[derive(Clone, Debug)]
struct SeedList(Vec<u64>);

fn parse_seeds(s: &str) -> Result<SeedList, String> {
    let bad = || format!("'{s}': expected seeds like 0,1,2 or a range 0..10");
    if let Some((a, b)) = s.split_once("..") {
        let (a, b): (u64, u64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim()
                .trim_start_matches('=')
                .parse()
                .map_err(|_| bad())?,
        );
        let end = if s.contains("..=") { b + 1 } else { b };
        if end <= a {
            return Err(bad());
        }
        return Ok(SeedList((a..end).collect()));
    }
    let seeds = s.split(',').map(|t| t.trim().parse().map_err(|_| bad()));
    seeds.collect::<Result<_, _>>().map(SeedList)
}

fn parse_filter(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .ok_or_else(|| format!("'{s}': expected PATH=VALUE"))
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("'{s}': expected I/N with 1 <= I <= N");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
    if i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

fn run(args: &RunArgs) -> Result<ExitCode> {
    if args.no_heap_tracking {
        harness::measure::set_heap_tracking(false);
    }
    let selection = Selection {
        seeds: args.seeds.clone().map(|s| s.0),
        filters: args.filters.clone(),
        shard: args.shard,
    };
    // Every problem of the file and its whole matrix, before anything is written.
    let checked = match &args.file {
        Some(path) => check_path(path, &selection)?,
        None => check(FLAGSHIP.0, FLAGSHIP.1, &selection)?,
    };
    print_warnings(&checked.warnings);
    let (file, runs) = (checked.file, checked.runs);
    if runs.is_empty() {
        return Err(Invalid::from(ConfigError {
            file: file.path.clone(),
            line: None,
            column: None,
            path: String::new(),
            message: "the selection (seeds, filters, shard) leaves no run".into(),
        })
        .into());
    }
    let options = RunOptions {
        out: args.out.clone(),
        jobs: args.jobs,
        resume: args.resume,
        progress: !args.no_progress,
        shard: args.shard,
    };
    let summary = run_sweep(&runs, &options)?;
    eprintln!(
        "{}: {} runs ({} executed, {} already complete), {} with a failed stage; table {}",
        file.base.experiment,
        summary.records.len(),
        summary.executed,
        summary.resumed,
        summary.failed,
        summary.parquet.display()
    );
    // The stage table of this sweep, as `ctbench report` prints it.
    let runs_dir = harness::runner::experiment_dir(&args.out, &file.base.experiment).join("runs");
    let mut located: Vec<_> = summary
        .records
        .iter()
        .map(|r| (runs_dir.join(&r.run_id), r.clone()))
        .collect();
    let mut replay_failed = false;
    if let Some(replayed) = replay_after_run(args, &located)? {
        replay_failed = !replayed;
        for (dir, record) in &mut located {
            *record = harness::records::RunRecord::read(&dir.join("record.json"))?;
        }
    }
    print!(
        "{}",
        harness::report::render(&located, harness::report::Format::Markdown)?
    );
    if let Some(signal) = summary.interrupted {
        eprintln!(
            "{}: interrupted by {}: {} of {} runs complete; `--resume` runs the rest",
            file.base.experiment,
            harness::runner::signal_name(signal),
            summary.records.len(),
            runs.len()
        );
        return Ok(ExitCode::from(128 + signal as u8));
    }
    if summary.failed > 0 && !args.allow_failures {
        eprintln!(
            "{}: {} of {} runs ended with a failed stage (exit {EXIT_RUN_FAILED}; --allow-failures exits 0)",
            file.base.experiment,
            summary.failed,
            summary.records.len()
        );
        return Ok(ExitCode::from(EXIT_RUN_FAILED));
    }
    if replay_failed && !args.allow_failures {
        eprintln!(
            "{}: a plan missed its replay goals (exit {EXIT_RUN_FAILED}; --allow-failures exits 0)",
            file.base.experiment
        );
        return Ok(ExitCode::from(EXIT_RUN_FAILED));
    }
    Ok(ExitCode::SUCCESS)
}

/// `run --verify` (the default for the main job when the venv exists): the MuJoCo replay of
/// every run with a trajectory. `Some(all goals met)` when it replayed, `None` when not; without
/// the venv the main job says how to get it.
fn replay_after_run(
    args: &RunArgs,
    located: &[(PathBuf, harness::records::RunRecord)],
) -> Result<Option<bool>> {
    if args.no_verify || !(args.verify || args.file.is_none()) {
        return Ok(None);
    }
    let dirs: Vec<PathBuf> = located
        .iter()
        .map(|(dir, _)| dir.clone())
        .filter(|dir| dir.join("trajectory.parquet").is_file())
        .collect();
    if dirs.is_empty() {
        return Ok(None);
    }
    let Some(python) = commands::verify::project_python() else {
        eprintln!(
            "replay: skipped (no Python venv with MuJoCo); `bash scripts/setup_venv.sh` makes it, \
             then `ctbench verify {}` replays these plans",
            dirs[0].display()
        );
        return Ok(None);
    };
    commands::verify::replay(&dirs, &python, &[]).map(Some)
}

fn print_warnings(warnings: &[ConfigError]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

/// `validate FILE...`: every problem of every file; exit 2 if any file is invalid.
fn validate(files: &[PathBuf]) -> Result<ExitCode> {
    let mut invalid = Vec::new();
    for f in files {
        match check_path(f, &Selection::default()) {
            Ok(checked) => {
                print_warnings(&checked.warnings);
                println!("{}: ok ({} runs)", f.display(), checked.runs.len());
            }
            Err(e) => invalid.extend(e.errors),
        }
    }
    if invalid.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        Err(Invalid { errors: invalid }.into())
    }
}

/// Whether an error is bad input (exit 2) rather than a failure to complete (exit 1).
fn is_invalid_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<Invalid>()
            || c.is::<ConfigError>()
            || c.is::<algorithms::pomdp::PomdpParseError>()
            || c.is::<robots::ModelError>()
            || c.is::<algorithms::pomdp::SolveFileError>()
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(&args),
        Command::Validate { files } => validate(&files),
        Command::Report {
            dirs,
            format,
            history,
            output,
            repo_url,
        } => (|| {
            if dirs.is_empty() && (format != "html" || history.is_none()) {
                eprintln!("error: report: give output directories (html: or --history DIR)");
                return Ok(ExitCode::from(EXIT_INVALID));
            }
            if format == "html" {
                let options = harness::html::HtmlOptions {
                    dirs,
                    history,
                    repo_url,
                };
                let page = harness::html::render(&options)?;
                match output {
                    Some(path) => {
                        harness::records::write_file(&path, page)?;
                        eprintln!("wrote {}", path.display());
                    }
                    None => print!("{page}"),
                }
                return Ok(ExitCode::SUCCESS);
            }
            let records = harness::report::collect_records(&dirs)?;
            if records.is_empty() {
                bail!(
                    "no run records under {}",
                    dirs.iter()
                        .map(|d| d.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            let format = if format == "csv" {
                harness::report::Format::Csv
            } else {
                harness::report::Format::Markdown
            };
            print!("{}", harness::report::render(&records, format)?);
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Bench {
            suite,
            baselines,
            update_baseline,
            time_threshold,
            out,
            record,
            history,
            instructions,
        } => {
            let options = harness::bench::BenchOptions {
                suite,
                baselines,
                update: update_baseline,
                time_threshold,
                out,
                record,
                history,
                instructions,
            };
            harness::bench::bench(&options).map(|regressed| {
                if regressed {
                    ExitCode::from(EXIT_RUN_FAILED)
                } else {
                    ExitCode::SUCCESS
                }
            })
        }
        Command::Inspect(args) => commands::inspect::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Verify(args) => commands::verify::run(&args).map(|ok| {
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_RUN_FAILED)
            }
        }),
        Command::Pomdp(command) => commands::pomdp::run(&command).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            match e.downcast_ref::<Invalid>() {
                // One line per problem, each `file:line:col: field: message`.
                Some(invalid) => {
                    for problem in &invalid.errors {
                        eprintln!("{problem}");
                    }
                    if invalid.errors.len() > 1 {
                        eprintln!(
                            "error: {} problems; nothing was run or written",
                            invalid.errors.len()
                        );
                    }
                }
                None => eprintln!("error: {}", one_line(&e)),
            }
            if is_invalid_input(&e) {
                ExitCode::from(EXIT_INVALID)
            } else {
                ExitCode::from(EXIT_ERROR)
            }
        }
    }
}
