//! Dynamics checked one algorithm against another, and autodiff against finite differences.

use fixtures::random::{random_q, random_vector, rel_err, rng, robot};
use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use robots::derivatives::{
    finite_difference_jacobian, jacobian, jacobian_wrt, rnea_derivatives, Wrt,
};
use robots::dynamics::{self, Data};
use robots::spatial::log3;
use robots::{load_robot, BaseKind, Model, RobotRequest};

const ROBOTS: [&str; 2] = ["draco_one_leg", "valkyrie"];

fn models() -> Vec<Model> {
    let mut models: Vec<Model> = ROBOTS.iter().map(|n| robot(n)).collect();
    // A planar base on a fixed-root URDF, so that every base kind is exercised.
    models.push(
        load_robot(&RobotRequest {
            base: Some(BaseKind::Planar),
            ..RobotRequest::named("valkyrie")
        })
        .unwrap(),
    );
    models
}

#[test]
fn catalogue_models_have_the_documented_sizes() {
    let draco = robot("draco_one_leg");
    assert_eq!((draco.nv(), draco.nu()), (6, 3));
    assert!(
        (draco.total_mass() - 21.2467).abs() < 1e-3,
        "{}",
        draco.total_mass()
    );
    let valkyrie = robot("valkyrie");
    assert_eq!(
        (valkyrie.nv(), valkyrie.nu(), valkyrie.root_link.as_str()),
        (34, 28, "pelvis")
    );
    assert!(
        (valkyrie.total_mass() - 135.9).abs() < 0.05,
        "{}",
        valkyrie.total_mass()
    );
}

#[test]
fn crba_is_symmetric_positive_definite_and_equals_the_rnea_jacobian_in_qdd() {
    for model in models() {
        let mut r = rng(1);
        let mut data = Data::new(&model);
        for _ in 0..10 {
            let q = random_q(&model, &mut r);
            let qd = random_vector(model.nv(), 2.0, &mut r);
            let qdd = random_vector(model.nv(), 2.0, &mut r);
            let m = dynamics::crba(&model, &mut data, &q).clone();
            assert!(
                (&m - m.transpose()).amax() == 0.0,
                "{}: M not symmetric",
                model.name
            );
            assert!(
                m.clone().cholesky().is_some(),
                "{}: M not positive definite",
                model.name
            );
            let (_, _, d_qdd) = rnea_derivatives(&model, &q, &qd, &qdd);
            let e = rel_err(d_qdd.as_slice(), m.as_slice());
            assert!(e < 1e-12, "{}: dRNEA/dqdd vs CRBA: {e:e}", model.name);
            // And RNEA = M qdd + b, with b = RNEA(q, qd, 0).
            let b = dynamics::bias(&model, &mut data, &q, &qd).clone();
            let tau = dynamics::rnea(&model, &mut data, &q, &qd, &qdd).clone();
            let e = rel_err(tau.as_slice(), (&m * &qdd + &b).as_slice());
            assert!(e < 1e-12, "{}: RNEA vs M qdd + b: {e:e}", model.name);
        }
    }
}

#[test]
fn bias_is_quadratic_in_velocity_plus_gravity() {
    // b(q, qd) - g(q) is a quadratic form in qd: b(2 qd) - g = 4 (b(qd) - g).
    for model in models() {
        let mut r = rng(2);
        let mut data = Data::new(&model);
        let q = random_q(&model, &mut r);
        let qd = random_vector(model.nv(), 2.0, &mut r);
        let g = dynamics::gravity(&model, &mut data, &q).clone();
        let b1 = dynamics::bias(&model, &mut data, &q, &qd).clone() - &g;
        let b2 = dynamics::bias(&model, &mut data, &q, &(&qd * 2.0)).clone() - &g;
        assert!(
            rel_err((b1 * 4.0).as_slice(), b2.as_slice()) < 1e-12,
            "{}",
            model.name
        );
    }
}

#[test]
fn gravity_is_the_gradient_of_potential_energy() {
    // V(q) = -m g . com(q), so g(q) = dV/dq = -m Jcom^T g.
    for model in models() {
        let mut r = rng(3);
        let mut data = Data::new(&model);
        let q = random_q(&model, &mut r);
        let g = dynamics::gravity(&model, &mut data, &q).clone();
        let (_, jcom) = dynamics::com_jacobian(&model, &mut data, &q);
        let expected = -(jcom.transpose() * model.gravity) * model.total_mass();
        let e = rel_err(g.as_slice(), expected.as_slice());
        assert!(e < 1e-11, "{}: {e:e}", model.name);
    }
}

#[test]
fn frame_jacobians_are_derivatives_of_frame_poses() {
    for model in models() {
        let mut r = rng(4);
        let mut dual = Data::<Dual64>::new(&model);
        let mut data = Data::new(&model);
        let mut jac = DMatrix::zeros(6, model.nv());
        let frames: Vec<usize> = (0..model.frames.len()).step_by(7).collect();
        for _ in 0..5 {
            let q = random_q(&model, &mut r);
            dynamics::forward_kinematics(&model, &mut data, &q);
            for &f in &frames {
                dynamics::frame_jacobian(&model, &data, f, &mut jac);
                let r0 = dynamics::frame_placement(&model, &data, f).rotation;
                // Position and orientation (the rotation vector of R(q) R(q0)^T, whose derivative
                // at q0 is the angular Jacobian), differentiated exactly.
                let (_, d) = jacobian(&q, |x| {
                    dynamics::forward_kinematics(&model, &mut dual, x);
                    let pose = dynamics::frame_placement(&model, &dual, f);
                    let w = log3(&(pose.rotation * r0.map(Dual64::from).transpose()));
                    let p = pose.translation;
                    DVector::from_vec(vec![p.x, p.y, p.z, w.x, w.y, w.z])
                });
                let e = rel_err(d.as_slice(), jac.as_slice());
                assert!(
                    e < 1e-10,
                    "{} frame {}: {e:e}",
                    model.name,
                    model.frames[f].name
                );
            }
        }
    }
}

/// The origin chain's origin is the frame placement's translation bit for bit (no component
/// is zero here), for every frame of every model, from data that the whole-tree pass never
/// touched; on Draco's body frame the revolute `virtual_ry` is dropped from the chain.
#[test]
fn origin_chains_give_the_frame_origins_bit_for_bit() {
    for model in models() {
        let mut r = rng(11);
        let mut data = Data::new(&model);
        for _ in 0..5 {
            let q = random_q(&model, &mut r);
            dynamics::forward_kinematics(&model, &mut data, &q);
            for f in 0..model.frames.len() {
                let mut fresh = Data::new(&model);
                let chain = dynamics::OriginChain::new(&model, f);
                let o = chain.origin(&model, &mut fresh, q.as_slice());
                let p = dynamics::frame_placement(&model, &data, f).translation;
                let bits =
                    |v: &nalgebra::Vector3<f64>| v.map(|c| if c == 0.0 { 0 } else { c.to_bits() });
                assert_eq!(
                    bits(&o),
                    bits(&p),
                    "{} frame {}",
                    model.name,
                    model.frames[f].name
                );
            }
        }
    }
    let draco = robot("draco_one_leg");
    let body = draco.frame_id("body").unwrap();
    let vx = draco.joint_index("virtual_x").unwrap();
    let vz = draco.joint_index("virtual_z").unwrap();
    assert_eq!(dynamics::OriginChain::new(&draco, body).bodies(), &[vx, vz]);
}

#[test]
fn jdot_qd_is_the_time_derivative_of_j_qd() {
    // d/dt (J(q) qd) = J qdd + Jdot qd; at qdd = 0 it is the derivative of J(q + t qd) qd at t = 0.
    for model in models() {
        let mut r = rng(5);
        let mut data = Data::new(&model);
        let mut dual = Data::<Dual64>::new(&model);
        let q = random_q(&model, &mut r);
        let qd = random_vector(model.nv(), 2.0, &mut r);
        for f in (0..model.frames.len()).step_by(5) {
            let jdot_qd = dynamics::frame_jdot_qd(&model, &mut data, &q, &qd, f);
            let t0 = DVector::from_element(1, 0.0);
            let (_, d) = jacobian(&t0, |t| {
                let qt = q.map(Dual64::from) + qd.map(Dual64::from) * t[0];
                dynamics::forward_kinematics(&model, &mut dual, &qt);
                let mut j = DMatrix::zeros(6, model.nv());
                dynamics::frame_jacobian(&model, &dual, f, &mut j);
                j * qd.map(Dual64::from)
            });
            let e = rel_err(jdot_qd.as_slice(), d.as_slice());
            assert!(
                e < 1e-10,
                "{} frame {}: {e:e}",
                model.name,
                model.frames[f].name
            );
        }
    }
}

#[test]
fn com_jacobian_is_the_derivative_of_the_com() {
    for model in models() {
        let mut r = rng(6);
        let mut data = Data::new(&model);
        let mut dual = Data::<Dual64>::new(&model);
        let q = random_q(&model, &mut r);
        let (com, jcom) = dynamics::com_jacobian(&model, &mut data, &q);
        let (value, d) = jacobian(&q, |x| {
            let c = dynamics::center_of_mass(&model, &mut dual, x);
            DVector::from_vec(vec![c.x, c.y, c.z])
        });
        assert!(rel_err(value.as_slice(), com.as_slice()) < 1e-14);
        let e = rel_err(d.as_slice(), jcom.as_slice());
        assert!(e < 1e-11, "{}: {e:e}", model.name);
    }
}

#[test]
fn autodiff_of_rnea_agrees_with_central_differences() {
    for model in models() {
        let mut r = rng(7);
        let mut data = Data::new(&model);
        let q = random_q(&model, &mut r);
        let qd = random_vector(model.nv(), 2.0, &mut r);
        let qdd = random_vector(model.nv(), 2.0, &mut r);
        let (d_q, d_qd, _) = rnea_derivatives(&model, &q, &qd, &qdd);
        let h = 1e-6;
        let fd_q = finite_difference_jacobian(&q, h, |x| {
            dynamics::rnea(&model, &mut data, x, &qd, &qdd).clone()
        });
        let fd_qd = finite_difference_jacobian(&qd, h, |x| {
            dynamics::rnea(&model, &mut data, &q, x, &qdd).clone()
        });
        let (eq, eqd) = (
            rel_err(d_q.as_slice(), fd_q.as_slice()),
            rel_err(d_qd.as_slice(), fd_qd.as_slice()),
        );
        assert!(
            eq < 1e-6 && eqd < 1e-6,
            "{}: dq {eq:e}, dqd {eqd:e}",
            model.name
        );
        // jacobian_wrt on Qd agrees with rnea_derivatives (one code path against the other).
        let mut dual = Data::<Dual64>::new(&model);
        let (_, d_qd2) = jacobian_wrt(&q, &qd, &qdd, Wrt::Qd, |a, b, c| {
            dynamics::rnea(&model, &mut dual, a, b, c).clone()
        });
        assert_eq!(d_qd2, d_qd);
    }
}

#[test]
fn a_locked_joint_model_matches_the_full_model_at_the_locked_values() {
    let full = robot("valkyrie");
    let mut r = rng(8);
    let q_full = random_q(&full, &mut r);
    let locked_names = [
        "torsoYaw",
        "torsoPitch",
        "torsoRoll",
        "lowerNeckPitch",
        "neckYaw",
        "upperNeckPitch",
    ];
    let locked: Vec<(String, f64)> = locked_names
        .iter()
        .map(|n| (n.to_string(), q_full[full.joint_index(n).unwrap()]))
        .collect();
    let reduced = load_robot(&RobotRequest {
        locked,
        ..RobotRequest::named("valkyrie")
    })
    .unwrap();
    assert_eq!(reduced.nv(), full.nv() - locked_names.len());
    let keep: Vec<usize> = reduced
        .joints
        .iter()
        .map(|j| full.joint_index(&j.name).unwrap())
        .collect();
    let q_red = DVector::from_iterator(keep.len(), keep.iter().map(|&i| q_full[i]));
    let (mut df, mut dr) = (Data::new(&full), Data::new(&reduced));
    let m_full = dynamics::crba(&full, &mut df, &q_full).clone();
    let m_red = dynamics::crba(&reduced, &mut dr, &q_red).clone();
    let m_sub = DMatrix::from_fn(keep.len(), keep.len(), |a, b| m_full[(keep[a], keep[b])]);
    assert!(rel_err(m_red.as_slice(), m_sub.as_slice()) < 1e-12);
    let g_full = dynamics::gravity(&full, &mut df, &q_full).clone();
    let g_red = dynamics::gravity(&reduced, &mut dr, &q_red).clone();
    let g_sub: Vec<f64> = keep.iter().map(|&i| g_full[i]).collect();
    assert!(rel_err(g_red.as_slice(), &g_sub) < 1e-12);
    let f = full.frame_id("leftPalm").unwrap();
    let fr = reduced.frame_id("leftPalm").unwrap();
    dynamics::forward_kinematics(&full, &mut df, &q_full);
    dynamics::forward_kinematics(&reduced, &mut dr, &q_red);
    let pf = dynamics::frame_placement(&full, &df, f).translation;
    let pr = dynamics::frame_placement(&reduced, &dr, fr).translation;
    assert!((pf - pr).norm() < 1e-12);
}

#[test]
fn bad_input_is_reported_with_its_source() {
    let err = robots::Model::from_urdf_str(
        "<robot name='x'><link name='a'></robot>",
        "bad.urdf",
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.starts_with("bad.urdf:1:"), "{err}");
    let err = robots::Model::from_urdf_str(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>",
        "dangling.urdf",
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("dangling.urdf") && err.contains("'j'") && err.contains("'b'"),
        "{err}"
    );
    let err = load_robot(&RobotRequest::named("no_such_robot_anywhere"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no_such_robot_anywhere"), "{err}");
    assert!(robot("draco_one_leg").frame_id("nope").is_err());
}

/// The chain-only frame Jacobian (`frame_jacobian_from_q`) equals the frame Jacobian after the
/// full forward kinematics, bit for bit, for every frame, even with stale placements off the
/// chain.
#[test]
fn chain_frame_jacobian_equals_the_full_kinematics_one() {
    let mut r = rng(21);
    for model in models() {
        let nv = model.nv();
        let (mut full, mut chain) = (Data::<f64>::new(&model), Data::<f64>::new(&model));
        let (mut a, mut b) = (DMatrix::zeros(6, nv), DMatrix::zeros(6, nv));
        for _ in 0..5 {
            let q = random_q(&model, &mut r);
            dynamics::forward_kinematics(&model, &mut full, &q);
            for frame in 0..model.frames.len() {
                dynamics::frame_jacobian(&model, &full, frame, &mut a);
                dynamics::frame_jacobian_from_q(&model, &mut chain, &q, frame, &mut b);
                assert_eq!(a, b, "{}: frame {}", model.name, model.frames[frame].name);
            }
        }
    }
}
