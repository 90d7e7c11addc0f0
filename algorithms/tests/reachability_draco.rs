//! Reachability on Draco (one contact, the planar CWC of eq. 37): every audited transition is
//! recomputed with `robots`' own contact dynamics (`constrained_forward_dynamics`,
//! `step_with_wrench`, `contact_terms`), which share no code with the propagation's affine
//! maps (the SRS's eq. 14 kernel); thread-count independence; the memory budget. The
//! log-log growth fit of the boundary mode's time is an ignored test (it times things):
//! `cargo test --release -p algorithms --test reachability_draco -- --ignored --nocapture`.

use algorithms::reachability::{
    propagate, Mode, ReachProblem, ReachResult, ReachStatus, ReachabilitySettings,
};
use nalgebra::DVector;
use robots::contact::contact_terms;
use robots::discrete::{constrained_forward_dynamics, step_with_wrench, Baumgarte};
use robots::{Contact, Data, Model};

use fixtures::draco::q_balanced;

fn draco() -> (Model, Vec<Contact>) {
    let model = fixtures::draco::model();
    let contacts = fixtures::draco::sole_at(&model, &q_balanced());
    (model, contacts)
}

fn problem<'a>(model: &'a Model, contacts: &'a [Contact]) -> ReachProblem<'a> {
    ReachProblem {
        model,
        contacts,
        output: fixtures::draco::srs_body_output(model),
    }
}

fn x0() -> DVector<f64> {
    let mut x = DVector::zeros(12);
    x.rows_mut(0, 6).copy_from(&q_balanced());
    x
}

fn settings(mode: Mode) -> ReachabilitySettings {
    ReachabilitySettings {
        mode,
        steps: 6,
        dt: 1e-3,
        inputs_per_state: 300,
        max_propagations_per_step: 3000,
        boundary_grid: 32,
        audit_per_step: 16,
        // 20 N m around the holding torques: a 200 N m spread (the default fraction 1) puts
        // most inputs outside the CWC.
        input_std_fraction: 0.1,
        ..ReachabilitySettings::default()
    }
}

#[test]
fn audited_transitions_satisfy_the_contact_dynamics_and_every_constraint() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let mut audited = 0;
    for mode in [Mode::Boundary, Mode::Randup] {
        let r = propagate(&p, &[x0()], &settings(mode), 11, None).unwrap();
        assert_eq!(r.status, ReachStatus::Completed, "{mode:?}");
        assert!(r.stats.iter().all(|s| s.reached > 0));
        // Some inputs are rejected (the CWC or limits cut the clipped Gaussian), not all.
        let infeasible: u64 = r.stats.iter().map(|s| s.infeasible).sum();
        let props: u64 = r.stats.iter().map(|s| s.propagations).sum();
        assert!(infeasible < props, "{infeasible} of {props}");
        let mut data = Data::<f64>::new(&model);
        for t in &r.audit {
            let (q, qd) = (t.x.rows(0, 6).into_owned(), t.x.rows(6, 6).into_owned());
            let acc = constrained_forward_dynamics(
                &model,
                &mut data,
                &contacts,
                &q,
                &qd,
                &t.u,
                Baumgarte::OFF,
            )
            .unwrap();
            let scale = acc.wrench.amax().max(1.0);
            assert!(
                (&acc.wrench - &t.wrench).amax() <= 1e-7 * scale,
                "{} vs {}",
                acc.wrench,
                t.wrench
            );
            let (qn, qdn) = step_with_wrench(
                &model,
                &mut data,
                &contacts,
                &q,
                &qd,
                &t.u,
                &acc.wrench,
                1e-3,
            )
            .unwrap();
            for i in 0..6 {
                assert!((qn[i] - t.next[i]).abs() <= 1e-10, "q {i}");
                assert!((qdn[i] - t.next[6 + i]).abs() <= 1e-7, "qd {i}");
                let j = &model.joints[i];
                assert!(qn[i] >= j.lower && qn[i] <= j.upper);
                assert!(qdn[i].abs() <= j.velocity_limit);
            }
            for (k, &jt) in model.actuated.iter().enumerate() {
                assert!(t.u[k].abs() <= model.joints[jt].effort_limit);
            }
            let terms = contact_terms(&model, &mut data, &contacts, &q, &qd);
            let cone = &terms.cone * &acc.wrench;
            assert!(cone.max() <= 1e-6 * scale, "CWC violated: {cone}");
            audited += 1;
        }
    }
    assert!(audited >= 40, "{audited}");
}

fn counters(r: &ReachResult) -> Vec<(usize, u64, u64, usize, usize, usize, u64)> {
    r.stats
        .iter()
        .map(|s| {
            (
                s.propagated_from,
                s.propagations,
                s.infeasible,
                s.dead_states,
                s.reached,
                s.boundary_states,
                s.bytes,
            )
        })
        .collect()
}

#[test]
fn draco_counters_and_sets_do_not_depend_on_the_thread_count() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    // Boundary mode with and without interior states (drawn by a hash of the lineage).
    for (mode, interior_states) in [(Mode::Boundary, 0), (Mode::Boundary, 200), (Mode::Full, 0)] {
        let s = ReachabilitySettings {
            steps: if mode == Mode::Full { 2 } else { 6 },
            inputs_per_state: if mode == Mode::Full { 40 } else { 300 },
            chunk_size: 32,
            interior_states,
            ..settings(mode)
        };
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| propagate(&p, &[x0()], &s, 12, None).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.reached, b.reached, "{mode:?} {interior_states}");
        assert_eq!(counters(&a), counters(&b), "{mode:?} {interior_states}");
        assert_eq!(a.audit, b.audit);
    }
}

#[test]
fn full_propagation_of_draco_stops_at_the_memory_budget() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let s = ReachabilitySettings {
        steps: 10,
        inputs_per_state: 200,
        memory_budget_mib: 16.0,
        ..settings(Mode::Full)
    };
    let r = propagate(&p, &[x0()], &s, 13, None).unwrap();
    match r.status {
        ReachStatus::MemoryBudget { step, bytes_needed } => {
            println!("{:?}", counters(&r));
            assert_eq!(step, 2, "{:?}", counters(&r));
            assert!(bytes_needed > 16 << 20);
        }
        other => panic!("{other:?}"),
    }
    assert!(r.peak_bytes <= 16 << 20);
}

/// Least-squares slope of `log y` on `log x` with its 95 % interval (Student t).
fn loglog_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = (
        x.iter().map(|v| v.ln()).collect(),
        y.iter().map(|v| v.ln()).collect(),
    );
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxx: f64 = lx.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = lx.iter().zip(&ly).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = sxy / sxx;
    let rss: f64 = lx
        .iter()
        .zip(&ly)
        .map(|(a, b)| (b - my - slope * (a - mx)).powi(2))
        .sum();
    let se = (rss / (n - 2.0) / sxx).sqrt();
    // t_{0.975} for the usual degrees of freedom here (>= 10).
    let t = if n - 2.0 >= 16.0 { 2.12 } else { 2.23 };
    (slope, t * se)
}

#[test]
#[ignore = "times the boundary mode: a measurement, not a check"]
fn boundary_time_grows_linearly_in_the_steps() {
    let (model, contacts) = draco();
    let p = problem(&model, &contacts);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for rep in 0..3 {
        for steps in [5usize, 10, 15, 20, 30, 40, 50] {
            let s = ReachabilitySettings {
                mode: Mode::Boundary,
                steps,
                dt: 1e-3,
                inputs_per_state: 100_000,
                max_propagations_per_step: 100_000,
                input_std_fraction: 0.1,
                keep_outputs_per_step: 2000,
                audit_per_step: 0,
                ..ReachabilitySettings::default()
            };
            let t0 = std::time::Instant::now();
            let r = propagate(&p, &[x0()], &s, rep, None).unwrap();
            let t = t0.elapsed().as_secs_f64();
            assert_eq!(r.status, ReachStatus::Completed);
            let nb: Vec<usize> = r.stats.iter().map(|s| s.boundary_states).collect();
            println!("rep {rep} steps {steps:2}: {t:.3} s, boundary states {nb:?}");
            xs.push(steps as f64);
            ys.push(t);
        }
    }
    let (slope, half) = loglog_fit(&xs, &ys);
    println!(
        "log-log exponent of time vs steps: {slope:.3} (95 % interval [{:.3}, {:.3}])",
        slope - half,
        slope + half
    );
}
