//! The bound-constrained least squares of the eq. 11 blocks ([`Block::box_least_squares`])
//! against the Goldfarb-Idnani solver on the same QP, cold and warm-started; the eq. 14
//! certificate ([`super::Certificate::find`]) against the solver's verdict.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{
    box_qp, Block, GramFactors, Limits, OutputMap, SrsCounts, SrsProblem, SrsSettings, Worker,
};
use crate::holdability::{holdable_states, HoldSettings};
use crate::qp::{GoldfarbIdnani, GoldfarbIdnaniSettings, QpSolver, QpStatus};
use std::f64::consts::PI;

/// A random block (`m` rows, `n` columns) with bounds `up, lo >= 0` of which about a third
/// are 0 (a coordinate at its limit, as after the clamp of eq. 12) and `h` large enough that
/// many bounds bind.
fn random_block(rng: &mut ChaCha8Rng, m: usize, n: usize) -> (Block, Vec<f64>, DVector<f64>) {
    let mut b = Block::new(0..m, 0..n, false);
    for v in b.jb.iter_mut() {
        *v = rng.random_range(-1.0..1.0);
    }
    let he: Vec<f64> = (0..m).map(|_| rng.random_range(-2.0..2.0)).collect();
    let bound = |rng: &mut ChaCha8Rng| {
        if rng.random_bool(0.3) {
            0.0
        } else {
            rng.random_range(0.0..0.5)
        }
    };
    let b_full = DVector::from_fn(2 * n, |_, _| bound(rng));
    (b, he, b_full)
}

/// The same QP for the solver: `H = 2 (J^T J + rho I)`, `f = 2 J^T h`.
fn solver_optimum(b: &mut Block, he: &[f64], b_full: &DVector<f64>, rho: f64) -> DVector<f64> {
    let (m, n) = (b.rows.len(), b.cols.len());
    let j = DMatrix::from_column_slice(m, n, &b.jb);
    let mut qp = box_qp(n);
    qp.set_h(&((j.transpose() * &j + DMatrix::identity(n, n) * rho) * 2.0))
        .unwrap();
    qp.set_f((j.transpose() * DVector::from_column_slice(he) * 2.0).as_slice())
        .unwrap();
    qp.set_b_in(b_full.as_slice()).unwrap();
    let mut gi = GoldfarbIdnani::new(GoldfarbIdnaniSettings::default());
    let sol = gi.solve(&qp).unwrap();
    assert_eq!(sol.status, QpStatus::Optimal);
    sol.x
}

#[test]
fn box_least_squares_matches_the_qp_solver() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let tol = GoldfarbIdnaniSettings::default().feas_tol;
    let mut with_active_bounds = 0;
    for trial in 0..400 {
        let (m, n) = if trial % 2 == 0 { (3, 6) } else { (6, 12) };
        let (mut b, he, b_full) = random_block(&mut rng, m, n);
        // rho well above the SRS's 1e-8 so that the solver's own n x n solve is accurate.
        let rho = 1e-3;
        let reference = solver_optimum(&mut b, &he, &b_full, rho);
        assert!(
            b.box_least_squares(&he, &b_full, rho, tol, false, &mut GramFactors::new(m)),
            "trial {trial}"
        );
        let cold = b.solution.x.clone();
        let err = (&cold - &reference).amax();
        assert!(err < 1e-9, "trial {trial}: cold start differs by {err}");
        with_active_bounds += usize::from(!b.solution.active_set.is_empty());
        // Warm from the optimum's own active set: the same point.
        assert!(b.box_least_squares(&he, &b_full, rho, tol, true, &mut GramFactors::new(m)));
        let err = (&b.solution.x - &cold).amax();
        assert!(err < 1e-12, "trial {trial}: warm start differs by {err}");
        // Warm from a wrong active set (every coordinate at its upper bound).
        b.solution.active_set = (0..n).collect();
        assert!(b.box_least_squares(&he, &b_full, rho, tol, true, &mut GramFactors::new(m)));
        let err = (&b.solution.x - &cold).amax();
        assert!(
            err < 1e-9,
            "trial {trial}: a wrong warm start ends {err} away"
        );
    }
    assert!(
        with_active_bounds > 200,
        "{with_active_bounds} of 400 had bounds active"
    );
}

#[test]
fn box_least_squares_declines_an_infeasible_start() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut b, he, mut b_full) = random_block(&mut rng, 3, 6);
    b_full[2] = -0.1;
    let tol = GoldfarbIdnaniSettings::default().feas_tol;
    assert!(!b.box_least_squares(&he, &b_full, 1e-8, tol, false, &mut GramFactors::new(3)));
}

/// The Draco SRS problem of the gate's scene, with this crate's types (fixtures links another
/// copy of them).
fn draco_problem(srs: &fixtures::draco::Srs) -> SrsProblem<'_> {
    SrsProblem {
        model: &srs.model,
        contacts: &srs.contacts,
        mean: fixtures::draco::at_rest(&fixtures::draco::q_init()),
        variance: DVector::from_fn(12, |i, _| if i < 6 { PI } else { 2.0 * PI }),
        output: OutputMap::FramePosition {
            frame: srs.model.frame_id("body").unwrap(),
            axes: vec![0, 2],
        },
    }
}

/// The holdability of the kept states, decided in the sampling pass from the eq. 14 build's
/// kinematics and contact terms (`Holdability::check_placed`), against the stand-alone test of
/// each kept state (`holdable_states`, which runs the kinematics itself), and the outputs
/// against `OutputMap::eval_state`: the same verdicts and the same bits.
#[test]
fn holdability_and_outputs_from_the_kept_states_kinematics_match_a_fresh_pass() {
    let srs = fixtures::draco::Srs::new();
    let problem = draco_problem(&srs);
    let settings = SrsSettings {
        samples: 400,
        ..Default::default()
    };
    let result = super::run_srs(&problem, &settings, 7).unwrap();
    let hold = HoldSettings {
        q_u: settings.q_u,
        q_c: settings.q_c,
    };
    let fresh: Vec<bool> =
        holdable_states(problem.model, problem.contacts, &result.states, hold, 64)
            .iter()
            .map(|v| v.holdable())
            .collect();
    assert!(result.states.len() > 200, "{} kept", result.states.len());
    assert_eq!(result.holdable, fresh);
    assert!(fresh.iter().any(|&h| h) && fresh.iter().any(|&h| !h));
    let mut data = robots::Data::new(problem.model);
    for (x, y) in result.states.iter().zip(&result.outputs) {
        let expected = problem.output.eval_state(problem.model, &mut data, x);
        let bits = |v: &DVector<f64>| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(y), bits(&expected));
    }
}

/// The eq. 14 certificate ([`super::Certificate::find`]) against the Goldfarb-Idnani solver on the
/// QPs of Draco's converged projections (the gate's scene): a state it shows feasible is one the
/// solver solves, its point meets every row, and it decides most of the feasible ones.
#[test]
fn certificate_agrees_with_the_solver_on_draco() {
    let srs = fixtures::draco::Srs::new();
    let problem = draco_problem(&srs);
    let settings = SrsSettings::default();
    let limits = Limits::new(problem.model, settings.alpha);
    let mut w = Worker::new(&problem, &settings, &limits);
    let mut counts = SrsCounts::default();
    let (mut certified, mut optimal, mut infeasible) = (0, 0, 0);
    for index in 0..600 {
        w.draw(7, index);
        let (_, converged) = w.project(&mut counts);
        if converged != Some(true) || limits.max_violation(&w.proj.z) > 0.0 {
            continue;
        }
        let (model, contacts) = (problem.model, problem.contacts);
        let z = w.proj.z.clone();
        assert!(w
            .feas
            .fill(model, contacts, &mut w.data, &limits, &z, &settings));
        let found = w.feas.interior_point_found(w.proj.feas_tol);
        w.feas.load().unwrap();
        let status = w.feas_solver.solve(&w.feas.qp).unwrap().status;
        match status {
            QpStatus::Optimal => optimal += 1,
            QpStatus::Infeasible => infeasible += 1,
            other => panic!("sample {index}: {other:?}"),
        }
        if found {
            certified += 1;
            assert_eq!(status, QpStatus::Optimal, "sample {index}");
            let y = DVector::from_column_slice(&w.feas.certificate.y);
            let eq = (&w.feas.a_eq * &y - &w.feas.b_eq).amax();
            assert!(
                eq < 1e-8 * (1.0 + w.feas.b_eq.amax()),
                "sample {index}: {eq}"
            );
            let slack = &w.feas.b_in - &w.feas.a_in * &y;
            assert!(slack.min() > 0.0, "sample {index}: slack {}", slack.min());
        }
    }
    assert!(infeasible > 20, "{infeasible} infeasible QPs");
    assert!(
        certified * 10 > optimal * 9,
        "{certified} of {optimal} feasible QPs certified"
    );
}
