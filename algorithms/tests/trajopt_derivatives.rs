//! The derivative strategies of the solver study (issue 11, item 6) on Draco segments: the
//! finite-difference Jacobian and gradient against the transcription's exact (autodiff) ones,
//! the Curtis-Powell-Reid colouring (structurally orthogonal, horizon-independent colour count),
//! and solutions with finite differences and with dense patterns against the exact sparse one.
//! The settings deserialise strictly and are validated.

#![allow(clippy::needless_range_loop)]

use algorithms::nlp::{
    Colouring, ColumnGroups, DensePattern, Derivatives, FdScheme, FiniteDifferenceSettings,
    FiniteDifferences, GradientSource, HessianMode, InteriorPoint, NlpProblem, NlpStatus,
    PatternMode,
};
use algorithms::trajopt::{
    initial_guess, solve_segment, OutputMap, SegmentProblem, SegmentResult, TrajoptSettings,
};
use nalgebra::DVector;
use robots::{Contact, Model};

struct Draco {
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
    x0: DVector<f64>,
    target: DVector<f64>,
}

fn draco() -> Draco {
    let fixtures::draco::Segment {
        model,
        contacts,
        output,
        x0,
        target,
        ..
    } = fixtures::draco::segment_by(10, [0.0, 0.01]);
    Draco {
        model,
        contacts,
        output,
        x0,
        target,
    }
}

fn settings(knots: usize) -> TrajoptSettings {
    TrajoptSettings {
        knots,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    }
}

/// A point off the initial guess (a moving trajectory, nonzero wrenches) to compare at.
fn test_point(p: &SegmentProblem) -> Vec<f64> {
    let mut x = vec![0.0; p.num_variables()];
    p.initial_point(&mut x);
    for (j, v) in x.iter_mut().enumerate() {
        *v += 0.05 * ((j as f64) * 0.7).sin();
    }
    x
}

fn with_problem<R>(d: &Draco, knots: usize, f: impl FnOnce(&mut SegmentProblem) -> R) -> R {
    let s = settings(knots);
    let guess = initial_guess(&d.model, &d.contacts, &d.output, &d.x0, &d.target, &s);
    let mut p = SegmentProblem::new(
        &d.model,
        &d.contacts,
        &d.output,
        &d.x0,
        &d.target,
        &s,
        guess,
    );
    f(&mut p)
}

/// max_k |a_k - b_k| / max(1, |b_k|).
fn rel_error(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

#[test]
fn finite_difference_jacobian_and_gradient_match_autodiff() {
    let d = draco();
    with_problem(&d, 12, |p| {
        let x = test_point(p);
        let nnz = p.jacobian_structure().nnz();
        let (mut jac, mut grad) = (vec![0.0; nnz], vec![0.0; x.len()]);
        let mut g = vec![0.0; p.num_constraints()];
        p.constraints(&x, &mut g);
        p.jacobian_values(&x, &mut jac);
        p.gradient(&x, &mut grad);
        let scale = jac.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (scheme, colouring, tol) in [
            (FdScheme::Central, Colouring::CurtisPowellReid, 1e-6),
            (FdScheme::Central, Colouring::PerColumn, 1e-6),
            // Forward differences: O(sqrt(eps)) relative to the objective's scale (Q_y = 1e3).
            (FdScheme::Forward, Colouring::CurtisPowellReid, 5e-5),
        ] {
            let fd_settings = FiniteDifferenceSettings {
                scheme,
                colouring,
                ..FiniteDifferenceSettings::default()
            };
            let mut fd = FiniteDifferences::new(&mut *p, fd_settings);
            let (mut jac_fd, mut grad_fd) = (vec![0.0; nnz], vec![0.0; x.len()]);
            let mut g2 = vec![0.0; fd.num_constraints()];
            fd.constraints(&x, &mut g2);
            fd.jacobian_values(&x, &mut jac_fd);
            fd.objective(&x);
            fd.gradient(&x, &mut grad_fd);
            let (ej, eg) = (rel_error(&jac_fd, &jac), rel_error(&grad_fd, &grad));
            eprintln!(
                "{scheme:?} {colouring:?}: {} groups, Jacobian error {ej:.2e} (largest entry \
                 {scale:.1}), gradient error {eg:.2e}, {:?}",
                fd.groups().groups.len(),
                fd.counts()
            );
            assert!(
                ej <= tol,
                "{scheme:?} {colouring:?}: Jacobian error {ej:.2e}"
            );
            assert!(
                eg <= tol,
                "{scheme:?} {colouring:?}: gradient error {eg:.2e}"
            );
        }
    });
}

#[test]
fn curtis_powell_reid_groups_are_orthogonal_and_do_not_grow_with_the_horizon() {
    let d = draco();
    let mut counts = Vec::new();
    for knots in [5, 20, 60] {
        with_problem(&d, knots, |p| {
            let (m, n) = (p.num_constraints(), p.num_variables());
            let pattern = p.jacobian_structure();
            let groups = ColumnGroups::curtis_powell_reid(&pattern, m, n);
            assert!(groups.structurally_orthogonal(&pattern));
            let per = ColumnGroups::per_column(n);
            assert!(per.structurally_orthogonal(&pattern));
            assert_eq!(per.groups.len(), n);
            // Every column in exactly one group.
            let mut seen = vec![0usize; n];
            for g in &groups.groups {
                for &c in g {
                    seen[c] += 1;
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
            // A colouring that merges two columns sharing a row is detected.
            let mut bad = groups.clone();
            let (r0, c0, c1) = (0, pattern.cols[0], pattern.cols[1]);
            assert_eq!(pattern.rows[1], r0);
            bad.group_of[c1] = bad.group_of[c0];
            assert!(!bad.structurally_orthogonal(&pattern));
            counts.push(groups.groups.len());
        });
    }
    eprintln!("colours for 5, 20, 60 intervals: {counts:?}");
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "{counts:?}");
    assert!(counts[0] < 60, "{counts:?}");
}

fn solve(d: &Draco, s: &TrajoptSettings) -> SegmentResult {
    let mut solver = InteriorPoint::new(s.nlp.clone()).unwrap();
    solve_segment(
        &d.model,
        &d.contacts,
        &d.output,
        &[],
        &d.x0,
        &d.target,
        s,
        &mut solver,
    )
    .unwrap()
}

fn max_dq(a: &SegmentResult, b: &SegmentResult) -> f64 {
    (0..a.q.len())
        .map(|k| (&a.q[k] - &b.q[k]).amax())
        .fold(0.0, f64::max)
}

#[test]
fn finite_differences_and_dense_patterns_reach_the_exact_optimum() {
    let d = draco();
    let exact = solve(&d, &settings(15));
    assert_eq!(exact.status, NlpStatus::Converged);
    let variants = [
        (
            "central FD, coloured, exact Hessian",
            TrajoptSettings {
                derivatives: Derivatives::FiniteDifferences,
                finite_differences: FiniteDifferenceSettings {
                    scheme: FdScheme::Central,
                    ..FiniteDifferenceSettings::default()
                },
                ..settings(15)
            },
        ),
        (
            "central FD per column, exact gradient",
            TrajoptSettings {
                derivatives: Derivatives::FiniteDifferences,
                finite_differences: FiniteDifferenceSettings {
                    scheme: FdScheme::Central,
                    colouring: Colouring::PerColumn,
                    gradient: GradientSource::Exact,
                    ..FiniteDifferenceSettings::default()
                },
                ..settings(15)
            },
        ),
        (
            "dense patterns",
            TrajoptSettings {
                pattern: PatternMode::Dense,
                ..settings(15)
            },
        ),
    ];
    for (name, s) in variants {
        let r = solve(&d, &s);
        let rel = (r.cost - exact.cost).abs() / exact.cost.abs();
        let dq = max_dq(&r, &exact);
        eprintln!(
            "{name}: {:?}, {} iterations (exact {}), relative cost difference {rel:.1e}, \
             max |dq| {dq:.1e}",
            r.status, r.iterations, exact.iterations
        );
        assert_eq!(r.status, NlpStatus::Converged, "{name}: {}", r.message);
        assert!(rel <= 1e-6, "{name}: relative cost difference {rel:.2e}");
        assert!(dq <= 1e-4, "{name}: trajectories differ by {dq:.2e}");
    }
}

#[test]
fn dense_pattern_scatters_the_sparse_values() {
    let d = draco();
    with_problem(&d, 4, |p| {
        let x = test_point(p);
        let (m, n) = (p.num_constraints(), p.num_variables());
        let pattern = p.jacobian_structure();
        let mut jac = vec![0.0; pattern.nnz()];
        p.jacobian_values(&x, &mut jac);
        let hp = p.hessian_structure().unwrap();
        let lambda: Vec<f64> = (0..m).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut hess = vec![0.0; hp.nnz()];
        p.hessian_values(&x, 0.7, &lambda, &mut hess);
        let mut dense = DensePattern::new(p);
        assert_eq!(dense.jacobian_structure().nnz(), m * n);
        let mut jd = vec![0.0; m * n];
        dense.jacobian_values(&x, &mut jd);
        let mut hd = vec![0.0; n * (n + 1) / 2];
        dense.hessian_values(&x, 0.7, &lambda, &mut hd);
        // Sums of the sparse entries per position, written out.
        let mut want_j = vec![0.0; m * n];
        for k in 0..jac.len() {
            want_j[pattern.rows[k] * n + pattern.cols[k]] += jac[k];
        }
        let mut want_h = vec![vec![0.0; n]; n];
        for k in 0..hess.len() {
            let (r, c) = (hp.rows[k], hp.cols[k]);
            want_h[r.max(c)][r.min(c)] += hess[k];
        }
        assert_eq!(jd, want_j);
        let mut idx = 0;
        for i in 0..n {
            for j in 0..=i {
                assert_eq!(hd[idx], want_h[i][j], "({i}, {j})");
                idx += 1;
            }
        }
    });
}

#[test]
fn strategy_settings_deserialise_strictly_and_validate() {
    let s: TrajoptSettings = serde_json::from_str(
        r#"{"derivatives": "finite_differences", "pattern": "dense",
            "nlp": {"hessian": "limited_memory"},
            "finite_differences": {"scheme": "central", "colouring": "per_column",
                                   "gradient": "exact", "relative_step": 1e-5}}"#,
    )
    .unwrap();
    assert_eq!(s.derivatives, Derivatives::FiniteDifferences);
    assert_eq!(s.pattern, PatternMode::Dense);
    assert_eq!(s.nlp.hessian, HessianMode::LimitedMemory);
    assert_eq!(s.finite_differences.colouring, Colouring::PerColumn);
    assert_eq!(s.finite_differences.step(), 1e-5);
    assert!(s.validate().is_ok());
    assert!(serde_json::from_str::<TrajoptSettings>(
        r#"{"finite_differences": {"colouring": "per_column", "step": 1e-5}}"#
    )
    .is_err());
    assert!(serde_json::from_str::<TrajoptSettings>(r#"{"derivatives": "symbolic"}"#).is_err());
    let bad = TrajoptSettings {
        finite_differences: FiniteDifferenceSettings {
            relative_step: Some(0.0),
            ..FiniteDifferenceSettings::default()
        },
        ..TrajoptSettings::default()
    };
    assert!(bad.validate().is_err());
    let d = FiniteDifferenceSettings::default();
    assert_eq!(d.step(), f64::EPSILON.sqrt());
}

/// One transcription to compare the derivative paths on.
struct Case<'a> {
    name: &'a str,
    model: &'a Model,
    contacts: &'a [Contact],
    output: &'a OutputMap,
    x0: &'a DVector<f64>,
    target: &'a DVector<f64>,
    end: algorithms::trajopt::EndCondition,
    obstacles: Vec<algorithms::waypoints::Obstacle>,
}

/// The analytic dynamics derivatives (the default) against dual numbers through the dynamics:
/// the transcription's Jacobian and Hessian values at an off-guess point with random
/// multipliers, for Draco (planar contact, both end conditions, with an obstacle row) and
/// Valkyrie (two 6-D sole contacts, a 3-D hand output).
#[test]
fn analytic_dynamics_derivatives_equal_autodiff() {
    use algorithms::trajopt::{DynamicsDerivatives, EndCondition};
    use algorithms::waypoints::Obstacle;
    let d = draco();
    let valkyrie = fixtures::valkyrie::model();
    let q_v = valkyrie.random_configuration(|lo, hi| 0.5 * (lo + hi) + 0.1 * (hi - lo));
    let v_contacts = fixtures::valkyrie::soles_at(&valkyrie, &q_v);
    let v_output = fixtures::valkyrie::palm_output(&valkyrie);
    let mut v_x0 = DVector::zeros(2 * valkyrie.nv());
    v_x0.rows_mut(0, valkyrie.nv()).copy_from(&q_v);
    let v_target = v_output.value(&valkyrie, &q_v) + DVector::from_vec(vec![0.01, 0.0, 0.0]);
    let draco_box = Obstacle::Box {
        name: "box".into(),
        min: vec![d.target[0] - 0.3, d.target[1] + 0.05],
        max: vec![d.target[0] + 0.3, d.target[1] + 0.1],
    };
    let cases = [
        Case {
            name: "draco rest",
            model: &d.model,
            contacts: &d.contacts,
            output: &d.output,
            x0: &d.x0,
            target: &d.target,
            end: EndCondition::Rest,
            obstacles: vec![draco_box.clone()],
        },
        Case {
            name: "draco free",
            model: &d.model,
            contacts: &d.contacts,
            output: &d.output,
            x0: &d.x0,
            target: &d.target,
            end: EndCondition::Free,
            obstacles: vec![draco_box],
        },
        Case {
            name: "valkyrie rest",
            model: &valkyrie,
            contacts: &v_contacts,
            output: &v_output,
            x0: &v_x0,
            target: &v_target,
            end: EndCondition::Rest,
            obstacles: vec![],
        },
    ];
    for c in cases {
        let (name, model, contacts, output, x0, target, end, obstacles) = (
            c.name,
            c.model,
            c.contacts,
            c.output,
            c.x0,
            c.target,
            c.end,
            c.obstacles,
        );
        let values = |mode: DynamicsDerivatives| {
            let s = TrajoptSettings {
                knots: 4,
                end,
                dynamics_derivatives: mode,
                terminal_tolerance: Some(1e-3),
                ..TrajoptSettings::default()
            };
            let guess = initial_guess(model, contacts, output, x0, target, &s);
            let mut p = SegmentProblem::with_obstacles(
                model, contacts, output, &obstacles, x0, target, &s, guess,
            )
            .unwrap();
            let x = test_point(&p);
            let m = p.num_constraints();
            let lambda: Vec<f64> = (0..m).map(|i| ((i as f64) * 1.3).cos()).collect();
            let mut jac = vec![0.0; p.jacobian_structure().nnz()];
            let mut hess = vec![0.0; p.hessian_structure().unwrap().nnz()];
            p.jacobian_values(&x, &mut jac);
            p.hessian_values(&x, 0.7, &lambda, &mut hess);
            (jac, hess)
        };
        let (ja, ha) = values(DynamicsDerivatives::Analytic);
        let (jd, hd) = values(DynamicsDerivatives::Autodiff);
        let (ej, eh) = (rel_error(&ja, &jd), rel_error(&ha, &hd));
        eprintln!("{name}: Jacobian {ej:.2e}, Hessian {eh:.2e}");
        assert!(ej < 1e-10, "{name}: Jacobian differs by {ej:.2e}");
        assert!(eh < 1e-9, "{name}: Hessian differs by {eh:.2e}");
    }
}

/// `sigma grad f(x) + J(x)^T lambda`, the gradient of the Lagrangian.
fn lagrangian_gradient(p: &mut SegmentProblem, x: &[f64], sigma: f64, lambda: &[f64]) -> Vec<f64> {
    let pattern = p.jacobian_structure();
    let mut jac = vec![0.0; pattern.nnz()];
    let mut grad = vec![0.0; x.len()];
    p.jacobian_values(x, &mut jac);
    p.gradient(x, &mut grad);
    for g in grad.iter_mut() {
        *g *= sigma;
    }
    for (e, v) in jac.iter().enumerate() {
        grad[pattern.cols[e]] += lambda[pattern.rows[e]] * v;
    }
    grad
}

/// The exact Hessian of the Lagrangian against central differences of its gradient, with the
/// terms of the executable-plans issue on: the margins (planning cone, its shifted bounds, the
/// joint and torque bounds), the wrench-rate cost with a join to a previous wrench, and the
/// ball and box terminal sets; Draco, both end conditions.
#[test]
fn hessian_with_margins_wrench_rate_and_ball_matches_differences_of_the_gradient() {
    use algorithms::trajopt::{EndCondition, GoalShape, Margins, Weight};
    let d = draco();
    for (end, shape) in [
        (EndCondition::Rest, GoalShape::Ball),
        (EndCondition::Free, GoalShape::Ball),
        (EndCondition::Rest, GoalShape::Box),
    ] {
        let s = TrajoptSettings {
            knots: 4,
            end,
            goal_shape: shape,
            q_wrench_rate: Weight::Scalar(0.3),
            margins: Margins {
                cop: 0.02,
                friction_scale: 0.8,
                min_normal_force: 10.0,
                joint_position: 0.05,
                torque_use: 0.9,
            },
            ..settings(4)
        };
        let guess = initial_guess(&d.model, &d.contacts, &d.output, &d.x0, &d.target, &s);
        let previous = DVector::from_vec(vec![3.0, 150.0, -1.0]);
        let mut p = SegmentProblem::new(
            &d.model,
            &d.contacts,
            &d.output,
            &d.x0,
            &d.target,
            &s,
            guess,
        )
        .after_wrench(Some(&previous));
        let x = test_point(&p);
        let m = p.num_constraints();
        let lambda: Vec<f64> = (0..m).map(|i| ((i as f64) * 1.3).cos()).collect();
        let sigma = 0.7;
        let pattern = p.hessian_structure().unwrap();
        let mut hess = vec![0.0; pattern.nnz()];
        p.hessian_values(&x, sigma, &lambda, &mut hess);
        let n = x.len();
        let mut exact = vec![vec![0.0; n]; n];
        for (e, v) in hess.iter().enumerate() {
            let (r, c) = (pattern.rows[e], pattern.cols[e]);
            assert!(
                r >= c,
                "{end:?} {shape:?}: entry ({r}, {c}) above the diagonal"
            );
            exact[r][c] += v;
            if r != c {
                exact[c][r] += v;
            }
        }
        let h = 1e-6;
        let mut worst = 0.0f64;
        for j in 0..n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += h;
            xm[j] -= h;
            let gp = lagrangian_gradient(&mut p, &xp, sigma, &lambda);
            let gm = lagrangian_gradient(&mut p, &xm, sigma, &lambda);
            for i in 0..n {
                let fd = (gp[i] - gm[i]) / (2.0 * h);
                worst = worst.max((fd - exact[i][j]).abs() / exact[i][j].abs().max(1.0));
            }
        }
        eprintln!("{end:?} {shape:?}: Hessian against differences {worst:.2e}");
        assert!(
            worst < 1e-5,
            "{end:?} {shape:?}: Hessian differs by {worst:.2e}"
        );
    }
}
