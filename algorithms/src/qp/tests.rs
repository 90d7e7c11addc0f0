//! Hand-solved cases for both backends.

use super::*;
use nalgebra::{dmatrix, dvector};

fn backends() -> Vec<Box<dyn QpSolver>> {
    vec![
        Box::new(GoldfarbIdnani::default()),
        Box::new(ClarabelQp::new(ClarabelQpSettings::with_tolerance(1e-10))),
    ]
}

fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

/// min 1/2 x^2 - 2x  s.t. x <= 1  ->  x = 1, lambda = 1 (x - 2 + lambda = 0), obj = -1.5.
#[test]
fn one_d_active_bound() {
    let p =
        QpProblem::with_inequalities(dmatrix![1.0], dvector![-2.0], dmatrix![1.0], dvector![1.0])
            .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal, "{}", s.name());
        assert_close(sol.x[0], 1.0, 1e-8, s.name());
        assert_close(sol.ineq_multipliers[0], 1.0, 1e-7, s.name());
        assert_close(sol.objective, -1.5, 1e-8, s.name());
        assert_eq!(sol.active_set, vec![0], "{}", s.name());
    }
}

/// min 1/2 x^2 - 2x  s.t. x <= 3  ->  inactive, x = 2, obj = -2.
#[test]
fn one_d_inactive_bound() {
    let p =
        QpProblem::with_inequalities(dmatrix![1.0], dvector![-2.0], dmatrix![1.0], dvector![3.0])
            .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal);
        assert_close(sol.x[0], 2.0, 1e-8, s.name());
        assert_close(sol.ineq_multipliers[0], 0.0, 1e-7, s.name());
        assert_close(sol.objective, -2.0, 1e-8, s.name());
        assert!(sol.active_set.is_empty(), "{}", s.name());
    }
}

/// min 1/2 |x|^2  s.t. x1 + 2 x2 >= 1  ->  x = (1, 2)/5, lambda = 1/5, obj = 1/10.
#[test]
fn two_d_one_active() {
    let p = QpProblem::with_inequalities(
        DMatrix::identity(2, 2),
        dvector![0.0, 0.0],
        dmatrix![-1.0, -2.0],
        dvector![-1.0],
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal);
        assert_close(sol.x[0], 0.2, 1e-8, s.name());
        assert_close(sol.x[1], 0.4, 1e-8, s.name());
        assert_close(sol.ineq_multipliers[0], 0.2, 1e-7, s.name());
        assert_close(sol.objective, 0.1, 1e-8, s.name());
    }
}

/// min 1/2 (x1^2 + 4 x2^2) - x1 - 4 x2  s.t. x1 + x2 = 1, x2 <= 0.1.
/// Unconstrained on the line: x1 = 1 - x2, objective 1/2 (1-x2)^2 + 2 x2^2 - 1 + x2 - 4 x2,
/// derivative -(1-x2) + 4 x2 - 3 = 5 x2 - 4 = 0 -> x2 = 0.8 > 0.1, so x2 = 0.1, x1 = 0.9.
/// Stationarity: x1 - 1 + mu = 0 -> mu = 0.1; 4 x2 - 4 + mu + lambda = 0 -> lambda = 3.5.
#[test]
fn two_d_equality_and_active_bound() {
    let p = QpProblem::new(
        dmatrix![1.0, 0.0; 0.0, 4.0],
        dvector![-1.0, -4.0],
        dmatrix![1.0, 1.0],
        dvector![1.0],
        dmatrix![0.0, 1.0],
        dvector![0.1],
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal);
        assert_close(sol.x[0], 0.9, 1e-8, s.name());
        assert_close(sol.x[1], 0.1, 1e-8, s.name());
        assert_close(sol.eq_multipliers[0], 0.1, 1e-7, s.name());
        assert_close(sol.ineq_multipliers[0], 3.5, 1e-7, s.name());
    }
}

/// x <= 0 and x >= 1: infeasible.
#[test]
fn infeasible_pair() {
    let p = QpProblem::with_inequalities(
        dmatrix![2.0],
        dvector![0.3],
        dmatrix![1.0; -1.0],
        dvector![0.0, -1.0],
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Infeasible, "{}", s.name());
        assert_eq!(sol.objective, f64::INFINITY);
    }
}

/// x1 + x2 = 1 given twice and as a consistent multiple: same optimum as once.
/// An inconsistent copy makes the problem infeasible.
#[test]
fn redundant_equalities() {
    let h = DMatrix::identity(2, 2);
    let f = dvector![0.0, 0.0];
    let none = (DMatrix::zeros(0, 2), DVector::zeros(0));
    let p = QpProblem::new(
        h.clone(),
        f.clone(),
        dmatrix![1.0, 1.0; 1.0, 1.0; 2.0, 2.0],
        dvector![1.0, 1.0, 2.0],
        none.0.clone(),
        none.1.clone(),
    )
    .unwrap();
    let q = QpProblem::new(
        h,
        f,
        dmatrix![1.0, 1.0; 2.0, 2.0],
        dvector![1.0, 2.5],
        none.0,
        none.1,
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal, "{}", s.name());
        assert_close(sol.x[0], 0.5, 1e-8, s.name());
        assert_close(sol.x[1], 0.5, 1e-8, s.name());
        // Multipliers are not unique; their combination is: a^T (mu1 + mu2 + 2 mu3) = -x.
        let m = &sol.eq_multipliers;
        assert_close(m[0] + m[1] + 2.0 * m[2], -0.5, 1e-7, s.name());
        assert_eq!(
            s.solve(&q).unwrap().status,
            QpStatus::Infeasible,
            "{}",
            s.name()
        );
    }
}

/// A duplicated active row and a looser parallel copy.
#[test]
fn duplicate_and_parallel_rows() {
    // min 1/2 |x - (2, 2)|^2  s.t. x1 <= 1 (twice), 2 x1 <= 3 (looser), x2 <= 1.
    let p = QpProblem::with_inequalities(
        DMatrix::identity(2, 2),
        dvector![-2.0, -2.0],
        dmatrix![1.0, 0.0; 1.0, 0.0; 2.0, 0.0; 0.0, 1.0],
        dvector![1.0, 1.0, 3.0, 1.0],
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal, "{}", s.name());
        assert_close(sol.x[0], 1.0, 1e-8, s.name());
        assert_close(sol.x[1], 1.0, 1e-8, s.name());
        let l = &sol.ineq_multipliers;
        assert_close(l[0] + l[1], 1.0, 1e-7, s.name());
        assert_close(l[2], 0.0, 1e-7, s.name());
        assert_close(l[3], 1.0, 1e-7, s.name());
    }
}

/// A zero-width slab a^T x <= 1, -a^T x <= -1 acts as an equality.
#[test]
fn zero_width_slab() {
    let p = QpProblem::with_inequalities(
        DMatrix::identity(2, 2),
        dvector![0.0, 0.0],
        dmatrix![1.0, 1.0; -1.0, -1.0],
        dvector![1.0, -1.0],
    )
    .unwrap();
    for mut s in backends() {
        let sol = s.solve(&p).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal, "{}", s.name());
        assert_close(sol.x[0], 0.5, 1e-7, s.name());
        assert_close(sol.x[1], 0.5, 1e-7, s.name());
    }
}

#[test]
fn unconstrained_and_zero_rows() {
    let h = dmatrix![2.0, 1.0; 1.0, 2.0];
    let f = dvector![1.0, -1.0];
    // x = -H^{-1} f = (-1, 1).
    let p = QpProblem::unconstrained(h.clone(), f.clone()).unwrap();
    let mut gi = GoldfarbIdnani::default();
    let sol = gi.solve(&p).unwrap();
    assert_eq!(sol.status, QpStatus::Optimal);
    assert_close(sol.x[0], -1.0, 1e-12, "x0");
    assert_close(sol.x[1], 1.0, 1e-12, "x1");
    // A zero row 0 <= 1 is ignored; 0 <= -1 is infeasible.
    let ok =
        QpProblem::with_inequalities(h.clone(), f.clone(), DMatrix::zeros(1, 2), dvector![1.0])
            .unwrap();
    assert_eq!(gi.solve(&ok).unwrap().status, QpStatus::Optimal);
    let bad = QpProblem::with_inequalities(h, f, DMatrix::zeros(1, 2), dvector![-1.0]).unwrap();
    assert_eq!(gi.solve(&bad).unwrap().status, QpStatus::Infeasible);
}

#[test]
fn warm_start_gives_the_same_optimum() {
    let p = QpProblem::with_inequalities(
        DMatrix::identity(2, 2),
        dvector![-2.0, -2.0],
        dmatrix![1.0, 0.0; 0.0, 1.0; 1.0, 1.0; -1.0, 0.0],
        dvector![1.0, 1.5, 2.2, 5.0],
    )
    .unwrap();
    let mut gi = GoldfarbIdnani::default();
    let cold = gi.solve(&p).unwrap();
    assert_eq!(cold.status, QpStatus::Optimal);
    // Every subset of rows (including wrong guesses and an unsatisfiable mix) as a start.
    for mask in 0u32..16 {
        let guess: Vec<usize> = (0..4).filter(|i| mask >> i & 1 == 1).collect();
        let warm = gi.solve_warm(&p, &guess).unwrap();
        assert_eq!(warm.status, QpStatus::Optimal, "guess {guess:?}");
        assert!((warm.x.clone() - &cold.x).amax() < 1e-12, "guess {guess:?}");
        assert_eq!(warm.active_set, cold.active_set, "guess {guess:?}");
    }
    let exact = gi.solve_warm(&p, &cold.active_set).unwrap();
    assert_eq!(exact.iterations, 0);
    assert!(matches!(
        gi.solve_warm(&p, &[4]),
        Err(QpError::InvalidActiveSet { index: 4, m_in: 4 })
    ));
}

#[test]
fn not_positive_definite_is_an_error() {
    let p = QpProblem::unconstrained(dmatrix![1.0, 0.0; 0.0, 0.0], dvector![1.0, 1.0]).unwrap();
    assert!(matches!(
        GoldfarbIdnani::default().solve(&p),
        Err(QpError::NotPositiveDefinite { pivot: 1, .. })
    ));
    let p = QpProblem::unconstrained(dmatrix![1.0, 2.0; 2.0, 1.0], dvector![1.0, 1.0]).unwrap();
    assert!(GoldfarbIdnani::default().solve(&p).is_err());
}

#[test]
fn constructor_names_the_offending_field() {
    let h = DMatrix::identity(2, 2);
    let f = dvector![0.0, 0.0];
    let e = QpProblem::new(
        h.clone(),
        f.clone(),
        DMatrix::zeros(1, 3),
        dvector![0.0],
        DMatrix::zeros(0, 2),
        DVector::zeros(0),
    );
    assert!(matches!(
        e,
        Err(QpError::DimensionMismatch { field: "a_eq", .. })
    ));
    let e = QpProblem::with_inequalities(h.clone(), f.clone(), DMatrix::zeros(2, 2), dvector![0.0]);
    assert!(matches!(
        e,
        Err(QpError::DimensionMismatch { field: "b_in", .. })
    ));
    let e = QpProblem::unconstrained(DMatrix::identity(3, 3), f.clone());
    assert!(matches!(
        e,
        Err(QpError::DimensionMismatch { field: "h", .. })
    ));
    let e = QpProblem::unconstrained(h.clone(), dvector![0.0, f64::NAN]);
    assert!(matches!(
        e,
        Err(QpError::NonFinite {
            field: "f",
            row: 1,
            ..
        })
    ));
    let e = QpProblem::with_inequalities(
        h.clone(),
        f.clone(),
        dmatrix![1.0, f64::INFINITY],
        dvector![0.0],
    );
    assert!(matches!(
        e,
        Err(QpError::NonFinite {
            field: "a_in",
            row: 0,
            col: 1
        })
    ));
    let e = QpProblem::unconstrained(dmatrix![1.0, 0.5; 0.0, 1.0], f.clone());
    assert!(matches!(e, Err(QpError::NotSymmetric { row: 0, col: 1 })));
    let e = QpProblem::unconstrained(DMatrix::zeros(0, 0), DVector::zeros(0));
    assert!(matches!(e, Err(QpError::Empty)));
    let mut p = QpProblem::unconstrained(h, f).unwrap();
    assert!(matches!(
        p.set_f(&[1.0]),
        Err(QpError::DimensionMismatch { field: "f", .. })
    ));
    p.set_f(&[1.0, 2.0]).unwrap();
    assert_eq!(p.f()[1], 2.0);
}

/// The in-place matrix setters check like the constructor, leave the problem unchanged on an
/// error, and give the same problem as a fresh build.
#[test]
fn matrix_setters_match_the_constructor() {
    let f = dvector![1.0, -1.0];
    let mut p = QpProblem::new(
        DMatrix::identity(2, 2),
        f.clone(),
        DMatrix::zeros(1, 2),
        dvector![0.0],
        DMatrix::zeros(2, 2),
        dvector![1.0, 1.0],
    )
    .unwrap();
    // Symmetric to within the tolerance: stored symmetrised.
    let h = dmatrix![2.0, 0.5; 0.5 + 1e-12, 3.0];
    let (a_eq, a_in) = (dmatrix![1.0, 1.0], dmatrix![1.0, 0.0; 0.0, -1.0]);
    p.set_h(&h).unwrap();
    p.set_a_eq(&a_eq).unwrap();
    p.set_a_in(&a_in).unwrap();
    let fresh = QpProblem::new(h, f, a_eq.clone(), dvector![0.0], a_in, dvector![1.0, 1.0]);
    assert_eq!(p, fresh.unwrap());
    assert_eq!(p.h()[(0, 1)], p.h()[(1, 0)]);
    let before = p.clone();
    assert!(matches!(
        p.set_h(&dmatrix![1.0, 0.5; 0.0, 1.0]),
        Err(QpError::NotSymmetric { row: 0, col: 1 })
    ));
    assert!(matches!(
        p.set_h(&DMatrix::identity(3, 3)),
        Err(QpError::DimensionMismatch { field: "h", .. })
    ));
    assert!(matches!(
        p.set_a_eq(&DMatrix::zeros(2, 2)),
        Err(QpError::DimensionMismatch { field: "a_eq", .. })
    ));
    assert!(matches!(
        p.set_a_in(&dmatrix![1.0, 0.0; f64::NAN, 1.0]),
        Err(QpError::NonFinite {
            field: "a_in",
            row: 1,
            col: 0
        })
    ));
    assert_eq!(p, before);
}

#[test]
fn iteration_limit_is_reported() {
    let p = QpProblem::with_inequalities(
        DMatrix::identity(2, 2),
        dvector![-2.0, -2.0],
        dmatrix![1.0, 0.0; 0.0, 1.0],
        dvector![1.0, 1.0],
    )
    .unwrap();
    let mut gi = GoldfarbIdnani::new(GoldfarbIdnaniSettings {
        max_iter: Some(1),
        ..Default::default()
    });
    assert_eq!(gi.solve(&p).unwrap().status, QpStatus::IterationLimit);
}

/// Reusing the factor and the normals (same `H`, same `A`, new `f` and `b`; then new `A`) gives
/// bit for bit what a solver without reuse gives, with bound rows, a zero row and a redundant
/// equality in the mix.
#[test]
fn reused_normals_give_the_same_solutions() {
    let h = dmatrix![2.0, 0.5, 0.0; 0.5, 1.0, 0.1; 0.0, 0.1, 3.0];
    let a_eq = dmatrix![1.0, 1.0, 0.0; 2.0, 2.0, 0.0];
    let a_in = dmatrix![1.0, 0.0, 0.0; 0.0, -3.0, 0.0; 0.0, 0.0, 0.0; 1.0, 1.0, 1.0];
    let build = |f: DVector<f64>, s: f64, a_in: &DMatrix<f64>| {
        QpProblem::new(
            h.clone(),
            f,
            a_eq.clone(),
            dvector![1.0, 2.0] * s,
            a_in.clone(),
            dvector![0.2, 0.5, 1.0, 0.3] * s,
        )
        .unwrap()
    };
    let mut a_in2 = a_in.clone();
    a_in2[(3, 2)] = -1.0;
    let problems = [
        build(dvector![-1.0, -1.0, -1.0], 1.0, &a_in),
        build(dvector![-2.0, 1.0, -1.0], 0.5, &a_in),
        build(dvector![-2.0, 1.0, -1.0], 0.5, &a_in2),
        build(dvector![1.0, -3.0, 2.0], 1.5, &a_in2),
    ];
    let mut reuse = GoldfarbIdnani::default();
    let mut fresh = GoldfarbIdnani::new(GoldfarbIdnaniSettings {
        reuse_factorization: false,
        ..Default::default()
    });
    let mut active = 0;
    for p in &problems {
        let (a, b) = (reuse.solve(p).unwrap(), fresh.solve(p).unwrap());
        assert_eq!(a.status, QpStatus::Optimal);
        assert_eq!(a, b);
        active += a.active_set.len();
    }
    assert!(active > 0, "no inequality was active: the test is vacuous");
}
