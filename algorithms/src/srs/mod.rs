//! The samplewise reachable set (SRS) of the paper's Section 4.1 (eqs. 7-14).
//!
//! # The maths
//!
//! State `x = z = [q; qd]` (`nq = nv`), `h_e(z) = [phi(q); J_c(q) qd]` (contact pose error and
//! contact velocity), `h_i(z)` the joint position and velocity limits, both sides. Each sample:
//!
//! 1. Draw `z0 ~ N(mu_x, diag(sigma_x))`, from its own random stream (`ChaCha8Rng` seeded with the
//!    run seed, stream = sample index).
//! 2. Project it onto `h_e = 0` by `z_{k+1} = z_k + gamma_k Delta z_k` (eq. 9). `Delta z_k` solves
//!    the least-squares QP of eq. 11, read with the slack as an equality,
//!    `w = J_e Delta z + h_e`, and a small step weight `rho`:
//!
//!    ```text
//!        minimise   ||J_e(z_k) Delta z + h_e(z_k)||^2 + rho ||Delta z||^2
//!        subject to J_i Delta z <= phi^d - h_i(z_k)
//!    ```
//!
//!    (`J_i` is constant: the limits are linear in `z`). The targets `phi^d` follow eq. 12 as
//!    chosen by [`LimitTarget`]. `gamma_k` is the Barzilai-Borwein step of eq. 10 with
//!    `gamma_0 = 1`, clipped to `[min_step, 1]`. Stop when `||h_e(z_k)|| <= eps`; give up after
//!    `max_iterations`.
//! 3. Check `h_i(z) <= 0` (eq. 13).
//! 4. Keep `z` when the feasibility QP of eq. 14 has a solution ([`feasibility_qp`]).
//! 5. (Not in the paper; [`SrsSettings::holdability`], on by default.) Record whether the kept
//!    state's configuration can be held at rest ([`crate::holdability`]): eq. 14 asks for one
//!    admissible step from `z`, which a falling robot also has; holdability asks for
//!    `qd = qdd = 0`. Decided in the sampling pass, per kept state, from the kinematics and
//!    contact terms of its eq. 14 build (the same verdicts as [`holdable_states`] on the kept
//!    states).
//!
//! # Departures from the letter of the paper (DESIGN.md 2.5)
//!
//! - **Eq. 11 is degenerate** (only the slack is penalised, and the first row is an inequality,
//!   which would let `h_e` go negative for free). It is read as the equality `w = J_e Delta z +
//!   h_e`, `w` is eliminated, and `rho ||Delta z||^2` (`step_regularisation`, default 1e-8) makes
//!   the step unique: the minimum-norm Gauss-Newton step (Levenberg-Marquardt with a tiny
//!   damping). `H = 2 (J_e^T J_e + rho I)` is positive definite, as Goldfarb-Idnani needs.
//! - **Eq. 12 freezes two-sided limits**: with `phi^d = min(h_i(z0), alpha)` a satisfied row keeps
//!   its initial depth, so both rows of a satisfied limit pin the coordinate at `z0`, and a sample
//!   beyond one side makes the QP infeasible. Default: [`LimitTarget::Box`] (the drawn sample is
//!   clamped into `[L + |alpha|, U - |alpha|]`, which is the eq. 12 solution per box, and every
//!   step stays in that box). [`LimitTarget::Alpha`] and the literal rule are selectable.
//! - **Eq. 10 leaves `gamma_0` open and is unbounded**: `gamma_0 = 1`; `gamma` is clipped to at
//!   most 1 (since `z_k` and `z_k + Delta z_k` both lie in the convex shrunk box, every step with
//!   `gamma <= 1` keeps the limits), and at least `min_step` (1e-3: `s^T y = 0` would otherwise
//!   stall the iteration forever); `||y|| = 0` gives `gamma = 1`. The iteration cap is
//!   `max_iterations` (default 100, not 1e6), and a stalled projection (`||h_e||` not down by 10x
//!   over `stall_window` = 10 iterations) stops early as "no convergence".
//! - **The projection Jacobian**: by default ([`ProjectionJacobian::Contact`])
//!   `J_e ~ [[J_c, 0], [0, J_c]]`, which drops `d(J_c qd)/dq` (see the enum); the stopping rule
//!   uses the exact `h_e`, so this changes the path, not the result's accuracy.
//!   [`ProjectionJacobian::Exact`] uses the autodiff Jacobian.
//! - **Eq. 14** is read as a QP in `(qdd, u, F_c)` (DESIGN.md 2.5), with `qdd` *eliminated*
//!   through the dynamics, `qdd = M^-1 (S^T u + J_c^T F_c - b)`, so that the variables are
//!   `y = [u; F_c]` and `H = 2 blockdiag(q_u I, q_c I)` is positive definite without any extra
//!   regularisation. Constraints: the contact acceleration `J_c qdd + Jdot_c qd = -(2 zeta omega
//!   J_c qd + omega^2 phi)` (Baumgarte, off by default), torque limits `|u| <= effort`, the CWC
//!   `W_c F_c <= 0`, and the next state of `f_D` (semi-implicit Euler, `dt`) inside the joint
//!   position and velocity limits (the un-shrunk limits, `h_i(v) <= 0`). `h_e(v) = 0` of eq. 7 is
//!   met to second order in `dt` by the acceleration row, not exactly (DESIGN.md 2.3).
//!   The position rows are scaled by `1/dt^2` and the velocity rows by `1/dt` (same set).
//!
//! # Cost per sample and the structure chosen for it
//!
//! A Draco sample costs about 5.5 projection iterations and, for the ~88 % that converge, one
//! eq. 14 QP. Measured with callgrind (3000 samples, one thread), per sample: about 185 k
//! instructions (350 k before the restructuring below, same kept samples), of which ~50 %
//! Goldfarb-Idnani solves (eq. 11 blocks ~37 %, about 6 k instructions each, mostly fixed cost:
//! on average 0.2 active-set changes per block solve; eq. 14 ~14 %, about 29 k each), ~15 %
//! `h_e` and `J_e` (forward kinematics, the frame Jacobian, `phi`), ~15 % building eq. 14
//! (contact terms, `M(q)` by CRBA and its Cholesky factor, `b(q, qd)` by RNEA, the dense
//! `P = M^-1 [S^T J_c^T]`), ~12 % assembling eq. 11. The default Jacobian is [`ProjectionJacobian::Contact`], which needs
//! no autodiff (`d(J_c qd)/dq` is dropped by design); only [`ProjectionJacobian::Exact`] runs the
//! `nq` dual-number passes.
//!
//! - **No allocation per sample or iteration.** Each rayon worker owns every buffer (`Worker`):
//!   the kinematics data, `h_e`/`J_e`, the QPs themselves (updated in place through
//!   [`QpProblem::set_h`], `set_f`, `set_a_eq`, `set_a_in`, `set_b_eq`, `set_b_in`), the contact
//!   terms ([`robots::contact::contact_terms_into`]), `M(q)` (factorised in place) and the
//!   solver workspaces. Only kept states and their outputs are allocated.
//! - **Eq. 11 in blocks.** With the default Jacobian, `J_e = [[J_c, 0], [0, J_c]]`, so
//!   `H = 2 (J_e^T J_e + rho I)` is block diagonal with two equal blocks, `f` splits, and the box
//!   rows act on one coordinate each: eq. 11 is *exactly* two independent `nv`-variable QPs (in
//!   `Delta q` and `Delta qd`) with the same `H` and box rows. They share one QP object, one `H`
//!   and one Cholesky factorisation (the solver reuses a bit-identical `H` and constraint
//!   matrix), and each is warm-started from its own previous active set. The step is the same
//!   as the coupled QP's up to rounding: on 10^5 samples the kept samples and all counts are
//!   identical to the coupled solve's; the states differ in the last bits.
//!   [`projection_qp`] still returns the coupled QP (for benchmarks); `projection_qps` counts
//!   eq. 11 QPs, one per iteration, however many blocks.
//! - **Eq. 11 without the generic solver.** Each block is a bound-constrained least squares,
//!   solved by a primal active-set method on `m x m` systems (`m` = 3 for Draco;
//!   [`Block::box_least_squares`]), warm-started from the block's previous active set; the
//!   Goldfarb-Idnani solver remains the fallback (a start outside the box, as with the literal
//!   rule). The steps are the QP's optimum, more accurately than the solver's `n x n` solve of
//!   the nearly singular `H` (`rho` = 1e-8), so the iterates move in the last digits and a few
//!   samples change outcome: on 10^5 Draco samples 544 482 projection iterations instead of
//!   546 079, 72 751 kept instead of 72 758. With the holdability shortcut
//!   (`crate::holdability`: `[S^T J_c^T]` is square for Draco, so no QP) a sample costs
//!   about 153 k instructions (206 k before; the gate's `srs_samples/draco_2000`).
//! - **Eq. 14 mostly without the solver.** Only its verdict is used, and a point that meets the
//!   equality rows and holds every inequality row with room to spare (the solver's own test with
//!   a band, `crate::qp::row_at`) shows the QP solvable, so the Goldfarb-Idnani solver would
//!   return `Optimal` ([`Feasibility::interior_point_found`]): the minimiser over the equalities
//!   (`H` is diagonal: an `n_c x n_c` solve), then the rows violated there (on Draco the friction
//!   and centre-of-pressure rows, one or two) held as equalities 1e-6 inside their bounds. It
//!   decides about 83 % of Draco's eq. 14 QPs (~7.5 k instructions each against ~29 k for the
//!   solve); the solver decides the rest, among them every infeasible one (the test never
//!   decides infeasibility). On 10^5 Draco samples the kept states, every counter and the
//!   holdability are bit-identical to the solver's; `run_srs` costs about 144 k instructions per
//!   sample (154 k before, the example `srs_profile` under callgrind, 2000 samples).
//! - **Kinematics once per eq. 14 build.** The contact terms leave the placements of `q` in
//!   `data`, so `b(q, qd)` and `M(q)` come from `placed_rnea` and `placed_crba` (the same bits as
//!   `rnea` and `crba`, without their two kinematics passes), and likewise `g(q)` in the
//!   holdability pass: about 139 k instructions per sample (the gate's `srs_samples/draco_2000`,
//!   277.7 M for 2000; 143.2 k before).
//! - **Second pass, the same bits** (2026-12-21; every counter, kept state, output and
//!   holdability bit-identical, 1 and 2 threads): the eq. 11 block kernel on slices, compiled
//!   for Draco's 6 x 3 blocks (`box_lsq`: it was about 3.8 k instructions per block solve, mostly
//!   nalgebra indexing and bounds checks), with the Gram factor of a free set shared by the two
//!   blocks (both have `J = J_c`); the small Cholesky solves compiled for 3 x 3 and 6 x 6; the
//!   kept state's kinematics once (the eq. 14 build reads the placements of the last `h_e`
//!   evaluation, through `robots::contact::placed_contact_terms_into`; the output and the
//!   holdability reuse them and the eq. 14 contact terms, so the holdability pass over the kept
//!   states is gone); `M(q)`'s factor and the solves for `P` and `c` in nalgebra's own operation
//!   order without its allocation (`small_linalg::cholesky_like_nalgebra`); `frame_jacobian`
//!   without the frame's rotation product. The gate's `srs_samples/draco_2000`: 277.7 M ->
//!   187.2 M instructions (**138.8 k -> 93.6 k per sample**, -32.6 %). What remains (callgrind, `srs_profile`, 2000 samples, inclusive): the
//!   projection's `h_e`/`J_e` (forward kinematics, `frame_jacobian`, `phi`) 28 %, the eq. 14
//!   build 17 %, the holdability 9 %, the Goldfarb-Idnani solves 6 %; the rest (about 40 %:
//!   the eq. 11 kernel, the certificate, the iterate updates and the draws) is inlined into
//!   `Worker::sample`.
//! - **Solver side** (`crate::qp`): the box rows have one non-zero each, so their slacks and
//!   `J^T n` cost one product (same numbers as the dense dot products); unchanged constraint
//!   matrices keep their normals; the eq. 14 `H` is constant, so its factor is reused.
//!
//! # Determinism
//!
//! Samples are processed in fixed chunks of `chunk_size` indices (rayon, one solver workspace per
//! worker); each chunk's counts, sums and histograms are combined in chunk order, and the
//! covariance is a second pass over fixed chunks of the kept states. The results are therefore
//! bit-identical for any number of threads.

mod box_lsq;
mod settings;
#[cfg(test)]
mod tests;

pub use settings::{LimitTarget, ProjectionJacobian, SettingsError, SrsSettings, StepRule};

use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use robots::contact::{contact_dim, contact_terms, placed_contact_terms_into, ContactTerms};
use robots::dynamics::{
    center_of_mass, com_jacobian, forward_kinematics, frame_jacobian, frame_jacobian_from_q,
    frame_placement, placed_crba, placed_rnea,
};
use robots::spatial::Real;
use robots::{Contact, Data, FrameId, Model, WrenchCone};

#[cfg(doc)]
use crate::holdability::holdable_states;
use crate::holdability::{HoldSettings, Holdability};
use crate::qp::{
    row_at, GoldfarbIdnani, GoldfarbIdnaniSettings, QpError, QpProblem, QpSolution, QpStatus,
    RowsAt,
};
use crate::small_linalg::{
    cholesky_like_nalgebra, cholesky_solve_like_nalgebra, cholesky_solve_upper,
};
use box_lsq::{BoxProblem, BoxState, GramFactors};

/// The output map `f_y` (a function of `q` only).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OutputMap {
    /// Chosen world axes (0 = x, 1 = y, 2 = z) of a frame's origin.
    FramePosition { frame: FrameId, axes: Vec<usize> },
    /// Chosen world axes of the whole-body centre of mass.
    Com { axes: Vec<usize> },
}

impl OutputMap {
    /// Output dimension `n_y`.
    pub fn dim(&self) -> usize {
        match self {
            OutputMap::FramePosition { axes, .. } | OutputMap::Com { axes } => axes.len(),
        }
    }

    /// `f_y(q)`, for any scalar (so that autodiff gives its derivatives).
    pub fn eval<T: Real>(&self, model: &Model, data: &mut Data<T>, q: &DVector<T>) -> DVector<T> {
        let (p, axes) = match self {
            OutputMap::FramePosition { frame, axes } => {
                forward_kinematics(model, data, q);
                (frame_placement(model, data, *frame).translation, axes)
            }
            OutputMap::Com { axes } => (center_of_mass(model, data, q), axes),
        };
        DVector::from_iterator(axes.len(), axes.iter().map(|&a| p[a]))
    }

    /// The `n_y x nv` Jacobian `J_y = d f_y / dq`, analytic: the chosen linear rows of the
    /// frame's world-aligned Jacobian, or of the COM Jacobian (`nq = nv` for every joint the
    /// models here use, so `d f_y / dq` is the geometric Jacobian).
    pub fn jacobian(&self, model: &Model, data: &mut Data<f64>, q: &DVector<f64>) -> DMatrix<f64> {
        let mut jy = DMatrix::zeros(self.dim(), model.nv());
        self.jacobian_into(model, data, q, &mut DMatrix::zeros(6, model.nv()), &mut jy);
        jy
    }

    /// [`OutputMap::jacobian`] into `jy` (`n_y x nv`), with `rows` (`6 x nv`) as scratch: no
    /// allocation for a frame output (the COM's Jacobian allocates its `3 x nv` result).
    pub fn jacobian_into(
        &self,
        model: &Model,
        data: &mut Data<f64>,
        q: &DVector<f64>,
        rows: &mut DMatrix<f64>,
        jy: &mut DMatrix<f64>,
    ) {
        debug_assert_eq!(
            model.nq(),
            model.nv(),
            "d f_y / dq is J_y only when nq = nv"
        );
        let axes = match self {
            OutputMap::FramePosition { frame, axes } => {
                // The frame's chain only (bit for bit the full kinematics' Jacobian).
                frame_jacobian_from_q(model, data, q, *frame, rows);
                axes
            }
            OutputMap::Com { axes } => {
                let (_, j3) = com_jacobian(model, data, q);
                rows.rows_mut(0, 3).copy_from(&j3);
                axes
            }
        };
        for (r, &axis) in axes.iter().enumerate() {
            jy.row_mut(r).copy_from(&rows.row(axis));
        }
    }

    /// [`OutputMap::eval`] at the body placements of `q` already in `data` (after the
    /// kinematics at `q`): a frame's position without the kinematics again (the same bits); the
    /// COM runs them.
    fn eval_placed(&self, model: &Model, data: &mut Data<f64>, q: &DVector<f64>) -> DVector<f64> {
        match self {
            OutputMap::FramePosition { frame, axes } => {
                let p = frame_placement(model, data, *frame).translation;
                DVector::from_iterator(axes.len(), axes.iter().map(|&a| p[a]))
            }
            OutputMap::Com { .. } => self.eval(model, data, q),
        }
    }

    /// `f_y(x)` of a state `x = [q; qd]`.
    pub fn eval_state<T: Real>(
        &self,
        model: &Model,
        data: &mut Data<T>,
        x: &DVector<T>,
    ) -> DVector<T> {
        let q = x.rows(0, model.nq()).into_owned();
        self.eval(model, data, &q)
    }
}

/// The inputs of one SRS run.
#[derive(Debug, Clone)]
pub struct SrsProblem<'a> {
    pub model: &'a Model,
    /// The planned contacts (their target poses define `phi`).
    pub contacts: &'a [Contact],
    /// `mu_x`, length `nq + nv`.
    pub mean: DVector<f64>,
    /// The diagonal of `Sigma_x` (variances), length `nq + nv`.
    pub variance: DVector<f64>,
    pub output: OutputMap,
}

/// Misuse of the SRS stage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SrsError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error("invalid problem: {0}")]
    Problem(String),
}

/// Why samples were dropped, and how many QPs were solved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SrsCounts {
    pub samples: usize,
    pub kept: usize,
    /// `||h_e|| > eps` after `max_iterations`.
    pub no_convergence: usize,
    /// The eq. 11 QP had no solution (only with [`LimitTarget::Literal`]).
    pub projection_infeasible: usize,
    /// Converged but `h_i > 0` somewhere.
    pub inequality_violated: usize,
    /// The eq. 14 QP is infeasible.
    pub infeasible: usize,
    /// A QP stopped without a verdict (iteration limit, numerical error) or `M(q)` was singular.
    pub numerical: usize,
    /// Eq. 11 QPs solved.
    pub projection_qps: u64,
    /// Eq. 14 QPs solved.
    pub feasibility_qps: u64,
    /// Kept states whose configuration is holdable at rest (with `holdability` on).
    pub holdable: usize,
}

/// Projection iterations per sample, over all samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationStats {
    pub total: u64,
    pub mean: f64,
    pub max: usize,
}

/// Histogram of one state coordinate before (drawn `z0`) and after projection (kept states).
/// `edges` has `bins + 1` entries over the coordinate's limits intersected with `mu +- 4 sigma`;
/// values outside go to `below` / `above`.
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinateHistogram {
    /// `q:<joint>` or `qd:<joint>`.
    pub name: String,
    pub edges: Vec<f64>,
    pub before: Vec<u64>,
    pub after: Vec<u64>,
    pub below_before: u64,
    pub above_before: u64,
    pub below_after: u64,
    pub above_after: u64,
}

/// The SRS and its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct SrsResult {
    /// The kept states `x = [q; qd]`, in sample order.
    pub states: Vec<DVector<f64>>,
    /// `f_y` of each kept state.
    pub outputs: Vec<DVector<f64>>,
    /// The sample index of each kept state.
    pub sample_indices: Vec<usize>,
    pub counts: SrsCounts,
    pub iterations: IterationStats,
    pub histograms: Vec<CoordinateHistogram>,
    /// Sample mean of the kept states (`mu_x^*`; zeros if none is kept).
    pub mean: DVector<f64>,
    /// Sample covariance of the kept states (`Sigma_x^*`, divided by `kept - 1`).
    pub covariance: DMatrix<f64>,
    /// Per kept state, whether its configuration can be held at rest ([`crate::holdability`]:
    /// static equilibrium under the CWC and the torque limits, `qd = qdd = 0`); empty when
    /// [`SrsSettings::holdability`] is off.
    pub holdable: Vec<bool>,
}

/// Per-coordinate bounds of the state.
#[derive(Debug, Clone)]
pub(crate) struct Limits {
    pub(crate) lo: DVector<f64>,
    pub(crate) hi: DVector<f64>,
    /// The shrunk box `[lo + |alpha|, hi - |alpha|]` (its midpoint if it is empty).
    lo_s: DVector<f64>,
    hi_s: DVector<f64>,
    pub(crate) effort: DVector<f64>,
}

impl Limits {
    pub(crate) fn new(model: &Model, alpha: f64) -> Self {
        let nq = model.nq();
        let nx = nq + model.nv();
        let (mut lo, mut hi) = (DVector::zeros(nx), DVector::zeros(nx));
        for (j, joint) in model.joints.iter().enumerate() {
            lo[j] = joint.lower;
            hi[j] = joint.upper;
            lo[nq + j] = -joint.velocity_limit;
            hi[nq + j] = joint.velocity_limit;
        }
        let a = alpha.abs();
        let mut lo_s = lo.add_scalar(a);
        let mut hi_s = hi.add_scalar(-a);
        for j in 0..nx {
            if lo_s[j] > hi_s[j] {
                let mid = 0.5 * (lo[j] + hi[j]);
                lo_s[j] = mid;
                hi_s[j] = mid;
            }
        }
        let effort = model.effort_limits();
        Self {
            lo_s,
            hi_s,
            lo,
            hi,
            effort,
        }
    }

    /// `max_r h_i(z)_r` (the largest limit violation; `<= 0` when all limits hold).
    pub(crate) fn max_violation(&self, z: &DVector<f64>) -> f64 {
        let mut m = f64::NEG_INFINITY;
        for j in 0..z.len() {
            m = m.max(z[j] - self.hi[j]).max(self.lo[j] - z[j]);
        }
        m
    }
}

/// Builds the eq. 14 feasibility QP of state `x` in `y = [u; F_c]` (see the module docs).
///
/// Returns `Ok(None)` when `M(q)` is not positive definite.
pub fn feasibility_qp(
    model: &Model,
    contacts: &[Contact],
    x: &DVector<f64>,
    settings: &SrsSettings,
) -> Result<Option<QpProblem>, QpError> {
    let mut data = Data::<f64>::new(model);
    let limits = Limits::new(model, settings.alpha);
    let mut feas = Feasibility::new(model, contacts, &limits, settings);
    Ok(feas
        .build(model, contacts, &mut data, &limits, x, settings)?
        .then(|| feas.qp.clone()))
}

/// The eq. 14 QP of one worker and the buffers that build it in place.
///
/// Also the per-state kernel of the reachability propagation (`crate::reachability`), which
/// reads the matrices that [`Feasibility::fill`] writes (in `y = [u; F_c]`: `qdd = P y + c`,
/// the contact rows `A_eq y = b_eq`, and the inequality rows `A_in y <= b_in`).
pub(crate) struct Feasibility {
    /// The QP (`H` is constant; the constraint data are overwritten per state).
    qp: QpProblem,
    terms: ContactTerms<f64>,
    q: DVector<f64>,
    qd: DVector<f64>,
    zero: DVector<f64>,
    /// `b(q, qd)`, then `c = -M^-1 b`.
    pub(crate) c: DVector<f64>,
    /// `M(q)`, factorised in place.
    mass: DMatrix<f64>,
    /// `[S^T J_c^T]`, then `P = M^-1 [S^T J_c^T]`.
    pub(crate) p: DMatrix<f64>,
    jqd: DVector<f64>,
    jc: DVector<f64>,
    pub(crate) a_eq: DMatrix<f64>,
    pub(crate) b_eq: DVector<f64>,
    pub(crate) a_in: DMatrix<f64>,
    pub(crate) b_in: DVector<f64>,
    /// The buffers of [`Feasibility::interior_point_found`].
    certificate: Certificate,
}

/// A point that shows an eq. 14 QP feasible without the solver ([`Certificate::find`]), and its
/// buffers.
struct Certificate {
    /// `1 / H_kk` (`H` is diagonal).
    inv_h: Vec<f64>,
    /// `|a_i|` of the inequality rows, and `A_in y`.
    row_norm: Vec<f64>,
    ay: Vec<f64>,
    /// The inequality rows held a margin inside their bounds.
    held: Vec<usize>,
    /// The rows `C` of the equality system (row-major, `n` wide), their targets `d`, the
    /// multipliers, `C H^-1 C^T` (upper triangle, row-major, factorised in place) and its
    /// diagonal before the factorisation.
    rows: Vec<f64>,
    target: Vec<f64>,
    multipliers: Vec<f64>,
    gram: Vec<f64>,
    gram_diag: Vec<f64>,
    y: Vec<f64>,
}

/// The margin (relative, in the units of the solver's tolerance test) by which the rows that a
/// [`Certificate`] holds lie inside their bounds: ten times the band of [`crate::qp::rows_at`].
const CERTIFICATE_MARGIN: f64 = 1e-6;

/// The constraint data of one eq. 14 QP (`A_eq y = b_eq`, `A_in y <= b_in`), column-major.
struct Rows<'a> {
    a_eq: &'a DMatrix<f64>,
    b_eq: &'a [f64],
    a_in: &'a DMatrix<f64>,
    b_in: &'a [f64],
}

impl Certificate {
    fn new(h: &DMatrix<f64>, m_in: usize) -> Self {
        let n = h.nrows();
        Self {
            inv_h: (0..n).map(|k| 1.0 / h[(k, k)]).collect(),
            row_norm: vec![0.0; m_in],
            ay: vec![0.0; m_in],
            held: Vec::with_capacity(n),
            rows: vec![0.0; n * n],
            target: vec![0.0; n],
            multipliers: vec![0.0; n],
            gram: vec![0.0; n * n],
            gram_diag: vec![0.0; n],
            y: vec![0.0; n],
        }
    }

    /// Whether the QP is shown feasible by a point that meets its equality rows and holds every
    /// inequality row with room to spare ([`row_at`]: the Goldfarb-Idnani solver's own test,
    /// with a band around its tolerance). Only the verdict of eq. 14 is used (a state is kept
    /// when the QP has a solution, whichever), and a strictly convex QP with such a point has
    /// one, which the solver finds (`Optimal`). The point: the minimiser of the objective over
    /// the equality rows (`H` is diagonal, so an `n_c x n_c` solve); while rows are violated
    /// there (or too close to call), they join the equalities, held a margin inside their
    /// bounds ([`Certificate::minimiser`]), up to `n` rows in all. `false` (the solver
    /// decides): non-finite data (which the QP rejects), a held row that is violated again,
    /// nearly dependent rows, or more rows than variables. Never decides infeasibility.
    fn find(&mut self, qp: &Rows, feas_tol: f64) -> bool {
        let (m_in, n) = qp.a_in.shape();
        let a = qp.a_in.as_slice();
        self.row_norm.fill(0.0);
        for col in a.chunks_exact(m_in) {
            for (s, v) in self.row_norm.iter_mut().zip(col) {
                *s += v * v;
            }
        }
        self.row_norm.iter_mut().for_each(|s| *s = s.sqrt());
        // Non-finite inequality data (non-finite norms, or an infinite bound); non-finite
        // equality data make `y` non-finite, which `minimiser` rejects.
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(finite(&self.row_norm) && finite(qp.b_in)) {
            return false;
        }
        self.held.clear();
        let mut yinf = 0.0;
        while qp.a_eq.nrows() + self.held.len() <= n {
            if !self.minimiser(qp, yinf) {
                return false;
            }
            yinf = self.y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            self.ay.fill(0.0);
            for (col, &yj) in a.chunks_exact(m_in).zip(&self.y) {
                for (s, v) in self.ay.iter_mut().zip(col) {
                    *s += v * yj;
                }
            }
            let before = self.held.len();
            for i in 0..m_in {
                match row_at(self.ay[i], self.row_norm[i], qp.b_in[i], yinf, feas_tol) {
                    RowsAt::Hold => {}
                    _ if self.held[..before].contains(&i) => return false,
                    _ => self.held.push(i),
                }
            }
            if self.held.len() == before {
                return true;
            }
        }
        false
    }

    /// `self.y`: the minimiser of `y^T H y` subject to `A_eq y = b_eq` and the `held` rows at
    /// `a_i y = b_i - margin (|a_i| + |b_i| + |a_i| y_inf)` (slack `margin (1 + |b_i| / |a_i| +
    /// y_inf)` in the solver's normalised units): `y = H^-1 C^T (C H^-1 C^T)^-1 d`. `false`
    /// when the rows are nearly dependent (a row's squared sine to the rows before it, in the
    /// `H^-1` metric, below 1e-6: far above the solver's dependency test) or `y` misses them
    /// by more than 1e-9 relative.
    fn minimiser(&mut self, qp: &Rows, yinf: f64) -> bool {
        let n = self.inv_h.len();
        let (nc, m_in) = (qp.a_eq.nrows(), qp.a_in.nrows());
        let k = nc + self.held.len();
        let (a_eq, a_in) = (qp.a_eq.as_slice(), qp.a_in.as_slice());
        for r in 0..k {
            let row = &mut self.rows[r * n..(r + 1) * n];
            if r < nc {
                row.iter_mut()
                    .enumerate()
                    .for_each(|(j, v)| *v = a_eq[j * nc + r]);
                self.target[r] = qp.b_eq[r];
            } else {
                let i = self.held[r - nc];
                let (norm, b) = (self.row_norm[i], qp.b_in[i]);
                row.iter_mut()
                    .enumerate()
                    .for_each(|(j, v)| *v = a_in[j * m_in + i]);
                self.target[r] = b - CERTIFICATE_MARGIN * (norm + b.abs() + norm * yinf);
            }
        }
        let rows = &self.rows[..k * n];
        for r in 0..k {
            let ri = &rows[r * n..(r + 1) * n];
            for c in r..k {
                let rc = &rows[c * n..(c + 1) * n];
                self.gram[r * k + c] = (0..n).map(|j| ri[j] * rc[j] * self.inv_h[j]).sum();
            }
            self.gram_diag[r] = self.gram[r * k + r];
        }
        let lambda = &mut self.multipliers[..k];
        lambda.copy_from_slice(&self.target[..k]);
        if !cholesky_solve_upper(&mut self.gram[..k * k], k, lambda) {
            return false;
        }
        if (0..k).any(|r| self.gram[r * k + r].powi(2) <= 1e-6 * self.gram_diag[r]) {
            return false;
        }
        self.y.fill(0.0);
        for (row, &l) in rows.chunks_exact(n).zip(lambda.iter()) {
            for (y, v) in self.y.iter_mut().zip(row) {
                *y += v * l;
            }
        }
        for (y, w) in self.y.iter_mut().zip(&self.inv_h) {
            *y *= w;
        }
        let d_max = self.target[..k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.y.iter().all(|v| v.is_finite())
            && rows.chunks_exact(n).zip(&self.target).all(|(row, &d)| {
                let ay: f64 = row.iter().zip(&self.y).map(|(v, y)| v * y).sum();
                (ay - d).abs() <= 1e-9 * (1.0 + d_max)
            })
    }
}

impl Feasibility {
    pub(crate) fn new(
        model: &Model,
        contacts: &[Contact],
        limits: &Limits,
        s: &SrsSettings,
    ) -> Self {
        let (nv, nu) = (model.nv(), model.nu());
        let nc = contact_dim(contacts);
        let terms = ContactTerms::zeros(model, contacts);
        let n = nu + nc;
        let m_in = 2 * nu + terms.cone.nrows() + 4 * nv;
        let mut h = DMatrix::zeros(n, n);
        for k in 0..nu {
            h[(k, k)] = 2.0 * s.q_u;
        }
        for k in 0..nc {
            h[(nu + k, nu + k)] = 2.0 * s.q_c;
        }
        let (a_eq, b_eq) = (DMatrix::zeros(nc, n), DVector::zeros(nc));
        let (mut a_in, mut b_in) = (DMatrix::zeros(m_in, n), DVector::zeros(m_in));
        // The torque limits `|u| <= effort` (constant rows; the rest is written per state).
        for k in 0..nu {
            a_in[(k, k)] = 1.0;
            b_in[k] = limits.effort[k];
            a_in[(nu + k, k)] = -1.0;
            b_in[nu + k] = limits.effort[k];
        }
        let qp = QpProblem::new(
            h.clone(),
            DVector::zeros(n),
            a_eq.clone(),
            b_eq.clone(),
            a_in.clone(),
            b_in.clone(),
        )
        .expect("the eq. 14 QP template is valid");
        Self {
            qp,
            terms,
            q: DVector::zeros(model.nq()),
            qd: DVector::zeros(nv),
            zero: DVector::zeros(nv),
            c: DVector::zeros(nv),
            mass: DMatrix::zeros(nv, nv),
            p: DMatrix::zeros(nv, n),
            jqd: DVector::zeros(nc),
            jc: DVector::zeros(nc),
            a_eq,
            b_eq,
            a_in,
            b_in,
            certificate: Certificate::new(&h, m_in),
        }
    }

    /// Writes the eq. 14 QP of state `x` into `self.qp`. `Ok(false)` when `M(q)` is not
    /// positive definite; `Err` for non-finite data.
    fn build(
        &mut self,
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<f64>,
        limits: &Limits,
        x: &DVector<f64>,
        s: &SrsSettings,
    ) -> Result<bool, QpError> {
        if !self.fill(model, contacts, data, limits, x, s) {
            return Ok(false);
        }
        self.load()?;
        Ok(true)
    }

    /// Copies the data that [`Feasibility::fill`] wrote into `self.qp`; `Err` for non-finite
    /// data.
    fn load(&mut self) -> Result<(), QpError> {
        self.qp.set_a_eq(&self.a_eq)?;
        self.qp.set_b_eq(self.b_eq.as_slice())?;
        self.qp.set_a_in(&self.a_in)?;
        self.qp.set_b_in(self.b_in.as_slice())
    }

    /// Whether the eq. 14 QP that [`Feasibility::fill`] wrote is shown feasible without the
    /// solver ([`Certificate::find`]).
    fn interior_point_found(&mut self, feas_tol: f64) -> bool {
        let rows = Rows {
            a_eq: &self.a_eq,
            b_eq: self.b_eq.as_slice(),
            a_in: &self.a_in,
            b_in: self.b_in.as_slice(),
        };
        self.certificate.find(&rows, feas_tol)
    }

    /// Writes the eq. 14 data of state `x` (`P`, `c`, `A_eq`, `b_eq`, `A_in`, `b_in`) into the
    /// buffers, not into the QP. `false` when `M(q)` is not positive definite. Infinite joint
    /// limits give infinite `b_in` rows (the QP itself rejects those; comparisons do not).
    pub(crate) fn fill(
        &mut self,
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<f64>,
        limits: &Limits,
        x: &DVector<f64>,
        s: &SrsSettings,
    ) -> bool {
        // The kinematics of `q`, then what `fill_placed` does at them: `contact_terms_into`.
        self.q.copy_from(&x.rows(0, model.nq()));
        forward_kinematics(model, data, &self.q);
        self.fill_placed(model, contacts, data, limits, x, s)
    }

    /// [`Feasibility::fill`] when `data` holds the body placements of `x`'s `q` already (the
    /// projection's last evaluation of `h_e`): the contact terms without the kinematics (the
    /// same bits).
    fn fill_placed(
        &mut self,
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<f64>,
        limits: &Limits,
        x: &DVector<f64>,
        s: &SrsSettings,
    ) -> bool {
        let (nq, nv) = (model.nq(), model.nv());
        self.q.copy_from(&x.rows(0, nq));
        self.qd.copy_from(&x.rows(nq, nv));
        placed_contact_terms_into(model, data, contacts, &self.qd, &mut self.terms);
        self.fill_from_terms(model, contacts, data, limits, s)
    }

    /// The rest of [`Feasibility::fill`], from the contact terms of `(self.q, self.qd)` and the
    /// placements of `self.q` in `data`.
    fn fill_from_terms(
        &mut self,
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<f64>,
        limits: &Limits,
        s: &SrsSettings,
    ) -> bool {
        let (nq, nv, nu) = (model.nq(), model.nv(), model.nu());
        let nc = contact_dim(contacts);
        let (q, qd) = (&self.q, &self.qd);
        // The contact terms leave the placements of `q` in `data`: `b` and `M` without the
        // kinematics again (the same bits as `rnea` and `crba`).
        self.c
            .copy_from(placed_rnea(model, data, qd, &self.zero, -model.gravity));
        self.mass.copy_from(placed_crba(model, data));
        // nalgebra's Cholesky factor and solves, operation for operation (the same bits),
        // without their allocation and generic indexing.
        if !cholesky_like_nalgebra(self.mass.as_mut_slice(), nv) {
            return false;
        }
        let n = nu + nc;
        // [S^T  J_c^T] and P = M^-1 [S^T J_c^T]; c = -M^-1 b, so qdd = P y + c.
        let p = &mut self.p;
        p.fill(0.0);
        for (k, &j) in model.actuated.iter().enumerate() {
            p[(j, k)] = 1.0;
        }
        let j = &self.terms.jacobian;
        p.view_mut((0, nu), (nv, nc)).tr_copy_from(j);
        let l = self.mass.as_slice();
        cholesky_solve_like_nalgebra(l, nv, p.as_mut_slice(), n);
        cholesky_solve_like_nalgebra(l, nv, self.c.as_mut_slice(), 1);
        self.c.neg_mut();
        let (p, c) = (&self.p, &self.c);
        self.a_eq.gemm(1.0, j, p, 0.0);
        let two_zeta_omega = 2.0 * s.baumgarte_zeta * s.baumgarte_omega;
        let omega_sq = s.baumgarte_omega * s.baumgarte_omega;
        self.jqd.gemm(1.0, j, qd, 0.0);
        self.jc.gemm(1.0, j, c, 0.0);
        let t = &self.terms;
        for i in 0..nc {
            self.b_eq[i] = -(t.jdot_qd[i]
                + self.jqd[i] * two_zeta_omega
                + t.pose_error[i] * omega_sq
                + self.jc[i]);
        }
        let cone_rows = t.cone.nrows();
        let (a_in, b_in) = (&mut self.a_in, &mut self.b_in);
        let mut r = 2 * nu;
        a_in.view_mut((r, nu), (cone_rows, nc)).copy_from(&t.cone);
        r += cone_rows;
        // The next-state rows, four per joint: `+-P_i y <= ...` (column-major writes).
        let m_in = a_in.nrows();
        let (a_s, p_s) = (a_in.as_mut_slice(), p.as_slice());
        for col in 0..n {
            let a_col = &mut a_s[col * m_in + r..(col + 1) * m_in];
            for (rows, &v) in a_col
                .chunks_exact_mut(4)
                .zip(&p_s[col * nv..(col + 1) * nv])
            {
                rows.copy_from_slice(&[v, -v, v, -v]);
            }
        }
        let dt = s.dt;
        for i in 0..nv {
            // Velocity: qd + dt qdd in [lo, hi]  <=>  P_i y <= (hi - qd)/dt - c_i, -P_i y <= ...
            let (vlo, vhi) = (limits.lo[nq + i], limits.hi[nq + i]);
            // Position: q + dt qd + dt^2 qdd in [lo, hi].
            let (plo, phi) = (limits.lo[i], limits.hi[i]);
            let q_pred = q[i] + dt * qd[i];
            b_in[r] = (vhi - qd[i]) / dt - c[i];
            b_in[r + 1] = -(vlo - qd[i]) / dt + c[i];
            b_in[r + 2] = (phi - q_pred) / (dt * dt) - c[i];
            b_in[r + 3] = -(plo - q_pred) / (dt * dt) + c[i];
            r += 4;
        }
        true
    }
}

/// The eq. 11 projection QP at `z` (rule `box`/`alpha` rows, the settings' Jacobian) in all
/// `nq + nv` variables, for benchmarks and tests. `run_srs` solves the same problem, split into
/// its diagonal blocks when the Jacobian is [`ProjectionJacobian::Contact`] (see the module docs).
pub fn projection_qp(
    problem: &SrsProblem,
    settings: &SrsSettings,
    z: &DVector<f64>,
) -> Result<QpProblem, QpError> {
    let model = problem.model;
    let limits = Limits::new(model, settings.alpha);
    let mut data = Data::new(model);
    let mut constraint = Constraint::new(model, problem.contacts);
    constraint.eval(problem, settings, &mut data, z);
    let nx = z.len();
    let mut b_in = DVector::zeros(2 * nx);
    shrunk_box_rows(&limits, z, &mut b_in);
    let mut qp = box_qp(nx);
    let mut block = Block::new(0..constraint.he.len(), 0..nx, false);
    block.load_jacobian(&constraint);
    block.assemble(
        &constraint,
        &b_in,
        settings.step_regularisation,
        false,
        &mut qp,
    )?;
    Ok(qp)
}

/// `b_in` of eq. 11 for the rules `box` and `alpha`: `[hi_s - z; z - lo_s]`.
fn shrunk_box_rows(lim: &Limits, z: &DVector<f64>, b_in: &mut DVector<f64>) {
    let nx = z.len();
    let (upper, lower) = b_in.as_mut_slice().split_at_mut(nx);
    let (hi, lo) = (&lim.hi_s.as_slice()[..nx], &lim.lo_s.as_slice()[..nx]);
    for (j, &zj) in z.as_slice().iter().enumerate() {
        upper[j] = hi[j] - zj;
        lower[j] = zj - lo[j];
    }
}

/// `h_e(z)` and the projection Jacobian `J_e(z)`, with their buffers.
struct Constraint {
    data_dual: Data<Dual64>,
    frame_jac: DMatrix<f64>,
    q: DVector<f64>,
    qd: DVector<f64>,
    he: DVector<f64>,
    je: DMatrix<f64>,
}

impl Constraint {
    fn new(model: &Model, contacts: &[Contact]) -> Self {
        let (nq, nv) = (model.nq(), model.nv());
        let nc = contact_dim(contacts);
        Self {
            data_dual: Data::new(model),
            frame_jac: DMatrix::zeros(6, nv),
            q: DVector::zeros(nq),
            qd: DVector::zeros(nv),
            he: DVector::zeros(2 * nc),
            je: DMatrix::zeros(2 * nc, nq + nv),
        }
    }

    /// Fills `he = h_e(z)` and `je = J_e(z)`.
    fn eval(
        &mut self,
        problem: &SrsProblem,
        s: &SrsSettings,
        data: &mut Data<f64>,
        z: &DVector<f64>,
    ) {
        let model = problem.model;
        let contacts = problem.contacts;
        let (nq, nv) = (model.nq(), model.nv());
        let nc = contact_dim(contacts);
        self.q.copy_from(&z.rows(0, nq));
        self.qd.copy_from(&z.rows(nq, nv));
        let (q, qd) = (&self.q, &self.qd);
        let (he, je) = (&mut self.he, &mut self.je);
        // Kinematics only (no acceleration pass, no cone): phi, J_c and J_c qd.
        forward_kinematics(model, data, q);
        // Every call writes the same entries of `h_e` and `J_e` (all of `h_e`; the blocks
        // `[phi, q]`, `[J_c qd, q]` and `[J_c qd, qd]` of `J_e`); the block `[phi, qd]` stays 0.
        let nr = 2 * nc;
        let je_s = je.as_mut_slice();
        let mut row = 0;
        for c in contacts {
            frame_jacobian(model, data, c.frame, &mut self.frame_jac);
            let rows: &[usize] = match c.cone {
                WrenchCone::Planar { .. } => &[0, 2, 4],
                WrenchCone::Rectangle { .. } => &[0, 1, 2, 3, 4, 5],
            };
            c.pose_error_into(model, data, &mut he.rows_mut(row, c.dim()));
            let fj = self.frame_jac.as_slice();
            for (k, &r) in rows.iter().enumerate() {
                let mut v = 0.0;
                for col in 0..nv {
                    let a = fj[col * 6 + r];
                    je_s[(nq + col) * nr + nc + row + k] = a;
                    v += a * qd[col];
                }
                he[nc + row + k] = v;
            }
            row += c.dim();
        }
        match s.jacobian {
            ProjectionJacobian::Contact => {
                for col in 0..nv {
                    let (left, right) = je_s.split_at_mut((nq + col) * nr);
                    left[col * nr..col * nr + nc].copy_from_slice(&right[nc..nr]);
                }
            }
            ProjectionJacobian::Exact => {
                let qd_dual = qd.map(Dual64::from);
                let mut q_dual = q.map(Dual64::from);
                for j in 0..nq {
                    q_dual[j].eps = 1.0;
                    let td = contact_terms(model, &mut self.data_dual, contacts, &q_dual, &qd_dual);
                    q_dual[j].eps = 0.0;
                    let vel = &td.jacobian * &qd_dual;
                    for r in 0..nc {
                        je[(r, j)] = td.pose_error[r].eps;
                        je[(nc + r, j)] = vel[r].eps;
                    }
                }
            }
        }
    }
}

/// One diagonal block of the eq. 11 QP: the variables `cols` of `Delta z` and the rows `rows` of
/// `J_e` and `h_e` that act on them (see [`Projection`]).
struct Block {
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
    /// `J_e[rows, cols]` equals the previous block's, so the block can share its QP and `H`.
    same_h: bool,
    solution: QpSolution,
    warm: Vec<usize>,
    /// `J_e[rows, cols]`, column-major.
    jb: Vec<f64>,
    /// `(J_F J_F^T + rho I)^-1 r`, then the residual `J x + h`.
    v: Vec<f64>,
    /// Per coordinate: held at its upper bound (1), its lower bound (-1), or free (0).
    held: Vec<i8>,
    /// The minimiser over the free coordinates.
    target: DVector<f64>,
    h: DMatrix<f64>,
    f: DVector<f64>,
    b_in: DVector<f64>,
}

/// A box-constrained QP template of `n` variables: `A_in = [I; -I]` (constant), `H`, `f`,
/// `b_in` to be overwritten.
fn box_qp(n: usize) -> QpProblem {
    let mut a_in = DMatrix::zeros(2 * n, n);
    for j in 0..n {
        a_in[(j, j)] = 1.0;
        a_in[(n + j, j)] = -1.0;
    }
    QpProblem::new(
        DMatrix::identity(n, n),
        DVector::zeros(n),
        DMatrix::zeros(0, n),
        DVector::zeros(0),
        a_in,
        DVector::zeros(2 * n),
    )
    .expect("the eq. 11 QP template is valid")
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Block {
    fn new(rows: std::ops::Range<usize>, cols: std::ops::Range<usize>, same_h: bool) -> Self {
        let (n, m) = (cols.len(), rows.len());
        Self {
            rows,
            cols,
            same_h,
            solution: QpSolution::with_dims(n, 0, 2 * n),
            warm: Vec::with_capacity(2 * n),
            jb: vec![0.0; n * m],
            v: vec![0.0; m],
            held: vec![0; n],
            target: DVector::zeros(n),
            h: DMatrix::zeros(n, n),
            f: DVector::zeros(n),
            b_in: DVector::zeros(2 * n),
        }
    }

    /// Copies `J = J_e[rows, cols]` (column-major, contiguous) into `self.jb`.
    fn load_jacobian(&mut self, con: &Constraint) {
        let nr = con.je.nrows();
        let je = con.je.as_slice();
        let (m, c0) = (self.rows.len(), self.cols.start);
        for (i, dst) in self.jb.chunks_exact_mut(m).enumerate() {
            let start = (c0 + i) * nr + self.rows.start;
            dst.copy_from_slice(&je[start..start + m]);
        }
    }

    /// Solves the block QP itself, without the Goldfarb-Idnani solver, into `self.solution`
    /// (`x`, `status`, and `active_set` in the QP's row numbering: `i` for `Delta_i <= up_i`,
    /// `n + i` for `-Delta_i <= lo_i`). The QP is a bound-constrained least squares,
    ///
    /// ```text
    ///     minimise ||J Delta + h||^2 + rho ||Delta||^2   subject to  -lo <= Delta <= up,
    /// ```
    ///
    /// solved by the primal active-set method (Nocedal and Wright, Algorithm 16.3) over the set
    /// `W` of coordinates held at a bound, from the previous active set when `warm` (then the
    /// held coordinates start at their bounds and the others at 0: feasible, as `lo, up >= 0`).
    /// Each step minimises over the free coordinates `F`, by the push-through identity
    /// `Delta_F = -J_F^T (J_F J_F^T + rho I)^-1 r` with `r = h + J_W Delta_W`: an `m x m`
    /// system (`m` = 3 rows for Draco) instead of the solver's `n x n` one, whose
    /// `H = 2 (J^T J + rho I)` is nearly singular at `rho` = 1e-8. If that point leaves the box, the step stops
    /// at the first bound, which joins `W`; if not, a held coordinate whose multiplier has the
    /// wrong sign (its gradient pushes it back inside) leaves `W`; with none, the point is the
    /// optimum (the QP is strictly convex, so it is the solver's optimum up to rounding). Bounds
    /// are held to the solver's test (violated when the slack is below
    /// `-feas_tol (1 + |b| + |x|_inf)`).
    ///
    /// `false` (the caller solves the QP instead): a bound below 0 (the start is not feasible:
    /// the literal eq. 12 rule), a singular system, or more than `4 n + 4` steps. Written here
    /// because the generic solver's fixed cost (its `n x n` factorisation and `J = L^-T`
    /// set-up, about 6 k instructions) is the whole cost of these 6-variable problems, and no
    /// library offers an allocation-free solver of this size.
    fn box_least_squares(
        &mut self,
        he: &[f64],
        b_full: &DVector<f64>,
        rho: f64,
        feas_tol: f64,
        warm: bool,
        factors: &mut GramFactors,
    ) -> bool {
        let (n, c0) = (self.cols.len(), self.cols.start);
        let nx = b_full.len() / 2;
        let b = b_full.as_slice();
        let (up, lo) = (&b[c0..c0 + n], &b[nx + c0..nx + c0 + n]);
        if (0..n).any(|i| !(up[i] >= 0.0 && lo[i] >= 0.0)) {
            return false;
        }
        // held[i]: 0 free, 1 at the upper bound, -1 at the lower one.
        self.held.fill(0);
        if warm {
            for &row in &self.solution.active_set {
                self.held[row % n] = if row < n { 1 } else { -1 };
            }
        }
        let problem = BoxProblem {
            jb: &self.jb,
            he,
            up,
            lo,
            rho,
            feas_tol,
        };
        let mut state = BoxState {
            x: self.solution.x.as_mut_slice(),
            target: self.target.as_mut_slice(),
            v: &mut self.v,
            held: &mut self.held,
            factors,
        };
        if !box_lsq::solve(&problem, &mut state) {
            return false;
        }
        self.solution.status = QpStatus::Optimal;
        self.solution.active_set.clear();
        for (i, &side) in self.held.iter().enumerate() {
            match side {
                1 => self.solution.active_set.push(i),
                -1 => self.solution.active_set.push(n + i),
                _ => {}
            }
        }
        true
    }

    /// Writes the block QP into `qp`: `H = 2 (J^T J + rho I)` (unless `h_loaded`: then `qp`
    /// holds it already) and `f = 2 J^T h_e` with `J = self.jb`, and `b_in` from the full
    /// `[upper rows; lower rows]` vector `b_full`.
    fn assemble(
        &mut self,
        con: &Constraint,
        b_full: &DVector<f64>,
        rho: f64,
        h_loaded: bool,
        qp: &mut QpProblem,
    ) -> Result<(), QpError> {
        let he = &con.he.as_slice()[self.rows.clone()];
        let (n, m, c0) = (self.cols.len(), self.rows.len(), self.cols.start);
        let nx = b_full.len() / 2;
        let (h, f) = (self.h.as_mut_slice(), self.f.as_mut_slice());
        for (i, ci) in self.jb.chunks_exact(m).enumerate() {
            if !h_loaded {
                for (j, cj) in self.jb.chunks_exact(m).enumerate().skip(i) {
                    let mut v = dot(ci, cj);
                    if i == j {
                        v += rho;
                    }
                    h[i * n + j] = 2.0 * v;
                    h[j * n + i] = 2.0 * v;
                }
            }
            f[i] = 2.0 * dot(ci, he);
        }
        self.b_in.rows_mut(0, n).copy_from(&b_full.rows(c0, n));
        self.b_in.rows_mut(n, n).copy_from(&b_full.rows(nx + c0, n));
        if !h_loaded {
            qp.set_h(&self.h)?;
        }
        qp.set_f(self.f.as_slice())?;
        qp.set_b_in(self.b_in.as_slice())
    }
}

/// The eq. 11 QP of one worker, split into its diagonal blocks, the iterates of eqs. 9-10, and
/// their buffers.
///
/// With [`ProjectionJacobian::Contact`], `J_e = [[J_c, 0], [0, J_c]]`, so `H` is block diagonal,
/// `f = [2 J_c^T phi; 2 J_c^T (J_c qd)]`, and the box rows act on one coordinate each: eq. 11
/// is *exactly* two independent QPs in `Delta q` and `Delta qd`, with the same `H` and the same
/// box rows: one QP object, one `H` build and one Cholesky factorisation (the solver reuses it
/// for the second block). With [`ProjectionJacobian::Exact`] it is one block of all `nq + nv`
/// variables.
struct Projection {
    blocks: Vec<Block>,
    /// The QP the blocks share (they have the same size).
    qp: QpProblem,
    /// The Gram factors of the current `J` (shared by the blocks with the same `J`).
    factors: GramFactors,
    solver: GoldfarbIdnani,
    /// The solver's feasibility tolerance, which the unconstrained steps are held to.
    feas_tol: f64,
    /// `Delta z`, gathered from the blocks.
    dz: DVector<f64>,
    /// `b_in` of the full QP, `[upper rows; lower rows]`.
    b_in: DVector<f64>,
    z: DVector<f64>,
    z_prev: DVector<f64>,
    dz_prev: DVector<f64>,
    sv: DVector<f64>,
    y: DVector<f64>,
    /// Literal eq. 12 targets, per row: `[upper rows; lower rows]`.
    literal: DVector<f64>,
    residuals: Vec<f64>,
}

impl Projection {
    /// `blocks`: `(rows of J_e, columns, same J as the previous block)` of each diagonal block.
    fn new(
        nx: usize,
        blocks: Vec<(std::ops::Range<usize>, std::ops::Range<usize>, bool)>,
        s: &SrsSettings,
    ) -> Self {
        let (mb, nb) = (blocks[0].0.len(), blocks[0].1.len());
        assert!(
            blocks.iter().all(|b| b.0.len() == mb && b.1.len() == nb),
            "blocks of unequal size"
        );
        Self {
            blocks: blocks
                .into_iter()
                .map(|(rows, cols, same_h)| Block::new(rows, cols, same_h))
                .collect(),
            qp: box_qp(nb),
            factors: GramFactors::new(mb),
            solver: GoldfarbIdnani::with_dims(GoldfarbIdnaniSettings::default(), nb, 0, 2 * nb),
            feas_tol: GoldfarbIdnaniSettings::default().feas_tol,
            dz: DVector::zeros(nx),
            b_in: DVector::zeros(2 * nx),
            z: DVector::zeros(nx),
            z_prev: DVector::zeros(nx),
            dz_prev: DVector::zeros(nx),
            sv: DVector::zeros(nx),
            y: DVector::zeros(nx),
            literal: DVector::zeros(2 * nx),
            residuals: Vec::with_capacity(s.max_iterations + 1),
        }
    }

    /// The blocks of eq. 11 for the settings' Jacobian (see [`Projection`]).
    fn blocks_for(
        model: &Model,
        nc: usize,
        jacobian: ProjectionJacobian,
    ) -> Vec<(std::ops::Range<usize>, std::ops::Range<usize>, bool)> {
        let (nq, nx) = (model.nq(), model.nq() + model.nv());
        match jacobian {
            // Both diagonal blocks of J_e are J_c (`Constraint::eval`).
            ProjectionJacobian::Contact => {
                vec![(0..nc, 0..nq, false), (nc..2 * nc, nq..nx, true)]
            }
            ProjectionJacobian::Exact => vec![(0..2 * nc, 0..nx, false)],
        }
    }

    /// Solves eq. 11 at the current constraint values into `self.dz`, block by block, each
    /// warm-started from its previous active set when `warm` (within one sample only, so that
    /// the result does not depend on which worker ran the previous sample): by
    /// [`Block::box_least_squares`], or by the Goldfarb-Idnani solver where that declines.
    /// `false` when a block QP is invalid or not solved to optimality.
    fn solve(&mut self, con: &Constraint, rho: f64, warm: bool) -> bool {
        let feas_tol = self.feas_tol;
        // Whether `self.qp` holds the `H` of the previous block (built in this call).
        let mut h_of_previous = false;
        for b in &mut self.blocks {
            b.load_jacobian(con);
            if !b.same_h {
                self.factors.clear();
            }
            let he = &con.he.as_slice()[b.rows.clone()];
            if !b.box_least_squares(he, &self.b_in, rho, feas_tol, warm, &mut self.factors) {
                let h_loaded = b.same_h && h_of_previous;
                if b.assemble(con, &self.b_in, rho, h_loaded, &mut self.qp)
                    .is_err()
                {
                    return false;
                }
                h_of_previous = true;
                b.warm.clear();
                if warm {
                    b.warm.extend_from_slice(&b.solution.active_set);
                }
                if self
                    .solver
                    .solve_warm_into(&self.qp, &b.warm, &mut b.solution)
                    .is_err()
                    || b.solution.status != QpStatus::Optimal
                {
                    return false;
                }
            } else {
                h_of_previous = false;
            }
            self.dz
                .rows_mut(b.cols.start, b.cols.len())
                .copy_from(&b.solution.x);
        }
        true
    }
}

/// How one sample ended.
enum Outcome {
    Kept,
    NoConvergence,
    ProjectionInfeasible,
    InequalityViolated,
    Infeasible,
    Numerical,
}

/// Per-worker scratch: kinematics data, the eq. 11 and eq. 14 QPs with their solver workspaces,
/// and every buffer of the per-sample work (nothing is allocated per sample except the kept
/// states and outputs).
struct Worker<'p> {
    problem: &'p SrsProblem<'p>,
    settings: &'p SrsSettings,
    limits: &'p Limits,
    std: DVector<f64>,
    data: Data<f64>,
    z0: DVector<f64>,
    constraint: Constraint,
    proj: Projection,
    feas: Feasibility,
    feas_solver: GoldfarbIdnani,
    feas_solution: QpSolution,
    /// The holdability test of the kept states (with [`SrsSettings::holdability`]).
    hold: Option<Holdability>,
}

/// A kept state, its sample index, its output and (with [`SrsSettings::holdability`]) whether
/// it is holdable.
struct KeptState {
    index: usize,
    state: DVector<f64>,
    output: DVector<f64>,
    holdable: Option<bool>,
}

/// What one chunk contributes to the result.
struct ChunkSummary {
    kept: Vec<KeptState>,
    counts: SrsCounts,
    iter_total: u64,
    iter_max: usize,
    before: Vec<Vec<u64>>,
    after: Vec<Vec<u64>>,
    below_before: Vec<u64>,
    above_before: Vec<u64>,
    below_after: Vec<u64>,
    above_after: Vec<u64>,
}

struct Bins {
    lo: Vec<f64>,
    width: Vec<f64>,
    bins: usize,
}

impl Bins {
    /// `Some(bin)`, or `Err(below?)`.
    fn locate(&self, j: usize, v: f64) -> Result<usize, bool> {
        let t = (v - self.lo[j]) / self.width[j];
        if t < 0.0 || t.is_nan() {
            Err(true)
        } else if t >= self.bins as f64 {
            if t == self.bins as f64 {
                Ok(self.bins - 1)
            } else {
                Err(false)
            }
        } else {
            Ok(t as usize)
        }
    }
}

impl<'p> Worker<'p> {
    fn new(problem: &'p SrsProblem<'p>, settings: &'p SrsSettings, limits: &'p Limits) -> Self {
        let model = problem.model;
        let nx = model.nq() + model.nv();
        let (nu, nc) = (model.nu(), contact_dim(problem.contacts));
        let feas = Feasibility::new(model, problem.contacts, limits, settings);
        let m_feas = feas.b_in.len();
        let gi = GoldfarbIdnaniSettings::default();
        Self {
            problem,
            settings,
            limits,
            std: problem.variance.map(f64::sqrt),
            data: Data::new(model),
            z0: DVector::zeros(nx),
            constraint: Constraint::new(model, problem.contacts),
            proj: Projection::new(
                nx,
                Projection::blocks_for(model, nc, settings.jacobian),
                settings,
            ),
            feas,
            feas_solver: GoldfarbIdnani::with_dims(gi, nu + nc, nc, m_feas),
            feas_solution: QpSolution::with_dims(nu + nc, nc, m_feas),
            hold: settings.holdability.then(|| {
                let hold = HoldSettings {
                    q_u: settings.q_u,
                    q_c: settings.q_c,
                };
                Holdability::new(model, problem.contacts, hold)
            }),
        }
    }

    /// Draws sample `index` into `self.z0`.
    fn draw(&mut self, seed: u64, index: usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index as u64);
        let mu = &self.problem.mean;
        for j in 0..mu.len() {
            let n: f64 = rng.sample(StandardNormal);
            self.z0[j] = mu[j] + self.std[j] * n;
        }
    }

    /// Projects `self.z0` into `self.proj.z` (eqs. 9-12). Returns the iteration count and
    /// whether it converged (`None` for an infeasible or failed eq. 11 QP).
    fn project(&mut self, counts: &mut SrsCounts) -> (usize, Option<bool>) {
        let s = self.settings;
        let lim = self.limits;
        let nx = self.z0.len();
        let z0 = &self.z0;
        let pr = &mut self.proj;
        match s.limit_target {
            LimitTarget::Box => {
                for j in 0..nx {
                    pr.z[j] = z0[j].clamp(lim.lo_s[j], lim.hi_s[j]);
                }
            }
            _ => pr.z.copy_from(z0),
        }
        let literal = s.limit_target == LimitTarget::Literal;
        if literal {
            for j in 0..nx {
                pr.literal[j] = (z0[j] - lim.hi[j]).min(s.alpha);
                pr.literal[nx + j] = (lim.lo[j] - z0[j]).min(s.alpha);
            }
        }
        pr.z_prev.copy_from(&pr.z);
        pr.dz_prev.fill(0.0);
        pr.residuals.clear();
        for k in 0..=s.max_iterations {
            self.constraint.eval(self.problem, s, &mut self.data, &pr.z);
            let r = self.constraint.he.norm();
            if r <= s.eps {
                return (k, Some(true));
            }
            let w = s.stall_window;
            if k == s.max_iterations || (w > 0 && k >= w && r > 0.1 * pr.residuals[k - w]) {
                return (k, Some(false));
            }
            pr.residuals.push(r);
            if literal {
                let z = &pr.z;
                for j in 0..nx {
                    pr.b_in[j] = pr.literal[j] - (z[j] - lim.hi[j]);
                    pr.b_in[nx + j] = pr.literal[nx + j] - (lim.lo[j] - z[j]);
                }
            } else {
                shrunk_box_rows(lim, &pr.z, &mut pr.b_in);
            }
            counts.projection_qps += 1;
            if !pr.solve(&self.constraint, s.step_regularisation, k > 0) {
                return (k, None);
            }
            let dz = &pr.dz;
            let gamma = if k == 0 || s.step_rule == StepRule::Unit {
                1.0
            } else {
                pr.sv.copy_from(&pr.z);
                pr.sv -= &pr.z_prev;
                pr.y.copy_from(dz);
                pr.y -= &pr.dz_prev;
                let yy = pr.y.norm_squared();
                let g = if yy > 0.0 {
                    pr.sv.dot(&pr.y).abs() / yy
                } else {
                    1.0
                };
                if g.is_finite() {
                    g.clamp(MIN_STEP, 1.0)
                } else {
                    1.0
                }
            };
            pr.z_prev.copy_from(&pr.z);
            pr.dz_prev.copy_from(dz);
            pr.z.axpy(gamma, dz, 1.0);
        }
        (s.max_iterations, Some(false))
    }

    /// Processes `self.z0`; on [`Outcome::Kept`] the state is `self.proj.z`.
    fn sample(&mut self, counts: &mut SrsCounts) -> (Outcome, usize) {
        let (iters, converged) = self.project(counts);
        let z = &self.proj.z;
        let outcome = match converged {
            None => Outcome::ProjectionInfeasible,
            Some(false) => Outcome::NoConvergence,
            Some(true) if self.limits.max_violation(z) > 0.0 => Outcome::InequalityViolated,
            Some(true) => self.feasibility(counts),
        };
        (outcome, iters)
    }

    /// Eq. 14 at the converged state `self.proj.z`: kept when its QP has a solution. A point
    /// inside the feasible set decides most kept states without the solver
    /// ([`Feasibility::interior_point_found`]); the rest go to the Goldfarb-Idnani solver.
    /// Either way the QP counts in `feasibility_qps`.
    fn feasibility(&mut self, counts: &mut SrsCounts) -> Outcome {
        let p = self.problem;
        let feas = &mut self.feas;
        // `self.data` holds the placements of the last `h_e` evaluation, at `self.proj.z`.
        if !feas.fill_placed(
            p.model,
            p.contacts,
            &mut self.data,
            self.limits,
            &self.proj.z,
            self.settings,
        ) {
            return Outcome::Numerical;
        }
        if feas.interior_point_found(self.proj.feas_tol) {
            counts.feasibility_qps += 1;
            return Outcome::Kept;
        }
        if feas.load().is_err() {
            return Outcome::Numerical;
        }
        counts.feasibility_qps += 1;
        match self
            .feas_solver
            .solve_into(&feas.qp, &mut self.feas_solution)
        {
            Ok(()) => match self.feas_solution.status {
                QpStatus::Optimal => Outcome::Kept,
                QpStatus::Infeasible => Outcome::Infeasible,
                _ => Outcome::Numerical,
            },
            Err(_) => Outcome::Numerical,
        }
    }

    fn chunk(&mut self, seed: u64, start: usize, end: usize, bins: &Bins) -> ChunkSummary {
        let nx = self.problem.mean.len();
        let mut sum = ChunkSummary {
            kept: Vec::new(),
            counts: SrsCounts::default(),
            iter_total: 0,
            iter_max: 0,
            before: vec![vec![0; bins.bins]; nx],
            after: vec![vec![0; bins.bins]; nx],
            below_before: vec![0; nx],
            above_before: vec![0; nx],
            below_after: vec![0; nx],
            above_after: vec![0; nx],
        };
        for index in start..end {
            self.draw(seed, index);
            for j in 0..nx {
                match bins.locate(j, self.z0[j]) {
                    Ok(b) => sum.before[j][b] += 1,
                    Err(true) => sum.below_before[j] += 1,
                    Err(false) => sum.above_before[j] += 1,
                }
            }
            let (outcome, iters) = self.sample(&mut sum.counts);
            sum.counts.samples += 1;
            sum.iter_total += iters as u64;
            sum.iter_max = sum.iter_max.max(iters);
            match outcome {
                Outcome::Kept => {
                    let z = self.proj.z.clone();
                    for j in 0..nx {
                        match bins.locate(j, z[j]) {
                            Ok(b) => sum.after[j][b] += 1,
                            Err(true) => sum.below_after[j] += 1,
                            Err(false) => sum.above_after[j] += 1,
                        }
                    }
                    let p = self.problem;
                    // `self.data` holds the placements of `z` (its last `h_e` evaluation) and
                    // `self.feas` its contact terms (its eq. 14 build).
                    let y = p.output.eval_placed(p.model, &mut self.data, &self.feas.q);
                    let holdable = self.hold.as_mut().map(|h| {
                        h.check_placed(p.model, p.contacts, &self.data, &self.feas.terms)
                            .holdable()
                    });
                    sum.counts.kept += 1;
                    sum.kept.push(KeptState {
                        index,
                        state: z,
                        output: y,
                        holdable,
                    });
                }
                Outcome::NoConvergence => sum.counts.no_convergence += 1,
                Outcome::ProjectionInfeasible => sum.counts.projection_infeasible += 1,
                Outcome::InequalityViolated => sum.counts.inequality_violated += 1,
                Outcome::Infeasible => sum.counts.infeasible += 1,
                Outcome::Numerical => sum.counts.numerical += 1,
            }
        }
        sum
    }
}

/// Lower clip of the Barzilai-Borwein step (see the module docs).
const MIN_STEP: f64 = 1e-3;

fn check_problem(p: &SrsProblem) -> Result<(), SrsError> {
    let m = p.model;
    let nx = m.nq() + m.nv();
    let bad = |s: String| Err(SrsError::Problem(s));
    if m.nq() != m.nv() {
        return bad(format!("nq = {} differs from nv = {}", m.nq(), m.nv()));
    }
    if p.contacts.is_empty() {
        return bad("no contacts".into());
    }
    if p.mean.len() != nx || p.variance.len() != nx {
        return bad(format!(
            "mean has {} and variance {} entries, expected nq + nv = {nx}",
            p.mean.len(),
            p.variance.len()
        ));
    }
    if p.mean.iter().any(|v| !v.is_finite()) {
        return bad("mean is not finite".into());
    }
    if p.variance.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return bad("variances must be finite and >= 0".into());
    }
    let axes_ok = match &p.output {
        OutputMap::FramePosition { frame, axes } => {
            *frame < m.frames.len() && axes.iter().all(|&a| a < 3)
        }
        OutputMap::Com { axes } => axes.iter().all(|&a| a < 3),
    };
    if !axes_ok || p.output.dim() == 0 {
        return bad("the output map names an unknown frame or axis, or has no axes".into());
    }
    Ok(())
}

/// Runs the SRS (see the module docs) on the current rayon pool.
pub fn run_srs(
    problem: &SrsProblem,
    settings: &SrsSettings,
    seed: u64,
) -> Result<SrsResult, SrsError> {
    settings.validate()?;
    check_problem(problem)?;
    let model = problem.model;
    let nx = model.nq() + model.nv();
    let limits = Limits::new(model, settings.alpha);
    let nbins = settings.histogram_bins;
    let (mut lo, mut width) = (vec![0.0; nx], vec![0.0; nx]);
    for j in 0..nx {
        let sd = problem.variance[j].sqrt();
        let (mut a, mut b) = (
            limits.lo[j].max(problem.mean[j] - 4.0 * sd),
            limits.hi[j].min(problem.mean[j] + 4.0 * sd),
        );
        if b.partial_cmp(&a) != Some(std::cmp::Ordering::Greater) {
            a = problem.mean[j] - 1.0;
            b = problem.mean[j] + 1.0;
        }
        lo[j] = a;
        width[j] = (b - a) / nbins as f64;
    }
    let bins = Bins {
        lo,
        width,
        bins: nbins,
    };
    let n = settings.samples;
    let chunk = settings.chunk_size;
    let n_chunks = n.div_ceil(chunk);
    let summaries: Vec<ChunkSummary> = (0..n_chunks)
        .into_par_iter()
        .map_init(
            || Worker::new(problem, settings, &limits),
            |w, c| w.chunk(seed, c * chunk, ((c + 1) * chunk).min(n), &bins),
        )
        .collect();

    let mut counts = SrsCounts::default();
    let mut iter_total = 0u64;
    let mut iter_max = 0usize;
    let mut hist: Vec<CoordinateHistogram> = (0..nx)
        .map(|j| {
            let nq = model.nq();
            let name = if j < nq {
                format!("q:{}", model.joints[j].name)
            } else {
                format!("qd:{}", model.joints[j - nq].name)
            };
            CoordinateHistogram {
                name,
                edges: (0..=nbins)
                    .map(|b| bins.lo[j] + bins.width[j] * b as f64)
                    .collect(),
                before: vec![0; nbins],
                after: vec![0; nbins],
                below_before: 0,
                above_before: 0,
                below_after: 0,
                above_after: 0,
            }
        })
        .collect();
    let (mut states, mut outputs, mut sample_indices) = (Vec::new(), Vec::new(), Vec::new());
    let mut holdable = Vec::new();
    for s in summaries {
        let c = s.counts;
        counts.samples += c.samples;
        counts.kept += c.kept;
        counts.no_convergence += c.no_convergence;
        counts.projection_infeasible += c.projection_infeasible;
        counts.inequality_violated += c.inequality_violated;
        counts.infeasible += c.infeasible;
        counts.numerical += c.numerical;
        counts.projection_qps += c.projection_qps;
        counts.feasibility_qps += c.feasibility_qps;
        iter_total += s.iter_total;
        iter_max = iter_max.max(s.iter_max);
        for (j, h) in hist.iter_mut().enumerate() {
            for b in 0..nbins {
                h.before[b] += s.before[j][b];
                h.after[b] += s.after[j][b];
            }
            h.below_before += s.below_before[j];
            h.above_before += s.above_before[j];
            h.below_after += s.below_after[j];
            h.above_after += s.above_after[j];
        }
        for k in s.kept {
            sample_indices.push(k.index);
            states.push(k.state);
            outputs.push(k.output);
            holdable.extend(k.holdable);
        }
    }
    let (mean, covariance) = chunked_mean_covariance(&states, nx, chunk);
    counts.holdable = holdable.iter().filter(|&&h| h).count();
    Ok(SrsResult {
        holdable,
        states,
        outputs,
        sample_indices,
        counts,
        iterations: IterationStats {
            total: iter_total,
            mean: if n > 0 {
                iter_total as f64 / n as f64
            } else {
                0.0
            },
            max: iter_max,
        },
        histograms: hist,
        mean,
        covariance,
    })
}

/// Mean and covariance (divided by `n - 1`) over fixed chunks combined in order: the result does
/// not depend on the thread count.
pub fn chunked_mean_covariance(
    points: &[DVector<f64>],
    dim: usize,
    chunk: usize,
) -> (DVector<f64>, DMatrix<f64>) {
    let n = points.len();
    if n == 0 {
        return (DVector::zeros(dim), DMatrix::zeros(dim, dim));
    }
    let sums: Vec<DVector<f64>> = points
        .par_chunks(chunk)
        .map(|c| c.iter().fold(DVector::zeros(dim), |acc, p| acc + p))
        .collect();
    let mean = sums.iter().fold(DVector::zeros(dim), |acc, s| acc + s) / n as f64;
    let outer: Vec<DMatrix<f64>> = points
        .par_chunks(chunk)
        .map(|c| {
            let mut m = DMatrix::zeros(dim, dim);
            for p in c {
                let d = p - &mean;
                m.ger(1.0, &d, &d, 1.0);
            }
            m
        })
        .collect();
    let cov = outer
        .iter()
        .fold(DMatrix::zeros(dim, dim), |acc, m| acc + m);
    let denom = if n > 1 { (n - 1) as f64 } else { 1.0 };
    (mean, cov / denom)
}
