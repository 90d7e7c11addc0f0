//! The analytic derivatives of `robots::analytic` checked against forward-mode autodiff of the
//! dynamics they differentiate, at random states with nonzero velocities and accelerations.

use fixtures::random::{random_q, random_vector, rel_err, rng, robot};
use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use robots::analytic::{
    cone_derivative, contact_wrench, frame_wrench_derivative, rnea_derivatives, DerivativeData,
};
use robots::derivatives::{jacobian, rnea_derivatives as autodiff_rnea_derivatives};
use robots::dynamics::{self, frame_jacobian, frame_placement, Data};
use robots::{load_robot, BaseKind, Contact, Model, RobotRequest};

/// Draco (its own prismatic and revolute virtual joints), Valkyrie on its spatial base (six
/// chained joints) and on a planar base: every joint kind and base of the crate.
fn models() -> Vec<Model> {
    vec![
        robot("draco_one_leg"),
        robot("valkyrie"),
        load_robot(&RobotRequest {
            base: Some(BaseKind::Planar),
            ..RobotRequest::named("valkyrie")
        })
        .unwrap(),
    ]
}

fn flat(m: &DMatrix<f64>) -> Vec<f64> {
    m.iter().copied().collect()
}

#[test]
fn analytic_rnea_derivatives_equal_autodiff() {
    let mut r = rng(12);
    for model in models() {
        let nv = model.nv();
        let mut data = DerivativeData::<f64>::new(&model);
        let mut plain = Data::<f64>::new(&model);
        let mut worst: f64 = 0.0;
        for _ in 0..20 {
            let q = random_q(&model, &mut r);
            let qd = random_vector(nv, 2.0, &mut r);
            let qdd = random_vector(nv, 5.0, &mut r);
            rnea_derivatives(&model, &mut data, &q, &qd, &qdd);
            let (d_q, d_qd, m) = autodiff_rnea_derivatives(&model, &q, &qd, &qdd);
            let tau = dynamics::rnea(&model, &mut plain, &q, &qd, &qdd).clone();
            for (what, a, b) in [
                ("tau", data.tau.as_slice().to_vec(), tau.as_slice().to_vec()),
                ("dtau/dq", flat(&data.dtau_dq), flat(&d_q)),
                ("dtau/dqd", flat(&data.dtau_dqd), flat(&d_qd)),
                ("M", flat(&data.mass_matrix), flat(&m)),
            ] {
                let e = rel_err(&a, &b);
                assert!(e < 1e-10, "{}: {what} differs by {e:.2e}", model.name);
                worst = worst.max(e);
            }
        }
        println!("{}: worst relative error {worst:.2e}", model.name);
    }
}

#[test]
fn analytic_derivatives_run_on_dual_numbers() {
    // The analytic code run on dual numbers gives second derivatives: the q-Jacobian of
    // (dtau/dq)^T lambda, the Hessian of lambda^T rnea, against central differences of the
    // analytic first derivatives in f64.
    let model = robot("valkyrie");
    let nv = model.nv();
    let mut r = rng(3);
    let q = random_q(&model, &mut r);
    let qd = random_vector(nv, 1.0, &mut r);
    let qdd = random_vector(nv, 1.0, &mut r);
    let lambda = random_vector(nv, 1.0, &mut r);
    let mut dual = DerivativeData::<Dual64>::new(&model);
    let lift = |v: &DVector<f64>| v.map(Dual64::from);
    // The q-Jacobian of (dtau/dq)^T lambda by duals over the analytic code ...
    let (_, hess) = jacobian(&q, |qx| {
        rnea_derivatives(&model, &mut dual, qx, &lift(&qd), &lift(&qdd));
        dual.dtau_dq.transpose() * lift(&lambda)
    });
    let mut plain = DerivativeData::<f64>::new(&model);
    let grad = |qx: &DVector<f64>, d: &mut DerivativeData<f64>| {
        rnea_derivatives(&model, d, qx, &qd, &qdd);
        d.dtau_dq.transpose() * &lambda
    };
    let h = 1e-6;
    for j in 0..nv {
        let mut qp = q.clone();
        qp[j] += h;
        let mut qm = q.clone();
        qm[j] -= h;
        let col = (grad(&qp, &mut plain) - grad(&qm, &mut plain)) / (2.0 * h);
        // Relative to the whole Hessian: some columns (the base translations) are zero.
        let e = (hess.column(j) - &col).amax() / hess.amax();
        assert!(e < 1e-6, "column {j}: {e:.2e}");
    }
    // The Hessian of a scalar is symmetric.
    let asym = (&hess - hess.transpose()).amax() / hess.amax();
    assert!(asym < 1e-9, "asymmetry {asym:.2e}");
}

/// A contact of each cone kind at a random configuration, with its rows of the frame wrench.
fn contacts(model: &Model, q: &DVector<f64>) -> Vec<Contact> {
    let cones = [fixtures::draco::cone(), fixtures::valkyrie::cone()];
    let frame = if model.name.contains("draco") {
        fixtures::draco::SOLE
    } else {
        fixtures::valkyrie::SOLES[0]
    };
    cones
        .iter()
        .map(|c| Contact::at_configuration(model, frame, *c, q).unwrap())
        .collect()
}

#[test]
fn wrench_and_cone_derivatives_equal_autodiff() {
    let mut r = rng(5);
    for model in models() {
        let nv = model.nv();
        let mut data = DerivativeData::<f64>::new(&model);
        for _ in 0..10 {
            let q = random_q(&model, &mut r);
            let zero = DVector::zeros(nv);
            rnea_derivatives(&model, &mut data, &q, &zero, &zero);
            for contact in contacts(&model, &q) {
                let wrench = random_vector(contact.dim(), 50.0, &mut r);
                let (f, n) = contact_wrench(&contact, wrench.as_slice());
                let mut analytic = DMatrix::zeros(nv, nv);
                frame_wrench_derivative(&model, &data, contact.frame, &f, &n, 1.0, &mut analytic);
                // Autodiff of J^T F and of W_c(q) F through the kinematics.
                let mut dd = Data::<Dual64>::new(&model);
                let wd = wrench.map(Dual64::from);
                let rows = contact.rows();
                let (_, jtf) = jacobian(&q, |qx| {
                    dynamics::forward_kinematics(&model, &mut dd, qx);
                    let mut jac = DMatrix::zeros(6, nv);
                    frame_jacobian(&model, &dd, contact.frame, &mut jac);
                    let jc = DMatrix::from_fn(rows.len(), nv, |i, j| jac[(rows[i], j)]);
                    jc.transpose() * &wd
                });
                let e = rel_err(&flat(&analytic), &flat(&jtf));
                assert!(
                    e < 1e-10,
                    "{} {}: d(J^T F)/dq {e:.2e}",
                    model.name,
                    contact.name
                );
                let (_, cone_ad) = jacobian(&q, |qx| {
                    dynamics::forward_kinematics(&model, &mut dd, qx);
                    let rot = frame_placement(&model, &dd, contact.frame).rotation;
                    contact.cone.world_matrix(&rot) * &wd
                });
                let rot = frame_placement(&model, &data.kinematics, contact.frame).rotation;
                let world_cone = contact.cone.world_matrix(&rot);
                let mut cone = DMatrix::zeros(world_cone.nrows(), nv);
                cone_derivative(
                    &model,
                    &data,
                    &contact,
                    &world_cone,
                    wrench.as_slice(),
                    &mut cone,
                );
                // The planar cone is meant for sagittal models: compare it where the contact
                // frame turns about y only (Draco).
                let sagittal = model.name.contains("draco");
                if contact.dim() == 6 || sagittal {
                    let e = rel_err(&flat(&cone), &flat(&cone_ad));
                    assert!(
                        e < 1e-10,
                        "{} {:?}: d(W F)/dq {e:.2e}",
                        model.name,
                        contact.cone
                    );
                }
            }
        }
    }
}

/// The closed-form velocity Hessian of `lambda^T rnea` against the `qd`-Jacobian of the
/// analytic `dtau/dqd^T lambda` by dual numbers, at random `(q, qd, qdd)`.
#[test]
fn velocity_hessian_equals_the_jacobian_of_the_velocity_gradient() {
    let mut r = rng(31);
    for model in models() {
        let nv = model.nv();
        let mut data = Data::<f64>::new(&model);
        let mut dual = DerivativeData::<Dual64>::new(&model);
        let mut h = DMatrix::zeros(nv, nv);
        for _ in 0..5 {
            let q = random_q(&model, &mut r);
            let (qd, qdd) = (
                random_vector(nv, 2.0, &mut r),
                random_vector(nv, 5.0, &mut r),
            );
            let lambda = random_vector(nv, 1.0, &mut r);
            robots::analytic::velocity_hessian(&model, &mut data, &q, lambda.as_slice(), &mut h);
            let lift = |v: &DVector<f64>| v.map(Dual64::from);
            let (_, reference) = jacobian(&qd, |qdv| {
                rnea_derivatives(&model, &mut dual, &lift(&q), qdv, &lift(&qdd));
                dual.dtau_dqd.tr_mul(&lift(&lambda))
            });
            let err = rel_err(&flat(&h), &flat(&reference));
            assert!(
                err < 1e-10,
                "{}: velocity Hessian differs by {err:.2e}",
                model.name
            );
            assert!((&h - h.transpose()).amax() < 1e-12 * h.amax().max(1.0));
        }
    }
}

/// The `O(n)` contracted derivatives (`dtau/dq^T lambda`, `dtau/dqd^T lambda`, `M lambda`,
/// `lambda^T d(J^T F)/dq`, `lambda_w^T d(W_c F)/dq`) against the matrices of
/// `rnea_derivatives`, `frame_wrench_derivative` and `cone_derivative` contracted, at random
/// states and multipliers.
#[test]
fn contracted_derivatives_equal_the_contracted_matrices() {
    use robots::analytic::{
        cone_derivative_contracted, frame_wrench_derivative_contracted, rnea_derivatives_contracted,
    };
    let mut r = rng(77);
    for model in models() {
        let nv = model.nv();
        let mut full = DerivativeData::<f64>::new(&model);
        let mut contracted = DerivativeData::<f64>::new(&model);
        for _ in 0..10 {
            let q = random_q(&model, &mut r);
            let (qd, qdd) = (
                random_vector(nv, 2.0, &mut r),
                random_vector(nv, 5.0, &mut r),
            );
            let lambda = random_vector(nv, 1.0, &mut r);
            rnea_derivatives(&model, &mut full, &q, &qd, &qdd);
            rnea_derivatives_contracted(&model, &mut contracted, &q, &qd, &qdd, lambda.as_slice());
            for (what, a, b) in [
                ("tau", &contracted.tau, full.tau.clone()),
                (
                    "dtau/dq^T l",
                    &contracted.dtau_dq_lambda,
                    full.dtau_dq.tr_mul(&lambda),
                ),
                (
                    "dtau/dqd^T l",
                    &contracted.dtau_dqd_lambda,
                    full.dtau_dqd.tr_mul(&lambda),
                ),
                ("M l", &contracted.mass_lambda, &full.mass_matrix * &lambda),
            ] {
                let e = rel_err(a.as_slice(), b.as_slice());
                assert!(e < 1e-12, "{}: {what} differs by {e:.2e}", model.name);
            }
            for contact in contacts(&model, &q) {
                let wrench = random_vector(contact.dim(), 50.0, &mut r);
                let (f, n) = contact_wrench(&contact, wrench.as_slice());
                let mut matrix = DMatrix::zeros(nv, nv);
                frame_wrench_derivative(&model, &full, contact.frame, &f, &n, -0.5, &mut matrix);
                let mut vector = DVector::zeros(nv);
                frame_wrench_derivative_contracted(
                    &model,
                    &contracted,
                    contact.frame,
                    &f,
                    &n,
                    -0.5,
                    &mut vector,
                );
                let e = rel_err(vector.as_slice(), matrix.tr_mul(&lambda).as_slice());
                assert!(e < 1e-12, "{}: lambda^T d(J^T F)/dq {e:.2e}", model.name);
                let rot = frame_placement(&model, &full.kinematics, contact.frame).rotation;
                let world_cone = contact.cone.world_matrix(&rot);
                let lam_w = random_vector(world_cone.nrows(), 1.0, &mut r);
                let mut cone = DMatrix::zeros(world_cone.nrows(), nv);
                cone_derivative(
                    &model,
                    &full,
                    &contact,
                    &world_cone,
                    wrench.as_slice(),
                    &mut cone,
                );
                let mut cone_vector = DVector::zeros(nv);
                cone_derivative_contracted(
                    &model,
                    &contracted,
                    &contact,
                    &world_cone.as_view(),
                    wrench.as_slice(),
                    lam_w.as_slice(),
                    &mut cone_vector,
                );
                let e = rel_err(cone_vector.as_slice(), cone.tr_mul(&lam_w).as_slice());
                assert!(e < 1e-12, "{}: lambda_w^T d(W F)/dq {e:.2e}", model.name);
            }
        }
    }
}

/// The world translations (`Model::is_world_translation`: a base's prismatic `x`, `y`, `z`)
/// leave inverse dynamics, its derivatives and the contact wrench and cone derivatives
/// unchanged (uniform gravity, relative placements only), which lets the transcription's
/// Hessian skip their columns: each quantity at `q` and at `q` moved along every world
/// translation, at random states.
#[test]
fn world_translations_leave_the_dynamics_derivatives_unchanged() {
    let expected = [
        vec!["virtual_x", "virtual_z"],
        vec!["base_x", "base_y", "base_z"],
        vec!["base_x", "base_z"],
    ];
    let mut r = rng(8);
    for (model, expected) in models().into_iter().zip(expected) {
        let nv = model.nv();
        let translations: Vec<usize> = (0..nv).filter(|&j| model.is_world_translation(j)).collect();
        let names: Vec<&str> = translations
            .iter()
            .map(|&j| model.joints[j].name.as_str())
            .collect();
        assert_eq!(names, expected, "{}", model.name);
        let mut data = DerivativeData::<f64>::new(&model);
        for _ in 0..5 {
            let q = random_q(&model, &mut r);
            let qd = random_vector(nv, 2.0, &mut r);
            let qdd = random_vector(nv, 5.0, &mut r);
            let wrench = random_vector(6, 50.0, &mut r);
            let mut terms = |q: &DVector<f64>| -> Vec<f64> {
                rnea_derivatives(&model, &mut data, q, &qd, &qdd);
                let mut all = data.tau.as_slice().to_vec();
                for m in [&data.dtau_dq, &data.dtau_dqd, &data.mass_matrix] {
                    all.extend(flat(m));
                }
                for contact in contacts(&model, q) {
                    let w = &wrench.as_slice()[..contact.dim()];
                    let (f, n) = contact_wrench(&contact, w);
                    let mut jtf = DMatrix::zeros(nv, nv);
                    frame_wrench_derivative(&model, &data, contact.frame, &f, &n, 1.0, &mut jtf);
                    let rot = frame_placement(&model, &data.kinematics, contact.frame).rotation;
                    let world_cone = contact.cone.world_matrix(&rot);
                    let mut cone = DMatrix::zeros(world_cone.nrows(), nv);
                    cone_derivative(&model, &data, &contact, &world_cone, w, &mut cone);
                    all.extend(flat(&jtf));
                    all.extend(flat(&cone));
                }
                all
            };
            let at_q = terms(&q);
            for &j in &translations {
                let mut moved = q.clone();
                moved[j] += 0.37;
                let e = rel_err(&terms(&moved), &at_q);
                assert!(
                    e < 1e-12,
                    "{} {}: moved by {e:.2e}",
                    model.name,
                    model.joints[j].name
                );
            }
        }
    }
}
