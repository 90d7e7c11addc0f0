//! Under `--features ipopt`: the pure-Rust interior point and IPOPT on the same Draco segments
//! (issue 6's backend checks). Both converge to the same local optimum, IPOPT warm-started at the
//! pure-Rust optimum stops within a few iterations (a KKT check), and both optima pass a
//! feasibility check written against `robots` directly (`robots::discrete::step_with_wrench`,
//! `robots::contact::contact_terms`, the cone of eq. 37 and the limits written out, the output
//! from `frame_placement`), not against the transcription's residual functions.
//!
//! `growth_with_knots` (ignored, `--ignored --nocapture`) prints the time and iteration table
//! for N = 50 ... 800.
#![cfg(feature = "ipopt")]
#![allow(clippy::needless_range_loop)]

use algorithms::nlp::{
    InteriorPoint, Ipopt, NlpProblem, NlpSolution, NlpSolver, NlpStatus, WarmStart,
};
use algorithms::trajopt::{
    initial_guess, solve_segment, OutputMap, SegmentProblem, TrajoptSettings,
};
use fixtures::draco::{FRICTION as MU, HALF_LENGTH as DX};
use nalgebra::DVector;
use robots::contact::contact_terms;
use robots::discrete::step_with_wrench;
use robots::dynamics::{forward_kinematics, frame_placement};
use robots::{Contact, Data, Model};

struct Setup {
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
    x0: DVector<f64>,
    y0: DVector<f64>,
}

fn setup() -> Setup {
    let (model, contacts) = fixtures::draco::scene();
    let output = fixtures::draco::body_output(&model);
    let q = fixtures::draco::balanced_q(&model, &contacts);
    let x0 = fixtures::draco::at_rest(&q);
    let y0 = output.value(&model, &q);
    Setup {
        model,
        contacts,
        output,
        x0,
        y0,
    }
}

/// The backends are compared on the free-end segments of issue 6 (targets ahead of the balanced
/// start, where a segment that ends at rest is infeasible: the COM is already near the toe).
fn settings(knots: usize) -> TrajoptSettings {
    TrajoptSettings {
        knots,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        end: algorithms::trajopt::EndCondition::Free,
        ..TrajoptSettings::default()
    }
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// Every constraint at every knot, from `robots` directly. Returns (max dynamics defect, max
/// `|phi|`, `|f_y(q_N) - y^f|_inf`); panics on a violated bound, cone or start.
fn independent_check(s: &Setup, x: &[f64], n: usize, target: &DVector<f64>) -> (f64, f64, f64) {
    let (nv, nu, nc) = (6, 3, 3);
    let stride = 2 * nv + nu + nc;
    let tol = 1e-8;
    let dt = 0.01;
    let q = |k: usize| DVector::from_column_slice(&x[k * stride..k * stride + nv]);
    let qd = |k: usize| DVector::from_column_slice(&x[k * stride + nv..k * stride + 2 * nv]);
    let mut data = Data::new(&s.model);
    assert!((q(0) - s.x0.rows(0, nv)).amax() == 0.0 && (qd(0) - s.x0.rows(nv, nv)).amax() == 0.0);
    let (mut defect, mut phi): (f64, f64) = (0.0, 0.0);
    for k in 0..n {
        let u = DVector::from_column_slice(&x[k * stride + 2 * nv..k * stride + 2 * nv + nu]);
        let f = DVector::from_column_slice(&x[k * stride + 2 * nv + nu..(k + 1) * stride]);
        let (q1, qd1) =
            step_with_wrench(&s.model, &mut data, &s.contacts, &q(k), &qd(k), &u, &f, dt).unwrap();
        defect = defect
            .max((q1 - q(k + 1)).amax())
            .max((qd1 - qd(k + 1)).amax() * dt);
        // eq. 37 for the flat foot (sole axes = world axes while phi = 0).
        assert!(
            f[0].abs() <= MU * f[1] + tol && f[2].abs() <= DX * f[1] + tol,
            "knot {k}: wrench {f}"
        );
        for a in 0..nu {
            let limit = s.model.joints[s.model.actuated[a]].effort_limit;
            assert!(u[a].abs() <= limit + tol, "knot {k}: torque {}", u[a]);
        }
    }
    for k in 0..=n {
        let terms = contact_terms(&s.model, &mut data, &s.contacts, &q(k), &qd(k));
        phi = phi.max(terms.pose_error.amax());
        for (j, joint) in s.model.joints.iter().enumerate() {
            assert!(q(k)[j] >= joint.lower - tol && q(k)[j] <= joint.upper + tol);
            assert!(qd(k)[j].abs() <= joint.velocity_limit + tol);
        }
    }
    forward_kinematics(&s.model, &mut data, &q(n));
    let p = frame_placement(&s.model, &data, s.output.frame).translation;
    let out = (p[0] - target[0]).abs().max((p[2] - target[1]).abs());
    (defect, phi, out)
}

struct Comparison {
    rust: NlpSolution,
    ipopt: NlpSolution,
    warm: NlpSolution,
    size: (usize, usize),
}

/// One segment of `n` intervals toward `y0 + offset`, solved by both backends from the same
/// start, then IPOPT warm-started at the pure-Rust optimum.
fn compare(s: &Setup, n: usize, offset: &[f64; 2]) -> Comparison {
    let target = &s.y0 + DVector::from_column_slice(offset);
    let settings = settings(n);
    let guess = initial_guess(&s.model, &s.contacts, &s.output, &s.x0, &target, &settings);
    let mut p = SegmentProblem::new(
        &s.model,
        &s.contacts,
        &s.output,
        &s.x0,
        &target,
        &settings,
        guess,
    );
    let size = (p.num_variables(), p.num_constraints());
    let rust = InteriorPoint::new(settings.nlp.clone())
        .unwrap()
        .solve(&mut p)
        .unwrap();
    let mut ipopt_solver = Ipopt::new(settings.nlp.clone()).unwrap();
    let ipopt = ipopt_solver.solve(&mut p).unwrap();
    let warm = ipopt_solver
        .solve_warm(&mut p, &WarmStart::from(&rust))
        .unwrap();
    Comparison {
        rust,
        ipopt,
        warm,
        size,
    }
}

fn row(n: usize, offset: &[f64; 2], c: &Comparison) -> String {
    let t = |s: &NlpSolution| s.wall_time.as_secs_f64();
    format!(
        "N = {n:4} offset {offset:?} size {:?}: pure Rust {:?} {} it {:.3} s cost {:.12e} viol \
         {:.1e} | IPOPT {:?} {} it {:.3} s cost {:.12e} viol {:.1e} | time ratio {:.2} | warm \
         IPOPT {:?} {} it | load {}",
        c.size,
        c.rust.status,
        c.rust.iterations,
        t(&c.rust),
        c.rust.objective,
        c.rust.constraint_violation,
        c.ipopt.status,
        c.ipopt.iterations,
        t(&c.ipopt),
        c.ipopt.objective,
        c.ipopt.constraint_violation,
        t(&c.rust) / t(&c.ipopt),
        c.warm.status,
        c.warm.iterations,
        load()
    )
}

/// The agreement checks on one segment.
fn check_agreement(s: &Setup, n: usize, offset: &[f64; 2]) {
    let c = compare(s, n, offset);
    eprintln!("{}", row(n, offset, &c));
    assert_eq!(c.rust.status, NlpStatus::Converged);
    assert_eq!(c.ipopt.status, NlpStatus::Converged);
    assert_eq!(c.warm.status, NlpStatus::Converged);
    let rel = (c.rust.objective - c.ipopt.objective).abs() / c.ipopt.objective.abs();
    assert!(rel <= 1e-6, "relative cost difference {rel:.2e}");
    assert!(c.rust.constraint_violation <= 1e-8);
    assert!(c.ipopt.constraint_violation <= 1e-8);
    // KKT check: the pure-Rust optimum is (nearly) a fixed point of IPOPT.
    assert!(
        c.warm.iterations <= 3,
        "warm start took {} iterations",
        c.warm.iterations
    );
    let rel_w = (c.warm.objective - c.rust.objective).abs() / c.rust.objective.abs();
    assert!(rel_w <= 1e-7, "warm-started cost moved by {rel_w:.2e}");
    let target = &s.y0 + DVector::from_column_slice(offset);
    for (name, sol) in [("pure Rust", &c.rust), ("IPOPT", &c.ipopt)] {
        let (defect, phi, out) = independent_check(s, &sol.x, n, &target);
        eprintln!("  {name}: independent check: defect {defect:.1e}, phi {phi:.1e}, |y_N - y^f| {out:.2e}");
        assert!(defect <= 1e-7, "{name}: dynamics defect {defect:.2e}");
        assert!(phi <= 1e-8, "{name}: contact pose error {phi:.2e}");
        assert!(
            out <= 1e-3 + 1e-8,
            "{name}: final output {out:.2e} from the target"
        );
    }
}

#[test]
fn backends_agree_on_50_knot_segments() {
    let s = setup();
    for offset in [[0.02, 0.0], [0.03, -0.02], [0.05, 0.0]] {
        check_agreement(&s, 50, &offset);
    }
}

#[test]
fn backends_agree_on_a_200_knot_segment() {
    let s = setup();
    check_agreement(&s, 200, &[0.03, -0.02]);
}

/// `solve_segment` (the harness's entry point) gives the same optimum with either backend.
#[test]
fn solve_segment_with_either_backend_reaches_the_same_optimum() {
    let s = setup();
    let target = &s.y0 + DVector::from_vec(vec![0.02, 0.0]);
    let settings = settings(30);
    let mut rust = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let a = solve_segment(
        &s.model,
        &s.contacts,
        &s.output,
        &[],
        &s.x0,
        &target,
        &settings,
        &mut rust,
    )
    .unwrap();
    let mut ipopt = Ipopt::new(settings.nlp.clone()).unwrap();
    let b = solve_segment(
        &s.model,
        &s.contacts,
        &s.output,
        &[],
        &s.x0,
        &target,
        &settings,
        &mut ipopt,
    )
    .unwrap();
    assert_eq!(a.status, NlpStatus::Converged);
    assert_eq!(b.status, NlpStatus::Converged);
    let rel = (a.cost - b.cost).abs() / b.cost.abs();
    assert!(rel < 1e-6, "relative cost difference {rel}");
    let mut dq: f64 = 0.0;
    for k in 0..a.q.len() {
        dq = dq.max((&a.q[k] - &b.q[k]).amax());
    }
    assert!(dq < 1e-4, "trajectories differ by {dq}");
}

/// The "single NLP" cost curve: time and iterations for N = 50 ... 800 (dt = 0.01 s, target
/// 3 cm forward and 2 cm down). Run with `--ignored --nocapture`.
#[test]
#[ignore]
fn growth_with_knots() {
    let s = setup();
    for n in [50, 100, 200, 400, 800] {
        let c = compare(&s, n, &[0.03, -0.02]);
        eprintln!("{}", row(n, &[0.03, -0.02], &c));
    }
}
