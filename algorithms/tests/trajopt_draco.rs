//! Draco segments: start checks, the balanced start, the transcription's Jacobian, a segment,
//! staged against single. Every check here recomputes the constraints with code that does not
//! share the transcription's residual functions (`robots::contact::contact_terms`,
//! `robots::discrete::step_with_wrench`, the cone inequalities of eq. 37 written out).

#![allow(clippy::needless_range_loop)]

use algorithms::nlp::{InteriorPoint, NlpProblem, NlpStatus};
use algorithms::trajopt::{
    balanced_start, check_start, initial_guess, solve_segment, solve_single, solve_staged,
    BalanceSettings, ContactRule, OutputMap, SegmentProblem, SegmentResult, StartCheck,
    StartTolerances, TrajoptError, TrajoptSettings,
};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::contact::contact_terms;
use robots::discrete::step_with_wrench;
use robots::dynamics::{center_of_mass, gravity};
use robots::{load_robot, Contact, Data, Model, RobotRequest, WrenchCone};

const MU: f64 = 0.4;
const DX: f64 = 0.1;

fn q_init() -> DVector<f64> {
    DVector::from_vec(vec![0.352, 0.348, 0.0, -0.95, 2.2, -1.25])
}

struct Draco {
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
}

fn draco() -> Draco {
    let model = load_robot(&RobotRequest::named("draco_one_leg")).unwrap();
    let cone = WrenchCone::Planar {
        friction: MU,
        half_length: DX,
    };
    let contacts = vec![Contact::at_configuration(&model, "foot_sole", cone, &q_init()).unwrap()];
    let output = OutputMap {
        frame: model.frame_id("body").unwrap(),
        axes: vec![0, 2],
    };
    Draco {
        model,
        contacts,
        output,
    }
}

fn balanced(d: &Draco) -> DVector<f64> {
    let q = balanced_start(
        &d.model,
        &d.contacts,
        &q_init(),
        &BalanceSettings::default(),
    )
    .unwrap()
    .q;
    let mut x = DVector::zeros(12);
    x.rows_mut(0, 6).copy_from(&q);
    x
}

/// eq. 37 written out for a flat foot (world axes = sole axes), with a tolerance.
fn in_cone(f: &DVector<f64>, tol: f64) -> bool {
    f[0].abs() <= MU * f[1] + tol && f[2].abs() <= DX * f[1] + tol && f[1] >= -tol
}

#[test]
fn q_init_at_rest_is_an_infeasible_start_not_a_solver_failure() {
    let d = draco();
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q_init());
    let err = check_start(&d.model, &d.contacts, &x0, &StartTolerances::default()).unwrap_err();
    assert!(
        matches!(err, StartCheck::NoAdmissibleWrench { residual, .. } if residual > 1.0),
        "{err:?}"
    );
    let target = d.output.value(&d.model, &q_init()) + DVector::from_vec(vec![0.02, 0.0]);
    let mut solver = InteriorPoint::new(TrajoptSettings::default().nlp).unwrap();
    let r = solve_segment(
        &d.model,
        &d.contacts,
        &d.output,
        &x0,
        &target,
        &TrajoptSettings::default(),
        &mut solver,
    );
    assert!(matches!(
        r,
        Err(TrajoptError::Start(StartCheck::NoAdmissibleWrench { .. }))
    ));
    // And the reason is the one of DESIGN.md 4: the COM is beyond the sole edge.
    let mut data = Data::new(&d.model);
    let com = center_of_mass(&d.model, &mut data, &q_init());
    let sole = d.contacts[0].target.translation;
    assert!(com.x - sole.x > DX, "COM {} sole {}", com.x, sole.x);
}

#[test]
fn balanced_start_is_in_static_equilibrium_inside_the_cwc() {
    let d = draco();
    let x0 = balanced(&d);
    let q = x0.rows(0, 6).into_owned();
    let qd = DVector::zeros(6);
    let mut data = Data::new(&d.model);
    let terms = contact_terms(&d.model, &mut data, &d.contacts, &q, &qd);
    assert!(terms.pose_error.amax() < 1e-8, "phi {}", terms.pose_error);
    // Solve S^T u + J^T F = g(q) (6 equations, 6 unknowns: unique for Draco).
    let g = gravity(&d.model, &mut data, &q).clone();
    let mut a = DMatrix::zeros(6, 6);
    for (k, &j) in d.model.actuated.iter().enumerate() {
        a[(j, k)] = 1.0;
    }
    a.view_mut((0, 3), (6, 3))
        .copy_from(&terms.jacobian.transpose());
    let w = a.lu().solve(&g).unwrap();
    let f = w.rows(3, 3).into_owned();
    assert!(in_cone(&f, 0.0), "wrench {f}");
    for k in 0..3 {
        assert!(w[k].abs() <= 200.0, "torque {}", w[k]);
    }
    // The COM is over the sole (within d_x), and the wrench carries the weight.
    let com = center_of_mass(&d.model, &mut data, &q);
    let sole = d.contacts[0].target.translation;
    assert!(
        (com.x - sole.x).abs() <= DX,
        "COM {} sole {}",
        com.x,
        sole.x
    );
    assert!((f[1] - d.model.total_mass() * 9.81).abs() < 1e-6);
    // The start check accepts it.
    check_start(&d.model, &d.contacts, &x0, &StartTolerances::default()).unwrap();
    // Joint limits hold.
    for (j, joint) in d.model.joints.iter().enumerate() {
        assert!(q[j] >= joint.lower && q[j] <= joint.upper);
    }
    eprintln!("balanced q = {}", q.transpose());
}

#[test]
fn transcription_jacobian_matches_central_differences() {
    for terminal_velocity in [false, true] {
        derivatives_match_central_differences(terminal_velocity);
    }
}

fn derivatives_match_central_differences(terminal_velocity: bool) {
    let d = draco();
    let x0 = balanced(&d);
    let settings = TrajoptSettings {
        knots: 4,
        terminal_tolerance: Some(1e-3),
        q_v: algorithms::trajopt::Weight::Scalar(3.0),
        contact: ContactRule {
            terminal_velocity,
            ..ContactRule::default()
        },
        ..TrajoptSettings::default()
    };
    let target =
        d.output.value(&d.model, &x0.rows(0, 6).into_owned()) + DVector::from_vec(vec![0.02, 0.01]);
    let guess = initial_guess(&d.model, &d.contacts, &d.output, &x0, &target, &settings);
    let mut p = SegmentProblem::new(
        &d.model,
        &d.contacts,
        &d.output,
        &x0,
        &target,
        &settings,
        guess.clone(),
    );
    let (n, m) = (p.num_variables(), p.num_constraints());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let x: Vec<f64> = guess
        .iter()
        .map(|v| v + rng.random_range(-0.05..0.05) * (1.0 + v.abs() * 0.0))
        .collect();
    let pat = p.jacobian_structure();
    let mut vals = vec![0.0; pat.nnz()];
    p.jacobian_values(&x, &mut vals);
    let mut jac = DMatrix::<f64>::zeros(m, n);
    for e in 0..pat.nnz() {
        jac[(pat.rows[e], pat.cols[e])] += vals[e];
    }
    let h = 1e-6;
    let mut max_err: f64 = 0.0;
    let mut gp = vec![0.0; m];
    let mut gm = vec![0.0; m];
    for j in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j] += h;
        xm[j] -= h;
        p.constraints(&xp, &mut gp);
        p.constraints(&xm, &mut gm);
        for i in 0..m {
            let fd: f64 = (gp[i] - gm[i]) / (2.0 * h);
            max_err = max_err.max((fd - jac[(i, j)]).abs() / (1.0 + fd.abs()));
        }
    }
    assert!(max_err < 1e-6, "jacobian error {max_err}");
    // The gradient too.
    let mut grad = vec![0.0; n];
    p.gradient(&x, &mut grad);
    let mut gerr: f64 = 0.0;
    for j in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j] += h;
        xm[j] -= h;
        let fd = (p.objective(&xp) - p.objective(&xm)) / (2.0 * h);
        gerr = gerr.max((fd - grad[j]).abs() / (1.0 + fd.abs()));
    }
    assert!(gerr < 1e-6, "gradient error {gerr}");
    // The Hessian of the Lagrangian against central differences of its exact gradient
    // (objective gradient + J^T lambda), at random multipliers.
    let lambda: Vec<f64> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
    let sigma = 0.7;
    let hp = p.hessian_structure().unwrap();
    let mut hv = vec![0.0; hp.nnz()];
    p.hessian_values(&x, sigma, &lambda, &mut hv);
    let mut hess = DMatrix::<f64>::zeros(n, n);
    for e in 0..hp.nnz() {
        let (r, c) = (hp.rows[e].max(hp.cols[e]), hp.rows[e].min(hp.cols[e]));
        hess[(r, c)] += hv[e];
    }
    let lag_grad = |p: &mut SegmentProblem, x: &[f64]| -> Vec<f64> {
        let mut g = vec![0.0; n];
        p.gradient(x, &mut g);
        let mut v = vec![0.0; pat.nnz()];
        p.jacobian_values(x, &mut v);
        let mut out: Vec<f64> = g.iter().map(|gi| sigma * gi).collect();
        for e in 0..pat.nnz() {
            out[pat.cols[e]] += lambda[pat.rows[e]] * v[e];
        }
        out
    };
    let mut herr: f64 = 0.0;
    for j in 0..n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[j] += h;
        xm[j] -= h;
        let gp = lag_grad(&mut p, &xp);
        let gm = lag_grad(&mut p, &xm);
        for i in j..n {
            let fd: f64 = (gp[i] - gm[i]) / (2.0 * h);
            herr = herr.max((fd - hess[(i, j)]).abs() / (1.0 + fd.abs()));
        }
    }
    assert!(herr < 1e-5, "hessian error {herr}");
    eprintln!(
        "terminal velocity {terminal_velocity}: derivative errors: jacobian {max_err:.2e}, \
         gradient {gerr:.2e}, hessian {herr:.2e}"
    );
}

/// Independent feasibility check of a result: dynamics by `step_with_wrench`, contact by
/// `contact_terms`, cone and limits written out. Returns (max defect, max phi).
fn check_feasible(d: &Draco, r: &SegmentResult, tol: f64) -> (f64, f64) {
    let mut data = Data::new(&d.model);
    let (mut defect, mut phi): (f64, f64) = (0.0, 0.0);
    let n = r.u.len();
    for k in 0..n {
        let (q1, qd1) = step_with_wrench(
            &d.model,
            &mut data,
            &d.contacts,
            &r.q[k],
            &r.qd[k],
            &r.u[k],
            &r.f[k],
            r.dt,
        )
        .unwrap();
        defect = defect
            .max((&q1 - &r.q[k + 1]).amax())
            .max((&qd1 - &r.qd[k + 1]).amax() * r.dt);
        assert!(in_cone(&r.f[k], tol), "knot {k}: wrench {}", r.f[k]);
        for a in 0..3 {
            assert!(
                r.u[k][a].abs() <= 200.0 + tol,
                "knot {k}: torque {}",
                r.u[k][a]
            );
        }
    }
    for k in 0..=n {
        let terms = contact_terms(&d.model, &mut data, &d.contacts, &r.q[k], &r.qd[k]);
        phi = phi.max(terms.pose_error.amax());
        for (j, joint) in d.model.joints.iter().enumerate() {
            assert!(r.q[k][j] >= joint.lower - tol && r.q[k][j] <= joint.upper + tol);
        }
    }
    (defect, phi)
}

fn report(name: &str, r: &SegmentResult) {
    eprintln!(
        "{name}: status {:?}, {} iterations, cost {:.6e}, violation {:.2e}, {:.3} s, size {:?}, \
         velocity residual {:.2e}",
        r.status,
        r.iterations,
        r.cost,
        r.constraint_violation,
        r.wall_time.as_secs_f64(),
        r.size,
        r.velocity_residual
    );
}

#[test]
fn draco_segment_converges_feasibly_to_the_target() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let off: Vec<f64> = std::env::var("TRAJOPT_OFF")
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or(vec![0.02, 0.0]);
    let target = &y0 + DVector::from_vec(off);
    let settings = TrajoptSettings {
        knots: 30,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    let mut nlp = settings.nlp.clone();
    if std::env::var("TRAJOPT_PRINT").is_ok() {
        nlp.print_level = 1;
    }
    let mut solver = InteriorPoint::new(nlp).unwrap();
    let r = solve_segment(
        &d.model,
        &d.contacts,
        &d.output,
        &x0,
        &target,
        &settings,
        &mut solver,
    )
    .unwrap();
    report("segment", &r);
    assert_eq!(r.status, NlpStatus::Converged);
    let (defect, phi) = check_feasible(&d, &r, 1e-7);
    eprintln!("independent check: defect {defect:.2e}, phi {phi:.2e}");
    assert!(defect < 1e-7, "defect {defect}");
    assert!(phi < 1e-7, "phi {phi}");
    let yf = r.outputs.last().unwrap();
    assert!(
        (yf - &target).amax() <= 1e-3 + 1e-8,
        "final output {yf} target {target}"
    );
    assert!(r.velocity_residual < 0.1);
}

#[test]
fn staged_and_single_both_converge_on_a_short_problem() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let waypoints = vec![
        &y0 + DVector::from_vec(vec![0.01, 0.0]),
        &y0 + DVector::from_vec(vec![0.02, 0.0]),
    ];
    let settings = TrajoptSettings {
        knots: 15,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let staged = solve_staged(
        &d.model,
        &d.contacts,
        &d.output,
        &x0,
        &waypoints,
        &settings,
        &mut solver,
    )
    .unwrap();
    for (i, s) in staged.segments.iter().enumerate() {
        report(&format!("staged segment {i}"), s);
    }
    assert!(staged.converged);
    assert_eq!(staged.segments.len(), 2);
    // Each segment starts where the previous one ended.
    assert_eq!(
        staged.segments[1].q[0],
        *staged.segments[0].q.last().unwrap()
    );
    assert_eq!(
        staged.segments[1].qd[0],
        *staged.segments[0].qd.last().unwrap()
    );
    for s in &staged.segments {
        let (defect, phi) = check_feasible(&d, s, 1e-7);
        assert!(defect < 1e-7 && phi < 1e-7, "defect {defect} phi {phi}");
    }
    let single = solve_single(
        &d.model,
        &d.contacts,
        &d.output,
        &x0,
        waypoints.last().unwrap(),
        30,
        &settings,
        &mut solver,
    )
    .unwrap();
    report("single", &single.segments[0]);
    assert!(single.converged);
    let (defect, phi) = check_feasible(&d, &single.segments[0], 1e-7);
    assert!(defect < 1e-7 && phi < 1e-7, "defect {defect} phi {phi}");
    eprintln!(
        "staged: {} iterations, {:.3} s; single: {} iterations, {:.3} s",
        staged.total_iterations,
        staged.total_time.as_secs_f64(),
        single.total_iterations,
        single.total_time.as_secs_f64()
    );
    // Both move the output toward the final target.
    let goal = waypoints.last().unwrap();
    let e0 = (&y0 - goal).norm();
    let es = (staged.segments[1].outputs.last().unwrap() - goal).norm();
    let e1 = (single.segments[0].outputs.last().unwrap() - goal).norm();
    assert!(es <= 1.5e-3 && e1 <= 1.5e-3, "errors {e0} {es} {e1}");
}

#[test]
fn settings_round_trip_and_validation() {
    let s = TrajoptSettings::default();
    s.validate().unwrap();
    let bad = TrajoptSettings {
        dt: -1.0,
        ..TrajoptSettings::default()
    };
    assert!(bad.validate().is_err());
    let bad = TrajoptSettings {
        q_c: algorithms::trajopt::Weight::Diagonal(vec![1.0, -1.0, 1.0]),
        ..TrajoptSettings::default()
    };
    assert!(bad.validate().is_err());
    assert!(s.validate_for(12, 2, 2).is_ok());
    let diag = TrajoptSettings {
        q_c: algorithms::trajopt::Weight::Diagonal(vec![1.0, 1.0]),
        ..TrajoptSettings::default()
    };
    assert!(diag.validate_for(12, 3, 2).is_err());
}

#[test]
fn eq38_torques_agree_with_the_static_split_at_the_balanced_start() {
    let d = draco();
    let x0 = balanced(&d);
    let q = x0.rows(0, 6).into_owned();
    let split =
        algorithms::trajopt::wrench_split(&d.model, &d.contacts, &q, &DVector::zeros(6), false);
    let u38 = algorithms::trajopt::whole_body_torques(&d.model, &d.contacts, &q);
    assert!(split.residual < 1e-6);
    assert!(
        (&u38 - &split.u).amax() < 1e-5,
        "eq. 38 {u38} vs split {}",
        split.u
    );
}
