//! Where one segment solve spends its time (issue 12): the Draco 50-knot segment of
//! `benches/trajopt.rs` (balanced start, body origin 2 cm forward, terminal box 1 mm, rest end),
//! solved with the pure-Rust interior point through a wrapper that times every callback. The
//! solver's own time (KKT assembly and factorisation, line search) is the rest.
//!
//! ```text
//! cargo run --release -p algorithms --example segment_profile -- \
//!     [--knots 50] [--derivatives analytic|autodiff] [--repeats 5] [--threads 2] [--evaluate N] \
//!     [--offset 0.02,0.0]
//! ```
//!
//! `--offset dx,dz` moves the target from the start's output (the default is the bench's 2 cm
//! forward; `0.0,0.03` is `experiments/peers.yaml`'s segment, 18 iterations).
//!
//! Prints one line per repeat and the median of each column, in seconds. With `--evaluate N`
//! it only times `N` Jacobian and Hessian evaluations at the initial guess (run it under
//! `valgrind --tool=callgrind` for counts that the machine's load does not change).

use std::time::{Duration, Instant};

use algorithms::nlp::{InteriorPoint, NlpProblem, NlpSolver, NlpStatus, SparsityPattern};
use algorithms::trajopt::DynamicsDerivatives;
use common::arg;

mod common;

/// Accumulated wall time per callback.
#[derive(Default, Clone, Copy)]
struct Times {
    objective: Duration,
    gradient: Duration,
    constraints: Duration,
    jacobian: Duration,
    hessian: Duration,
    hessian_calls: usize,
}

struct Timed<'a, P: NlpProblem> {
    inner: &'a mut P,
    times: Times,
}

fn timed<R>(slot: &mut Duration, f: impl FnOnce() -> R) -> R {
    let t = Instant::now();
    let r = f();
    *slot += t.elapsed();
    r
}

impl<P: NlpProblem> NlpProblem for Timed<'_, P> {
    fn num_variables(&self) -> usize {
        self.inner.num_variables()
    }
    fn num_constraints(&self) -> usize {
        self.inner.num_constraints()
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        self.inner.variable_bounds(x_l, x_u)
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        self.inner.constraint_bounds(g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.inner.initial_point(x)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        let inner = &mut *self.inner;
        timed(&mut self.times.objective, || inner.objective(x))
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        let inner = &mut *self.inner;
        timed(&mut self.times.gradient, || inner.gradient(x, grad))
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let inner = &mut *self.inner;
        timed(&mut self.times.constraints, || inner.constraints(x, g))
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        self.inner.jacobian_structure()
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        let inner = &mut *self.inner;
        timed(&mut self.times.jacobian, || {
            inner.jacobian_values(x, values)
        })
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.inner.hessian_structure()
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let inner = &mut *self.inner;
        self.times.hessian_calls += 1;
        timed(&mut self.times.hessian, || {
            inner.hessian_values(x, sigma, lambda, values)
        })
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let knots: usize = arg(&args, "--knots", 50);
    let repeats: usize = arg(&args, "--repeats", 5);
    let threads: usize = arg(&args, "--threads", 2);
    let derivatives = match arg(&args, "--derivatives", "analytic".to_string()).as_str() {
        "analytic" => DynamicsDerivatives::Analytic,
        "autodiff" => DynamicsDerivatives::Autodiff,
        other => panic!("--derivatives: unknown {other} (analytic | autodiff)"),
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .unwrap();

    let mut seg = fixtures::draco::segment(knots);
    seg.settings.dynamics_derivatives = derivatives;
    // The fixture's target is the body origin 2 cm forward; --offset moves it (0.0,0.03 is
    // the peers segment, 18 iterations).
    let offset: Vec<f64> = arg(&args, "--offset", "0.02,0.0".to_string())
        .split(',')
        .map(|v| v.parse().expect("--offset: two numbers dx,dz"))
        .collect();
    assert_eq!(offset.len(), 2, "--offset: two numbers dx,dz");
    seg.target[0] += offset[0] - 0.02;
    seg.target[1] += offset[1];
    let settings = &seg.settings;
    let new_problem = || seg.problem();
    let evaluations: usize = arg(&args, "--evaluate", 0);
    if evaluations > 0 {
        // Only the derivative callbacks, `evaluations` times each at the initial guess with
        // unit multipliers: a load-independent count under `valgrind --tool=callgrind`.
        let mut p = new_problem();
        let mut x = vec![0.0; p.num_variables()];
        p.initial_point(&mut x);
        let lambda = vec![1.0; p.num_constraints()];
        let mut jac = vec![0.0; p.jacobian_structure().nnz()];
        let mut hess = vec![0.0; p.hessian_structure().unwrap().nnz()];
        let (mut tj, mut th) = (Duration::ZERO, Duration::ZERO);
        for _ in 0..evaluations {
            timed(&mut tj, || p.jacobian_values(&x, &mut jac));
            timed(&mut th, || p.hessian_values(&x, 1.0, &lambda, &mut hess));
        }
        let per = |d: Duration| d.as_secs_f64() / evaluations as f64 * 1e3;
        println!(
            "{derivatives:?}: jacobian {:.3} ms, hessian {:.3} ms per evaluation ({knots} knots)",
            per(tj),
            per(th)
        );
        return;
    }
    println!(
        "knots {knots}, derivatives {derivatives:?}, {threads} threads; seconds: \
         solve objective gradient constraints jacobian hessian solver_own iterations cost"
    );
    let mut rows: Vec<[f64; 7]> = Vec::new();
    for _ in 0..repeats {
        let mut problem = new_problem();
        let mut wrapped = Timed {
            inner: &mut problem,
            times: Times::default(),
        };
        let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
        let t = Instant::now();
        let sol = solver.solve(&mut wrapped).unwrap();
        let total = t.elapsed().as_secs_f64();
        assert_eq!(sol.status, NlpStatus::Converged, "{}", sol.message);
        let tm = wrapped.times;
        let callbacks = [
            tm.objective,
            tm.gradient,
            tm.constraints,
            tm.jacobian,
            tm.hessian,
        ]
        .map(|d| d.as_secs_f64());
        let own = total - callbacks.iter().sum::<f64>();
        let row = [
            total,
            callbacks[0],
            callbacks[1],
            callbacks[2],
            callbacks[3],
            callbacks[4],
            own,
        ];
        println!(
            "{}  {} {:.10e}",
            row.map(|v| format!("{v:.4}")).join(" "),
            sol.iterations,
            sol.objective
        );
        rows.push(row);
    }
    let median = |c: usize| {
        let mut v: Vec<f64> = rows.iter().map(|r| r[c]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "median: {}",
        (0..7)
            .map(|c| format!("{:.4}", median(c)))
            .collect::<Vec<_>>()
            .join(" ")
    );
}
