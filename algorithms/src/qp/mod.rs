//! The small-QP layer: one problem type, one solver trait, two backends.
//!
//! Every QP here has the dense form
//!
//! ```text
//!     minimise    1/2 x^T H x + f^T x
//!     subject to  A_eq x  = b_eq        (multipliers mu,     sign free)
//!                 A_in x <= b_in        (multipliers lambda, lambda >= 0)
//! ```
//!
//! with the Lagrangian `L = 1/2 x^T H x + f^T x + mu^T (A_eq x - b_eq) + lambda^T (A_in x - b_in)`,
//! so that at an optimum `H x + f + A_eq^T mu + A_in^T lambda = 0`. Both backends report
//! multipliers in this convention.
//!
//! - [`GoldfarbIdnani`]: the dual active-set method of Goldfarb and Idnani (1983) for strictly
//!   convex QPs, dense, allocation-free per solve, warm-startable. This is the hot-path solver
//!   (DESIGN.md section 3: millions of QPs with 10-40 variables). Its module documents the
//!   algorithm.
//! - [`ClarabelQp`]: an adapter to the Clarabel interior-point solver. It is the reference the
//!   dense solver is cross-checked against (`tests/qp_vs_clarabel.rs`), and it also accepts
//!   positive *semi*-definite `H`.
//!
//! Infeasibility is a [`QpStatus`], not an error: `Err(QpError)` means misuse (inconsistent
//! dimensions, an `H` that the backend cannot handle, an invalid warm-start index).

mod clarabel_qp;
mod goldfarb_idnani;

pub use clarabel_qp::{ClarabelQp, ClarabelQpSettings};
pub(crate) use goldfarb_idnani::{row_at, rows_at, RowsAt};
pub use goldfarb_idnani::{GoldfarbIdnani, GoldfarbIdnaniSettings};

use nalgebra::{DMatrix, DVector};

/// Misuse of the QP layer. Infeasible or unsolved problems are reported through [`QpStatus`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QpError {
    /// A matrix or vector has the wrong shape. `field` is one of `h`, `f`, `a_eq`, `b_eq`,
    /// `a_in`, `b_in`; shapes are `(rows, cols)` (a vector is `(len, 1)`).
    #[error("`{field}` has shape {found:?}, expected {expected:?}")]
    DimensionMismatch {
        field: &'static str,
        expected: (usize, usize),
        found: (usize, usize),
    },
    /// An entry is NaN or infinite.
    #[error("`{field}` has a non-finite entry at ({row}, {col})")]
    NonFinite {
        field: &'static str,
        row: usize,
        col: usize,
    },
    /// `H` is not symmetric (beyond a relative tolerance of 1e-10).
    #[error("`h` is not symmetric: h[({row}, {col})] differs from h[({col}, {row})]")]
    NotSymmetric { row: usize, col: usize },
    /// The problem has no variables.
    #[error("the problem has no variables (n = 0)")]
    Empty,
    /// The Cholesky factorisation of `H` failed: the dense dual method needs `H` positive
    /// definite (use [`ClarabelQp`] for semi-definite `H`).
    #[error("`h` is not positive definite (Cholesky pivot {pivot} is {value:e})")]
    NotPositiveDefinite { pivot: usize, value: f64 },
    /// A warm-start index does not name an inequality row.
    #[error("warm-start index {index} is out of range (the problem has {m_in} inequalities)")]
    InvalidActiveSet { index: usize, m_in: usize },
    /// A backend refused the problem or its settings.
    #[error("backend error: {0}")]
    Backend(String),
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QpStatus {
    /// An optimum within the backend's tolerances.
    Optimal,
    /// The constraints have no common point (primal infeasible).
    Infeasible,
    /// The iteration cap was reached first.
    IterationLimit,
    /// The backend lost accuracy or could not certify its answer (see each backend).
    NumericalError,
}

/// The data of one QP, owned and validated: shapes agree, entries are finite, `H` is symmetric.
///
/// `H` is stored symmetrised, `(H + H^T) / 2`, so that backends reading either triangle see the
/// same matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct QpProblem {
    h: DMatrix<f64>,
    f: DVector<f64>,
    a_eq: DMatrix<f64>,
    b_eq: DVector<f64>,
    a_in: DMatrix<f64>,
    b_in: DVector<f64>,
}

fn check_finite_matrix(field: &'static str, m: &DMatrix<f64>) -> Result<(), QpError> {
    match m.as_slice().iter().position(|x| !x.is_finite()) {
        Some(k) => Err(QpError::NonFinite {
            field,
            row: k % m.nrows(),
            col: k / m.nrows(),
        }),
        None => Ok(()),
    }
}

fn check_shape(
    field: &'static str,
    m: &DMatrix<f64>,
    expected: (usize, usize),
) -> Result<(), QpError> {
    if m.shape() != expected {
        return Err(QpError::DimensionMismatch {
            field,
            expected,
            found: m.shape(),
        });
    }
    Ok(())
}

/// Checks that the square `h` is symmetric (relative tolerance 1e-10).
fn check_symmetric(h: &DMatrix<f64>) -> Result<(), QpError> {
    let n = h.nrows();
    let hs = h.as_slice();
    let scale = hs.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
    for c in 0..n {
        for r in 0..c {
            if (hs[c * n + r] - hs[r * n + c]).abs() > 1e-10 * scale {
                return Err(QpError::NotSymmetric { row: r, col: c });
            }
        }
    }
    Ok(())
}

/// Replaces the square `h` by `(H + H^T) / 2`.
fn symmetrise(h: &mut DMatrix<f64>) {
    let n = h.nrows();
    let hs = h.as_mut_slice();
    for c in 0..n {
        for r in 0..c {
            let mean = 0.5 * (hs[c * n + r] + hs[r * n + c]);
            hs[c * n + r] = mean;
            hs[r * n + c] = mean;
        }
    }
}

fn check_finite_slice(field: &'static str, v: &[f64]) -> Result<(), QpError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(row) => Err(QpError::NonFinite { field, row, col: 0 }),
        None => Ok(()),
    }
}

fn check_len(field: &'static str, len: usize, expected: usize) -> Result<(), QpError> {
    if len != expected {
        return Err(QpError::DimensionMismatch {
            field,
            expected: (expected, 1),
            found: (len, 1),
        });
    }
    Ok(())
}

impl QpProblem {
    /// Builds a QP. Empty constraint blocks are `0 x n` matrices with empty vectors (see
    /// [`QpProblem::unconstrained`] and [`QpProblem::with_inequalities`] for shortcuts).
    ///
    /// Errors name the offending field: a shape mismatch, a non-finite entry, an asymmetric `h`,
    /// or `n = 0`.
    pub fn new(
        h: DMatrix<f64>,
        f: DVector<f64>,
        a_eq: DMatrix<f64>,
        b_eq: DVector<f64>,
        a_in: DMatrix<f64>,
        b_in: DVector<f64>,
    ) -> Result<Self, QpError> {
        let n = f.len();
        if n == 0 {
            return Err(QpError::Empty);
        }
        check_shape("h", &h, (n, n))?;
        check_shape("a_eq", &a_eq, (a_eq.nrows(), n))?;
        check_len("b_eq", b_eq.len(), a_eq.nrows())?;
        check_shape("a_in", &a_in, (a_in.nrows(), n))?;
        check_len("b_in", b_in.len(), a_in.nrows())?;
        check_finite_matrix("h", &h)?;
        check_finite_slice("f", f.as_slice())?;
        check_finite_matrix("a_eq", &a_eq)?;
        check_finite_slice("b_eq", b_eq.as_slice())?;
        check_finite_matrix("a_in", &a_in)?;
        check_finite_slice("b_in", b_in.as_slice())?;
        check_symmetric(&h)?;
        let mut h = h;
        symmetrise(&mut h);
        Ok(Self {
            h,
            f,
            a_eq,
            b_eq,
            a_in,
            b_in,
        })
    }

    /// `minimise 1/2 x^T H x + f^T x` without constraints.
    pub fn unconstrained(h: DMatrix<f64>, f: DVector<f64>) -> Result<Self, QpError> {
        let n = f.len();
        Self::new(
            h,
            f,
            DMatrix::zeros(0, n),
            DVector::zeros(0),
            DMatrix::zeros(0, n),
            DVector::zeros(0),
        )
    }

    /// A QP with inequalities only.
    pub fn with_inequalities(
        h: DMatrix<f64>,
        f: DVector<f64>,
        a_in: DMatrix<f64>,
        b_in: DVector<f64>,
    ) -> Result<Self, QpError> {
        let n = f.len();
        Self::new(h, f, DMatrix::zeros(0, n), DVector::zeros(0), a_in, b_in)
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.f.len()
    }
    /// Number of equality rows.
    pub fn m_eq(&self) -> usize {
        self.b_eq.len()
    }
    /// Number of inequality rows.
    pub fn m_in(&self) -> usize {
        self.b_in.len()
    }
    /// `(n, m_eq, m_in)`.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.n(), self.m_eq(), self.m_in())
    }
    pub fn h(&self) -> &DMatrix<f64> {
        &self.h
    }
    pub fn f(&self) -> &DVector<f64> {
        &self.f
    }
    pub fn a_eq(&self) -> &DMatrix<f64> {
        &self.a_eq
    }
    pub fn b_eq(&self) -> &DVector<f64> {
        &self.b_eq
    }
    pub fn a_in(&self) -> &DMatrix<f64> {
        &self.a_in
    }
    pub fn b_in(&self) -> &DVector<f64> {
        &self.b_in
    }

    /// Replaces `H` in place (no allocation), with the checks and the symmetrisation of
    /// [`QpProblem::new`]. On an error the problem is left unchanged.
    pub fn set_h(&mut self, h: &DMatrix<f64>) -> Result<(), QpError> {
        let n = self.n();
        check_shape("h", h, (n, n))?;
        check_finite_matrix("h", h)?;
        check_symmetric(h)?;
        self.h.as_mut_slice().copy_from_slice(h.as_slice());
        symmetrise(&mut self.h);
        Ok(())
    }
    /// Replaces `A_eq` in place (no allocation); the shape must stay the same.
    pub fn set_a_eq(&mut self, a_eq: &DMatrix<f64>) -> Result<(), QpError> {
        check_shape("a_eq", a_eq, self.a_eq.shape())?;
        check_finite_matrix("a_eq", a_eq)?;
        self.a_eq.as_mut_slice().copy_from_slice(a_eq.as_slice());
        Ok(())
    }
    /// Replaces `A_in` in place (no allocation); the shape must stay the same.
    pub fn set_a_in(&mut self, a_in: &DMatrix<f64>) -> Result<(), QpError> {
        check_shape("a_in", a_in, self.a_in.shape())?;
        check_finite_matrix("a_in", a_in)?;
        self.a_in.as_mut_slice().copy_from_slice(a_in.as_slice());
        Ok(())
    }
    /// Replaces `f` in place (no allocation), for hot loops that change only the linear data.
    pub fn set_f(&mut self, f: &[f64]) -> Result<(), QpError> {
        check_len("f", f.len(), self.n())?;
        check_finite_slice("f", f)?;
        self.f.as_mut_slice().copy_from_slice(f);
        Ok(())
    }
    /// Replaces `b_eq` in place (no allocation).
    pub fn set_b_eq(&mut self, b_eq: &[f64]) -> Result<(), QpError> {
        check_len("b_eq", b_eq.len(), self.m_eq())?;
        check_finite_slice("b_eq", b_eq)?;
        self.b_eq.as_mut_slice().copy_from_slice(b_eq);
        Ok(())
    }
    /// Replaces `b_in` in place (no allocation).
    pub fn set_b_in(&mut self, b_in: &[f64]) -> Result<(), QpError> {
        check_len("b_in", b_in.len(), self.m_in())?;
        check_finite_slice("b_in", b_in)?;
        self.b_in.as_mut_slice().copy_from_slice(b_in);
        Ok(())
    }

    /// `1/2 x^T H x + f^T x`.
    pub fn objective(&self, x: &DVector<f64>) -> f64 {
        objective_of(&self.h, &self.f, x.as_slice())
    }
}

/// `1/2 x^T H x + f^T x` without temporaries.
pub(crate) fn objective_of(h: &DMatrix<f64>, f: &DVector<f64>, x: &[f64]) -> f64 {
    let n = x.len();
    let hs = h.as_slice();
    let mut quad = 0.0;
    for c in 0..n {
        let col = &hs[c * n..(c + 1) * n];
        let hx: f64 = col.iter().zip(x).map(|(a, b)| a * b).sum();
        quad += x[c] * hx;
    }
    let lin: f64 = f.as_slice().iter().zip(x).map(|(a, b)| a * b).sum();
    0.5 * quad + lin
}

/// The result of a solve.
///
/// On [`QpStatus::Optimal`], `x` is the minimiser, `objective = 1/2 x^T H x + f^T x`, and the
/// multipliers satisfy `H x + f + A_eq^T eq_multipliers + A_in^T ineq_multipliers = 0` with
/// `ineq_multipliers >= 0`. `active_set` lists (ascending) the inequality rows held active at the
/// solution. Otherwise `objective` is `+inf` for [`QpStatus::Infeasible`] and the other fields
/// hold the last iterate, which carries no guarantee.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub status: QpStatus,
    pub x: DVector<f64>,
    pub objective: f64,
    pub eq_multipliers: DVector<f64>,
    pub ineq_multipliers: DVector<f64>,
    /// Active-set changes (dense solver) or interior-point iterations (Clarabel).
    pub iterations: usize,
    pub active_set: Vec<usize>,
}

impl QpSolution {
    /// An empty solution with buffers sized for `(n, m_eq, m_in)`, to be filled by the
    /// allocation-free `solve_into` entry points.
    pub fn with_dims(n: usize, m_eq: usize, m_in: usize) -> Self {
        Self {
            status: QpStatus::NumericalError,
            x: DVector::zeros(n),
            objective: f64::NAN,
            eq_multipliers: DVector::zeros(m_eq),
            ineq_multipliers: DVector::zeros(m_in),
            iterations: 0,
            active_set: Vec::with_capacity(n.min(m_in)),
        }
    }

    /// Resizes the buffers when the dimensions differ (allocates only then).
    pub(crate) fn fit(&mut self, n: usize, m_eq: usize, m_in: usize) {
        if self.x.len() != n {
            self.x = DVector::zeros(n);
        }
        if self.eq_multipliers.len() != m_eq {
            self.eq_multipliers = DVector::zeros(m_eq);
        }
        if self.ineq_multipliers.len() != m_in {
            self.ineq_multipliers = DVector::zeros(m_in);
        }
        self.active_set.clear();
        if self.active_set.capacity() < n.min(m_in) {
            self.active_set.reserve(n.min(m_in));
        }
    }
}

/// A QP backend.
pub trait QpSolver {
    /// Solves `problem`. `Err` only for misuse; infeasibility is a status.
    fn solve(&mut self, problem: &QpProblem) -> Result<QpSolution, QpError>;

    /// Solves `problem` starting from a guess of the active inequality rows (for example the
    /// previous solution's `active_set`). The optimum does not depend on the guess. Backends
    /// that cannot warm-start ignore it (the default).
    fn solve_warm(
        &mut self,
        problem: &QpProblem,
        initial_active_set: &[usize],
    ) -> Result<QpSolution, QpError> {
        let _ = initial_active_set;
        self.solve(problem)
    }

    /// A short name for reports.
    fn name(&self) -> &'static str;
}

#[cfg(test)]
mod tests;
