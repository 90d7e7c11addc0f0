//! The layout of the decision vector `[q_k, qd_k, u_k, F_k]` per knot and of the constraint
//! rows (interval rows: dynamics eq. 36b and cones eq. 36d; knot rows: contact eq. 36c and
//! obstacles), and the terminal output set.

use super::*;

/// The terminal rows are posed with `tol (1 - GOAL_BACKOFF)`, so that a solution within the
/// solver's constraint tolerance still meets `tol` when `verify` measures it (1 um for a 1 mm
/// goal).
pub(super) const GOAL_BACKOFF: f64 = 1e-3;

/// The terminal set of a segment that aims at a target: `|f_y(q_N) - y^f| <= tol` in the
/// Euclidean norm ([`GoalShape::Ball`], one row `|e|^2 / (2 tol) <= tol / 2`, scaled so that
/// its violation reads in metres near the boundary, as `|e| - tol`), or in the max norm
/// ([`GoalShape::Box`], `n_y` rows `-tol <= e_i <= tol`); `e = f_y(q_N) - y^f`.
#[derive(Clone, Debug)]
pub(crate) struct Terminal {
    pub shape: GoalShape,
    pub tolerance: f64,
    /// `y^f`.
    pub target: DVector<f64>,
}

impl Terminal {
    /// The number of rows for an output of dimension `ny`.
    pub fn rows(&self, ny: usize) -> usize {
        match self.shape {
            GoalShape::Ball => 1,
            GoalShape::Box => ny,
        }
    }

    /// The rows at the output `y`.
    pub fn values<T: Real>(&self, y: &DVector<T>) -> DVector<T> {
        let target = &self.target;
        let e = DVector::from_fn(y.len(), |i, _| y[i] - T::from_f64(target[i]).unwrap());
        match self.shape {
            GoalShape::Ball => {
                DVector::from_element(1, e.dot(&e) / T::from_f64(2.0 * self.tolerance).unwrap())
            }
            GoalShape::Box => e,
        }
    }

    /// The bounds of the rows.
    pub fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        let t = self.tolerance * (1.0 - GOAL_BACKOFF);
        match self.shape {
            GoalShape::Ball => {
                lower[0] = f64::NEG_INFINITY;
                upper[0] = t / 2.0;
            }
            GoalShape::Box => {
                lower.fill(-t);
                upper.fill(t);
            }
        }
    }

    /// `d(lambda^T rows)/dy` at the output `y`.
    pub fn output_gradient<T: Real>(&self, lambda: &[f64], y: &DVector<T>) -> DVector<T> {
        let c = |x: f64| T::from_f64(x).unwrap();
        let target = &self.target;
        match self.shape {
            GoalShape::Ball => DVector::from_fn(y.len(), |i, _| {
                (y[i] - c(target[i])) * c(lambda[0] / self.tolerance)
            }),
            GoalShape::Box => DVector::from_fn(y.len(), |i, _| c(lambda[i])),
        }
    }
}

/// Index layout of the decision vector and of the rows.
///
/// Knot `k < N` holds `[q_k, qd_k, u_k, F_k]` (stride `2 nv + nu + nc`), the last knot holds
/// `[q_N, qd_N]`, and `[u_N, F_N]` too when the segment ends at rest (`rest`).
///
/// Rows: interval `k` holds its interval rows (position defects, dynamics defects, cone rows)
/// and then the knot rows of knot `k + 1` (`phi(q_{k+1})`, the `no` obstacle rows), except that
/// with `rest` the last interval has no knot rows (see [`SegmentProblem`]); the terminal rows
/// follow.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    pub n: usize,
    pub nv: usize,
    pub nu: usize,
    pub nc: usize,
    pub nw: usize,
    pub ny: usize,
    /// Obstacle rows per knot.
    pub no: usize,
    /// The segment ends at rest with a final wrench.
    pub rest: bool,
}

impl Layout {
    pub fn stride(&self) -> usize {
        2 * self.nv + self.nu + self.nc
    }
    pub fn q(&self, k: usize) -> usize {
        k * self.stride()
    }
    pub fn qd(&self, k: usize) -> usize {
        k * self.stride() + self.nv
    }
    pub fn u(&self, k: usize) -> usize {
        k * self.stride() + 2 * self.nv
    }
    pub fn f(&self, k: usize) -> usize {
        k * self.stride() + 2 * self.nv + self.nu
    }
    pub fn num_variables(&self) -> usize {
        self.n * self.stride() + 2 * self.nv + if self.rest { self.nu + self.nc } else { 0 }
    }
    /// Rows per interval: position defects, dynamics defects, cone rows, then the knot rows
    /// `phi(q_{k+1})` and the obstacle rows of `f_y(q_{k+1})`.
    pub fn rows_per_step(&self) -> usize {
        self.interval_rows() + self.knot_rows()
    }
    /// Position defects, dynamics defects, cone rows.
    pub fn interval_rows(&self) -> usize {
        2 * self.nv + self.nw
    }
    /// `phi(q_k)` and the obstacle rows of one knot.
    pub fn knot_rows(&self) -> usize {
        self.nc + self.no
    }
    /// Whether interval `k` holds the knot rows of knot `k + 1` (all but the last interval of
    /// a segment that ends at rest).
    pub fn has_knot_rows(&self, k: usize) -> bool {
        !(self.rest && k + 1 == self.n)
    }
    /// The first knot row of knot `k` (`1 <= k`, and `k < N` or not `rest`).
    pub fn knot_row(&self, k: usize) -> usize {
        (k - 1) * self.rows_per_step() + self.interval_rows()
    }
    /// The multipliers of interval `k`'s dynamics rows, cone rows, and of the knot rows of
    /// `q_k` (rows of interval `k - 1`; knot 0 has none).
    pub fn interval_multipliers<'l>(
        &self,
        lambda: &'l [f64],
        k: usize,
    ) -> (&'l [f64], &'l [f64], &'l [f64]) {
        let (nv, nw) = (self.nv, self.nw);
        let r0 = k * self.rows_per_step();
        let knot: &[f64] = if k == 0 {
            &[]
        } else {
            let r = self.knot_row(k);
            &lambda[r..r + self.knot_rows()]
        };
        (
            &lambda[r0 + nv..r0 + 2 * nv],
            &lambda[r0 + 2 * nv..r0 + 2 * nv + nw],
            knot,
        )
    }
    /// The first terminal row.
    pub fn tail(&self) -> usize {
        self.n * self.rows_per_step() - if self.rest { self.knot_rows() } else { 0 }
    }
}
