//! The NLP backends on textbook problems with known optima (Hock and Schittkowski 1981), on
//! infeasible and iteration-limited runs, on misuse, and on a 200-knot pendulum swing-up
//! (direct transcription) that exercises the sparse path.
//!
//! Every solution is checked independently here: objective and point against the published
//! optimum, and the first-order KKT conditions recomputed from the problem's callbacks.

// Index loops mirror the maths (several arrays indexed together); iterator chains would not
// make them clearer.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use algorithms::nlp::{
    HessianMode, InteriorPoint, NlpError, NlpProblem, NlpSettings, NlpSolution, NlpSolver,
    NlpStatus, SparsityPattern,
};

const INF: f64 = f64::INFINITY;

type Scalar = fn(&[f64]) -> f64;
type Vector = fn(&[f64], &mut [f64]);
type Hess = fn(&[f64], f64, &[f64], &mut [f64]);

/// A small problem with a dense Jacobian (row-major, `m x n`) and a dense lower-triangle Hessian
/// (row-major: (0,0), (1,0), (1,1), (2,0), ...).
#[derive(Clone)]
struct Dense {
    name: &'static str,
    n: usize,
    m: usize,
    x_l: Vec<f64>,
    x_u: Vec<f64>,
    g_l: Vec<f64>,
    g_u: Vec<f64>,
    x0: Vec<f64>,
    f: Scalar,
    grad: Vector,
    g: Vector,
    jac: Vector,
    hess: Hess,
}

impl NlpProblem for Dense {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.m
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        x_l.copy_from_slice(&self.x_l);
        x_u.copy_from_slice(&self.x_u);
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        g_l.copy_from_slice(&self.g_l);
        g_u.copy_from_slice(&self.g_u);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.x0);
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        (self.f)(x)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        (self.grad)(x, grad)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        (self.g)(x, g)
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let mut p = SparsityPattern::new();
        for i in 0..self.m {
            for j in 0..self.n {
                p.push(i, j);
            }
        }
        p
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        (self.jac)(x, values)
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        let mut p = SparsityPattern::new();
        for i in 0..self.n {
            for j in 0..=i {
                p.push(i, j);
            }
        }
        Some(p)
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        (self.hess)(x, sigma, lambda, values)
    }
}

fn problem_hs071() -> Dense {
    Dense {
        name: "HS71",
        n: 4,
        m: 2,
        x_l: vec![1.0; 4],
        x_u: vec![5.0; 4],
        g_l: vec![25.0, 40.0],
        g_u: vec![INF, 40.0],
        x0: vec![1.0, 5.0, 5.0, 1.0],
        f: |x| x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2],
        grad: |x, g| {
            g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
            g[1] = x[0] * x[3];
            g[2] = x[0] * x[3] + 1.0;
            g[3] = x[0] * (x[0] + x[1] + x[2]);
        },
        g: |x, g| {
            g[0] = x[0] * x[1] * x[2] * x[3];
            g[1] = x.iter().map(|v| v * v).sum();
        },
        jac: |x, v| {
            v[0] = x[1] * x[2] * x[3];
            v[1] = x[0] * x[2] * x[3];
            v[2] = x[0] * x[1] * x[3];
            v[3] = x[0] * x[1] * x[2];
            for j in 0..4 {
                v[4 + j] = 2.0 * x[j];
            }
        },
        hess: |x, s, l, v| {
            // (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3)
            v[0] = s * 2.0 * x[3] + 2.0 * l[1];
            v[1] = s * x[3] + l[0] * x[2] * x[3];
            v[2] = 2.0 * l[1];
            v[3] = s * x[3] + l[0] * x[1] * x[3];
            v[4] = l[0] * x[0] * x[3];
            v[5] = 2.0 * l[1];
            v[6] = s * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
            v[7] = s * x[0] + l[0] * x[0] * x[2];
            v[8] = s * x[0] + l[0] * x[0] * x[1];
            v[9] = 2.0 * l[1];
        },
    }
}

fn problem_hs076() -> Dense {
    Dense {
        name: "HS76",
        n: 4,
        m: 3,
        x_l: vec![0.0; 4],
        x_u: vec![INF; 4],
        g_l: vec![-INF, -INF, 1.5],
        g_u: vec![5.0, 4.0, INF],
        x0: vec![0.5; 4],
        f: |x| {
            x[0] * x[0] + 0.5 * x[1] * x[1] + x[2] * x[2] + 0.5 * x[3] * x[3] - x[0] * x[2]
                + x[2] * x[3]
                - x[0]
                - 3.0 * x[1]
                + x[2]
                - x[3]
        },
        grad: |x, g| {
            g[0] = 2.0 * x[0] - x[2] - 1.0;
            g[1] = x[1] - 3.0;
            g[2] = 2.0 * x[2] - x[0] + x[3] + 1.0;
            g[3] = x[3] + x[2] - 1.0;
        },
        g: |x, g| {
            g[0] = x[0] + 2.0 * x[1] + x[2] + x[3];
            g[1] = 3.0 * x[0] + x[1] + 2.0 * x[2] - x[3];
            g[2] = x[1] + 4.0 * x[2];
        },
        jac: |_, v| {
            v.copy_from_slice(&[1.0, 2.0, 1.0, 1.0, 3.0, 1.0, 2.0, -1.0, 0.0, 1.0, 4.0, 0.0]);
        },
        hess: |_, s, _, v| {
            v.copy_from_slice(&[2.0 * s, 0.0, s, -s, 0.0, 2.0 * s, 0.0, 0.0, s, s]);
        },
    }
}

fn problem_hs035() -> Dense {
    Dense {
        name: "HS35",
        n: 3,
        m: 1,
        x_l: vec![0.0; 3],
        x_u: vec![INF; 3],
        g_l: vec![-INF],
        g_u: vec![3.0],
        x0: vec![0.5; 3],
        f: |x| {
            9.0 - 8.0 * x[0] - 6.0 * x[1] - 4.0 * x[2]
                + 2.0 * x[0] * x[0]
                + 2.0 * x[1] * x[1]
                + x[2] * x[2]
                + 2.0 * x[0] * x[1]
                + 2.0 * x[0] * x[2]
        },
        grad: |x, g| {
            g[0] = -8.0 + 4.0 * x[0] + 2.0 * x[1] + 2.0 * x[2];
            g[1] = -6.0 + 4.0 * x[1] + 2.0 * x[0];
            g[2] = -4.0 + 2.0 * x[2] + 2.0 * x[0];
        },
        g: |x, g| g[0] = x[0] + x[1] + 2.0 * x[2],
        jac: |_, v| v.copy_from_slice(&[1.0, 1.0, 2.0]),
        hess: |_, s, _, v| v.copy_from_slice(&[4.0 * s, 2.0 * s, 4.0 * s, 2.0 * s, 0.0, 2.0 * s]),
    }
}

fn problem_hs039() -> Dense {
    Dense {
        name: "HS39",
        n: 4,
        m: 2,
        x_l: vec![-INF; 4],
        x_u: vec![INF; 4],
        g_l: vec![0.0, 0.0],
        g_u: vec![0.0, 0.0],
        x0: vec![2.0; 4],
        f: |x| -x[0],
        grad: |_, g| g.copy_from_slice(&[-1.0, 0.0, 0.0, 0.0]),
        g: |x, g| {
            g[0] = x[1] - x[0].powi(3) - x[2] * x[2];
            g[1] = x[0] * x[0] - x[1] - x[3] * x[3];
        },
        jac: |x, v| {
            v.copy_from_slice(&[
                -3.0 * x[0] * x[0],
                1.0,
                -2.0 * x[2],
                0.0,
                2.0 * x[0],
                -1.0,
                0.0,
                -2.0 * x[3],
            ]);
        },
        hess: |x, _, l, v| {
            v.fill(0.0);
            v[0] = -6.0 * x[0] * l[0] + 2.0 * l[1];
            v[5] = -2.0 * l[0];
            v[9] = -2.0 * l[1];
        },
    }
}

fn problem_hs006() -> Dense {
    Dense {
        name: "HS6",
        n: 2,
        m: 1,
        x_l: vec![-INF; 2],
        x_u: vec![INF; 2],
        g_l: vec![0.0],
        g_u: vec![0.0],
        x0: vec![-1.2, 1.0],
        f: |x| (1.0 - x[0]).powi(2),
        grad: |x, g| {
            g[0] = -2.0 * (1.0 - x[0]);
            g[1] = 0.0;
        },
        g: |x, g| g[0] = 10.0 * (x[1] - x[0] * x[0]),
        jac: |x, v| v.copy_from_slice(&[-20.0 * x[0], 10.0]),
        hess: |_, s, l, v| v.copy_from_slice(&[2.0 * s - 20.0 * l[0], 0.0, 0.0]),
    }
}

fn problem_rosenbrock() -> Dense {
    Dense {
        name: "Rosenbrock",
        n: 2,
        m: 0,
        x_l: vec![-INF; 2],
        x_u: vec![INF; 2],
        g_l: vec![],
        g_u: vec![],
        x0: vec![-1.2, 1.0],
        f: |x| 100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2),
        grad: |x, g| {
            g[0] = -400.0 * x[0] * (x[1] - x[0] * x[0]) - 2.0 * (1.0 - x[0]);
            g[1] = 200.0 * (x[1] - x[0] * x[0]);
        },
        g: |_, _| {},
        jac: |_, _| {},
        hess: |x, s, _, v| {
            v[0] = s * (1200.0 * x[0] * x[0] - 400.0 * x[1] + 2.0);
            v[1] = s * (-400.0 * x[0]);
            v[2] = s * 200.0;
        },
    }
}

/// `x1^2 + x2^2 <= 1` and `x1 + x2 >= 3` cannot both hold.
fn problem_infeasible() -> Dense {
    Dense {
        name: "infeasible",
        n: 2,
        m: 2,
        x_l: vec![-INF; 2],
        x_u: vec![INF; 2],
        g_l: vec![-INF, 3.0],
        g_u: vec![1.0, INF],
        x0: vec![0.5, 0.5],
        f: |x| (x[0] - 2.0).powi(2) + x[1] * x[1],
        grad: |x, g| {
            g[0] = 2.0 * (x[0] - 2.0);
            g[1] = 2.0 * x[1];
        },
        g: |x, g| {
            g[0] = x[0] * x[0] + x[1] * x[1];
            g[1] = x[0] + x[1];
        },
        jac: |x, v| v.copy_from_slice(&[2.0 * x[0], 2.0 * x[1], 1.0, 1.0]),
        hess: |_, s, l, v| v.copy_from_slice(&[2.0 * s + 2.0 * l[0], 0.0, 2.0 * s + 2.0 * l[0]]),
    }
}

/// The first-order KKT residuals of `sol` recomputed from the callbacks: stationarity, primal
/// feasibility, multiplier signs and complementarity (max norms).
fn kkt_residuals(p: &mut dyn NlpProblem, sol: &NlpSolution) -> (f64, f64, f64) {
    let (n, m) = (p.num_variables(), p.num_constraints());
    let x = &sol.x;
    let mut grad = vec![0.0; n];
    p.gradient(x, &mut grad);
    let jp = p.jacobian_structure();
    let mut jv = vec![0.0; jp.nnz()];
    p.jacobian_values(x, &mut jv);
    let mut r = grad.clone();
    for k in 0..jp.nnz() {
        r[jp.cols[k]] += jv[k] * sol.constraint_multipliers[jp.rows[k]];
    }
    for j in 0..n {
        r[j] += sol.upper_bound_multipliers[j] - sol.lower_bound_multipliers[j];
    }
    let stationarity = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let (mut x_l, mut x_u) = (vec![0.0; n], vec![0.0; n]);
    p.variable_bounds(&mut x_l, &mut x_u);
    let (mut g_l, mut g_u) = (vec![0.0; m], vec![0.0; m]);
    p.constraint_bounds(&mut g_l, &mut g_u);
    let mut g = vec![0.0; m];
    p.constraints(x, &mut g);
    let mut feas: f64 = 0.0;
    let mut compl: f64 = 0.0;
    for j in 0..n {
        feas = feas.max(x_l[j] - x[j]).max(x[j] - x_u[j]);
        let (zl, zu) = (
            sol.lower_bound_multipliers[j],
            sol.upper_bound_multipliers[j],
        );
        compl = compl.max(-zl).max(-zu);
        if x_l[j].is_finite() {
            compl = compl.max((zl * (x[j] - x_l[j])).abs());
        } else {
            compl = compl.max(zl.abs());
        }
        if x_u[j].is_finite() {
            compl = compl.max((zu * (x_u[j] - x[j])).abs());
        } else {
            compl = compl.max(zu.abs());
        }
    }
    for i in 0..m {
        feas = feas.max(g_l[i] - g[i]).max(g[i] - g_u[i]);
        let l = sol.constraint_multipliers[i];
        if g_l[i] != g_u[i] {
            // lambda > 0 pushes against the upper bound, lambda < 0 against the lower one.
            let (lu, ll) = (l.max(0.0), (-l).max(0.0));
            compl = compl.max(if g_u[i].is_finite() {
                (lu * (g_u[i] - g[i])).abs()
            } else {
                lu
            });
            compl = compl.max(if g_l[i].is_finite() {
                (ll * (g[i] - g_l[i])).abs()
            } else {
                ll
            });
        }
    }
    (stationarity, feas, compl)
}

fn settings(mode: HessianMode) -> NlpSettings {
    NlpSettings {
        hessian: mode,
        ..NlpSettings::default()
    }
}

/// The backends to run: the pure-Rust one always, IPOPT under the feature.
fn backends(mode: HessianMode) -> Vec<Box<dyn NlpSolver>> {
    #[allow(unused_mut)]
    let mut v: Vec<Box<dyn NlpSolver>> =
        vec![Box::new(InteriorPoint::new(settings(mode)).unwrap())];
    #[cfg(feature = "ipopt")]
    v.push(Box::new(
        algorithms::nlp::Ipopt::new(settings(mode)).unwrap(),
    ));
    v
}

fn mode_name(mode: HessianMode) -> &'static str {
    match mode {
        HessianMode::Exact => "exact",
        HessianMode::LimitedMemory => "l-bfgs",
    }
}

/// Solves `make()` with every backend and both Hessian modes; checks the optimum and the KKT
/// conditions; returns the solutions.
fn check_optimum(make: fn() -> Dense, f_star: f64, x_star: &[f64]) -> Vec<(String, NlpSolution)> {
    let mut out = Vec::new();
    for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
        for mut solver in backends(mode) {
            let mut p = make();
            let sol = solver.solve(&mut p).unwrap();
            let label = format!("{} {} {}", p.name, solver.name(), mode_name(mode));
            let f_err = (sol.objective - f_star).abs() / f_star.abs().max(1.0);
            let x_err = sol
                .x
                .iter()
                .zip(x_star)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            let (st, fe, co) = kkt_residuals(&mut p, &sol);
            println!(
                "{label:40} status {:?} iters {:3} f {:.10} |f-f*|/max(1,|f*|) {f_err:.1e} |x-x*| {x_err:.1e} \
                 kkt: stat {st:.1e} feas {fe:.1e} compl {co:.1e} time {:.2?}",
                sol.status, sol.iterations, sol.objective, sol.wall_time
            );
            assert_eq!(sol.status, NlpStatus::Converged, "{label}: {}", sol.message);
            assert!(
                f_err <= 1e-6,
                "{label}: objective {} vs {f_star}",
                sol.objective
            );
            assert!(x_err <= 1e-5, "{label}: x {:?} vs {x_star:?}", sol.x);
            // Feasibility within the bound relaxation (1e-8 relative, as IPOPT's bound_relax_factor).
            assert!(
                st <= 1e-6 && fe <= 1e-6 && co <= 1e-6,
                "{label}: KKT residuals {st:e} {fe:e} {co:e}"
            );
            assert!(sol.constraint_violation <= 1e-6);
            out.push((label, sol));
        }
    }
    // Cross-check the backends (and modes) against each other.
    let f0 = out[0].1.objective;
    for (label, s) in &out {
        assert!(
            (s.objective - f0).abs() <= 1e-6 * f0.abs().max(1.0),
            "{label}: {} vs {f0}",
            s.objective
        );
    }
    out
}

#[test]
fn hs071() {
    check_optimum(
        problem_hs071,
        17.0140173,
        &[1.0, 4.742999637, 3.821149984, 1.379408291],
    );
}

#[test]
fn hs071_with_fixed_variable() {
    // x1 sits at its lower bound 1 at the optimum, so fixing it changes nothing.
    check_optimum(
        || {
            let mut p = problem_hs071();
            p.name = "HS71 (x1 fixed)";
            p.x_u[0] = 1.0;
            p
        },
        17.0140173,
        &[1.0, 4.742999637, 3.821149984, 1.379408291],
    );
}

#[test]
fn hs076() {
    // The exact optimum is (3, 23, 0, 6)/11 with f* = -103/22.
    check_optimum(
        problem_hs076,
        -4.681818181,
        &[3.0 / 11.0, 23.0 / 11.0, 0.0, 6.0 / 11.0],
    );
}

#[test]
fn hs035() {
    check_optimum(problem_hs035, 1.0 / 9.0, &[4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0]);
}

#[test]
fn hs039() {
    check_optimum(problem_hs039, -1.0, &[1.0, 1.0, 0.0, 0.0]);
}

#[test]
fn hs006() {
    check_optimum(problem_hs006, 0.0, &[1.0, 1.0]);
}

#[test]
fn rosenbrock_unconstrained() {
    check_optimum(problem_rosenbrock, 0.0, &[1.0, 1.0]);
}

#[test]
fn infeasible_constraints_are_reported() {
    for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
        for mut solver in backends(mode) {
            let mut p = problem_infeasible();
            let sol = solver.solve(&mut p).unwrap();
            println!(
                "infeasible {} {}: status {:?} ({}) iters {} violation {:.3e}",
                solver.name(),
                mode_name(mode),
                sol.status,
                sol.message,
                sol.iterations,
                sol.constraint_violation
            );
            assert_eq!(sol.status, NlpStatus::Infeasible, "{}", sol.message);
            // The closest the two sets come: the disc's boundary point (1/sqrt 2, 1/sqrt 2) is at
            // distance 3 - sqrt 2 (in x1 + x2) from the half-plane.
            assert!(sol.constraint_violation > 0.1);
        }
    }
}

#[test]
fn iteration_limit_is_reported() {
    for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
        let s = NlpSettings {
            max_iterations: 2,
            ..settings(mode)
        };
        #[allow(unused_mut)]
        let mut solvers: Vec<Box<dyn NlpSolver>> =
            vec![Box::new(InteriorPoint::new(s.clone()).unwrap())];
        #[cfg(feature = "ipopt")]
        solvers.push(Box::new(algorithms::nlp::Ipopt::new(s.clone()).unwrap()));
        for mut solver in solvers {
            let sol = solver.solve(&mut problem_hs071()).unwrap();
            assert_eq!(
                sol.status,
                NlpStatus::IterationLimit,
                "{} {}",
                solver.name(),
                sol.message
            );
            assert_eq!(sol.iterations, 2, "{}", solver.name());
            assert!(sol.x.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn misuse_is_an_error() {
    let mut solver = InteriorPoint::new(NlpSettings::default()).unwrap();
    let mut p = problem_hs071();
    p.x0[2] = f64::NAN;
    assert_eq!(
        solver.solve(&mut p),
        Err(NlpError::NonFinite {
            callback: "initial_point",
            index: 2
        })
    );

    let mut p = problem_hs071();
    p.f = |_| f64::NAN;
    assert_eq!(
        solver.solve(&mut p),
        Err(NlpError::NonFinite {
            callback: "objective",
            index: 0
        })
    );

    let mut p = problem_hs071();
    p.x_l[1] = 6.0;
    assert!(matches!(
        solver.solve(&mut p),
        Err(NlpError::InvalidBounds {
            what: "variable",
            index: 1,
            ..
        })
    ));

    /// A problem without a Hessian whose Jacobian pattern (if `.1`) names a constraint that
    /// does not exist.
    struct BadPattern(Dense, bool);
    impl NlpProblem for BadPattern {
        fn num_variables(&self) -> usize {
            self.0.num_variables()
        }
        fn num_constraints(&self) -> usize {
            self.0.num_constraints()
        }
        fn variable_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            self.0.variable_bounds(l, u)
        }
        fn constraint_bounds(&self, l: &mut [f64], u: &mut [f64]) {
            self.0.constraint_bounds(l, u)
        }
        fn initial_point(&self, x: &mut [f64]) {
            self.0.initial_point(x)
        }
        fn objective(&mut self, x: &[f64]) -> f64 {
            self.0.objective(x)
        }
        fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
            self.0.gradient(x, g)
        }
        fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
            self.0.constraints(x, g)
        }
        fn jacobian_structure(&self) -> SparsityPattern {
            if self.1 {
                SparsityPattern::from_entries(vec![0, 7], vec![0, 0])
            } else {
                self.0.jacobian_structure()
            }
        }
        fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) {
            if self.1 {
                v.fill(1.0)
            } else {
                self.0.jacobian_values(x, v)
            }
        }
    }
    let lbfgs = NlpSettings {
        hessian: HessianMode::LimitedMemory,
        ..NlpSettings::default()
    };
    assert!(matches!(
        InteriorPoint::new(lbfgs.clone())
            .unwrap()
            .solve(&mut BadPattern(problem_hs071(), true)),
        Err(NlpError::PatternOutOfRange {
            what: "jacobian_structure",
            entry: 1,
            ..
        })
    ));
    // Exact Hessians from a problem without one; L-BFGS is fine.
    let mut no_hessian = BadPattern(problem_hs071(), false);
    assert_eq!(
        solver.solve(&mut no_hessian),
        Err(NlpError::HessianUnavailable)
    );
    let sol = InteriorPoint::new(lbfgs)
        .unwrap()
        .solve(&mut no_hessian)
        .unwrap();
    assert_eq!(sol.status, NlpStatus::Converged);

    assert!(InteriorPoint::new(NlpSettings {
        tolerance: 0.0,
        ..NlpSettings::default()
    })
    .is_err());

    #[cfg(feature = "ipopt")]
    {
        let mut ipopt = algorithms::nlp::Ipopt::new(NlpSettings::default()).unwrap();
        let mut p = problem_hs071();
        p.f = |_| f64::NAN;
        assert_eq!(
            ipopt.solve(&mut p),
            Err(NlpError::NonFinite {
                callback: "objective",
                index: 0
            })
        );
        let mut p = problem_hs071();
        p.jac = |_, v| v.fill(f64::INFINITY);
        assert!(matches!(
            ipopt.solve(&mut p),
            Err(NlpError::NonFinite {
                callback: "jacobian_values",
                ..
            })
        ));
        assert_eq!(
            ipopt.solve(&mut BadPattern(problem_hs071(), false)),
            Err(NlpError::HessianUnavailable)
        );
    }
}

#[test]
fn settings_deserialise_strictly() {
    use serde::de::value::{Error, MapDeserializer};
    use serde::Deserialize;
    let read = |entries: Vec<(&'static str, &'static str)>| {
        NlpSettings::deserialize(MapDeserializer::<_, Error>::new(entries.into_iter()))
    };
    let s = read(vec![("hessian", "limited_memory")]).unwrap();
    assert_eq!(s.hessian, HessianMode::LimitedMemory);
    assert_eq!(s.tolerance, NlpSettings::default().tolerance);
    assert!(read(vec![("hessian", "bfgs")]).is_err());
    assert!(
        read(vec![("tolerence", "1e-6")]).is_err(),
        "unknown fields are rejected"
    );
    assert!(NlpSettings::default().validate().is_ok());
}

/// Pendulum swing-up by direct transcription: `N` knots of `(theta, omega, u)` (the last knot
/// without `u`), semi-implicit Euler defects `omega+ = omega + dt (u - sin theta)`,
/// `theta+ = theta + dt omega+`, rest at the bottom to rest at the top, `|u| <= u_max`, and the
/// cost `dt sum u^2`.
#[derive(Clone)]
pub struct Pendulum {
    knots: usize,
    dt: f64,
    u_max: f64,
}

impl Pendulum {
    fn th(k: usize) -> usize {
        3 * k
    }
    fn om(k: usize) -> usize {
        3 * k + 1
    }
    fn u(k: usize) -> usize {
        3 * k + 2
    }
}

impl NlpProblem for Pendulum {
    fn num_variables(&self) -> usize {
        3 * self.knots + 2
    }
    fn num_constraints(&self) -> usize {
        2 * self.knots
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        x_l.fill(-INF);
        x_u.fill(INF);
        for k in 0..self.knots {
            x_l[Self::u(k)] = -self.u_max;
            x_u[Self::u(k)] = self.u_max;
        }
        let last = self.knots;
        for (j, v) in [
            (Self::th(0), 0.0),
            (Self::om(0), 0.0),
            (Self::th(last), std::f64::consts::PI),
            (Self::om(last), 0.0),
        ] {
            x_l[j] = v;
            x_u[j] = v;
        }
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        g_l.fill(0.0);
        g_u.fill(0.0);
    }
    fn initial_point(&self, x: &mut [f64]) {
        let n = self.knots;
        for k in 0..=n {
            x[Self::th(k)] = std::f64::consts::PI * k as f64 / n as f64;
            x[Self::om(k)] = 0.0;
            if k < n {
                x[Self::u(k)] = 0.0;
            }
        }
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        (0..self.knots)
            .map(|k| self.dt * x[Self::u(k)].powi(2))
            .sum()
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        for k in 0..self.knots {
            grad[Self::u(k)] = 2.0 * self.dt * x[Self::u(k)];
        }
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let dt = self.dt;
        for k in 0..self.knots {
            let om_next = x[Self::om(k + 1)];
            g[2 * k] = om_next - x[Self::om(k)] - dt * (x[Self::u(k)] - x[Self::th(k)].sin());
            g[2 * k + 1] = x[Self::th(k + 1)] - x[Self::th(k)] - dt * om_next;
        }
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let mut p = SparsityPattern::new();
        for k in 0..self.knots {
            for j in [Self::om(k + 1), Self::om(k), Self::u(k), Self::th(k)] {
                p.push(2 * k, j);
            }
            for j in [Self::th(k + 1), Self::th(k), Self::om(k + 1)] {
                p.push(2 * k + 1, j);
            }
        }
        p
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) {
        let dt = self.dt;
        for k in 0..self.knots {
            let o = 7 * k;
            v[o..o + 7].copy_from_slice(&[
                1.0,
                -1.0,
                -dt,
                dt * x[Self::th(k)].cos(),
                1.0,
                -1.0,
                -dt,
            ]);
        }
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        let mut p = SparsityPattern::new();
        for k in 0..self.knots {
            p.push(Self::u(k), Self::u(k));
            p.push(Self::th(k), Self::th(k));
        }
        Some(p)
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], v: &mut [f64]) {
        for k in 0..self.knots {
            v[2 * k] = 2.0 * self.dt * sigma;
            v[2 * k + 1] = -self.dt * x[Self::th(k)].sin() * lambda[2 * k];
        }
    }
}

/// `min -x^T Q x s.t. ||x||^2 = 1` with a dense positive definite `Q`: the optimum is
/// `-lambda_max(Q)` at the top eigenvector. The dense Hessian makes the KKT factor dense, so
/// faer takes its supernodal path, and the problem is nonconvex, so the inertia correction
/// works there too.
struct Rayleigh {
    q: nalgebra::DMatrix<f64>,
}

impl NlpProblem for Rayleigh {
    fn num_variables(&self) -> usize {
        self.q.nrows()
    }
    fn num_constraints(&self) -> usize {
        1
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        x_l.fill(-INF);
        x_u.fill(INF);
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        g_l[0] = 1.0;
        g_u[0] = 1.0;
    }
    fn initial_point(&self, x: &mut [f64]) {
        let n = x.len();
        for (i, v) in x.iter_mut().enumerate() {
            *v = (1.0 + (i % 3) as f64) / (n as f64).sqrt();
        }
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        let x = nalgebra::DVector::from_column_slice(x);
        -(x.transpose() * &self.q * &x)[0]
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        let g = &self.q * nalgebra::DVector::from_column_slice(x) * -2.0;
        grad.copy_from_slice(g.as_slice());
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x.iter().map(|v| v * v).sum();
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let n = self.q.nrows();
        SparsityPattern::from_entries(vec![0; n], (0..n).collect())
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        for (v, xi) in values.iter_mut().zip(x) {
            *v = 2.0 * xi;
        }
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        let mut p = SparsityPattern::new();
        for i in 0..self.q.nrows() {
            for j in 0..=i {
                p.push(i, j);
            }
        }
        Some(p)
    }
    fn hessian_values(&mut self, _: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let mut k = 0;
        for i in 0..self.q.nrows() {
            for j in 0..=i {
                values[k] =
                    -2.0 * sigma * self.q[(i, j)] + if i == j { 2.0 * lambda[0] } else { 0.0 };
                k += 1;
            }
        }
    }
}

#[test]
fn dense_nonconvex_rayleigh_quotient() {
    let n = 150;
    // A fixed pseudo-random matrix (a linear congruential generator keeps the test self-contained).
    let mut state: u64 = 12345;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let a = nalgebra::DMatrix::<f64>::from_fn(n, n, |_, _| next());
    let q = a.transpose() * &a / n as f64 + nalgebra::DMatrix::<f64>::identity(n, n);
    let eig = nalgebra::SymmetricEigen::new(q.clone());
    let lmax = eig.eigenvalues.max();
    for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
        for mut solver in backends(mode) {
            let mut p = Rayleigh { q: q.clone() };
            let sol = solver.solve(&mut p).unwrap();
            let (st, fe, co) = kkt_residuals(&mut p, &sol);
            let f_err = (sol.objective + lmax).abs() / lmax;
            println!(
                "Rayleigh n={n} {} {}: status {:?} iters {} f {:.10} (f* {:.10}) rel err {f_err:.1e} time {:.2?} \
                 kkt: stat {st:.1e} feas {fe:.1e} compl {co:.1e}",
                solver.name(),
                mode_name(mode),
                sol.status,
                sol.iterations,
                sol.objective,
                -lmax,
                sol.wall_time
            );
            assert_eq!(sol.status, NlpStatus::Converged, "{}", sol.message);
            assert!(f_err <= 1e-6);
            assert!(
                st <= 1e-6 && fe <= 1e-7 && co <= 1e-6,
                "KKT residuals {st:e} {fe:e} {co:e}"
            );
        }
    }
}

#[test]
fn pendulum_swing_up_200_knots() {
    let make = || Pendulum {
        knots: 200,
        dt: 0.05,
        u_max: 0.5,
    };
    let mut results = Vec::new();
    for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
        for mut solver in backends(mode) {
            let mut p = make();
            let t = Instant::now();
            let sol = solver.solve(&mut p).unwrap();
            let elapsed = t.elapsed();
            let (st, fe, co) = kkt_residuals(&mut p, &sol);
            println!(
                "pendulum N=200 ({} vars, {} cons) {} {}: status {:?} iters {} f {:.10} time {:.1?} \
                 kkt: stat {st:.1e} feas {fe:.1e} compl {co:.1e}",
                p.num_variables(),
                p.num_constraints(),
                solver.name(),
                mode_name(mode),
                sol.status,
                sol.iterations,
                sol.objective,
                elapsed
            );
            assert_eq!(sol.status, NlpStatus::Converged, "{}", sol.message);
            assert!(
                st <= 1e-6 && fe <= 1e-7 && co <= 1e-6,
                "KKT residuals {st:e} {fe:e} {co:e}"
            );
            results.push(sol);
        }
    }
    // Every backend and mode reaches the same local optimum.
    let f0 = results[0].objective;
    for s in &results {
        assert!(
            (s.objective - f0).abs() <= 1e-6 * f0.abs().max(1.0),
            "{} vs {f0}",
            s.objective
        );
    }
    // Scaling of the sparse path: ten times the knots (same horizon, finer steps).
    let mut solver = InteriorPoint::new(settings(HessianMode::Exact)).unwrap();
    for knots in [1000, 2000] {
        let mut p = Pendulum {
            knots,
            dt: 10.0 / knots as f64,
            u_max: 0.5,
        };
        let sol = solver.solve(&mut p).unwrap();
        let (st, fe, co) = kkt_residuals(&mut p, &sol);
        println!(
            "pendulum N={knots} ({} vars, {} cons) interior-point exact: status {:?} iters {} f {:.10} time {:.1?} \
             kkt: stat {st:.1e} feas {fe:.1e} compl {co:.1e}",
            p.num_variables(),
            p.num_constraints(),
            sol.status,
            sol.iterations,
            sol.objective,
            sol.wall_time
        );
        assert_eq!(sol.status, NlpStatus::Converged, "{}", sol.message);
        assert!(
            st <= 1e-6 && fe <= 1e-7 && co <= 1e-6,
            "KKT residuals {st:e} {fe:e} {co:e}"
        );
    }
}

/// Regression test: IPOPT solves started from several threads at once crashed with SIGSEGV
/// (Debian's IPOPT uses MUMPS, which is not reentrant); the backend now runs one at a time.
#[cfg(feature = "ipopt")]
#[test]
fn ipopt_solves_from_several_threads_at_once() {
    let objectives: Vec<f64> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|_| {
                scope.spawn(|| {
                    let mut ipopt = algorithms::nlp::Ipopt::new(NlpSettings::default()).unwrap();
                    let mut p = problem_hs071();
                    let sol = ipopt.solve(&mut p).unwrap();
                    assert_eq!(sol.status, NlpStatus::Converged);
                    sol.objective
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for f in objectives {
        assert!((f - 17.0140173).abs() < 1e-6, "{f}");
    }
}

/// The finite-difference wrapper on HS71 (a dense 2 x 4 Jacobian): its gradient and Jacobian
/// against the hand-written ones, then solves with central-differenced first derivatives (exact
/// and L-BFGS Hessians, every backend) against the published optimum.
#[test]
fn hs071_with_finite_differences() {
    use algorithms::nlp::{
        solve_with, Colouring, DerivativeStrategy, Derivatives, FdScheme, FiniteDifferenceSettings,
        FiniteDifferences,
    };
    let x = [1.3, 4.2, 3.7, 1.9];
    let mut exact = problem_hs071();
    let (mut grad, mut jac) = (vec![0.0; 4], vec![0.0; 8]);
    exact.gradient(&x, &mut grad);
    exact.jacobian_values(&x, &mut jac);
    for (scheme, tol) in [(FdScheme::Forward, 1e-6), (FdScheme::Central, 1e-9)] {
        for colouring in [Colouring::CurtisPowellReid, Colouring::PerColumn] {
            let fd_settings = FiniteDifferenceSettings {
                scheme,
                colouring,
                ..FiniteDifferenceSettings::default()
            };
            let mut inner = problem_hs071();
            let mut fd = FiniteDifferences::new(&mut inner, fd_settings.clone());
            // A dense Jacobian: every column shares a row with every other.
            assert_eq!(fd.groups().groups.len(), 4);
            let (mut g_fd, mut j_fd) = (vec![0.0; 4], vec![0.0; 8]);
            fd.gradient(&x, &mut g_fd);
            fd.jacobian_values(&x, &mut j_fd);
            for (a, b) in g_fd.iter().zip(&grad).chain(j_fd.iter().zip(&jac)) {
                assert!(
                    (a - b).abs() <= tol * b.abs().max(1.0),
                    "{scheme:?} {colouring:?}: {a} vs {b}"
                );
            }
            let counts = fd.counts();
            let per_group = if scheme == FdScheme::Central { 2 } else { 1 };
            assert_eq!(counts.constraints, 4 * per_group);
            assert_eq!(counts.objective, 4 * per_group);
            // Solves with central differences only: with forward ones (error ~1e-7 here) the
            // pure-Rust interior point stalls short of the 1e-8 tolerance.
            if scheme == FdScheme::Forward {
                continue;
            }
            for mode in [HessianMode::Exact, HessianMode::LimitedMemory] {
                for mut solver in backends(mode) {
                    let mut p = problem_hs071();
                    let strategy = DerivativeStrategy {
                        derivatives: Derivatives::FiniteDifferences,
                        finite_differences: fd_settings.clone(),
                        ..DerivativeStrategy::default()
                    };
                    let sol = solve_with(solver.as_mut(), &mut p, &strategy).unwrap();
                    let label = format!("{} {scheme:?} {colouring:?} {mode:?}", solver.name());
                    assert_eq!(sol.status, NlpStatus::Converged, "{label}: {}", sol.message);
                    assert!(
                        (sol.objective - 17.0140173).abs() <= 1e-6 * 17.0,
                        "{label}: {}",
                        sol.objective
                    );
                    let x_star = [1.0, 4.742999637, 3.821149984, 1.379408291];
                    for (a, b) in sol.x.iter().zip(&x_star) {
                        assert!((a - b).abs() <= 1e-5, "{label}: x {:?}", sol.x);
                    }
                }
            }
        }
    }
}
