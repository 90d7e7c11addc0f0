//! The solver study of issue 11 (item 6): why the paper's single NLP took ~10x the staged
//! pipeline (Table 1: 7867 s against 839 s), measured on a Draco scene for each derivative
//! strategy, both backends, and single horizons of `N = 50 ... 400` knots.
//!
//! The scene: the balanced start near the paper's `q_init` and `n_w = N / segment_knots`
//! waypoints `y_i = y_0 + i step` (`i = 1..n_w`, `step` = 1 cm backward by default, so the
//! path grows with the horizon at a fixed speed, as a longer waypoint chain would in the
//! paper's scene); the goal is the last waypoint. The staged plan (Algorithm 2) solves one `segment_knots`-interval NLP per waypoint, each
//! from the previous segment's last state; the single plan solves one NLP of `N` intervals from
//! the start to the goal. Both have the terminal output box (1 mm) and the same weights, so at
//! `N = segment_knots` they are the same problem. Staged and single run side by side in one
//! process, one after the other, for every strategy, backend and `N`.
//!
//! Strategies (see `algorithms::nlp::finite_difference`):
//!
//! | name              | first derivatives                               | Hessian      | pattern |
//! |-------------------|-------------------------------------------------|--------------|---------|
//! | `exact`           | exact (autodiff)                                | exact        | sparse  |
//! | `exact_lbfgs`     | exact                                           | L-BFGS       | sparse  |
//! | `fd_cpr`          | central differences, CPR colouring, FD gradient | exact        | sparse  |
//! | `fd_cpr_exact_gradient` | central differences, CPR colouring, exact gradient | exact | sparse |
//! | `fd_cpr_lbfgs`    | central differences, CPR colouring, FD gradient | L-BFGS       | sparse  |
//! | `fd_naive`        | central differences per column, FD gradient     | exact        | sparse  |
//! | `fd_naive_lbfgs`  | central differences per column, FD gradient     | L-BFGS       | sparse  |
//! | `dense`           | exact                                           | exact        | dense   |
//!
//! Central differences because forward ones (error ~1e-6 on these rows) stall the interior point
//! short of the 1e-8 tolerances. The `fd_*_lbfgs` strategies are not run by default (each run
//! costs its iteration cap times an `O(N^2)` iteration); name them with `--strategies`.
//! (`fd_*` with the exact Hessian is a hybrid that isolates the cost of the differenced first
//! derivatives from the iteration count of L-BFGS.)
//!
//! A (strategy, backend) pair whose plan took longer than `--budget` seconds at some `N` is not
//! run at larger `N` (its growth is already known); L-BFGS runs are capped at
//! `--lbfgs-max-iterations` (it does not converge on these segments, see `trajopt`'s docs), so
//! their rows say `converged = false` and their seconds per iteration is the informative number.
//!
//! ```text
//! cargo run --release -p algorithms --example solver_study [--features ipopt] -- \
//!     [--knots 50,100,200,400] [--segment-knots 50] [--strategies exact,fd_cpr,...] \
//!     [--backends interior_point,ipopt] [--budget 40] [--lbfgs-max-iterations 100] \
//!     [--step -0.01,0.0] [--out results/solver_study/solver_study.csv]
//! ```
//!
//! Output: a CSV with one row per (strategy, backend, plan, N): seconds, iterations, cost,
//! converged, status, seconds per iteration, NLP size, the number of CPR colours; and the
//! machine load at the start and the end. `scripts/plot_solver_study.py` draws it.

use std::fmt::Write as _;
use std::time::Instant;

use algorithms::nlp::{
    Colouring, ColumnGroups, Derivatives, FdScheme, FiniteDifferenceSettings, GradientSource,
    HessianMode, InteriorPoint, NlpProblem, NlpSolver, PatternMode,
};
use algorithms::trajopt::{
    initial_guess, solve_single, solve_staged, MultiResult, OutputMap, SegmentProblem,
    TrajoptSettings,
};
use nalgebra::DVector;
use robots::{Contact, Model};

const STRATEGIES: [&str; 8] = [
    "exact",
    "exact_lbfgs",
    "fd_cpr",
    "fd_cpr_exact_gradient",
    "fd_cpr_lbfgs",
    "fd_naive",
    "fd_naive_lbfgs",
    "dense",
];

/// The strategies run without `--strategies` (the `fd_*_lbfgs` ones cost their iteration cap
/// times an `O(N^2)` iteration).
const DEFAULT_STRATEGIES: [&str; 6] = [
    "exact",
    "exact_lbfgs",
    "fd_cpr",
    "fd_cpr_exact_gradient",
    "fd_naive",
    "dense",
];

struct Args {
    knots: Vec<usize>,
    segment_knots: usize,
    strategies: Vec<String>,
    backends: Vec<String>,
    budget: f64,
    lbfgs_max_iterations: usize,
    step: [f64; 2],
    out: String,
}

fn list<T: std::str::FromStr>(s: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    s.split(',').map(|v| v.trim().parse().unwrap()).collect()
}

fn parse_args() -> Args {
    let mut a = Args {
        knots: vec![50, 100, 200, 400],
        segment_knots: 50,
        strategies: DEFAULT_STRATEGIES.iter().map(|s| s.to_string()).collect(),
        backends: vec!["interior_point".into()],
        budget: 40.0,
        lbfgs_max_iterations: 100,
        step: [-0.01, 0.0],
        out: "results/solver_study/solver_study.csv".into(),
    };
    if cfg!(feature = "ipopt") {
        a.backends.push("ipopt".into());
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let v = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--knots" => a.knots = list(&v),
            "--segment-knots" => a.segment_knots = v.parse().unwrap(),
            "--strategies" => a.strategies = list(&v),
            "--backends" => a.backends = list(&v),
            "--budget" => a.budget = v.parse().unwrap(),
            "--lbfgs-max-iterations" => a.lbfgs_max_iterations = v.parse().unwrap(),
            "--step" => {
                let g: Vec<f64> = list(&v);
                a.step = [g[0], g[1]];
            }
            "--out" => a.out = v,
            other => panic!("unknown argument {other} (see the example's docs)"),
        }
        i += 2;
    }
    for s in &a.strategies {
        assert!(STRATEGIES.contains(&s.as_str()), "unknown strategy {s}");
    }
    for n in &a.knots {
        assert!(
            n % a.segment_knots == 0,
            "--knots must be multiples of --segment-knots"
        );
    }
    a
}

/// The settings of one strategy.
fn strategy(name: &str, segment_knots: usize, lbfgs_max_iterations: usize) -> TrajoptSettings {
    let mut s = TrajoptSettings {
        knots: segment_knots,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    // Central differences: forward ones (error ~1e-6 here) stall the interior point short of
    // the 1e-8 tolerances (tests/trajopt_derivatives.rs).
    let fd = |colouring, gradient| FiniteDifferenceSettings {
        scheme: FdScheme::Central,
        colouring,
        gradient,
        ..FiniteDifferenceSettings::default()
    };
    // A chained start of the staged plan carries the O(dt) velocity residual of the previous
    // segment's last knot; 1 cm/s (the default) rejected one at N = 400 (1.9 cm/s).
    s.contact.chained_velocity_tolerance = 0.05;
    if name.ends_with("lbfgs") {
        s.nlp.hessian = HessianMode::LimitedMemory;
        s.nlp.max_iterations = lbfgs_max_iterations;
    }
    if name.starts_with("fd_") {
        s.derivatives = Derivatives::FiniteDifferences;
        let colouring = if name.starts_with("fd_naive") {
            Colouring::PerColumn
        } else {
            Colouring::CurtisPowellReid
        };
        let gradient = if name.ends_with("exact_gradient") {
            GradientSource::Exact
        } else {
            GradientSource::FiniteDifferences
        };
        s.finite_differences = fd(colouring, gradient);
    }
    if name == "dense" {
        s.pattern = PatternMode::Dense;
    }
    s
}

fn solver(backend: &str, s: &TrajoptSettings) -> Box<dyn NlpSolver> {
    match backend {
        "interior_point" => Box::new(InteriorPoint::new(s.nlp.clone()).unwrap()),
        #[cfg(feature = "ipopt")]
        "ipopt" => Box::new(algorithms::nlp::Ipopt::new(s.nlp.clone()).unwrap()),
        other => panic!("unknown backend {other} (ipopt needs --features ipopt)"),
    }
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

struct Scene {
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
    x0: DVector<f64>,
    y0: DVector<f64>,
}

fn scene() -> Scene {
    let (model, contacts) = fixtures::draco::scene();
    let output = fixtures::draco::body_output(&model);
    let q = fixtures::draco::balanced_q(&model, &contacts);
    let x0 = fixtures::draco::at_rest(&q);
    let y0 = output.value(&model, &q);
    Scene {
        model,
        contacts,
        output,
        x0,
        y0,
    }
}

/// The NLP size and the number of CPR colours of an `n`-interval segment.
fn size_and_colours(sc: &Scene, s: &TrajoptSettings, n: usize) -> (usize, usize, usize) {
    let s = TrajoptSettings {
        knots: n,
        ..s.clone()
    };
    let guess = initial_guess(&sc.model, &sc.contacts, &sc.output, &sc.x0, &sc.y0, &s);
    let p = SegmentProblem::new(
        &sc.model,
        &sc.contacts,
        &sc.output,
        &sc.x0,
        &sc.y0,
        &s,
        guess,
    );
    let (nv, m) = (p.num_variables(), p.num_constraints());
    let colours = ColumnGroups::curtis_powell_reid(&p.jacobian_structure(), m, nv)
        .groups
        .len();
    (nv, m, colours)
}

/// A solve of each kind, outside the measurements (thread pool, allocator).
fn warm_up(sc: &Scene) {
    let s = strategy("exact", 10, 10);
    let mut solver = InteriorPoint::new(s.nlp.clone()).unwrap();
    let wp = [&sc.y0 + DVector::from_vec(vec![0.005, 0.0])];
    let _ = solve_staged(
        &sc.model,
        &sc.contacts,
        &sc.output,
        &[],
        &sc.x0,
        &wp,
        &s,
        &mut solver,
    );
}

/// The `staged` plan through `waypoints`, or the `single` NLP of `n` intervals to the last.
fn solve_plan(
    sc: &Scene,
    backend: &str,
    s: &TrajoptSettings,
    plan: &str,
    waypoints: &[DVector<f64>],
    n: usize,
) -> Result<MultiResult, algorithms::trajopt::TrajoptError> {
    let mut solver = solver(backend, s);
    if plan == "staged" {
        solve_staged(
            &sc.model,
            &sc.contacts,
            &sc.output,
            &[],
            &sc.x0,
            waypoints,
            s,
            solver.as_mut(),
        )
    } else {
        let goal = waypoints.last().expect("n_w >= 1");
        solve_single(
            &sc.model,
            &sc.contacts,
            &sc.output,
            &[],
            &sc.x0,
            goal,
            n,
            s,
            solver.as_mut(),
        )
    }
}

/// Prints one plan's result and returns its CSV row.
fn report_plan(
    r: &MultiResult,
    (name, backend, plan, n, n_w): (&str, &str, &str, usize, usize),
    (pv, pm, pc): (usize, usize, usize),
) -> String {
    let secs = r.total_time.as_secs_f64();
    let last = r.segments.last().expect("a segment");
    let l = load();
    eprintln!(
        "{name:15} {backend:14} {plan:6} N = {n:4} ({n_w} wp): {secs:9.3} s \
         {:5} it cost {:.6e} {} {:?} | load {l}",
        r.total_iterations,
        r.total_cost,
        if r.converged {
            "converged"
        } else {
            "NOT converged"
        },
        last.status
    );
    format!(
        "{name},{backend},{plan},{n},{n_w},{secs:.6},{},{:.12e},{},{:?},{:.6},\
         {pv},{pm},{pc},{}",
        r.total_iterations,
        r.total_cost,
        r.converged,
        last.status,
        secs / r.total_iterations.max(1) as f64,
        l
    )
}

fn main() {
    let args = parse_args();
    let sc = scene();
    let step = DVector::from_column_slice(&args.step);
    let load_start = load();
    eprintln!(
        "solver study: start output {:?}, step {:?} per {} knots, load {load_start}",
        sc.y0.as_slice(),
        args.step,
        args.segment_knots
    );
    let mut csv = String::from(
        "strategy,backend,plan,knots,waypoints,seconds,iterations,cost,converged,status,\
         seconds_per_iteration,variables,constraints,colours,load\n",
    );
    warm_up(&sc);
    let mut over_budget: Vec<(String, String)> = Vec::new();
    let t_all = Instant::now();
    for &n in &args.knots {
        let n_w = n / args.segment_knots;
        let waypoints: Vec<DVector<f64>> = (1..=n_w).map(|i| &sc.y0 + &step * i as f64).collect();
        for name in &args.strategies {
            let s = strategy(name, args.segment_knots, args.lbfgs_max_iterations);
            let (nv, m, colours) = size_and_colours(&sc, &s, n);
            for backend in &args.backends {
                if over_budget.contains(&(name.clone(), backend.clone())) {
                    eprintln!(
                        "{name:15} {backend:14} N = {n:4}: skipped (over budget at a smaller N)"
                    );
                    continue;
                }
                let mut worst: f64 = 0.0;
                for plan in ["staged", "single"] {
                    let (w, row) = match solve_plan(&sc, backend, &s, plan, &waypoints, n) {
                        Ok(r) => {
                            let sizes = if plan == "single" {
                                (nv, m, colours)
                            } else {
                                size_and_colours(&sc, &s, args.segment_knots)
                            };
                            let secs = r.total_time.as_secs_f64();
                            (secs, report_plan(&r, (name, backend, plan, n, n_w), sizes))
                        }
                        Err(e) => {
                            eprintln!("{name:15} {backend:14} {plan:6} N = {n:4}: error: {e}");
                            let l = load();
                            (
                                0.0,
                                format!("{name},{backend},{plan},{n},{n_w},,,,false,Error,,,,,{l}"),
                            )
                        }
                    };
                    worst = worst.max(w);
                    writeln!(csv, "{row}").unwrap();
                }
                if worst > args.budget {
                    over_budget.push((name.clone(), backend.clone()));
                }
            }
        }
    }
    let load_end = load();
    eprintln!(
        "done in {:.1} s; load at start {load_start}, at end {load_end}",
        t_all.elapsed().as_secs_f64()
    );
    if let Some(dir) = std::path::Path::new(&args.out).parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(&args.out, csv).unwrap();
    eprintln!("wrote {}", args.out);
}
