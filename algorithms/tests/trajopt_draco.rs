//! Draco segments: start checks, the balanced start, the transcription's Jacobian, a segment,
//! staged against single. Every check here recomputes the constraints with code that does not
//! share the transcription's residual functions (`robots::contact::contact_terms`,
//! `robots::discrete::step_with_wrench`, the cone inequalities of eq. 37 written out).

#![allow(clippy::needless_range_loop)]

use algorithms::nlp::{InteriorPoint, NlpProblem, NlpStatus, Restart};
use algorithms::trajopt::yardstick;
use algorithms::trajopt::{
    balanced_start, check_start, initial_guess, shifted_guess, solve_segment, solve_segment_from,
    solve_single, solve_staged, verify, BalanceSettings, ContactRule, EndCondition, InitialGuess,
    ObstacleRule, OutputMap, SegmentProblem, SegmentResult, StartCheck, StartTolerances,
    TrajoptError, TrajoptSettings, VerifyTolerances,
};
use algorithms::waypoints::Obstacle;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::contact::contact_terms;
use robots::discrete::step_with_wrench;
use robots::dynamics::{center_of_mass, gravity};
use robots::{Contact, Data, Model};

use fixtures::draco::{q_init, FRICTION as MU, HALF_LENGTH as DX};

struct Draco {
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
}

fn draco() -> Draco {
    let (model, contacts) = fixtures::draco::scene();
    let output = fixtures::draco::body_output(&model);
    Draco {
        model,
        contacts,
        output,
    }
}

fn balanced(d: &Draco) -> DVector<f64> {
    fixtures::draco::at_rest(&fixtures::draco::balanced_q(&d.model, &d.contacts))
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
        &[],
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
    for (end, terminal_velocity) in [
        (EndCondition::Free, false),
        (EndCondition::Free, true),
        (EndCondition::Rest, false),
    ] {
        derivatives_match_central_differences(end, terminal_velocity);
    }
}

/// A box and a ball a few centimetres from the start's output, so that the obstacle rows of
/// the perturbed knots have nonzero curvature.
fn nearby_obstacles(y0: &DVector<f64>) -> Vec<Obstacle> {
    vec![
        Obstacle::Box {
            name: "box".into(),
            min: vec![y0[0] + 0.01, y0[1] - 0.02],
            max: vec![y0[0] + 0.03, y0[1] + 0.005],
        },
        Obstacle::Ball {
            name: "ball".into(),
            centre: vec![y0[0] - 0.02, y0[1] + 0.03],
            radius: 0.015,
        },
    ]
}

fn derivatives_match_central_differences(end: EndCondition, terminal_velocity: bool) {
    let d = draco();
    let x0 = balanced(&d);
    let settings = TrajoptSettings {
        knots: 4,
        terminal_tolerance: Some(1e-3),
        q_v: algorithms::trajopt::Weight::Scalar(3.0),
        end,
        contact: ContactRule {
            terminal_velocity,
            ..ContactRule::default()
        },
        ..TrajoptSettings::default()
    };
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let target = &y0 + DVector::from_vec(vec![0.02, 0.01]);
    let guess = initial_guess(&d.model, &d.contacts, &d.output, &x0, &target, &settings);
    let obstacles = nearby_obstacles(&y0);
    let mut p = SegmentProblem::with_obstacles(
        &d.model,
        &d.contacts,
        &d.output,
        &obstacles,
        &x0,
        &target,
        &settings,
        guess.clone(),
    )
    .unwrap();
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
        "end {end:?}, terminal velocity {terminal_velocity}: derivative errors: jacobian \
         {max_err:.2e}, gradient {gerr:.2e}, hessian {herr:.2e}"
    );
}

/// Independent feasibility check of a result: dynamics by `step_with_wrench`, contact by
/// `contact_terms`, cone and limits written out. Returns (max defect, max phi).
fn check_feasible(d: &Draco, r: &SegmentResult, tol: f64) -> (f64, f64) {
    let mut data = Data::new(&d.model);
    let (mut defect, mut phi): (f64, f64) = (0.0, 0.0);
    let n = r.intervals();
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
    }
    // Every wrench and torque, the final knot's (rest end) included.
    for k in 0..r.u.len() {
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
        .unwrap_or(vec![0.0, 0.02]);
    let target = &y0 + DVector::from_vec(off);
    let settings = TrajoptSettings {
        knots: 30,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        end: if std::env::var("TRAJOPT_FREE").is_ok() {
            EndCondition::Free
        } else {
            EndCondition::Rest
        },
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
        &[],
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
    // Upward: a target 1-2 cm ahead of the balanced start puts the COM at the toe, where the
    // robot cannot stop (the segments end at rest).
    let waypoints = vec![
        &y0 + DVector::from_vec(vec![0.0, 0.01]),
        &y0 + DVector::from_vec(vec![0.0, 0.02]),
    ];
    let settings = TrajoptSettings {
        knots: 15,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let staged = staged_plan(&d, &x0, &waypoints, &settings, "staged segment");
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
    // The hand-over is at rest (the default end).
    assert_eq!(staged.segments[1].qd[0].amax(), 0.0);
    for s in &staged.segments {
        let (defect, phi) = check_feasible(&d, s, 1e-7);
        assert!(defect < 1e-7 && phi < 1e-7, "defect {defect} phi {phi}");
    }
    let goal = waypoints.last().unwrap();
    let v = verify(
        &d.model,
        &d.contacts,
        &d.output,
        &staged.segments,
        &[],
        Some(goal),
        &VerifyTolerances::default(),
    );
    assert!(v.passed(), "staged: {:?}", v.failures);
    let single = solve_single(
        &d.model,
        &d.contacts,
        &d.output,
        &[],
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
    let v = verify(
        &d.model,
        &d.contacts,
        &d.output,
        &single.segments,
        &[],
        Some(goal),
        &VerifyTolerances::default(),
    );
    assert!(v.passed(), "single: {:?}", v.failures);
    eprintln!(
        "staged: {} iterations, {:.3} s; single: {} iterations, {:.3} s",
        staged.total_iterations,
        staged.total_time.as_secs_f64(),
        single.total_iterations,
        single.total_time.as_secs_f64()
    );
    // Both move the output toward the final target.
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
    // J_c qd_N = 0 is implied by the rest end (a repeated row would break LICQ).
    let implied = TrajoptSettings {
        contact: ContactRule {
            terminal_velocity: true,
            ..ContactRule::default()
        },
        ..TrajoptSettings::default()
    };
    assert!(implied.validate().is_err());
    let free = TrajoptSettings {
        end: EndCondition::Free,
        ..implied
    };
    free.validate().unwrap();
    let odd = TrajoptSettings {
        obstacles: ObstacleRule {
            exponent: 7,
            ..ObstacleRule::default()
        },
        ..TrajoptSettings::default()
    };
    assert!(odd.validate().is_err());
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

/// The verify tolerances of these tests (the goal is checked separately where it matters).
fn tolerances() -> VerifyTolerances {
    VerifyTolerances::default()
}

fn rest_settings(knots: usize) -> TrajoptSettings {
    TrajoptSettings {
        knots,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    }
}

fn solve(
    d: &Draco,
    obstacles: &[Obstacle],
    x0: &DVector<f64>,
    target: &DVector<f64>,
    settings: &TrajoptSettings,
) -> SegmentResult {
    let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
    solve_segment(
        &d.model,
        &d.contacts,
        &d.output,
        obstacles,
        x0,
        target,
        settings,
        &mut solver,
    )
    .unwrap()
}

#[test]
fn verify_passes_an_optimised_segment_and_fails_one_that_crosses_a_box() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let target = &y0 + DVector::from_vec(vec![0.0, 0.03]);
    let r = solve(&d, &[], &x0, &target, &rest_settings(30));
    report("free of obstacles", &r);
    assert_eq!(r.status, NlpStatus::Converged);
    let segs = std::slice::from_ref(&r);
    let ok = verify(
        &d.model,
        &d.contacts,
        &d.output,
        segs,
        &[],
        Some(&target),
        &tolerances(),
    );
    assert!(ok.passed(), "{:?}", ok.failures);
    assert_eq!(ok.end_speed, 0.0);
    assert!(ok.hold_residual < 1e-6 && ok.goal_error.unwrap() <= 1e-3 + 1e-8);
    // A ceiling across the straight path: knots inside it.
    let wall = Obstacle::Box {
        name: "ceiling".into(),
        min: vec![y0[0] - 0.05, y0[1] + 0.01],
        max: vec![y0[0] + 0.05, y0[1] + 0.015],
    };
    let bad = verify(
        &d.model,
        &d.contacts,
        &d.output,
        segs,
        std::slice::from_ref(&wall),
        Some(&target),
        &tolerances(),
    );
    assert!(!bad.passed());
    assert!(bad.knots_in_obstacles > 0 && bad.obstacle_penetration > 1e-3);
    // A sheet between two knots: no knot inside, one chord through it.
    let k = (0..r.intervals())
        .max_by(|&a, &b| {
            let step = |k: usize| (r.outputs[k + 1][1] - r.outputs[k][1]).abs();
            step(a).total_cmp(&step(b))
        })
        .unwrap();
    let (a, b) = (&r.outputs[k], &r.outputs[k + 1]);
    let mid = 0.5 * (a[1] + b[1]);
    let half = 0.1 * (b[1] - a[1]).abs();
    let sheet = Obstacle::Box {
        name: "sheet".into(),
        min: vec![y0[0] - 0.05, mid - half],
        max: vec![y0[0] + 0.05, mid + half],
    };
    let bad = verify(
        &d.model,
        &d.contacts,
        &d.output,
        segs,
        std::slice::from_ref(&sheet),
        Some(&target),
        &tolerances(),
    );
    eprintln!("sheet between knots {k} and {}: {:?}", k + 1, bad.failures);
    assert!(!bad.passed());
    assert_eq!(bad.knots_in_obstacles, 0);
    assert!(bad.chords_in_obstacles >= 1);
    // And a goal it did not reach fails too.
    let far = &target + DVector::from_vec(vec![0.0, 0.01]);
    let bad = verify(
        &d.model,
        &d.contacts,
        &d.output,
        segs,
        &[],
        Some(&far),
        &tolerances(),
    );
    assert!(!bad.passed() && bad.goal_error.unwrap() > 5e-3);
}

#[test]
fn a_segment_with_a_box_on_its_path_goes_around_it_and_verifies() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let target = &y0 + DVector::from_vec(vec![0.0, 0.03]);
    // The straight path rises with x within 1.1 mm of the start's; the block (grown by the
    // 2 mm margin) covers it, and the way around is behind it (ahead, the COM would pass the
    // toe, where the robot cannot stop).
    let block = Obstacle::Box {
        name: "block".into(),
        min: vec![y0[0] + 0.001, y0[1] + 0.01],
        max: vec![y0[0] + 0.02, y0[1] + 0.02],
    };
    let obstacles = std::slice::from_ref(&block);
    let r = solve(&d, obstacles, &x0, &target, &rest_settings(30));
    report("around a block", &r);
    assert_eq!(r.status, NlpStatus::Converged);
    let v = verify(
        &d.model,
        &d.contacts,
        &d.output,
        std::slice::from_ref(&r),
        obstacles,
        Some(&target),
        &tolerances(),
    );
    eprintln!("verify: {v:?}");
    assert!(v.passed(), "{:?}", v.failures);
    // The independent checks of this file agree.
    let (defect, phi) = check_feasible(&d, &r, 1e-7);
    assert!(defect < 1e-7 && phi < 1e-7);
    // It went around: some knot beside the block's x range at the block's height.
    let around = r
        .outputs
        .iter()
        .any(|y| y[1] > y0[1] + 0.01 && y[1] < y0[1] + 0.02 && y[0] <= y0[0] + 0.001);
    assert!(around);
    // Without the rows the same problem goes through the block.
    let off = TrajoptSettings {
        obstacles: ObstacleRule {
            enabled: false,
            ..ObstacleRule::default()
        },
        ..rest_settings(30)
    };
    let through = solve(&d, obstacles, &x0, &target, &off);
    let v = verify(
        &d.model,
        &d.contacts,
        &d.output,
        std::slice::from_ref(&through),
        obstacles,
        Some(&target),
        &tolerances(),
    );
    assert!(!v.passed() && v.obstacle_penetration > 0.0);
}

#[test]
fn a_segment_that_starts_moving_brakes_to_rest_and_verifies() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    // A free-end segment leaves the robot moving.
    let free = TrajoptSettings {
        end: EndCondition::Free,
        ..rest_settings(15)
    };
    let first = solve(
        &d,
        &[],
        &x0,
        &(&y0 + DVector::from_vec(vec![0.0, 0.02])),
        &free,
    );
    assert_eq!(first.status, NlpStatus::Converged);
    let moving = first.final_state();
    let speed = moving.rows(6, 6).amax();
    eprintln!("moving start: |qd| = {speed:.3}");
    assert!(speed > 0.05, "the start is not moving: {speed}");
    // The next segment ends at rest: it must brake.
    let mut s = rest_settings(30);
    s.contact.velocity_tolerance = s.contact.chained_velocity_tolerance;
    for guess in [InitialGuess::Hold, InitialGuess::Interpolate] {
        s.initial_guess = guess;
        let y1 = first.outputs.last().unwrap();
        let target = y1 + DVector::from_vec(vec![0.0, 0.005]);
        let r = solve(&d, &[], &moving, &target, &s);
        report(&format!("braking ({guess:?} guess)"), &r);
        assert_eq!(r.status, NlpStatus::Converged);
        let v = verify(
            &d.model,
            &d.contacts,
            &d.output,
            std::slice::from_ref(&r),
            &[],
            Some(&target),
            &tolerances(),
        );
        assert!(v.passed(), "{:?}", v.failures);
        assert_eq!(v.end_speed, 0.0);
        // The chain of both: the first one ends moving, which verify flags at rest.
        let chain = [first.clone(), r.clone()];
        let v = verify(
            &d.model,
            &d.contacts,
            &d.output,
            &chain,
            &[],
            Some(&target),
            &tolerances(),
        );
        assert!(!v.passed() && v.hand_over_speed > 0.05 && v.chain_gap == 0.0);
        let lenient = VerifyTolerances {
            require_rest: false,
            require_final_rest: false,
            ..tolerances()
        };
        let v = verify(
            &d.model,
            &d.contacts,
            &d.output,
            &chain,
            &[],
            Some(&target),
            &lenient,
        );
        assert!(v.passed(), "{:?}", v.failures);
    }
}

#[test]
fn the_hold_guess_is_consistent_with_a_moving_start() {
    let d = draco();
    let mut x0 = balanced(&d);
    // Any velocity: the guess must start with it and brake to rest.
    for j in 0..6 {
        x0[6 + j] = 0.1 * (j as f64 - 2.5);
    }
    let s = rest_settings(10);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let g = initial_guess(&d.model, &d.contacts, &d.output, &x0, &y0, &s);
    let stride = 12 + 3 + 3;
    let qd = |k: usize| DVector::from_column_slice(&g[k * stride + 6..k * stride + 12]);
    let q = |k: usize| DVector::from_column_slice(&g[k * stride..k * stride + 6]);
    assert_eq!(qd(0), x0.rows(6, 6).into_owned());
    // Uniform braking: qd_1 = (1 - 1/N) qd_0, and qd_N = 0.
    assert!((qd(1) - x0.rows(6, 6) * 0.9).amax() < 1e-12);
    assert!(qd(10).amax() < 1e-12);
    // Every position defect holds on the guess.
    for k in 0..10 {
        assert!((q(k + 1) - q(k) - qd(k + 1) * 0.01).amax() < 1e-12);
    }
    // The final knot has a wrench: the guess has N + 1 of them.
    assert_eq!(g.len(), 10 * stride + 12 + 6);
}

/// A Draco segment 3 cm up (the CI segment), solved without and with margins.
fn margin_segment(margins: algorithms::trajopt::Margins, rate: f64) -> (Draco, SegmentResult) {
    let d = draco();
    let x0 = margin_start(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let target = &y0 + DVector::from_vec(vec![0.0, 0.03]);
    let settings = TrajoptSettings {
        knots: 20,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        q_wrench_rate: algorithms::trajopt::Weight::Scalar(rate),
        margins,
        ..TrajoptSettings::default()
    };
    let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let r = solve_segment(
        &d.model,
        &d.contacts,
        &d.output,
        &[],
        &x0,
        &target,
        &settings,
        &mut solver,
    )
    .unwrap();
    assert_eq!(
        r.status,
        NlpStatus::Converged,
        "{margins:?}",
        margins = settings.margins
    );
    let yf = r.outputs.last().unwrap();
    assert!(
        (yf - &target).norm() <= 1e-3 + 1e-8,
        "the goal is a ball: final output {yf}, target {target}"
    );
    (d, r)
}

/// The balanced start with its centre of pressure 2 cm inside the toe (as the harness's start
/// stage does for a CoP margin of 2 cm): a start closer to the edge than the margin cannot be
/// left without a jump.
fn margin_start(d: &Draco) -> DVector<f64> {
    let settings = BalanceSettings {
        margin: 0.02 / DX,
        ..BalanceSettings::default()
    };
    let q = balanced_start(&d.model, &d.contacts, &q_init(), &settings)
        .unwrap()
        .q;
    let mut x = DVector::zeros(12);
    x.rows_mut(0, 6).copy_from(&q);
    x
}

/// A plan posed with margins has them at every knot (less the solver's tolerance), measured
/// here from eq. 37 written out for the flat foot (sole axes = world axes) and the URDF limits,
/// and the margins bind: the plan without them rides closer to the sole edge, the friction
/// limit and the torque limit than the margins allow, and costs less.
#[test]
fn a_plan_posed_with_margins_keeps_them_at_every_knot() {
    use algorithms::trajopt::Margins;
    let margins = Margins {
        cop: 0.02,
        friction_scale: 0.8,
        min_normal_force: 10.0,
        joint_position: 0.02,
        torque_use: 0.9,
    };
    let (d, plain) = margin_segment(Margins::default(), 0.0);
    let (_, kept) = margin_segment(margins.clone(), 0.0);
    let tol = 1e-6;
    let x0 = margin_start(&d);
    let (mut cop, mut friction, mut normal, mut torque) =
        (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for f in &kept.f {
        normal = normal.min(f[1]);
        cop = cop.min(DX - f[2].abs() / f[1]);
        friction = friction.max(f[0].abs() / (MU * f[1]));
    }
    for u in &kept.u {
        for (a, &j) in d.model.actuated.iter().enumerate() {
            torque = torque.max(u[a].abs() / d.model.joints[j].effort_limit);
        }
    }
    eprintln!("with margins: CoP {cop:.4} m from the edge, friction ratio {friction:.4}, normal force {normal:.2} N, torque use {torque:.4}");
    assert!(cop >= margins.cop - tol, "CoP {cop}");
    assert!(
        friction <= margins.friction_scale + tol,
        "friction ratio {friction}"
    );
    assert!(
        normal >= margins.min_normal_force - tol,
        "normal force {normal}"
    );
    assert!(torque <= margins.torque_use + tol, "torque use {torque}");
    for q in &kept.q[1..] {
        for (j, joint) in d.model.joints.iter().enumerate() {
            let room = margins
                .joint_position
                .min(x0[j] - joint.lower)
                .min(joint.upper - x0[j]);
            if joint.lower.is_finite() {
                assert!(q[j] - joint.lower >= room - tol, "joint {j} at {}", q[j]);
            }
            if joint.upper.is_finite() {
                assert!(joint.upper - q[j] >= room - tol, "joint {j} at {}", q[j]);
            }
        }
    }
    // The library's measure of the same margins agrees.
    let a = algorithms::trajopt::achieved(&d.model, &d.contacts, std::slice::from_ref(&kept));
    assert!((a.cop_edge_distance - cop).abs() < 1e-9, "{a:?}");
    assert!((a.friction_ratio - friction).abs() < 1e-9, "{a:?}");
    assert!((a.min_normal_force - normal).abs() < 1e-9, "{a:?}");
    let p = algorithms::trajopt::achieved(&d.model, &d.contacts, std::slice::from_ref(&plain));
    eprintln!(
        "without margins: {p:?}; cost {} against {}",
        plain.cost, kept.cost
    );
    assert!(
        p.cop_edge_distance < margins.cop
            || p.friction_ratio > margins.friction_scale
            || p.torque_use > margins.torque_use,
        "the margins do not bind: {p:?}"
    );
    assert!(
        kept.cost >= plain.cost - 1e-6,
        "a smaller feasible set cannot cost less"
    );
}

/// The wrench-rate cost smooths the contact force: the largest change between consecutive
/// wrenches falls.
#[test]
fn the_wrench_rate_cost_lowers_the_largest_wrench_jump() {
    use algorithms::trajopt::{achieved, Margins};
    let (d, rough) = margin_segment(Margins::default(), 0.0);
    let (_, smooth) = margin_segment(Margins::default(), 1e-3);
    let jump =
        |r: &SegmentResult| achieved(&d.model, &d.contacts, std::slice::from_ref(r)).wrench_jump;
    eprintln!(
        "largest wrench jump: {:.3} N without, {:.3} N with the rate cost",
        jump(&rough),
        jump(&smooth)
    );
    assert!(
        jump(&smooth) < 0.5 * jump(&rough),
        "{} against {}",
        jump(&smooth),
        jump(&rough)
    );
}

/// How Algorithm 2 poses each segment (`staged_segment`, shared by `solve_staged` and the
/// peers): with moving hand-overs every segment but the last is a window of twice the knots
/// toward the next waypoint, ending in the waypoint's set at its middle knot; the window before
/// the last ends in the goal's set, the others in a waypoint's; the chained starts get the looser
/// velocity tolerance; with rest hand-overs there are no windows.
#[test]
fn staged_segments_are_posed_with_windows_and_the_chained_tolerances() {
    use algorithms::trajopt::{staged_segment, Handover, Window};
    let waypoints: Vec<DVector<f64>> = (1..=3)
        .map(|i| DVector::from_vec(vec![0.1 * i as f64, 0.5]))
        .collect();
    let base = TrajoptSettings {
        knots: 12,
        terminal_tolerance: Some(1e-3),
        waypoint_tolerance: Some(5e-3),
        handover: Handover::Moving,
        ..TrajoptSettings::default()
    };
    let posed: Vec<_> = (0..3)
        .map(|i| staged_segment(&base, &waypoints, i))
        .collect();
    let window = |i: usize| Window {
        knot: 12,
        waypoint: &waypoints[i],
        tolerance: 5e-3,
    };
    assert_eq!(posed[0].window, Some(window(0)));
    assert_eq!(posed[1].window, Some(window(1)));
    assert_eq!(posed[2].window, None);
    let targets: Vec<_> = posed.iter().map(|p| p.target).collect();
    assert_eq!(targets, vec![&waypoints[1], &waypoints[2], &waypoints[2]]);
    let knots: Vec<_> = posed.iter().map(|p| p.settings.knots).collect();
    assert_eq!(knots, vec![24, 24, 12]);
    let terminal: Vec<_> = posed
        .iter()
        .map(|p| p.settings.terminal_tolerance)
        .collect();
    assert_eq!(terminal, vec![Some(5e-3), Some(1e-3), Some(1e-3)]);
    let velocity: Vec<_> = posed
        .iter()
        .map(|p| p.settings.contact.velocity_tolerance)
        .collect();
    let chained = base.contact.chained_velocity_tolerance;
    assert_eq!(
        velocity,
        vec![base.contact.velocity_tolerance, chained, chained]
    );
    let rest = TrajoptSettings {
        handover: Handover::Rest,
        ..base.clone()
    };
    for i in 0..3 {
        let p = staged_segment(&rest, &waypoints, i);
        assert_eq!(
            (p.window, p.target, p.settings.knots),
            (None, &waypoints[i], 12)
        );
        let own = if i < 2 { Some(5e-3) } else { Some(1e-3) };
        assert_eq!(p.settings.terminal_tolerance, own, "segment {i}");
    }
}

/// A staged plan with moving hand-overs (receding-horizon windows): it converges, hands over
/// moving states (no stop before the goal), ends at rest and holdable, passes the independent
/// check, and each window's hand-over knot lies in its waypoint's ball.
#[test]
fn staged_with_moving_handovers_does_not_stop_before_the_goal() {
    use algorithms::trajopt::Handover;
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let waypoints: Vec<DVector<f64>> = (1..=3)
        .map(|i| &y0 + DVector::from_vec(vec![0.0, 0.01 * i as f64]))
        .collect();
    let settings = TrajoptSettings {
        knots: 12,
        dt: 0.01,
        terminal_tolerance: Some(1e-3),
        waypoint_tolerance: Some(5e-3),
        handover: Handover::Moving,
        ..TrajoptSettings::default()
    };
    let staged = staged_plan(&d, &x0, &waypoints, &settings, "moving segment");
    assert!(staged.converged);
    assert_eq!(staged.segments.len(), 3);
    for (i, s) in staged.segments.iter().enumerate() {
        assert_eq!(s.intervals(), 12, "segment {i} keeps one segment's knots");
        let y = s.outputs.last().unwrap();
        let radius = if i + 1 == waypoints.len() { 1e-3 } else { 5e-3 };
        assert!(
            (y - &waypoints[i]).norm() <= radius + 1e-7,
            "segment {i} ends at {y}"
        );
    }
    let tol = VerifyTolerances {
        require_rest: false,
        ..VerifyTolerances::default()
    };
    let v = verify(
        &d.model,
        &d.contacts,
        &d.output,
        &staged.segments,
        &[],
        waypoints.last(),
        &tol,
    );
    assert!(v.passed(), "{:?}", v.failures);
    assert_eq!(v.stops, 0, "hand-over speed {}", v.hand_over_speed);
    assert!(
        v.hand_over_speed > 1e-4,
        "hand-over speed {}",
        v.hand_over_speed
    );
    assert!(
        v.end_speed <= 1e-8,
        "the plan ends at rest: {}",
        v.end_speed
    );
}

/// The staged plan through `waypoints` without obstacles, each segment reported.
fn staged_plan(
    d: &Draco,
    x0: &DVector<f64>,
    waypoints: &[DVector<f64>],
    settings: &TrajoptSettings,
    label: &str,
) -> algorithms::trajopt::MultiResult {
    let mut solver = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let staged = solve_staged(
        &d.model,
        &d.contacts,
        &d.output,
        &[],
        x0,
        waypoints,
        settings,
        &mut solver,
    )
    .unwrap();
    for (i, s) in staged.segments.iter().enumerate() {
        report(&format!("{label} {i}"), s);
    }
    staged
}

// Warm starts (issue 22): from the optimum, the interior point with a small restart barrier
// converges in fewer iterations than from the cold guess, to the same point; a shifted guess
// has the segment's layout; a guess of the wrong length, or a restart out of range, is refused.

/// The CI-like segment of the warm-start tests: 15 intervals, 2 cm up, from the balanced start.
fn warm_segment(d: &Draco) -> (DVector<f64>, DVector<f64>, TrajoptSettings) {
    let x0 = balanced(d);
    let target =
        d.output.value(&d.model, &x0.rows(0, 6).into_owned()) + DVector::from_vec(vec![0.0, 0.02]);
    let settings = TrajoptSettings {
        knots: 15,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    (x0, target, settings)
}

#[test]
fn a_warm_start_from_the_optimum_takes_fewer_iterations_than_a_cold_start() {
    let d = draco();
    let (x0, target, s) = warm_segment(&d);
    let mut cold = InteriorPoint::new(s.nlp.clone()).unwrap();
    assert_eq!(cold.restart(), Restart::default());
    let (m, c, o) = (&d.model, &d.contacts, &d.output);
    let r0 = solve_segment(m, c, o, &[], &x0, &target, &s, &mut cold).unwrap();
    assert_eq!(r0.status, NlpStatus::Converged);
    let guess = shifted_guess(&r0, 0, &s);
    let restart = Restart {
        barrier: 1e-6,
        bound_push: 1e-8,
    };
    let mut warm = InteriorPoint::new(s.nlp.clone())
        .unwrap()
        .with_restart(restart)
        .unwrap();
    let r1 = solve_segment_from(m, c, o, &[], &x0, &target, &s, &mut warm, guess).unwrap();
    eprintln!("cold {} iterations, warm {}", r0.iterations, r1.iterations);
    assert_eq!(r1.status, NlpStatus::Converged);
    assert!(
        r1.iterations < r0.iterations,
        "{} >= {}",
        r1.iterations,
        r0.iterations
    );
    let scale = r0.cost.abs().max(1.0);
    assert!(
        (r1.cost - r0.cost).abs() <= 1e-6 * scale,
        "{} vs {}",
        r1.cost,
        r0.cost
    );
}

#[test]
fn a_shifted_guess_moves_the_knots_and_repeats_the_last() {
    let d = draco();
    let (x0, target, s) = warm_segment(&d);
    let mut solver = InteriorPoint::new(s.nlp.clone()).unwrap();
    let (m, c, o) = (&d.model, &d.contacts, &d.output);
    let r = solve_segment(m, c, o, &[], &x0, &target, &s, &mut solver).unwrap();
    let g = shifted_guess(&r, 2, &s);
    let stride = 12 + 3 + 3;
    assert_eq!(g.len(), 15 * stride + stride);
    assert_eq!(&g[..6], r.q[2].as_slice());
    assert_eq!(&g[stride + 6..stride + 12], r.qd[3].as_slice());
    assert_eq!(&g[15 * stride..15 * stride + 6], r.q[15].as_slice());
    assert_eq!(&g[14 * stride..14 * stride + 6], r.q[15].as_slice());
    let short = TrajoptSettings { knots: 10, ..s };
    let err = solve_segment_from(m, c, o, &[], &x0, &target, &short, &mut solver, g).unwrap_err();
    assert!(matches!(err, TrajoptError::Nlp(_)), "{err}");
    assert!(err.to_string().contains("warm start x"), "{err}");
}

#[test]
fn a_restart_out_of_range_is_refused() {
    let s = TrajoptSettings::default().nlp;
    for barrier in [0.0, -1.0, f64::NAN, 0.5] {
        let restart = Restart {
            barrier,
            bound_push: 1e-3,
        };
        let e = InteriorPoint::new(s.clone())
            .unwrap()
            .with_restart(restart)
            .unwrap_err();
        assert!(e.to_string().contains("restart barrier"), "{e}");
    }
}

#[test]
fn the_yardstick_of_a_segment_is_its_own_cost_and_of_two_halves_their_join() {
    let d = draco();
    let x0 = balanced(&d);
    let y0 = d.output.value(&d.model, &x0.rows(0, 6).into_owned());
    let target = &y0 + DVector::from_vec(vec![0.0, 0.02]);
    let settings = rest_settings(16);
    let r = solve(&d, &[], &x0, &target, &settings);
    assert_eq!(r.status, NlpStatus::Converged);
    let y = yardstick(
        &d.model,
        &d.contacts,
        std::slice::from_ref(&r),
        &x0,
        &target,
        &settings,
    );
    // Posed without the Q_v and wrench-rate terms, the NLP's cost is eqs. 34-35 itself.
    assert!(
        (y.objective - r.cost).abs() <= 1e-9 * r.cost.abs().max(1.0),
        "yardstick {} cost {}",
        y.objective,
        r.cost
    );
    assert!((y.duration - 0.16).abs() < 1e-12);
    let straight = (r.outputs.last().unwrap() - &y0).norm();
    assert!(y.path_length >= straight - 1e-12 && y.path_length > 0.0);
    let effort: f64 = r.u[..16].iter().map(|u| u.norm_squared() * 0.01).sum();
    assert!((y.effort - effort).abs() <= 1e-12 * effort);
    // The same trajectory cut in two at knot 8 (the join counted once) has the same yardstick.
    let cut = |range: std::ops::Range<usize>, tail: bool| {
        let take = |v: &Vec<DVector<f64>>| {
            let end = if tail { v.len() } else { range.end + 1 };
            v[range.start..end].to_vec()
        };
        SegmentResult {
            q: take(&r.q),
            qd: take(&r.qd),
            u: take(&r.u),
            f: take(&r.f),
            outputs: take(&r.outputs),
            ..r.clone()
        }
    };
    let halves = [cut(0..8, false), cut(8..16, true)];
    let joined = yardstick(&d.model, &d.contacts, &halves, &x0, &target, &settings);
    for ((name, a), (_, b)) in y.entries().iter().zip(joined.entries()) {
        assert!(
            (a - b).abs() <= 1e-12 * a.abs().max(1.0),
            "{name}: {a} vs {b}"
        );
    }
}
