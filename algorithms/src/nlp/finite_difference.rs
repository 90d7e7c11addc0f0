//! Derivative strategies as wrappers over any [`NlpProblem`]: finite differences of the first
//! derivatives ([`FiniteDifferences`]) and dense patterns ([`DensePattern`]).
//!
//! They exist for the solver study of issue 11 (item 6): the paper's single NLP took 7867 s
//! against 839 s for the staged pipeline, while with exact sparse derivatives and a sparse
//! `LDL^T` both plans cost the same per knot here. These wrappers reproduce what a user pays
//! without exact derivatives, or with a solver that ignores sparsity, so that the
//! single-over-staged ratio can be measured for each strategy.
//!
//! # Finite differences
//!
//! The constraint Jacobian is approximated on the problem's own sparsity pattern. Forward
//! differences: for a group `C` of columns and steps `h_j`,
//!
//! ```text
//! J[i][j] ~ (g_i(x + sum_{c in C} h_c e_c) - g_i(x)) / h_j      (j in C, (i, j) in pattern)
//! ```
//!
//! which is exact up to `O(h)` as long as no two columns of `C` share a row (they are
//! *structurally orthogonal*): then row `i` sees only its own column of the group. Central
//! differences use `(g(x + h e_C) - g(x - h e_C)) / (2 h_j)`, `O(h^2)`.
//!
//! Column groups ([`Colouring`]):
//!
//! - [`Colouring::CurtisPowellReid`] (Curtis, Powell and Reid 1974, "On the estimation of sparse
//!   Jacobian matrices"): the columns are coloured greedily in their natural order, each taking
//!   the smallest colour not used by a column that shares a row with it. A Jacobian then costs
//!   one constraint evaluation per colour (two for central differences), and the number of
//!   colours is bounded by the largest number of columns that meet in a row's neighbourhood:
//!   for a direct transcription it does not grow with the horizon.
//! - [`Colouring::PerColumn`]: one column at a time, `n` evaluations per Jacobian (what a user
//!   without colouring gets, and what IPOPT's own `jacobian_approximation
//!   finite-difference-values` does). Each evaluation costs `O(N)` on an `N`-knot
//!   transcription, so a Jacobian costs `O(N^2)`.
//!
//! The objective gradient ([`GradientSource`]) is either differenced component by component
//! (`n` objective evaluations for forward differences, `2 n` for central ones: the objective is
//! one row, so no colouring applies) or taken from the problem.
//!
//! ## Step sizes
//!
//! `h_j = r max(|x_j|, 1)`, with the relative step `r` of [`FiniteDifferenceSettings`], by
//! default the textbook balance of truncation against rounding error (Nocedal and Wright,
//! *Numerical Optimization*, 2nd ed., sec. 8.1; Dennis and Schnabel 1983, sec. 5.4):
//! `r = sqrt(eps) ~ 1.5e-8` for forward differences (error `O(sqrt(eps))`) and
//! `r = eps^(1/3) ~ 6.1e-6` for central ones (error `O(eps^(2/3))`). The step actually taken is
//! `(x_j + h_j) - x_j`, which is exact in floating point. Variable bounds are not respected by
//! the perturbed points (the problems here are defined everywhere); fixed variables are
//! differenced like any other column.
//!
//! ## The Hessian
//!
//! With finite differences the natural Hessian is
//! [`HessianMode::LimitedMemory`](super::HessianMode::LimitedMemory): a user without first
//! derivatives has no second ones either. With [`HessianMode::Exact`](super::HessianMode::Exact)
//! the wrapper passes the problem's exact Hessian
//! through: a hybrid that isolates the cost of the differenced first derivatives from the
//! iteration count of L-BFGS.
//!
//! The wrapper caches `f(x)` and `g(x)` of the last point at which the solver evaluated them,
//! so the base point of a forward difference is not evaluated twice; [`FdCounts`] counts the
//! evaluations spent on differences.
//!
//! # Dense patterns
//!
//! [`DensePattern`] declares the full `m x n` Jacobian and the full lower triangle of the
//! `n x n` Hessian, and scatters the problem's sparse values into them (zeros elsewhere). A
//! solver then stores `O(N^2)` entries and factorises the KKT matrix in `O(N^3)`: what a solver
//! that ignores sparsity pays.

// Index loops mirror the maths (several arrays indexed together).
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use super::{NlpError, NlpProblem, SparsityPattern};

/// Where the first derivatives come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Derivatives {
    /// The problem's own gradient and Jacobian.
    #[default]
    Exact,
    /// Finite differences ([`FiniteDifferences`], configured by [`FiniteDifferenceSettings`]).
    FiniteDifferences,
}

/// Forward or central differences.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FdScheme {
    /// `(f(x + h) - f(x)) / h`: one evaluation per group, error `O(h)`.
    #[default]
    Forward,
    /// `(f(x + h) - f(x - h)) / 2h`: two evaluations per group, error `O(h^2)`.
    Central,
}

/// How the Jacobian's columns are grouped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Colouring {
    /// Greedy Curtis-Powell-Reid colouring: one evaluation per colour.
    #[default]
    CurtisPowellReid,
    /// One column per evaluation (no colouring).
    PerColumn,
}

/// Where the objective gradient comes from when [`Derivatives::FiniteDifferences`] is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GradientSource {
    /// Differenced component by component (`n` or `2 n` objective evaluations).
    #[default]
    FiniteDifferences,
    /// The problem's exact gradient (only the Jacobian is differenced).
    Exact,
}

/// Whether the solver sees the problem's sparse patterns or dense ones ([`DensePattern`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PatternMode {
    /// The problem's patterns.
    #[default]
    Sparse,
    /// Full Jacobian and Hessian patterns.
    Dense,
}

/// Settings of [`FiniteDifferences`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FiniteDifferenceSettings {
    /// Forward or central differences.
    pub scheme: FdScheme,
    /// The Jacobian's column groups.
    pub colouring: Colouring,
    /// The objective gradient: differenced or exact.
    pub gradient: GradientSource,
    /// The relative step `r` of `h_j = r max(|x_j|, 1)`; default `sqrt(eps)` (forward) or
    /// `eps^(1/3)` (central), see the module docs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relative_step: Option<f64>,
}

impl FiniteDifferenceSettings {
    /// Checks the step.
    pub fn validate(&self) -> Result<(), NlpError> {
        if let Some(r) = self.relative_step {
            if !(r.is_finite() && r > 0.0 && r < 1.0) {
                return Err(NlpError::InvalidSettings(
                    "finite_differences.relative_step: must be in (0, 1)".into(),
                ));
            }
        }
        Ok(())
    }

    /// The relative step in use.
    pub fn step(&self) -> f64 {
        self.relative_step.unwrap_or(match self.scheme {
            FdScheme::Forward => f64::EPSILON.sqrt(),
            FdScheme::Central => f64::EPSILON.cbrt(),
        })
    }
}

/// A partition of the columns into structurally orthogonal groups.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ColumnGroups {
    /// The group of each column.
    pub group_of: Vec<usize>,
    /// The columns of each group, in increasing order.
    pub groups: Vec<Vec<usize>>,
}

impl ColumnGroups {
    /// The greedy Curtis-Powell-Reid colouring of the columns of `pattern` (`n` columns).
    pub fn curtis_powell_reid(pattern: &SparsityPattern, m: usize, n: usize) -> Self {
        let mut row_cols: Vec<Vec<usize>> = vec![Vec::new(); m];
        let mut col_rows: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (&r, &c) in pattern.rows.iter().zip(&pattern.cols) {
            row_cols[r].push(c);
            col_rows[c].push(r);
        }
        for v in row_cols.iter_mut().chain(col_rows.iter_mut()) {
            v.sort_unstable();
            v.dedup();
        }
        let mut group_of = vec![usize::MAX; n];
        // `stamp[c] == j + 1` when colour `c` is forbidden for column `j`.
        let mut stamp: Vec<usize> = Vec::new();
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for j in 0..n {
            for &r in &col_rows[j] {
                for &other in &row_cols[r] {
                    let c = group_of[other];
                    if c != usize::MAX {
                        stamp[c] = j + 1;
                    }
                }
            }
            let colour = (0..groups.len())
                .find(|&c| stamp[c] != j + 1)
                .unwrap_or(groups.len());
            if colour == groups.len() {
                groups.push(Vec::new());
                stamp.push(0);
            }
            group_of[j] = colour;
            groups[colour].push(j);
        }
        Self { group_of, groups }
    }

    /// One group per column.
    pub fn per_column(n: usize) -> Self {
        Self {
            group_of: (0..n).collect(),
            groups: (0..n).map(|j| vec![j]).collect(),
        }
    }

    /// Whether no two columns of a group share a row of `pattern`.
    pub fn structurally_orthogonal(&self, pattern: &SparsityPattern) -> bool {
        // (row, group) -> the column that owns it.
        let mut owner = std::collections::HashMap::new();
        for (&r, &c) in pattern.rows.iter().zip(&pattern.cols) {
            match owner.insert((r, self.group_of[c]), c) {
                Some(prev) if prev != c => return false,
                _ => {}
            }
        }
        true
    }
}

/// Evaluations spent on differences (beyond the solver's own calls).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FdCounts {
    /// Objective evaluations for gradients.
    pub objective: usize,
    /// Constraint evaluations for Jacobians.
    pub constraints: usize,
    /// Jacobians approximated.
    pub jacobians: usize,
    /// Gradients approximated.
    pub gradients: usize,
}

/// A problem whose gradient and Jacobian are finite differences (see the [module docs](self)).
pub struct FiniteDifferences<'a> {
    problem: &'a mut dyn NlpProblem,
    settings: FiniteDifferenceSettings,
    n: usize,
    m: usize,
    pattern: SparsityPattern,
    groups: ColumnGroups,
    /// The pattern entries of each group, each with a flag: `false` for a repeated position
    /// (its value is 0, the first copy carries it).
    entries_of_group: Vec<Vec<(usize, bool)>>,
    last_f: Option<(Vec<f64>, f64)>,
    last_g: Option<(Vec<f64>, Vec<f64>)>,
    counts: FdCounts,
}

impl<'a> FiniteDifferences<'a> {
    /// Wraps `problem`; the column groups are computed here, once.
    pub fn new(problem: &'a mut dyn NlpProblem, settings: FiniteDifferenceSettings) -> Self {
        let (n, m) = (problem.num_variables(), problem.num_constraints());
        let pattern = problem.jacobian_structure();
        let groups = match settings.colouring {
            Colouring::CurtisPowellReid => ColumnGroups::curtis_powell_reid(&pattern, m, n),
            Colouring::PerColumn => ColumnGroups::per_column(n),
        };
        let mut entries_of_group = vec![Vec::new(); groups.groups.len()];
        let mut first = std::collections::HashSet::new();
        for (k, (&r, &c)) in pattern.rows.iter().zip(&pattern.cols).enumerate() {
            if r < m && c < n {
                entries_of_group[groups.group_of[c]].push((k, first.insert((r, c))));
            }
        }
        Self {
            problem,
            settings,
            n,
            m,
            pattern,
            groups,
            entries_of_group,
            last_f: None,
            last_g: None,
            counts: FdCounts::default(),
        }
    }

    /// The column groups in use.
    pub fn groups(&self) -> &ColumnGroups {
        &self.groups
    }

    /// The evaluations spent so far.
    pub fn counts(&self) -> FdCounts {
        self.counts
    }

    fn steps(&self, x: &[f64]) -> Vec<f64> {
        let r = self.settings.step();
        x.iter()
            .map(|&v| {
                let h = r * v.abs().max(1.0);
                (v + h) - v
            })
            .collect()
    }

    fn base_objective(&mut self, x: &[f64]) -> f64 {
        if let Some((xs, f)) = &self.last_f {
            if xs[..] == x[..] {
                return *f;
            }
        }
        let f = self.problem.objective(x);
        self.last_f = Some((x.to_vec(), f));
        f
    }

    fn base_constraints(&mut self, x: &[f64]) -> Vec<f64> {
        if let Some((xs, g)) = &self.last_g {
            if xs[..] == x[..] {
                return g.clone();
            }
        }
        let mut g = vec![0.0; self.m];
        self.problem.constraints(x, &mut g);
        self.last_g = Some((x.to_vec(), g.clone()));
        g
    }
}

impl NlpProblem for FiniteDifferences<'_> {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.m
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        self.problem.variable_bounds(x_l, x_u)
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        self.problem.constraint_bounds(g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.problem.initial_point(x)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        let f = self.problem.objective(x);
        self.last_f = Some((x.to_vec(), f));
        f
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        if self.settings.gradient == GradientSource::Exact {
            self.problem.gradient(x, grad);
            return;
        }
        self.counts.gradients += 1;
        let h = self.steps(x);
        let mut xp = x.to_vec();
        match self.settings.scheme {
            FdScheme::Forward => {
                let f0 = self.base_objective(x);
                for j in 0..self.n {
                    xp[j] = x[j] + h[j];
                    grad[j] = (self.problem.objective(&xp) - f0) / h[j];
                    xp[j] = x[j];
                }
                self.counts.objective += self.n;
            }
            FdScheme::Central => {
                for j in 0..self.n {
                    xp[j] = x[j] + h[j];
                    let fp = self.problem.objective(&xp);
                    xp[j] = x[j] - h[j];
                    let fm = self.problem.objective(&xp);
                    xp[j] = x[j];
                    grad[j] = (fp - fm) / (2.0 * h[j]);
                }
                self.counts.objective += 2 * self.n;
            }
        }
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        self.problem.constraints(x, g);
        self.last_g = Some((x.to_vec(), g.to_vec()));
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        self.pattern.clone()
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        values.fill(0.0);
        self.counts.jacobians += 1;
        let h = self.steps(x);
        let central = self.settings.scheme == FdScheme::Central;
        let g0 = if central {
            Vec::new()
        } else {
            self.base_constraints(x)
        };
        let (mut gp, mut gm) = (vec![0.0; self.m], vec![0.0; self.m]);
        let mut xp = x.to_vec();
        for (group, entries) in self.groups.groups.iter().zip(&self.entries_of_group) {
            if entries.is_empty() {
                continue;
            }
            for &c in group {
                xp[c] = x[c] + h[c];
            }
            self.problem.constraints(&xp, &mut gp);
            if central {
                for &c in group {
                    xp[c] = x[c] - h[c];
                }
                self.problem.constraints(&xp, &mut gm);
                self.counts.constraints += 2;
            } else {
                self.counts.constraints += 1;
            }
            for &c in group {
                xp[c] = x[c];
            }
            for &(k, primary) in entries {
                if !primary {
                    continue;
                }
                let (r, c) = (self.pattern.rows[k], self.pattern.cols[k]);
                values[k] = if central {
                    (gp[r] - gm[r]) / (2.0 * h[c])
                } else {
                    (gp[r] - g0[r]) / h[c]
                };
            }
        }
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.problem.hessian_structure()
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        self.problem.hessian_values(x, sigma, lambda, values)
    }
}

/// A problem whose Jacobian and Hessian patterns are declared dense (see the
/// [module docs](self)). Jacobian entries are row-major `(i, j)` at `i n + j`; Hessian entries
/// are the lower triangle row by row, `(i, j)` (`j <= i`) at `i (i + 1) / 2 + j`.
pub struct DensePattern<'a> {
    problem: &'a mut dyn NlpProblem,
    n: usize,
    jac: SparsityPattern,
    hess: Option<SparsityPattern>,
    buf: Vec<f64>,
}

impl<'a> DensePattern<'a> {
    /// Wraps `problem`.
    pub fn new(problem: &'a mut dyn NlpProblem) -> Self {
        let n = problem.num_variables();
        let jac = problem.jacobian_structure();
        let hess = problem.hessian_structure();
        Self {
            problem,
            n,
            jac,
            hess,
            buf: Vec::new(),
        }
    }
}

impl NlpProblem for DensePattern<'_> {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.problem.num_constraints()
    }
    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        self.problem.variable_bounds(x_l, x_u)
    }
    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        self.problem.constraint_bounds(g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.problem.initial_point(x)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        self.problem.objective(x)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        self.problem.gradient(x, grad)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        self.problem.constraints(x, g)
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let m = self.problem.num_constraints();
        let mut p = SparsityPattern::new();
        for i in 0..m {
            for j in 0..self.n {
                p.push(i, j);
            }
        }
        p
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        self.buf.resize(self.jac.nnz(), 0.0);
        self.problem.jacobian_values(x, &mut self.buf);
        values.fill(0.0);
        for k in 0..self.buf.len() {
            values[self.jac.rows[k] * self.n + self.jac.cols[k]] += self.buf[k];
        }
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.hess.as_ref()?;
        let mut p = SparsityPattern::new();
        for i in 0..self.n {
            for j in 0..=i {
                p.push(i, j);
            }
        }
        Some(p)
    }
    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let Some(h) = &self.hess else {
            values.fill(0.0);
            return;
        };
        self.buf.resize(h.nnz(), 0.0);
        self.problem.hessian_values(x, sigma, lambda, &mut self.buf);
        values.fill(0.0);
        for k in 0..self.buf.len() {
            let (r, c) = (h.rows[k].max(h.cols[k]), h.rows[k].min(h.cols[k]));
            values[r * (r + 1) / 2 + c] += self.buf[k];
        }
    }
}
