//! Reachability on a system whose discrete-time reachable set is known exactly: a 2 kg point
//! mass on two prismatic joints (x, z), forces `|u_i| <= 30 N`, gravity, no contact, a fixed
//! base (`tests/data/point_mass.urdf`).
//!
//! # The exact set
//!
//! `a_k = u_k / m - g e_z` with each component in its own interval `[a_lo, a_hi]` (x:
//! `[-15, 15]`, z: `[-24.81, 5.19]` m/s^2), independently per step and axis. Semi-implicit Euler
//! from rest at `p_0`: `v_N = dt sum_{k<N} a_k`, and `p_N = p_0 + dt sum_{j=1..N} v_j =
//! p_0 + dt^2 sum_{k<N} (N - k) a_k`. Each coordinate is a positively weighted sum of
//! independent intervals, so the reachable outputs at step `N` are exactly the box
//! `p_0 + c_N [a_lo, a_hi]` (per axis) with `c_N = dt^2 N (N + 1) / 2` (not the continuous
//! `dt^2 N^2 / 2`: that is the discrete-time extreme). Its corners are reached by holding an
//! input corner for all `N` steps. As `a_lo < 0 < a_hi` on both axes, the boxes are nested, so
//! the cumulative set up to step `N` is the step-`N` box. The joint limits (+-10 m, 100 m/s) are
//! never active here.

use algorithms::reachability::{
    propagate, sequential, BoundarySet, InputMean, InputSampler, Mode, ReachProblem, ReachResult,
    ReachStatus, ReachabilitySettings,
};
use algorithms::srs::OutputMap;
use nalgebra::DVector;
use robots::discrete::step_with_wrench;
use robots::{load_robot, Data, Model, RobotRequest};

const MASS: f64 = 2.0;
const FORCE: f64 = 30.0;
const G: f64 = 9.81;

fn model() -> Model {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/point_mass.urdf");
    load_robot(&RobotRequest::named(path)).unwrap()
}

fn problem(model: &Model) -> ReachProblem<'_> {
    ReachProblem {
        model,
        contacts: &[],
        output: OutputMap::FramePosition {
            frame: model.frame_id("mass").unwrap(),
            axes: vec![0, 2],
        },
    }
}

fn start() -> DVector<f64> {
    DVector::from_vec(vec![0.1, 0.2, 0.0, 0.0])
}

/// The exact box of step `n`: `[lo_x, hi_x, lo_z, hi_z]`.
fn exact_box(n: usize, dt: f64) -> [f64; 4] {
    let c = dt * dt * (n * (n + 1)) as f64 / 2.0;
    let a = FORCE / MASS;
    let p0 = start();
    [
        p0[0] - c * a,
        p0[0] + c * a,
        p0[1] + c * (-a - G),
        p0[1] + c * (a - G),
    ]
}

fn settings(mode: Mode) -> ReachabilitySettings {
    ReachabilitySettings {
        mode,
        steps: 20,
        dt: 0.01,
        boundary_set: BoundarySet::Step,
        max_propagations_per_step: 20_000,
        ..ReachabilitySettings::default()
    }
}

fn assert_inside_exact(r: &ReachResult, dt: f64) {
    let slack = 1e-12;
    for i in 0..r.reached.len() {
        let k = r.reached.step[i] as usize;
        let b = exact_box(k, dt);
        let y = r.reached.output(i);
        assert!(
            y[0] >= b[0] - slack
                && y[0] <= b[1] + slack
                && y[1] >= b[2] - slack
                && y[1] <= b[3] + slack,
            "output {y:?} of step {k} outside the exact box {b:?}"
        );
    }
}

#[test]
fn the_holding_input_is_the_gravity_force_and_corner_inputs_reach_the_exact_corners() {
    let m = model();
    let p = problem(&m);
    // Zero spread: every input is the mean, so one trajectory per corner mean.
    for (sx, sz) in [(1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let s = ReachabilitySettings {
            mode: Mode::Full,
            steps: 12,
            dt: 0.01,
            inputs_per_state: 1,
            input_sampler: InputSampler::Gaussian,
            input_mean: InputMean::Values(vec![sx * FORCE, sz * FORCE]),
            input_std: Some(vec![0.0, 0.0]),
            ..ReachabilitySettings::default()
        };
        let r = propagate(&p, &[start()], &s, 0, None).unwrap();
        assert_eq!(r.status, ReachStatus::Completed);
        let last = r.reached.of_step(12);
        assert_eq!(last.len(), 1);
        let b = exact_box(12, 0.01);
        let want = [
            if sx > 0.0 { b[1] } else { b[0] },
            if sz > 0.0 { b[3] } else { b[2] },
        ];
        assert!(
            (last[0][0] - want[0]).abs() < 1e-12,
            "{:?} {want:?}",
            last[0]
        );
        assert!(
            (last[0][1] - want[1]).abs() < 1e-12,
            "{:?} {want:?}",
            last[0]
        );
    }
    // The default mean holds the mass against gravity.
    let r = propagate(&p, &[start()], &settings(Mode::Boundary), 0, None).unwrap();
    assert!(r.input_mean[0].abs() < 1e-6, "{}", r.input_mean);
    assert!(
        (r.input_mean[1] - MASS * G).abs() < 1e-6,
        "{}",
        r.input_mean
    );
}

#[test]
fn every_propagated_output_lies_inside_the_exact_set() {
    let m = model();
    let p = problem(&m);
    for mode in [Mode::Boundary, Mode::Randup] {
        let r = propagate(&p, &[start()], &settings(mode), 1, None).unwrap();
        assert_eq!(r.status, ReachStatus::Completed, "{mode:?}");
        assert_eq!(r.last_step(), 20);
        assert_inside_exact(&r, 0.01);
    }
    let full = ReachabilitySettings {
        steps: 3,
        inputs_per_state: 20,
        max_propagations_per_step: 0,
        ..settings(Mode::Full)
    };
    let r = propagate(&p, &[start()], &full, 1, None).unwrap();
    assert_eq!(r.reached.of_step(3).len(), 8000);
    assert_inside_exact(&r, 0.01);
}

/// Area of the hull of step `k` over the area of the exact box.
fn coverage(r: &ReachResult, k: usize) -> f64 {
    let b = exact_box(k, r.dt);
    r.hull(Some(k)).area().unwrap() / ((b[1] - b[0]) * (b[3] - b[2]))
}

#[test]
fn boundary_mode_covers_most_of_the_exact_set_at_the_default_sample_count() {
    let m = model();
    let p = problem(&m);
    let mut lines = Vec::new();
    let mut at_default = 0.0;
    let default = ReachabilitySettings::default();
    for n_u in [30, 100, default.inputs_per_state] {
        for set in [BoundarySet::Step, BoundarySet::Cumulative] {
            let s = ReachabilitySettings {
                inputs_per_state: n_u,
                boundary_set: set,
                // The default sample count: N_u and the default cap per step.
                max_propagations_per_step: default.max_propagations_per_step,
                ..settings(Mode::Boundary)
            };
            let r = propagate(&p, &[start()], &s, 2, None).unwrap();
            let c = coverage(&r, 20);
            let cum = r.hull(None).area().unwrap() / {
                let b = exact_box(20, 0.01);
                (b[1] - b[0]) * (b[3] - b[2])
            };
            let nb: Vec<usize> = r.stats.iter().map(|s| s.boundary_states).collect();
            lines.push(format!(
                "N_u = {n_u:5} {set:?}: step-20 coverage {c:.3}, cumulative {cum:.3}, boundary states per step {nb:?}"
            ));
            if n_u == default.inputs_per_state && set == default.boundary_set {
                at_default = cum;
            }
        }
    }
    let ru = propagate(
        &p,
        &[start()],
        &ReachabilitySettings {
            inputs_per_state: 10_000,
            ..settings(Mode::Randup)
        },
        2,
        None,
    )
    .unwrap();
    lines.push(format!(
        "randup 1e4 particles: step-20 coverage {:.3} (padded convex hull)",
        coverage(&ru, 20)
    ));
    println!("{}", lines.join("\n"));
    assert!(at_default >= 0.9, "{}", lines.join("\n"));
}

#[test]
fn boundary_states_are_a_subset_of_the_full_set() {
    let m = model();
    let p = problem(&m);
    let base = ReachabilitySettings {
        steps: 3,
        inputs_per_state: 12,
        max_propagations_per_step: 0,
        boundary_grid: 8,
        ..settings(Mode::Full)
    };
    let full = propagate(&p, &[start()], &base, 3, None).unwrap();
    let bnd = propagate(
        &p,
        &[start()],
        &ReachabilitySettings {
            mode: Mode::Boundary,
            ..base.clone()
        },
        3,
        None,
    )
    .unwrap();
    assert_eq!(full.last_step(), 3);
    assert_eq!(bnd.last_step(), 3);
    for k in 0..=3 {
        let f: std::collections::HashSet<(u64, u64)> = full
            .reached
            .of_step(k)
            .iter()
            .map(|y| (y[0].to_bits(), y[1].to_bits()))
            .collect();
        let b = bnd.reached.of_step(k);
        assert!(!b.is_empty());
        assert!(b.len() <= f.len());
        for y in &b {
            assert!(
                f.contains(&(y[0].to_bits(), y[1].to_bits())),
                "step {k}: {y:?}"
            );
        }
        if k >= 2 {
            assert!(
                b.len() < f.len(),
                "step {k}: the boundary mode propagated everything"
            );
        }
    }
}

#[test]
fn audited_transitions_match_the_robots_step_function_and_the_limits() {
    let m = model();
    let p = problem(&m);
    let r = propagate(&p, &[start()], &settings(Mode::Boundary), 4, None).unwrap();
    assert!(r.audit.len() >= 20, "{}", r.audit.len());
    let mut data = Data::<f64>::new(&m);
    for t in &r.audit {
        let (q, qd) = (t.x.rows(0, 2).into_owned(), t.x.rows(2, 2).into_owned());
        assert!(t.u.iter().all(|u| u.abs() <= FORCE));
        assert_eq!(t.wrench.len(), 0);
        let (qn, qdn) =
            step_with_wrench(&m, &mut data, &[], &q, &qd, &t.u, &t.wrench, 0.01).unwrap();
        for i in 0..2 {
            assert!((qn[i] - t.next[i]).abs() < 1e-12);
            assert!((qdn[i] - t.next[2 + i]).abs() < 1e-12);
            assert!(qn[i].abs() <= 10.0 && qdn[i].abs() <= 100.0);
        }
    }
}

#[test]
fn counters_and_sets_do_not_depend_on_the_thread_count() {
    let m = model();
    let p = problem(&m);
    for mode in [Mode::Boundary, Mode::Randup, Mode::Full] {
        let s = ReachabilitySettings {
            steps: if mode == Mode::Full { 2 } else { 8 },
            inputs_per_state: 300,
            chunk_size: 64,
            ..settings(mode)
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| propagate(&p, &[start()], &s, 5, None).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.reached, b.reached, "{mode:?}");
        assert_eq!(a.status, b.status);
        let strip = |r: &ReachResult| {
            r.stats
                .iter()
                .map(|s| {
                    (
                        s.propagated_from,
                        s.propagations,
                        s.infeasible,
                        s.reached,
                        s.boundary_states,
                        s.bytes,
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(strip(&a), strip(&b), "{mode:?}");
        assert_eq!(a.audit, b.audit);
    }
}

#[test]
fn full_mode_stops_at_its_memory_budget_before_allocating() {
    let m = model();
    let p = problem(&m);
    let s = ReachabilitySettings {
        steps: 5,
        inputs_per_state: 100,
        max_propagations_per_step: 0,
        memory_budget_mib: 0.1,
        ..settings(Mode::Full)
    };
    let r = propagate(&p, &[start()], &s, 6, None).unwrap();
    // Step 1 holds 100 states (~6 kB); step 2 would need 10^4 (~570 kB).
    match r.status {
        ReachStatus::MemoryBudget { step, bytes_needed } => {
            assert_eq!(step, 1);
            assert!(bytes_needed > (0.1 * 1024.0 * 1024.0) as u64);
        }
        other => panic!("{other:?}"),
    }
    assert!(r.peak_bytes <= (0.1 * 1024.0 * 1024.0) as u64);
    assert_eq!(r.last_step(), 1);
}

#[test]
fn queries_and_sequential_reachability() {
    let m = model();
    let p = problem(&m);
    let s = settings(Mode::Boundary);
    let r = propagate(&p, &[start()], &s, 7, None).unwrap();
    let p0 = start();
    // A point well inside the step-10 box (and outside the step-3 box) is first reached
    // between them.
    let b3 = exact_box(3, 0.01);
    let y = [p0[0] + 1.5 * (b3[1] - p0[0]), p0[1]];
    let k = r.reached_at(&y, 1e-4).unwrap();
    assert!((4..=10).contains(&k), "{k}");
    assert_eq!(r.reached_at(&[5.0, 5.0], 1e-3), None);

    // Waypoints 6 cm apart in x: each is reached within 20 steps from the previous cell.
    let wps = vec![
        vec![p0[0], p0[1]],
        vec![p0[0] + 0.06, p0[1]],
        vec![p0[0] + 0.12, p0[1] - 0.02],
    ];
    let seq = sequential(&p, &p0, &wps, 0.01, &s, 8).unwrap();
    assert_eq!(seq.unreachable, None);
    assert_eq!(seq.segments.len(), 2);
    for seg in &seq.segments {
        let k = seg.reached_step.unwrap();
        assert!((1..=20).contains(&k));
    }
    // A cell 1 m away is not reachable in 0.2 s (the exact box is 0.315 m wide in x).
    let far = vec![vec![p0[0], p0[1]], vec![p0[0] + 1.0, p0[1]]];
    let seq = sequential(&p, &p0, &far, 0.01, &s, 8).unwrap();
    assert_eq!(seq.unreachable, Some(0));
}

#[test]
fn a_small_cell_near_the_start_is_reached_though_the_outline_passes_over_it() {
    // A 2 mm cell 1 cm from the start, at rest: the set's outline sweeps past it within a few
    // steps, and boundary states alone are its outline. The states nearest the target centre
    // that every step propagates (issue 27) are actual reached states; one of them enters the
    // cell, and it is inside the exact box.
    let m = model();
    let p = problem(&m);
    let s = settings(Mode::Boundary);
    let p0 = start();
    let wps = vec![vec![p0[0], p0[1]], vec![p0[0] + 0.01, p0[1] + 0.005]];
    let seq = sequential(&p, &p0, &wps, 0.002, &s, 3).unwrap();
    assert_eq!(seq.unreachable, None);
    let seg = &seq.segments[0];
    let k = seg.reached_step.unwrap();
    let b = exact_box(k, s.dt);
    let states = &seg.result.target_states;
    assert!(!states.is_empty());
    for i in 0..states.len() {
        let y = states.output(i);
        assert!((y[0] - wps[1][0]).abs() <= 0.002 + s.tolerance, "{y:?}");
        assert!(b[0] - 1e-12 <= y[0] && y[0] <= b[1] + 1e-12, "{y:?} {b:?}");
        assert!(b[2] - 1e-12 <= y[1] && y[1] <= b[3] + 1e-12, "{y:?} {b:?}");
    }
}

/// The reachability settings of the CI experiment (`experiments/ci/draco_fig6.yaml`), read
/// from the file so that the test checks the project's own settings.
fn ci_settings() -> ReachabilitySettings {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/ci/draco_fig6.yaml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    serde_yaml_ng::from_value(doc["stages"]["reachability"].clone()).unwrap()
}

#[test]
fn at_the_ci_settings_every_mode_covers_the_exact_set_and_stays_inside_it() {
    let m = model();
    let p = problem(&m);
    let ci = ci_settings();
    assert_eq!(ci.input_sampler, InputSampler::Feasible);
    let mut lines = Vec::new();
    let mut worst: f64 = 1.0;
    for mode in [Mode::Full, Mode::Boundary, Mode::Randup] {
        let s = ReachabilitySettings { mode, ..ci.clone() };
        let r = propagate(&p, &[start()], &s, 0, None).unwrap();
        assert_inside_exact(&r, s.dt);
        let k = r.last_step();
        assert!(k >= 2, "{mode:?}: {:?}", r.status);
        let c = coverage(&r, k);
        let infeasible: u64 = r.stats.iter().map(|s| s.infeasible).sum();
        lines.push(format!(
            "{mode:?}: step {k} coverage {c:.4} ({infeasible} infeasible)"
        ));
        worst = worst.min(c);
    }
    // The Gaussian sampler at the CI experiment's former spread, for comparison (issue 27: 4.5 %).
    let gaussian = ReachabilitySettings {
        input_sampler: InputSampler::Gaussian,
        input_std_fraction: 0.1,
        ..ci
    };
    let r = propagate(&p, &[start()], &gaussian, 0, None).unwrap();
    let cg = coverage(&r, r.last_step());
    lines.push(format!("Gaussian 10 %, boundary: coverage {cg:.4}"));
    println!("{}", lines.join("\n"));
    assert!(worst >= 0.9, "{}", lines.join("\n"));
    assert!(cg < worst, "{}", lines.join("\n"));
}
