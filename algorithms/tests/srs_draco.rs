//! Properties of the Draco SRS (paper Section 4.1, DESIGN.md 2.5).

use std::time::Instant;

use algorithms::qp::{ClarabelQp, ClarabelQpSettings, QpSolver, QpStatus};
use algorithms::srs::{
    feasibility_qp, run_srs, LimitTarget, ProjectionJacobian, SrsResult, SrsSettings,
};
use nalgebra::DVector;
use robots::contact::contact_terms;
use robots::discrete::step_with_wrench;
use robots::{Contact, Data, Model};

use fixtures::draco::{scene as draco, srs_problem as problem};

fn report(label: &str, r: &SrsResult, secs: f64) {
    let c = &r.counts;
    println!(
        "{label}: {} samples in {secs:.3} s ({:.0}/s); kept {} ({:.1} %); no conv {}, proj infeas {}, \
         ineq {}, eq14 infeasible {}, numerical {}; iterations mean {:.2} max {}; QPs {} + {}",
        c.samples,
        c.samples as f64 / secs,
        c.kept,
        100.0 * c.kept as f64 / c.samples as f64,
        c.no_convergence,
        c.projection_infeasible,
        c.inequality_violated,
        c.infeasible,
        c.numerical,
        r.iterations.mean,
        r.iterations.max,
        c.projection_qps,
        c.feasibility_qps
    );
}

/// Independent checks of one kept state: `||h_e|| <= eps`, `h_i <= 0`.
fn check_state(model: &Model, contacts: &[Contact], x: &DVector<f64>, eps: f64) {
    let (q, qd) = (x.rows(0, 6).into_owned(), x.rows(6, 6).into_owned());
    let mut data = Data::<f64>::new(model);
    let t = contact_terms(model, &mut data, contacts, &q, &qd);
    let vel = &t.jacobian * &qd;
    let he = (t.pose_error.norm_squared() + vel.norm_squared()).sqrt();
    assert!(he <= eps, "||h_e|| = {he:e}");
    for (j, joint) in model.joints.iter().enumerate() {
        assert!(
            q[j] >= joint.lower && q[j] <= joint.upper,
            "q[{j}] = {} outside limits",
            q[j]
        );
        assert!(qd[j].abs() <= joint.velocity_limit);
    }
}

/// Re-solves eq. 14 with Clarabel and checks its `(u, F_c)` with the robots crate's own
/// `f_D` (`step_with_wrench`), torque limits and cone.
fn check_feasible_with_clarabel(
    model: &Model,
    contacts: &[Contact],
    x: &DVector<f64>,
    s: &SrsSettings,
) {
    let qp = feasibility_qp(model, contacts, x, s).unwrap().unwrap();
    let mut clarabel = ClarabelQp::new(ClarabelQpSettings::with_tolerance(1e-10));
    let sol = clarabel.solve(&qp).unwrap();
    assert_eq!(
        sol.status,
        QpStatus::Optimal,
        "Clarabel finds eq. 14 infeasible at {x}"
    );
    let nu = model.nu();
    let u = sol.x.rows(0, nu).into_owned();
    let f = sol.x.rows(nu, 3).into_owned();
    let (q, qd) = (x.rows(0, 6).into_owned(), x.rows(6, 6).into_owned());
    let mut data = Data::<f64>::new(model);
    let t = contact_terms(model, &mut data, contacts, &q, &qd);
    let tol = 1e-6;
    for (k, &j) in model.actuated.iter().enumerate() {
        assert!(
            u[k].abs() <= model.joints[j].effort_limit + tol,
            "torque {k} = {}",
            u[k]
        );
    }
    let cone = &t.cone * &f;
    assert!(
        cone.max() <= tol * f.norm().max(1.0),
        "cone row {}",
        cone.max()
    );
    let (qn, qdn) = step_with_wrench(model, &mut data, contacts, &q, &qd, &u, &f, s.dt).unwrap();
    for (j, joint) in model.joints.iter().enumerate() {
        assert!(
            qn[j] >= joint.lower - 1e-9 && qn[j] <= joint.upper + 1e-9,
            "next q[{j}] = {}",
            qn[j]
        );
        assert!(qdn[j].abs() <= joint.velocity_limit + 1e-9);
    }
    // The contact acceleration row: J qdd + Jdot qd = 0 (Baumgarte off).
    let qdd = (&qdn - &qd) / s.dt;
    let acc = &t.jacobian * qdd + &t.jdot_qd;
    assert!(
        acc.norm() <= 1e-6 * (1.0 + t.jdot_qd.norm()),
        "contact acceleration {}",
        acc.norm()
    );
}

#[test]
fn draco_srs_keeps_feasible_states_spread_over_the_joint_ranges() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let s = SrsSettings {
        samples: 10_000,
        ..Default::default()
    };
    let t = Instant::now();
    let r = run_srs(&p, &s, 2024).unwrap();
    report("draco 1e4", &r, t.elapsed().as_secs_f64());
    let c = r.counts;
    assert_eq!(c.samples, 10_000);
    assert_eq!(
        c.kept
            + c.no_convergence
            + c.projection_infeasible
            + c.inequality_violated
            + c.infeasible
            + c.numerical,
        c.samples
    );
    assert!(
        c.kept * 10 >= c.samples,
        "kept only {} of {}",
        c.kept,
        c.samples
    );
    assert_eq!(r.states.len(), c.kept);
    assert_eq!(r.outputs.len(), c.kept);
    // Holdability of the kept states: one verdict each, the count, and the COM's ground
    // projection within the sole for exactly the holdable ones (Draco's equilibrium is unique,
    // and 200 N m never binds at rest).
    assert_eq!(r.holdable.len(), c.kept);
    assert_eq!(r.holdable.iter().filter(|&&h| h).count(), c.holdable);
    println!("holdable: {} of {} kept", c.holdable, c.kept);
    assert!(c.holdable > 0 && c.holdable < c.kept);
    for (x, &h) in r.states.iter().zip(&r.holdable) {
        let q = x.rows(0, 6).into_owned();
        let com = robots::dynamics::center_of_mass(&model, &mut Data::new(&model), &q);
        let offset = (com.x - contacts[0].target.translation.x).abs();
        if (offset - 0.1).abs() > 1e-9 {
            assert_eq!(h, offset < 0.1, "COM offset {offset}");
        }
    }
    for x in &r.states {
        check_state(&model, &contacts, x, s.eps);
    }
    for x in r.states.iter().step_by(50) {
        check_feasible_with_clarabel(&model, &contacts, x, &s);
    }
    // Spread: each actuated joint's kept values cover at least half of its range.
    for &j in &model.actuated {
        let joint = &model.joints[j];
        let (lo, hi) = r
            .states
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x[j]), b.max(x[j]))
            });
        println!(
            "{}: kept range [{lo:.3}, {hi:.3}] of [{}, {}]",
            joint.name, joint.lower, joint.upper
        );
        assert!(
            hi - lo >= 0.5 * (joint.upper - joint.lower),
            "{} spans only [{lo}, {hi}]",
            joint.name
        );
    }
    // Histograms account for every sample (before) and every kept state (after).
    for h in &r.histograms {
        let before: u64 = h.before.iter().sum::<u64>() + h.below_before + h.above_before;
        let after: u64 = h.after.iter().sum::<u64>() + h.below_after + h.above_after;
        assert_eq!(before as usize, c.samples, "{}", h.name);
        assert_eq!(after as usize, c.kept, "{}", h.name);
    }
    // Sample mean of the kept states.
    let mean = r.states.iter().fold(DVector::zeros(12), |a, x| a + x) / c.kept as f64;
    assert!((mean - &r.mean).norm() < 1e-9);
    // The output ellipsoid of the SRS.
    let model_ref = &model;
    let out = p.output.clone();
    let g = algorithms::ellipsoid::propagate_second_order(&r.mean, &r.covariance, |x| {
        let mut d = Data::new(model_ref);
        out.eval_state(model_ref, &mut d, x)
    })
    .unwrap();
    let e = algorithms::ellipsoid::Ellipsoid::from_gaussian(&g, 0.95).unwrap();
    let goal = DVector::from_vec(vec![0.51, 0.52]);
    println!(
        "ellipsoid mean {} cov {} kappa {:.3}; goal inside: {}; fraction of SRS outputs inside {:.3}",
        g.mean.transpose(),
        g.covariance,
        e.kappa,
        e.contains(&goal),
        e.fraction_inside(&r.outputs)
    );
}

#[test]
#[ignore]
fn explore_rules() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    for window in [0, 10, 5] {
        for target in [LimitTarget::Box, LimitTarget::Alpha] {
            let rule = window;
            let s = SrsSettings {
                samples: 4000,
                stall_window: window,
                limit_target: target,
                ..Default::default()
            };
            let t = Instant::now();
            let r = run_srs(&p, &s, 1).unwrap();
            report(
                &format!("{rule:?}/{target:?}"),
                &r,
                t.elapsed().as_secs_f64(),
            );
        }
    }
}

/// The paper-sized run: `cargo test --release --test srs_draco -- --ignored million --nocapture`
/// (`SRS_SAMPLES=100000` for fewer samples). Prints a checksum of the kept set.
#[test]
#[ignore]
fn million() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let samples = std::env::var("SRS_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let s = SrsSettings {
        samples,
        chunk_size: 1024,
        ..Default::default()
    };
    let t = Instant::now();
    let r = run_srs(&p, &s, 2024).unwrap();
    report("draco million", &r, t.elapsed().as_secs_f64());
    println!(
        "kept-set checksum {:016x} (states), {:016x} (sample indices)",
        checksum(&r, true),
        checksum(&r, false)
    );
}

/// FNV-1a over the sample indices of the kept states and, with `bits`, the bits of the states:
/// equal checksums across builds mean the same kept samples (bit-identical states).
fn checksum(r: &SrsResult, bits: bool) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut mix = |v: u64| {
        h ^= v;
        h = h.wrapping_mul(0x100_0000_01b3);
    };
    for (i, x) in r.sample_indices.iter().zip(&r.states) {
        mix(*i as u64);
        if bits {
            x.iter().for_each(|v| mix(v.to_bits()));
        }
    }
    h
}

#[test]
fn results_are_identical_with_one_and_two_threads() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let s = SrsSettings {
        samples: 1500,
        chunk_size: 64,
        ..Default::default()
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_srs(&p, &s, 99).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert!(a.counts.kept > 0);
    assert_eq!(a, b);
    // A different seed gives a different set (the comparison above is not vacuous).
    let c = run_srs(&p, &s, 100).unwrap();
    assert_ne!(a.states, c.states);
}

#[test]
fn literal_eq12_targets_freeze_the_limits() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let s = SrsSettings {
        samples: 500,
        limit_target: LimitTarget::Literal,
        ..Default::default()
    };
    let r = run_srs(&p, &s, 5).unwrap();
    report("literal", &r, 1.0);
    assert!(r.counts.projection_infeasible * 2 > r.counts.samples);
}

#[test]
fn exact_projection_jacobian_also_converges() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let s = SrsSettings {
        samples: 400,
        jacobian: ProjectionJacobian::Exact,
        ..Default::default()
    };
    let r = run_srs(&p, &s, 11).unwrap();
    report("exact jacobian", &r, 1.0);
    assert!(r.counts.kept * 10 >= r.counts.samples);
    for x in &r.states {
        check_state(&model, &contacts, x, s.eps);
    }
}

#[test]
fn settings_validate_and_reject_unknown_fields() {
    assert!(SrsSettings::default().validate().is_ok());
    let bad = SrsSettings {
        alpha: 0.1,
        ..Default::default()
    };
    assert_eq!(bad.validate().unwrap_err().field, "alpha");
    let bad = SrsSettings {
        step_regularisation: 0.0,
        ..Default::default()
    };
    assert_eq!(bad.validate().unwrap_err().field, "step_regularisation");
    let s: SrsSettings =
        serde_json::from_str(r#"{"samples": 5, "limit_target": "alpha"}"#).unwrap();
    assert_eq!((s.samples, s.limit_target), (5, LimitTarget::Alpha));
    assert!(serde_json::from_str::<SrsSettings>(r#"{"sample": 5}"#).is_err());
}
