//! The holdability QP (algorithms::holdability) against independent checks on the one-leg
//! Draco: a brute-force statics solve (with `n_u = n_c = 3`, `nv = 6` the equilibrium
//! `S^T u + J_c^T F = g` has exactly one solution: solve the 6 x 6 system, then check the cone
//! of eq. 37 and the torque limits written out), the COM's ground projection, and Clarabel on
//! the same QP.

use algorithms::holdability::{holdable_states, HoldSettings, HoldStatus, Holdability};
use algorithms::qp::{ClarabelQp, ClarabelQpSettings, QpProblem, QpSolver, QpStatus};
use fixtures::draco::{scene as draco, FRICTION as MU, HALF_LENGTH as DX};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::contact::contact_terms;
use robots::dynamics::{center_of_mass, forward_kinematics, frame_placement, gravity};
use robots::{Contact, Data, Model};

/// A random configuration with the foot flat on its planned sole pose: hip, knee and ankle
/// drawn over their limits widened by `widen`, pitch = -(hip + knee + ankle), and the body
/// position chosen so that the sole lands on its target.
fn on_the_sole(model: &Model, contact: &Contact, rng: &mut ChaCha8Rng, widen: f64) -> DVector<f64> {
    let mut q = DVector::zeros(6);
    for j in 3..6 {
        let (lo, hi) = (model.joints[j].lower, model.joints[j].upper);
        q[j] = rng.random_range(lo - widen..hi + widen);
    }
    q[2] = -(q[3] + q[4] + q[5]);
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    let p = frame_placement(model, &data, contact.frame).translation;
    q[0] = contact.target.translation.x - p.x;
    q[1] = contact.target.translation.z - p.z;
    q
}

/// The brute-force statics: the unique `(u, F)` and the smallest slack of the cone rows
/// (`mu f_z - |f_x|`, `d_x f_z - |tau_y|`) and the torque rows, divided by the weight so
/// that it is comparable with a tolerance.
fn brute_force(model: &Model, contacts: &[Contact], q: &DVector<f64>) -> (DVector<f64>, f64) {
    let mut data = Data::new(model);
    let t = contact_terms(model, &mut data, contacts, q, &DVector::zeros(6));
    let g = gravity(model, &mut data, q).clone();
    let mut a = DMatrix::zeros(6, 6);
    for (k, &j) in model.actuated.iter().enumerate() {
        a[(j, k)] = 1.0;
    }
    a.view_mut((0, 3), (6, 3))
        .copy_from(&t.jacobian.transpose());
    let y = a.lu().solve(&g).expect("[S^T J_c^T] is regular");
    let (fx, fz, ty) = (y[3], y[4], y[5]);
    let weight = model.total_mass() * 9.81;
    let mut slack = (MU * fz - fx.abs()).min(DX * fz - ty.abs()) / weight;
    for k in 0..3 {
        let e = model.joints[model.actuated[k]].effort_limit;
        slack = slack.min((e - y[k].abs()) / weight);
    }
    (y, slack)
}

/// `d_x - |x_com - x_sole|`: the margin of the COM's ground projection.
fn com_margin(model: &Model, contact: &Contact, q: &DVector<f64>) -> f64 {
    let mut data = Data::new(model);
    let com = center_of_mass(model, &mut data, q);
    DX - (com.x - contact.target.translation.x).abs()
}

fn check_against_brute_force(model: &Model, contacts: &[Contact], n: usize, widen: f64, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut hold = Holdability::new(model, contacts, HoldSettings::default());
    let (mut holdable, mut not, mut near, mut disagree) = (0, 0, 0, 0);
    let (mut max_split_err, mut max_margin_err) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let q = on_the_sole(model, &contacts[0], &mut rng, widen);
        let v = hold.check(model, contacts, &q);
        assert_ne!(v.status, HoldStatus::Numerical, "q = {q}");
        let (y, slack) = brute_force(model, contacts, &q);
        // The split is the unique solution whether held or relaxed (unless the relaxed split
        // violates friction, which has no reason to: f_x = 0 at rest on flat ground).
        let split = DVector::from_iterator(6, hold.u().iter().chain(hold.f().iter()).copied());
        max_split_err = max_split_err.max((&split - &y).amax() / y.amax());
        max_margin_err =
            max_margin_err.max((v.cop_margin - com_margin(model, &contacts[0], &q)).abs());
        if slack.abs() < 1e-7 {
            near += 1;
            continue;
        }
        let bf = slack > 0.0;
        if bf != v.holdable() {
            disagree += 1;
        }
        if bf {
            holdable += 1;
        } else {
            not += 1;
        }
    }
    println!(
        "{n} configurations (widen {widen}): {holdable} holdable, {not} not, {near} within 1e-7 of \
         the boundary, {disagree} disagreements; max split error {max_split_err:.2e} (relative), \
         max |cop_margin - COM margin| {max_margin_err:.2e} m"
    );
    assert_eq!(disagree, 0);
    assert!(holdable > n / 50 && not > n / 50, "{holdable} / {not}");
    assert!(max_split_err < 1e-9, "{max_split_err}");
    assert!(max_margin_err < 1e-9, "{max_margin_err}");
}

#[test]
fn holdability_matches_brute_force_statics_on_thousands_of_configurations() {
    let (model, contacts) = draco();
    check_against_brute_force(&model, &contacts, 5000, 0.3, 1);
}

#[test]
fn holdability_matches_brute_force_with_binding_torque_limits() {
    // 30 N m makes the torque rows decide a share of the verdicts.
    let (mut model, contacts) = draco();
    for j in model.actuated.clone() {
        model.joints[j].effort_limit = 30.0;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut torque_bound, mut cop_ok) = (0, 0);
    for _ in 0..2000 {
        let q = on_the_sole(&model, &contacts[0], &mut rng, 0.3);
        let (y, _) = brute_force(&model, &contacts, &q);
        if y[5].abs() <= DX * y[4] {
            cop_ok += 1;
            if (0..3).any(|k| y[k].abs() > 30.0) {
                torque_bound += 1;
            }
        }
    }
    assert!(
        torque_bound > 20 && torque_bound < cop_ok,
        "{torque_bound} of {cop_ok}"
    );
    check_against_brute_force(&model, &contacts, 3000, 0.3, 2);
}

#[test]
fn holdability_matches_clarabel_on_the_same_qp() {
    let (model, contacts) = draco();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut hold = Holdability::new(&model, &contacts, HoldSettings::default());
    let mut clarabel = ClarabelQp::new(ClarabelQpSettings::default());
    let (mut agree, mut held) = (0, 0);
    let n = 300;
    for _ in 0..n {
        let q = on_the_sole(&model, &contacts[0], &mut rng, 0.3);
        let v = hold.check(&model, &contacts, &q);
        // The QP of the module docs, written out: min |u|^2 + |F|^2 s.t. [S^T J_c^T] y = g,
        // |u| <= effort, W_c F <= 0.
        let mut data = Data::new(&model);
        let t = contact_terms(&model, &mut data, &contacts, &q, &DVector::zeros(6));
        let g = gravity(&model, &mut data, &q).clone();
        let mut a_eq = DMatrix::zeros(6, 6);
        for (k, &j) in model.actuated.iter().enumerate() {
            a_eq[(j, k)] = 1.0;
        }
        a_eq.view_mut((0, 3), (6, 3))
            .copy_from(&t.jacobian.transpose());
        let m = 6 + t.cone.nrows();
        let mut a_in = DMatrix::zeros(m, 6);
        let mut b_in = DVector::zeros(m);
        for k in 0..3 {
            let e = model.joints[model.actuated[k]].effort_limit;
            a_in[(k, k)] = 1.0;
            a_in[(3 + k, k)] = -1.0;
            b_in[k] = e;
            b_in[3 + k] = e;
        }
        a_in.view_mut((6, 3), (t.cone.nrows(), 3))
            .copy_from(&t.cone);
        let qp = QpProblem::new(
            DMatrix::identity(6, 6) * 2.0,
            DVector::zeros(6),
            a_eq,
            g,
            a_in,
            b_in,
        )
        .unwrap();
        let s = clarabel.solve(&qp).unwrap();
        let ours = if v.holdable() {
            QpStatus::Optimal
        } else {
            QpStatus::Infeasible
        };
        if s.status == QpStatus::NumericalError {
            continue; // Clarabel's reduced accuracy near the boundary: no verdict to compare.
        }
        assert_eq!(s.status, ours, "q = {q}, margin {}", v.cop_margin);
        agree += 1;
        if v.holdable() {
            held += 1;
            let split = DVector::from_iterator(6, hold.u().iter().chain(hold.f().iter()).copied());
            let err = (&split - &s.x).amax() / s.x.amax();
            assert!(err < 1e-6, "split differs by {err:e}");
        }
    }
    println!("Clarabel: {agree} of {n} verdicts compared and equal, {held} holdable");
    assert!(agree >= n * 9 / 10 && held > 20, "{agree} {held}");
}

#[test]
fn holdable_states_are_the_same_on_one_and_two_threads() {
    let (model, contacts) = draco();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let states: Vec<DVector<f64>> = (0..3000)
        .map(|_| on_the_sole(&model, &contacts[0], &mut rng, 0.3))
        .collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| holdable_states(&model, &contacts, &states, HoldSettings::default(), 64))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.len(), states.len());
    assert_eq!(one, two);
    let mut hold = Holdability::new(&model, &contacts, HoldSettings::default());
    for (x, v) in states.iter().zip(&one).step_by(97) {
        assert_eq!(hold.check(&model, &contacts, x), *v);
    }
}
