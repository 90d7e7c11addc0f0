//! The short-horizon reach test of eq. 23 (`algorithms::waypoints::reach`) against an
//! independent formulation: the full linear programme of eq. 14 in `(qdd, u, F_c)`, solved by
//! Clarabel, on Draco's SRS states.

use algorithms::qp::{ClarabelQp, ClarabelQpSettings, QpProblem, QpSolver, QpStatus};
use algorithms::srs::{run_srs, SrsSettings};
use algorithms::waypoints::{ReachOracle, ShortHorizonOracle};
use nalgebra::{DMatrix, DVector};
use robots::contact::contact_terms;
use robots::dynamics::{bias, crba, forward_kinematics, frame_jacobian};
use robots::{Contact, Data, Model};

const HORIZON: f64 = 0.05;

/// `max d . J_y (qd + h qdd)` over `(qdd, u, F)` with the dynamics and contact rows of eq. 14 as
/// equalities, the CWC and the torque limits, by Clarabel (`None` if it is not solved).
fn reference(
    model: &Model,
    contacts: &[Contact],
    frame: usize,
    x: &DVector<f64>,
    d: &[f64],
) -> Option<f64> {
    let (nv, nu) = (model.nv(), model.nu());
    let q = x.rows(0, nv).into_owned();
    let qd = x.rows(nv, nv).into_owned();
    let mut data = Data::<f64>::new(model);
    let m = crba(model, &mut data, &q).clone();
    let b = bias(model, &mut data, &q, &qd).clone();
    let t = contact_terms(model, &mut data, contacts, &q, &qd);
    let nc = t.jacobian.nrows();
    forward_kinematics(model, &mut data, &q);
    let mut j6 = DMatrix::zeros(6, nv);
    frame_jacobian(model, &data, frame, &mut j6);
    // The output is the frame's world x and z (linear rows 0 and 2).
    let jy = DMatrix::from_rows(&[j6.row(0).into_owned(), j6.row(2).into_owned()]);
    let n = nv + nu + nc;
    // Equalities: M qdd - S^T u - J_c^T F = -b ; J_c qdd = -Jdot_c qd.
    let mut a_eq = DMatrix::zeros(nv + nc, n);
    a_eq.view_mut((0, 0), (nv, nv)).copy_from(&m);
    for (k, &j) in model.actuated.iter().enumerate() {
        a_eq[(j, nv + k)] = -1.0;
    }
    a_eq.view_mut((0, nv + nu), (nv, nc))
        .copy_from(&(-t.jacobian.transpose()));
    a_eq.view_mut((nv, 0), (nc, nv)).copy_from(&t.jacobian);
    let mut b_eq = DVector::zeros(nv + nc);
    b_eq.rows_mut(0, nv).copy_from(&(-&b));
    b_eq.rows_mut(nv, nc).copy_from(&(-&t.jdot_qd));
    // Inequalities: |u| <= limit ; W_c F <= 0.
    let rows = 2 * nu + t.cone.nrows();
    let mut a_in = DMatrix::zeros(rows, n);
    let mut b_in = DVector::zeros(rows);
    for (k, &j) in model.actuated.iter().enumerate() {
        a_in[(2 * k, nv + k)] = 1.0;
        a_in[(2 * k + 1, nv + k)] = -1.0;
        b_in[2 * k] = model.joints[j].effort_limit;
        b_in[2 * k + 1] = model.joints[j].effort_limit;
    }
    a_in.view_mut((2 * nu, nv + nu), (t.cone.nrows(), nc))
        .copy_from(&t.cone);
    // Objective: minimise -h d . J_y qdd (an LP: H = 0).
    let dy = DVector::from_column_slice(d);
    let mut f = DVector::zeros(n);
    f.rows_mut(0, nv)
        .copy_from(&(-(jy.transpose() * &dy) * HORIZON));
    let problem = QpProblem::new(DMatrix::zeros(n, n), f, a_eq, b_eq, a_in, b_in).ok()?;
    let sol = ClarabelQp::new(ClarabelQpSettings::with_tolerance(1e-10))
        .solve(&problem)
        .ok()?;
    (sol.status == QpStatus::Optimal).then(|| -sol.objective + dy.dot(&(&jy * &qd)))
}

#[test]
fn short_horizon_reach_matches_the_eq14_linear_programme() {
    let (model, contacts) = fixtures::draco::scene();
    let problem = fixtures::draco::srs_problem(&model, &contacts);
    let output = problem.output.clone();
    let settings = SrsSettings {
        samples: 400,
        ..Default::default()
    };
    let srs = run_srs(&problem, &settings, 7).unwrap();
    assert!(
        srs.states.len() > 100,
        "only {} states kept",
        srs.states.len()
    );
    let oracle = ShortHorizonOracle::new(&model, &contacts, &output, &srs.states, HORIZON);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let directions = [
        [1.0, 0.0],
        [s, s],
        [0.0, 1.0],
        [-s, s],
        [-1.0, 0.0],
        [-s, -s],
        [0.0, -1.0],
        [s, -s],
    ];
    // All directions at once (one set of maps per sample, one tester warm-starting each
    // direction's QP from the previous sample's) decide as one at a time.
    let all: Vec<&[f64]> = directions.iter().map(|d| d.as_slice()).collect();
    let mut each = Vec::new();
    let mut tester = oracle.tester();
    for i in 0..40 {
        tester.can_reach_each(i, &all, &mut each);
        let one_by_one: Vec<bool> = all.iter().map(|d| oracle.can_reach(i, d)).collect();
        assert_eq!(each, one_by_one, "state {i}");
    }
    let (mut compared, mut reachable, mut unreachable) = (0, 0, 0);
    for (i, x) in srs.states.iter().enumerate().take(150) {
        for d in &directions {
            let ours = oracle.best_progress(i, d);
            let theirs = reference(
                &model,
                &contacts,
                model.frame_id(fixtures::draco::BODY).unwrap(),
                x,
                d,
            );
            let (Some(a), Some(b)) = (ours, theirs) else {
                panic!("state {i}, direction {d:?}: ours {ours:?}, Clarabel {theirs:?}");
            };
            let scale = 1.0 + b.abs();
            assert!(
                (a - b).abs() <= 1e-5 * scale,
                "state {i}, direction {d:?}: ours {a}, Clarabel {b}"
            );
            // The decision agrees wherever the margin exceeds the comparison tolerance.
            if b.abs() > 1e-4 * scale {
                assert_eq!(
                    oracle.can_reach(i, d),
                    b > 0.0,
                    "state {i}, direction {d:?}"
                );
            }
            compared += 1;
            if b > 0.0 {
                reachable += 1;
            } else {
                unreachable += 1;
            }
        }
    }
    println!("{compared} tests: {reachable} reachable, {unreachable} not");
    // Both answers occur, so the comparison checks the decision both ways.
    assert!(
        reachable > 50 && unreachable > 50,
        "{reachable} / {unreachable}"
    );
}

/// The oracle's analytic output Jacobian (`OutputMap::jacobian`) against forward-mode autodiff
/// of `f_y`, at random configurations: a frame (Draco's body, Valkyrie's palm, floating base
/// included) and the centre of mass.
#[test]
fn output_jacobian_matches_autodiff() {
    use algorithms::srs::OutputMap;
    use num_dual::Dual64;
    let draco = fixtures::draco::model();
    let valkyrie = fixtures::valkyrie::model();
    let palm = fixtures::valkyrie::palm_output(&valkyrie);
    let cases = [
        (&draco, fixtures::draco::srs_body_output(&draco)),
        (
            &valkyrie,
            OutputMap::FramePosition {
                frame: palm.frame,
                axes: palm.axes.clone(),
            },
        ),
        (
            &valkyrie,
            OutputMap::Com {
                axes: vec![0, 2, 1],
            },
        ),
    ];
    let mut rng = fixtures::random::rng(11);
    for (model, output) in cases {
        for _ in 0..5 {
            let q = fixtures::random::random_q(model, &mut rng);
            let analytic = output.jacobian(model, &mut Data::new(model), &q);
            let (_, dual) = robots::derivatives::jacobian(&q, |qq: &DVector<Dual64>| {
                output.eval(model, &mut Data::new(model), qq)
            });
            let err = fixtures::random::rel_err(analytic.as_slice(), dual.as_slice());
            assert!(err < 1e-12, "{output:?}: relative error {err:e}");
        }
    }
}

/// On Valkyrie (the reduced model of `experiments/valkyrie.yaml`, 3-D palm output, 26
/// directions), one tester over 40 states (witnesses, warm starts across samples) decides as
/// one cold QP per state and direction, and both answers occur.
#[test]
fn valkyrie_tester_decides_as_cold_solves() {
    let model = fixtures::valkyrie::reduced_model();
    assert_eq!(model.nv(), 23);
    let q0 = fixtures::valkyrie::reduced_q_init();
    let contacts = fixtures::valkyrie::soles_at(&model, &q0);
    let palm = fixtures::valkyrie::palm_output(&model);
    let output = algorithms::srs::OutputMap::FramePosition {
        frame: palm.frame,
        axes: palm.axes,
    };
    let mut states = fixtures::valkyrie::reduced_states(40, 3);
    // Large velocities, so that some directions cannot be reached.
    for x in states.iter_mut().skip(20) {
        for v in x.rows_mut(23, 23).iter_mut() {
            *v *= 30.0;
        }
    }
    let oracle = ShortHorizonOracle::new(&model, &contacts, &output, &states, HORIZON);
    let directions: Vec<Vec<f64>> = (0..27)
        .map(|o| [o / 9, o / 3 % 3, o % 3].map(|k| k as f64 - 1.0))
        .filter(|o| o.iter().any(|&k| k != 0.0))
        .map(|o| {
            let n = o.iter().map(|v| v * v).sum::<f64>().sqrt();
            o.iter().map(|v| v / n).collect()
        })
        .collect();
    let all: Vec<&[f64]> = directions.iter().map(|d| d.as_slice()).collect();
    let (mut each, mut tester) = (Vec::new(), oracle.tester());
    let (mut yes, mut no) = (0, 0);
    for i in 0..states.len() {
        tester.can_reach_each(i, &all, &mut each);
        let cold: Vec<bool> = all.iter().map(|d| oracle.can_reach(i, d)).collect();
        assert_eq!(each, cold, "state {i}");
        yes += cold.iter().filter(|&&c| c).count();
        no += cold.iter().filter(|&&c| !c).count();
    }
    assert!(yes > 100 && no > 20, "{yes} reachable, {no} not");
}
