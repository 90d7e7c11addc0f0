//! The direct transcription of eq. 36 for one segment, as an [`NlpProblem`].

// Index loops mirror the block layout of the transcription.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use robots::analytic::{
    cone_derivative, cone_derivative_contracted, contact_wrench, frame_wrench_derivative,
    frame_wrench_derivative_contracted, rnea_derivatives, rnea_derivatives_contracted,
    DerivativeData,
};
use robots::contact::{contact_dim, Contact};
use robots::dynamics::{
    crba, forward_kinematics, frame_jacobian, frame_jacobian_from_q, frame_placement,
    place_frame_chain, rnea, Data,
};
use robots::spatial::{log3, skew, Real};
use robots::Model;

use num_dual::HyperDual64;
use rayon::prelude::*;
use std::sync::Mutex;

use super::ad::{hessian_pairs, jacobian_columns, DualJ};
use super::obstacles::{smooth_obstacles, SmoothObstacle};
use super::{
    DynamicsDerivatives, EndCondition, GoalShape, Margins, OutputMap, TrajoptError, TrajoptSettings,
};
use crate::nlp::{NlpProblem, SparsityPattern};
use crate::waypoints::Obstacle;

/// Kinematic contact terms without the acceleration pass: `phi(q)`, `J_c(q)`, `W_c(q)`.
pub(crate) fn contact_kinematics<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    contacts: &[Contact],
    q: &DVector<T>,
) -> (DVector<T>, DMatrix<T>, DMatrix<T>) {
    forward_kinematics(model, data, q);
    placed_contact_kinematics(model, data, contacts)
}

/// [`contact_kinematics`] from `data` that holds the forward kinematics of `q`.
fn placed_contact_kinematics<T: Real>(
    model: &Model,
    data: &Data<T>,
    contacts: &[Contact],
) -> (DVector<T>, DMatrix<T>, DMatrix<T>) {
    let mut phi = DVector::zeros(contact_dim(contacts));
    let mut row = 0;
    for c in contacts {
        c.pose_error_into(model, data, &mut phi.rows_mut(row, c.dim()));
        row += c.dim();
    }
    let (jc, w) = placed_contact_jacobians(model, data, contacts);
    (phi, jc, w)
}

/// `J_c(q)` and `W_c(q)` from `data` that holds the forward kinematics of `q` (the part of
/// [`placed_contact_kinematics`] that the derivatives need; no pose error).
fn placed_contact_jacobians<T: Real>(
    model: &Model,
    data: &Data<T>,
    contacts: &[Contact],
) -> (DMatrix<T>, DMatrix<T>) {
    let nc = contact_dim(contacts);
    let nw: usize = contacts.iter().map(|c| c.cone.num_rows()).sum();
    let mut jc = DMatrix::zeros(nc, model.nv());
    let mut w = DMatrix::zeros(nw, nc);
    let mut frame_jac = DMatrix::zeros(6, model.nv());
    let (mut row, mut wrow) = (0, 0);
    for c in contacts {
        frame_jacobian(model, data, c.frame, &mut frame_jac);
        for (k, &r) in c.rows().iter().enumerate() {
            jc.row_mut(row + k).copy_from(&frame_jac.row(r));
        }
        let rot = frame_placement(model, data, c.frame).rotation;
        let wc = c.cone.world_matrix(&rot);
        w.view_mut((wrow, row), (wc.nrows(), wc.ncols()))
            .copy_from(&wc);
        row += c.dim();
        wrow += wc.nrows();
    }
    (jc, w)
}

/// `d (J_c^T F) / dq` (`nv x nv`, scaled by `scale`) added to `out`, and `d (W_c F) / dq`
/// (`n_w x nv`) into `cone`, for the contact wrenches `f` (stacked), at the kinematics of the
/// last [`rnea_derivatives`] in `dd`; `w` is `W_c(q)` (block diagonal over the contacts).
#[allow(clippy::too_many_arguments)]
fn wrench_derivatives<T: Real>(
    model: &Model,
    contacts: &[Contact],
    dd: &DerivativeData<T>,
    w: &DMatrix<T>,
    f: &[T],
    scale: T,
    out: &mut DMatrix<T>,
    cone: &mut DMatrix<T>,
) {
    let nv = model.nv();
    let (mut row, mut wrow) = (0, 0);
    let mut block = DMatrix::zeros(0, nv);
    for c in contacts {
        let fc = &f[row..row + c.dim()];
        let (force, moment) = contact_wrench(c, fc);
        frame_wrench_derivative(model, dd, c.frame, &force, &moment, scale, out);
        let rows = c.cone.num_rows();
        let wc = w.view((wrow, row), (rows, c.dim())).into_owned();
        block.resize_mut(rows, nv, T::zero());
        cone_derivative(model, dd, c, &wc, fc, &mut block);
        cone.view_mut((wrow, 0), (rows, nv)).copy_from(&block);
        row += c.dim();
        wrow += rows;
    }
}

/// [`wrench_derivatives`] contracted: `scale * lambda_d^T d (J_c^T F) / dq` added to `out` and
/// `lambda_w^T d (W_c F) / dq` added to `cone` (both length `nv`), after
/// [`rnea_derivatives_contracted`] with `lambda_d`.
#[allow(clippy::too_many_arguments)]
fn wrench_derivatives_contracted<T: Real>(
    model: &Model,
    contacts: &[Contact],
    dd: &DerivativeData<T>,
    w: &DMatrix<T>,
    f: &[T],
    lam_w: &[T],
    scale: T,
    out: &mut DVector<T>,
    cone: &mut DVector<T>,
) {
    let (mut row, mut wrow) = (0, 0);
    for c in contacts {
        let fc = &f[row..row + c.dim()];
        let (force, moment) = contact_wrench(c, fc);
        frame_wrench_derivative_contracted(model, dd, c.frame, &force, &moment, scale, out);
        let rows = c.cone.num_rows();
        let wc = w.view((wrow, row), (rows, c.dim()));
        cone_derivative_contracted(model, dd, c, &wc, fc, &lam_w[wrow..wrow + rows], cone);
        row += c.dim();
        wrow += rows;
    }
}

/// The output `f_y(q)`: selected world coordinates of a frame origin.
pub(crate) fn output_value<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    output: &OutputMap,
    q: &DVector<T>,
) -> DVector<T> {
    forward_kinematics(model, data, q);
    placed_output(model, data, output)
}

/// `f_y` from `data` that holds the forward kinematics of `q`.
fn placed_output<T: Real>(model: &Model, data: &Data<T>, output: &OutputMap) -> DVector<T> {
    let p = frame_placement(model, data, output.frame).translation;
    DVector::from_iterator(output.axes.len(), output.axes.iter().map(|&a| p[a]))
}

fn dot<T: Real>(lambda: &[f64], v: &DVector<T>) -> T {
    let mut s = T::zero();
    for (l, x) in lambda.iter().zip(v.iter()) {
        s += *x * T::from_f64(*l).unwrap();
    }
    s
}

/// The terminal rows are posed with `tol (1 - GOAL_BACKOFF)`, so that a solution within the
/// solver's constraint tolerance still meets `tol` when `verify` measures it (1 um for a 1 mm
/// goal).
const GOAL_BACKOFF: f64 = 1e-3;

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

/// One segment of eq. 36: from the fixed start `x_0` toward the output target `y^f`.
///
/// Decision variables: `x_k = [q_k; qd_k]` for `k = 0..=N`, `u_k` and `F_k` for `k < N`, and
/// `u_N`, `F_N` when the segment ends at rest (accelerations are eliminated: `qdd_k =
/// (qd_{k+1} - qd_k) / dt`). Constraints, per interval `k = 0..N-1`, in this order:
///
/// - position defect `q_{k+1} - q_k - dt qd_{k+1} = 0` (`nv` rows);
/// - dynamics defect, in impulse form,
///   `M(q_k) (qd_{k+1} - qd_k) + dt (b(q_k, qd_k) - S^T u_k - J_c(q_k)^T F_k) = 0` (`nv` rows,
///   evaluated as `dt (rnea(q_k, qd_k, (qd_{k+1} - qd_k) / dt) - S^T u_k - J_c^T F_k)`);
/// - the CWC `W_c(q_k) F_k <= 0` (eq. 6);
/// - the knot rows of knot `k + 1`: the contact pose `phi(q_{k+1}) = 0` (`n_c` rows;
///   `phi(q_0) = 0` is checked on the start) and one obstacle row `g_o(f_y(q_{k+1})) >= 0` per
///   obstacle (see `obstacles.rs`);
///
/// then the terminal rows: optionally `J_c(q_N) qd_N = 0` (`n_c` rows, free end only); with
/// the rest end the static equilibrium `S^T u_N + J_c(q_N)^T F_N - g(q_N) = 0` (`nv` rows) and
/// the CWC `W_c(q_N) F_N <= 0`; optionally the terminal output set `|f_y(q_N) - y^f| <= tol`
/// ([`Terminal`]: one row for a ball, `n_y` for a box).
///
/// With the rest end `qd_N = 0` is a pair of equal bounds, so the last position defect reads
/// `q_N = q_{N-1}`: the knot rows of `q_N` would repeat those of `q_{N-1}` (dependent
/// gradients, LICQ fails), so the last interval has none.
pub struct SegmentProblem<'a> {
    model: &'a Model,
    /// The contacts with the planning cones of [`TrajoptSettings::margins`].
    contacts: Vec<Contact>,
    /// The upper bounds of every cone row (`W_local f_min e_z`, [`Margins::cone_upper_bounds`]).
    cone_upper: Vec<f64>,
    margins: Margins,
    output: &'a OutputMap,
    obstacles: Vec<SmoothObstacle>,
    pub(crate) layout: Layout,
    dt: f64,
    x0: DVector<f64>,
    /// `y^f` of the output cost at every knot (one target, or a window's two: [`Self::windowed`]).
    targets: Vec<DVector<f64>>,
    qy: DVector<f64>,
    qc: DVector<f64>,
    qx: DVector<f64>,
    qv: DVector<f64>,
    /// `Q_r`, the wrench-rate weight, and whether it has a nonzero entry.
    qr: DVector<f64>,
    rate: bool,
    /// The last wrench of the previous segment of a staged plan (the join term of `Q_r`).
    previous_wrench: Option<DVector<f64>>,
    terminal_velocity: bool,
    /// The output sets `|f_y(q_k) - y| <= tol` (a ball or a box) and their knots `k`, whose rows
    /// follow the other terminal rows in this order: the terminal set at knot `N`, if any, and a
    /// window's hand-over set at its knot ([`Self::windowed`]). At most one per knot.
    output_sets: Vec<(usize, Terminal)>,
    /// Analytic dynamics derivatives (or dual numbers through the dynamics).
    analytic: bool,
    guess: Vec<f64>,
    pattern: SparsityPattern,
    hess_pattern: SparsityPattern,
    /// Local indices (in `[q_k, qd_k, u_k, F_k, qd_{k+1}]`) of the Hessian row blocks of an
    /// interval: `[q_k, qd_k, F_k, qd_{k+1}]` against `q_k`, and `qd_k` against itself.
    hess_rows: Vec<usize>,
    q_local: Vec<usize>,
    /// The number of Jacobian entries of an interval without and with knot rows, and the
    /// number of Hessian entries of an interval.
    jac_per_interval: usize,
    jac_per_knot: usize,
    hess_per_interval: usize,
    /// Scratch of the serial evaluations (the parallel ones have a [`Workspace`] per task).
    jac_buf: DMatrix<f64>,
    data: Data<f64>,
    jdata: Data<DualJ>,
    rows: RowScratch,
    /// Workspaces kept between evaluations (one per parallel task), so that the scratch is
    /// allocated once per problem, not once per task and call.
    pool: Mutex<Vec<Workspace>>,
}

/// Scratch of [`SegmentProblem::interval_rows_f64`]: `q`, `qd`, `qdd`, the generalised
/// force `S^T u + J_c^T F`, a `6 x nv` frame Jacobian, each contact's local cone matrix and the
/// buffers of its world matrix.
struct RowScratch {
    q: DVector<f64>,
    qd: DVector<f64>,
    qdd: DVector<f64>,
    jac: DMatrix<f64>,
    local: Vec<DMatrix<f64>>,
    to_local: Vec<DMatrix<f64>>,
    cone: Vec<DMatrix<f64>>,
    tau: DVector<f64>,
}

impl RowScratch {
    fn new(model: &Model, contacts: &[Contact]) -> Self {
        let nv = model.nv();
        let local: Vec<DMatrix<f64>> = contacts.iter().map(|c| c.cone.local_matrix()).collect();
        Self {
            q: DVector::zeros(nv),
            qd: DVector::zeros(nv),
            qdd: DVector::zeros(nv),
            jac: DMatrix::zeros(6, nv),
            to_local: contacts
                .iter()
                .map(|c| DMatrix::zeros(c.dim(), c.dim()))
                .collect(),
            cone: local
                .iter()
                .map(|m| DMatrix::zeros(m.nrows(), m.ncols()))
                .collect(),
            local,
            tau: DVector::zeros(nv),
        }
    }
}

/// The knots handed to one parallel task at least.
const MIN_KNOTS_PER_TASK: usize = 8;

/// Scratch of one task's derivative evaluations.
struct Workspace {
    data: Data<f64>,
    jdata: Data<DualJ>,
    hdata: Data<HyperDual64>,
    /// The analytic derivatives, in `f64` (Jacobian) and on dual numbers (Hessian).
    derivatives: DerivativeData<f64>,
    dual_derivatives: DerivativeData<DualJ>,
    buf: [DMatrix<f64>; 4],
}

impl Workspace {
    fn new(model: &Model) -> Self {
        Self {
            data: Data::new(model),
            jdata: Data::new(model),
            hdata: Data::new(model),
            derivatives: DerivativeData::new(model),
            dual_derivatives: DerivativeData::new(model),
            buf: std::array::from_fn(|_| DMatrix::zeros(0, 0)),
        }
    }
}

/// A [`Workspace`] taken from a problem's pool, given back when dropped. The workspaces are
/// scratch only (every evaluation overwrites what it reads), so which task gets which one
/// does not change any result.
struct Pooled<'p> {
    ws: Option<Workspace>,
    pool: &'p Mutex<Vec<Workspace>>,
}

impl<'p> Pooled<'p> {
    fn take(pool: &'p Mutex<Vec<Workspace>>, model: &Model) -> Self {
        let ws = pool
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .unwrap_or_else(|| Workspace::new(model));
        Self { ws: Some(ws), pool }
    }

    fn get(&mut self) -> &mut Workspace {
        self.ws.as_mut().expect("taken until dropped")
    }
}

impl Drop for Pooled<'_> {
    fn drop(&mut self) {
        if let Some(ws) = self.ws.take() {
            self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(ws);
        }
    }
}

impl<'a> SegmentProblem<'a> {
    /// Fills the first entries of `values`, `len(k)` for interval `k`, with `fill(ws, k,
    /// entries)` in parallel (at least [`MIN_KNOTS_PER_TASK`] intervals and one workspace per
    /// task); returns the entries after them (the last knot's).
    fn per_interval<'v>(
        &self,
        values: &'v mut [f64],
        len: impl Fn(usize) -> usize,
        fill: impl Fn(&mut Workspace, usize, &mut [f64]) + Sync + Send,
    ) -> &'v mut [f64] {
        let mut chunks = Vec::with_capacity(self.layout.n);
        let mut rest = values;
        for k in 0..self.layout.n {
            let (a, b) = std::mem::take(&mut rest).split_at_mut(len(k));
            chunks.push(a);
            rest = b;
        }
        let model = self.model;
        chunks
            .into_par_iter()
            .enumerate()
            .with_min_len(MIN_KNOTS_PER_TASK)
            .for_each_init(
                || Pooled::take(&self.pool, model),
                |ws, (k, out)| fill(ws.get(), k, out),
            );
        rest
    }

    /// The Jacobian entries of interval `k`.
    fn jac_len(&self, k: usize) -> usize {
        self.jac_per_interval
            + if self.layout.has_knot_rows(k) {
                self.jac_per_knot
            } else {
                0
            }
    }

    /// Builds the transcription. `x0 = [q_0; qd_0]`, `target = y^f`; `guess` is a full decision
    /// vector (see [`super::initial_guess`]), `obstacles` the rows of `obstacles.rs`. Dimensions
    /// are checked by the caller ([`super::solve_segment`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_rows(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        obstacles: Vec<SmoothObstacle>,
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Self {
        let nv = model.nv();
        let nc = contact_dim(contacts);
        let nw = contacts.iter().map(|c| c.cone.num_rows()).sum();
        let margins = settings.margins.clone();
        let contacts = margins.planning_contacts(contacts);
        let qr = settings.q_wrench_rate.diagonal(nc);
        let layout = Layout {
            n: settings.knots,
            nv,
            nu: model.nu(),
            nc,
            nw,
            ny: output.axes.len(),
            no: obstacles.len(),
            rest: settings.end == EndCondition::Rest,
        };
        let mut p = Self {
            model,
            cone_upper: margins.cone_upper_bounds(&contacts),
            rows: RowScratch::new(model, &contacts),
            contacts,
            margins,
            output,
            obstacles,
            layout,
            dt: settings.dt,
            x0: x0.clone(),
            targets: vec![target.clone(); settings.knots + 1],
            qy: settings.q_y.diagonal(layout.ny),
            qc: settings.q_c.diagonal(nc),
            qx: settings.q_x.diagonal(2 * nv),
            qv: settings.q_v.diagonal(nv),
            rate: qr.iter().any(|&w| w != 0.0),
            qr,
            previous_wrench: None,
            terminal_velocity: settings.contact.terminal_velocity && !layout.rest,
            output_sets: settings
                .terminal_tolerance
                .map(|tolerance| {
                    let terminal = Terminal {
                        shape: settings.goal_shape,
                        tolerance,
                        target: target.clone(),
                    };
                    (settings.knots, terminal)
                })
                .into_iter()
                .collect(),
            analytic: settings.dynamics_derivatives == DynamicsDerivatives::Analytic,
            guess,
            pattern: SparsityPattern::new(),
            hess_pattern: SparsityPattern::new(),
            hess_rows: (0..2 * nv)
                .chain(2 * nv + layout.nu..layout.stride() + nv)
                .collect(),
            q_local: (0..nv).collect(),
            jac_per_interval: 0,
            jac_per_knot: layout.knot_rows() * nv,
            hess_per_interval: 0,
            jac_buf: DMatrix::zeros(0, 0),
            data: Data::new(model),
            jdata: Data::new(model),
            pool: Mutex::new(Vec::new()),
        };
        p.build_patterns();
        p
    }

    /// The Jacobian and Hessian patterns and the entry counts per interval.
    fn build_patterns(&mut self) {
        let layout = self.layout;
        self.pattern = self.build_pattern();
        self.hess_pattern = self.build_hessian_pattern();
        let (j_last, h_last) = self.last_knot_entries();
        let knot_entries =
            (0..layout.n).filter(|&k| layout.has_knot_rows(k)).count() * self.jac_per_knot;
        self.jac_per_interval = (self.pattern.nnz() - j_last - knot_entries) / layout.n;
        let pairs = (0..layout.n).filter(|&k| self.wrench_pair(k)).count() * layout.nc;
        self.hess_per_interval = (self.hess_pattern.nnz() - h_last - pairs) / layout.n;
    }

    /// A receding-horizon window of a staged plan with moving hand-overs (see
    /// [`super::Handover::Moving`]): the knots `0..=m` aim at `waypoint` (the output cost's
    /// target) and knot `m` must lie in its set, `|f_y(q_m) - waypoint| <= tolerance` (rows after
    /// the terminal rows); the knots after `m` keep the problem's own target, the next waypoint.
    pub(crate) fn windowed(
        mut self,
        m: usize,
        waypoint: &DVector<f64>,
        shape: GoalShape,
        tolerance: f64,
    ) -> Self {
        for t in &mut self.targets[..=m] {
            t.clone_from(waypoint);
        }
        let set = Terminal {
            shape,
            tolerance,
            target: waypoint.clone(),
        };
        self.output_sets.push((m, set));
        self.build_patterns();
        self
    }

    /// The output sets with the first row of each (see [`SegmentProblem::output_sets`]).
    fn output_set_rows(&self) -> impl Iterator<Item = (usize, &(usize, Terminal))> {
        let ny = self.layout.ny;
        let total: usize = self.output_sets.iter().map(|(_, t)| t.rows(ny)).sum();
        let mut r = self.num_rows() - total;
        self.output_sets.iter().map(move |set| {
            let first = r;
            r += set.1.rows(ny);
            (first, set)
        })
    }

    /// The output set at knot `k` and its multipliers, if any.
    fn output_set_multipliers<'l>(
        &'l self,
        lambda: &'l [f64],
        k: usize,
    ) -> Option<(&'l Terminal, &'l [f64])> {
        let ny = self.layout.ny;
        self.output_set_rows()
            .find(|(_, (m, _))| *m == k)
            .map(|(r, (_, t))| (t, &lambda[r..r + t.rows(ny)]))
    }

    /// The same problem with the join term `(F_0 - F_prev)^T Q_r (F_0 - F_prev)` to the last
    /// wrench of the previous segment (a staged plan's hand-over).
    pub fn after_wrench(mut self, previous: Option<&DVector<f64>>) -> Self {
        self.previous_wrench = previous.cloned();
        self
    }

    /// Whether the wrench-rate term pairs `F_k` with `F_{k+1}` (the pair's Hessian entries
    /// belong to interval `k`).
    fn wrench_pair(&self, k: usize) -> bool {
        self.rate && (k + 1 < self.layout.n || self.layout.rest)
    }

    /// The number of wrench-rate terms that hold `F_k` (its pairs and the join).
    fn rate_terms(&self, k: usize) -> f64 {
        if !self.rate {
            return 0.0;
        }
        let before = k > 0 || self.previous_wrench.is_some();
        let after = k < self.layout.n && self.wrench_pair(k);
        f64::from(u8::from(before) + u8::from(after))
    }

    /// The wrench-rate cost `sum_k (F_{k+1} - F_k)^T Q_r (F_{k+1} - F_k)` over the segment's
    /// consecutive wrenches, plus the join term, and its gradient (added into `grad`).
    fn wrench_rate_cost(&self, x: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        if !self.rate {
            return 0.0;
        }
        let l = self.layout;
        let last = if l.rest { l.n } else { l.n - 1 };
        let mut total = 0.0;
        let mut term = |a: Option<usize>, b: usize, grad: &mut Option<&mut [f64]>| {
            for i in 0..l.nc {
                let fa = match (a, &self.previous_wrench) {
                    (Some(a), _) => x[l.f(a) + i],
                    (None, Some(p)) => p[i],
                    (None, None) => return,
                };
                let d = x[l.f(b) + i] - fa;
                total += self.qr[i] * d * d;
                if let Some(g) = grad.as_deref_mut() {
                    g[l.f(b) + i] += 2.0 * self.qr[i] * d;
                    if let Some(a) = a {
                        g[l.f(a) + i] -= 2.0 * self.qr[i] * d;
                    }
                }
            }
        };
        term(None, 0, &mut grad);
        for k in 0..last {
            term(Some(k), k + 1, &mut grad);
        }
        total
    }

    /// The transcription with the rows of `obstacles` under `settings.obstacles`; `Err` for an
    /// obstacle whose dimension is not the output's.
    #[allow(clippy::too_many_arguments)]
    pub fn with_obstacles(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        obstacles: &[Obstacle],
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Result<Self, TrajoptError> {
        let rows = smooth_obstacles(obstacles, &settings.obstacles, output.axes.len())
            .map_err(TrajoptError::Settings)?;
        Ok(Self::from_rows(
            model, contacts, output, rows, x0, target, settings, guess,
        ))
    }

    /// The transcription without obstacles.
    pub fn new(
        model: &'a Model,
        contacts: &[Contact],
        output: &'a OutputMap,
        x0: &DVector<f64>,
        target: &DVector<f64>,
        settings: &TrajoptSettings,
        guess: Vec<f64>,
    ) -> Self {
        Self::from_rows(
            model,
            contacts,
            output,
            Vec::new(),
            x0,
            target,
            settings,
            guess,
        )
    }

    fn num_rows(&self) -> usize {
        let l = &self.layout;
        let mut m = l.tail();
        if self.terminal_velocity {
            m += l.nc;
        }
        if l.rest {
            m += l.nv + l.nw;
        }
        for (_, t) in &self.output_sets {
            m += t.rows(l.ny);
        }
        m
    }

    /// The pattern, in the order in which [`Self::jacobian_values`] writes the entries.
    fn build_pattern(&self) -> SparsityPattern {
        let l = self.layout;
        let (nv, nc, nw) = (l.nv, l.nc, l.nw);
        let mut p = SparsityPattern::new();
        for k in 0..l.n {
            let r0 = k * l.rows_per_step();
            // Position defects: -q_k + q_{k+1} - dt qd_{k+1}.
            for i in 0..nv {
                p.push(r0 + i, l.q(k) + i);
                p.push(r0 + i, l.q(k + 1) + i);
                p.push(r0 + i, l.qd(k + 1) + i);
            }
            // Dynamics defects and cone rows over [q_k, qd_k, u_k, F_k, qd_{k+1}].
            let cols = self.dyn_cols(k);
            for i in 0..nv {
                for &c in &cols {
                    p.push(r0 + nv + i, c);
                }
            }
            for i in 0..nw {
                for j in 0..nv {
                    p.push(r0 + 2 * nv + i, l.q(k) + j);
                }
                for j in 0..nc {
                    p.push(r0 + 2 * nv + i, l.f(k) + j);
                }
            }
            // phi(q_{k+1}) and the obstacle rows.
            if l.has_knot_rows(k) {
                for i in 0..l.knot_rows() {
                    for j in 0..nv {
                        p.push(r0 + l.interval_rows() + i, l.q(k + 1) + j);
                    }
                }
            }
        }
        let mut r = l.tail();
        if self.terminal_velocity {
            for i in 0..nc {
                for j in 0..2 * nv {
                    p.push(r + i, l.q(l.n) + j);
                }
            }
            r += nc;
        }
        if l.rest {
            // Static equilibrium over [q_N, u_N, F_N], then the cone over [q_N, F_N].
            for i in 0..nv {
                for j in 0..nv + l.nu + nc {
                    p.push(r + i, l.q(l.n) + if j < nv { j } else { nv + j });
                }
            }
            for i in 0..nw {
                for j in 0..nv {
                    p.push(r + nv + i, l.q(l.n) + j);
                }
                for j in 0..nc {
                    p.push(r + nv + i, l.f(l.n) + j);
                }
            }
            r += nv + nw;
        }
        for (m, t) in &self.output_sets {
            for i in 0..t.rows(l.ny) {
                for j in 0..nv {
                    p.push(r + i, l.q(*m) + j);
                }
            }
            r += t.rows(l.ny);
        }
        p
    }

    /// The Hessian pattern, in the order in which [`Self::hessian_values`] writes the entries:
    /// per interval `k` the block `[q_k, qd_k, F_k, qd_{k+1}] x q_k` (lower triangle in
    /// `q_k x q_k`), the block `qd_k x qd_k` (lower triangle), the constant diagonals of the
    /// `Q_x` and `Q_c` terms; then the block `[q_N, qd_N] x q_N` of the last knot, the `Q_v`
    /// diagonal and, with the rest end, the block `F_N x q_N` and the `Q_c` diagonal of `F_N`.
    /// `u` enters linearly, and `F_k`, `qd_{k+1}` only through products with functions of
    /// `q_k`, so every other block is zero.
    fn build_hessian_pattern(&self) -> SparsityPattern {
        let l = self.layout;
        let nv = l.nv;
        let mut p = SparsityPattern::new();
        for k in 0..l.n {
            let cols = self.dyn_cols(k);
            for (i, &r) in self.hess_rows.iter().enumerate() {
                for j in 0..nv.min(i + 1) {
                    p.push(cols[r], cols[j]);
                }
            }
            for i in 0..nv {
                for j in 0..=i {
                    p.push(l.qd(k) + i, l.qd(k) + j);
                }
            }
            for i in 0..2 * nv {
                p.push(l.q(k) + i, l.q(k) + i);
            }
            for i in 0..l.nc {
                p.push(l.f(k) + i, l.f(k) + i);
            }
            if self.wrench_pair(k) {
                for i in 0..l.nc {
                    p.push(l.f(k + 1) + i, l.f(k) + i);
                }
            }
        }
        for i in 0..2 * nv {
            for j in 0..nv.min(i + 1) {
                p.push(l.q(l.n) + i, l.q(l.n) + j);
            }
        }
        for i in 0..nv {
            p.push(l.qd(l.n) + i, l.qd(l.n) + i);
        }
        if l.rest {
            for i in 0..l.nc {
                for j in 0..nv {
                    p.push(l.f(l.n) + i, l.q(l.n) + j);
                }
            }
            for i in 0..l.nc {
                p.push(l.f(l.n) + i, l.f(l.n) + i);
            }
        }
        p
    }

    /// The number of Jacobian and Hessian entries after the intervals' (the terminal rows, the
    /// last knot's Hessian block).
    fn last_knot_entries(&self) -> (usize, usize) {
        let l = self.layout;
        let mut jac = 0;
        let mut hess = (0..2 * l.nv).map(|i| l.nv.min(i + 1)).sum::<usize>() + l.nv;
        if self.terminal_velocity {
            jac += l.nc * 2 * l.nv;
        }
        if l.rest {
            jac += l.nv * (l.nv + l.nu + l.nc) + l.nw * (l.nv + l.nc);
            hess += l.nc * l.nv + l.nc;
        }
        for (_, t) in &self.output_sets {
            jac += t.rows(l.ny) * l.nv;
        }
        (jac, hess)
    }
    /// The columns of the dynamics rows of interval `k`: `q_k, qd_k, u_k, F_k, qd_{k+1}`.
    fn dyn_cols(&self, k: usize) -> Vec<usize> {
        let l = self.layout;
        let mut cols: Vec<usize> = (l.q(k)..l.q(k) + l.stride()).collect();
        cols.extend(l.qd(k + 1)..l.qd(k + 1) + l.nv);
        cols
    }

    /// Dynamics defect and cone rows of one interval, on any scalar, and `phi(q_k)`.
    /// `z = [q_k, qd_k, u_k, F_k, qd_{k+1}]`. The defect is evaluated as
    /// `dt (rnea(q_k, qd_k, (qd_{k+1} - qd_k) / dt) - S^T u_k - J_c^T F_k)`, which equals
    /// `M(q_k) (qd_{k+1} - qd_k) + dt (b - S^T u_k - J_c^T F_k)` (one recursive pass instead of
    /// `M` and `b`).
    fn interval_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        l: &Layout,
        dt: f64,
        z: &DVector<T>,
    ) -> (DVector<T>, DVector<T>) {
        let nv = l.nv;
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let u = z.rows(2 * nv, l.nu).into_owned();
        let f = z.rows(2 * nv + l.nu, l.nc).into_owned();
        let qd1 = z.rows(l.stride(), nv).into_owned();
        let dtt = T::from_f64(dt).unwrap();
        let qdd = (qd1 - &qd) / dtt;
        let id = rnea(model, data, &q, &qd, &qdd).clone();
        // rnea left the kinematics of q in data.
        let (phi, jc, w) = placed_contact_kinematics(model, data, contacts);
        let tau = robots::discrete::actuation(model, &u) + jc.transpose() * &f;
        let defect = (id - tau) * dtt;
        let cone = w * f;
        let mut out = DVector::zeros(nv + l.nw);
        out.rows_mut(0, nv).copy_from(&defect);
        out.rows_mut(nv, l.nw).copy_from(&cone);
        (out, phi)
    }

    /// [`Self::interval_rows`] in `f64` into `out` (dynamics defects, then cone rows), on the
    /// scratch of `self` (no allocation); leaves the kinematics of `q_k` in `self.data`.
    fn interval_rows_f64(&mut self, x: &[f64], k: usize, out: &mut [f64]) {
        let l = self.layout;
        let (nv, nc, dt) = (l.nv, l.nc, self.dt);
        let (model, contacts) = (self.model, &self.contacts[..]);
        let RowScratch {
            q,
            qd,
            qdd,
            jac,
            local,
            to_local,
            cone,
            tau,
        } = &mut self.rows;
        q.copy_from_slice(&x[l.q(k)..l.q(k) + nv]);
        qd.copy_from_slice(&x[l.qd(k)..l.qd(k) + nv]);
        for i in 0..nv {
            qdd[i] = (x[l.qd(k + 1) + i] - qd[i]) / dt;
        }
        let data = &mut self.data;
        rnea(model, data, q, qd, qdd);
        tau.fill(0.0);
        for (a, &j) in model.actuated.iter().enumerate() {
            tau[j] = x[l.u(k) + a];
        }
        let f = &x[l.f(k)..l.f(k) + nc];
        let (mut row, mut wrow) = (0, 0);
        for (((c, local), to_local), cone) in contacts
            .iter()
            .zip(local.iter())
            .zip(to_local.iter_mut())
            .zip(cone.iter_mut())
        {
            frame_jacobian(model, data, c.frame, jac);
            let rows = c.rows();
            for i in 0..nv {
                for (m, &r) in rows.iter().enumerate() {
                    tau[i] += jac[(r, i)] * f[row + m];
                }
            }
            let rot = frame_placement(model, data, c.frame).rotation;
            c.cone
                .world_matrix_into(local, &rot, to_local, &mut cone.as_view_mut());
            for r in 0..local.nrows() {
                let mut v = 0.0;
                for m in 0..c.dim() {
                    v += cone[(r, m)] * f[row + m];
                }
                out[nv + wrow + r] = v;
            }
            row += c.dim();
            wrow += local.nrows();
        }
        for i in 0..nv {
            out[i] = (data.tau[i] - tau[i]) * dt;
        }
    }

    /// The knot rows `[phi(q); g_o(f_y(q))]` into `out`, at the kinematics in `self.data`.
    fn placed_knot_rows(&mut self, out: &mut [f64]) {
        let (model, data) = (self.model, &self.data);
        let mut row = 0;
        for c in &self.contacts {
            let mut view =
                nalgebra::DVectorViewMut::from_slice(&mut out[row..row + c.dim()], c.dim());
            c.pose_error_into(model, data, &mut view);
            row += c.dim();
        }
        let y = placed_output(model, data, self.output);
        for (i, o) in self.obstacles.iter().enumerate() {
            out[row + i] = o.value(&y);
        }
    }

    /// The gradient of `lambda_d^T (dynamics rows) + lambda_w^T (cone rows)` with respect to
    /// `[F_k, qd_{k+1}]`, a function of `q_k` alone: `[W_c(q)^T lambda_w - dt J_c(q) lambda_d;
    /// M(q) lambda_d]`, with `M lambda_d = rnea(q, 0, lambda_d) - rnea(q, 0, 0)`. Its
    /// `q`-Jacobian is the bilinear Hessian block.
    fn bilinear_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        dt: f64,
        lam_d: &[f64],
        lam_w: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (ld, lw) = (lift(lam_d), lift(lam_w));
        let gf = w.transpose() * lw - jc * &ld * T::from_f64(dt).unwrap();
        let zero = DVector::zeros(q.len());
        let g = rnea(model, data, q, &zero, &zero).clone();
        let gv = rnea(model, data, q, &zero, &ld) - g;
        let mut out = DVector::zeros(gf.len() + gv.len());
        out.rows_mut(0, gf.len()).copy_from(&gf);
        out.rows_mut(gf.len(), gv.len()).copy_from(&gv);
        out
    }

    /// `dt lambda_d^T rnea(q, qd, (qd1 - qd) / dt)`.
    fn inertial<T: Real>(
        model: &Model,
        data: &mut Data<T>,
        dt: f64,
        lam_d: &[f64],
        q: &DVector<T>,
        qd: &DVector<T>,
        qd1: &DVector<T>,
    ) -> T {
        let dtt = T::from_f64(dt).unwrap();
        let qdd = (qd1 - qd) / dtt;
        dot(lam_d, rnea(model, data, q, qd, &qdd)) * dtt
    }

    /// The `qd_k x qd_k` block of `h(qd_k) = dt lambda_d^T rnea(q_k, qd_k, (qd_{k+1} - qd_k) /
    /// dt)`: inverse dynamics is affine in the acceleration and quadratic in the velocity, so
    /// the block is `dt` times the closed-form velocity Hessian of `lambda_d^T rnea`
    /// ([`robots::analytic::velocity_hessian`]), which depends on `q_k` alone.
    fn velocity_hessian(
        model: &Model,
        data: &mut Data<f64>,
        dt: f64,
        lam_d: &[f64],
        q: &DVector<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let scaled: Vec<f64> = lam_d.iter().map(|l| l * dt).collect();
        out.resize_mut(q.len(), q.len(), 0.0);
        robots::analytic::velocity_hessian(model, data, q, &scaled, out);
    }

    /// The reference (autodiff path) for [`Self::velocity_hessian`]: the `qd_k x qd_k` block of `h(qd_k) = dt lambda_d^T rnea(q_k, qd_k, (qd_{k+1} - qd_k) /
    /// dt)`. Inverse dynamics of a tree of one-degree-of-freedom joints is a quadratic polynomial
    /// in the velocity and affine in the acceleration, so `h` is quadratic in `qd_k` and its
    /// second differences are exact: `h(v + e_i + e_j) - h(v + e_i) - h(v + e_j) + h(v) = H_ij`
    /// (`i = j` included), `1 + nv + nv (nv + 1) / 2` evaluations in `f64`.
    fn velocity_hessian_differences(
        model: &Model,
        data: &mut Data<f64>,
        l: &Layout,
        dt: f64,
        lam_d: &[f64],
        z: &DVector<f64>,
        out: &mut DMatrix<f64>,
    ) {
        let nv = l.nv;
        let q = z.rows(0, nv).into_owned();
        let qd1 = z.rows(l.stride(), nv).into_owned();
        let mut h = |v: &DVector<f64>| -> f64 {
            let qdd = (&qd1 - v) / dt;
            dot(lam_d, rnea(model, data, &q, v, &qdd)) * dt
        };
        let mut v = z.rows(nv, nv).into_owned();
        let h0 = h(&v);
        let hi: Vec<f64> = (0..nv)
            .map(|i| {
                v[i] += 1.0;
                let r = h(&v);
                v[i] -= 1.0;
                r
            })
            .collect();
        out.resize_mut(nv, nv, 0.0);
        for i in 0..nv {
            for j in 0..=i {
                v[i] += 1.0;
                v[j] += 1.0;
                let hij = h(&v);
                v[i] -= 1.0;
                v[j] -= 1.0;
                out[(i, j)] = hij - hi[i] - hi[j] + h0;
                out[(j, i)] = out[(i, j)];
            }
        }
    }

    /// `sum_i Q_y,i (y^f_i - y_i)^2`.
    /// `sigma e_y^T Q_y e_y` and, at a window's hand-over knot, `lambda_h^T h(y)` of its
    /// waypoint rows `h`.
    fn output_terms<T: Real>(
        target: &DVector<f64>,
        qy: &DVector<f64>,
        sigma: f64,
        handover: Option<(&Terminal, &[f64])>,
        y: &DVector<T>,
    ) -> T {
        let rows = handover.map_or(T::zero(), |(t, lam)| dot(lam, &t.values(y)));
        Self::output_cost(target, qy, y) * T::from_f64(sigma).unwrap() + rows
    }

    fn output_cost<T: Real>(target: &DVector<f64>, qy: &DVector<f64>, y: &DVector<T>) -> T {
        let mut s = T::zero();
        for i in 0..y.len() {
            let e = T::from_f64(target[i]).unwrap() - y[i];
            s += e * e * T::from_f64(qy[i]).unwrap();
        }
        s
    }

    /// `[q_k, qd_k, u_k, F_k, qd_{k+1}]` from the decision vector.
    fn dyn_local(l: &Layout, x: &[f64], k: usize) -> DVector<f64> {
        let (a, b) = (l.q(k), l.qd(k + 1));
        DVector::from_iterator(
            l.stride() + l.nv,
            x[a..a + l.stride()].iter().chain(&x[b..b + l.nv]).copied(),
        )
    }

    fn q_at(&self, x: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&x[self.layout.q(k)..self.layout.q(k) + self.layout.nv])
    }

    /// The knot rows of a knot: `[phi(q); g_o(f_y(q))]`.
    fn knot_values<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &mut Data<T>,
        q: &DVector<T>,
    ) -> DVector<T> {
        forward_kinematics(model, data, q);
        let nc = contact_dim(contacts);
        let mut out = DVector::zeros(nc + obstacles.len());
        let mut row = 0;
        for c in contacts {
            c.pose_error_into(model, data, &mut out.rows_mut(row, c.dim()));
            row += c.dim();
        }
        let y = placed_output(model, data, output);
        for (i, o) in obstacles.iter().enumerate() {
            out[nc + i] = o.value(&y);
        }
        out
    }

    /// `lambda_phi^T phi(q) + lambda_o^T g_o(f_y(q))`: the knot rows' part of the Lagrangian,
    /// after the forward kinematics of `q` (in `data`); `lambda` holds the knot rows'
    /// multipliers (empty for the start knot, which has none).
    fn knot_lagrangian<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &Data<T>,
        lambda: &[f64],
        phi: &DVector<T>,
    ) -> T {
        if lambda.is_empty() {
            return T::zero();
        }
        let nc = contact_dim(contacts);
        let y = placed_output(model, data, output);
        let mut s = dot(&lambda[..nc], phi);
        for (i, o) in obstacles.iter().enumerate() {
            s += o.value(&y) * T::from_f64(lambda[nc + i]).unwrap();
        }
        s
    }

    /// The `q`-Jacobian of the knot rows `[phi(q); g_o(f_y(q))]` (`(n_c + n_o) x nv`, into
    /// `rows`), after the forward kinematics of `q` (in `data`), analytically: the frame
    /// Jacobian's rows for the positions, the rotation error's derivative `d atan2(E_02, E_00)`
    /// (planar) or `J_l^-1(rho)` for `rho = log3(E)`, `E = R R_0^T`, `dE = [w] E` (6-D), and
    /// `grad g_o(y)^T J_y` for the obstacle rows (`J_y` the output frame's position rows).
    /// `jac` is a `6 x nv` scratch.
    fn knot_jacobian<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &Data<T>,
        jac: &mut DMatrix<T>,
        rows: &mut DMatrix<T>,
    ) {
        let nv = model.nv();
        let c = |x: f64| T::from_f64(x).unwrap();
        let nc = contact_dim(contacts);
        rows.resize_mut(nc + obstacles.len(), nv, T::zero());
        jac.resize_mut(6, nv, T::zero());
        let mut row = 0;
        for contact in contacts {
            frame_jacobian(model, data, contact.frame, jac);
            let r = frame_placement(model, data, contact.frame).rotation;
            let e = r * contact.target.rotation.map(c).transpose();
            if contact.dim() == 3 {
                // phi = (x, z, atan2(E_02, E_00)).
                let (a, b) = (e[(0, 2)], e[(0, 0)]);
                let den = a * a + b * b;
                for j in 0..nv {
                    let (wy, wz) = (jac[(4, j)], jac[(5, j)]);
                    let da = wy * e[(2, 2)] - wz * e[(1, 2)];
                    let db = wy * e[(2, 0)] - wz * e[(1, 0)];
                    rows[(row, j)] = jac[(0, j)];
                    rows[(row + 1, j)] = jac[(2, j)];
                    rows[(row + 2, j)] = (b * da - a * db) / den;
                }
            } else {
                // phi = (p - p_0, log3(E)); d log3 = J_l^-1(rho) w.
                let rho = log3(&e);
                let theta = rho.norm();
                let jl_inv = if theta < c(1e-6) {
                    // The derivative of log3's first-order branch, (tr(E) I - E^T) / 2.
                    (nalgebra::Matrix3::identity() * e.trace() - e.transpose()) * c(0.5)
                } else {
                    let k = skew(&rho);
                    let beta = T::one() / (theta * theta)
                        - (T::one() + theta.cos()) / (c(2.0) * theta * theta.sin());
                    nalgebra::Matrix3::identity() - k * c(0.5) + k * k * beta
                };
                for j in 0..nv {
                    for i in 0..3 {
                        rows[(row + i, j)] = jac[(i, j)];
                        let mut s = T::zero();
                        for m in 0..3 {
                            s += jl_inv[(i, m)] * jac[(3 + m, j)];
                        }
                        rows[(row + 3 + i, j)] = s;
                    }
                }
            }
            row += contact.dim();
        }
        if !obstacles.is_empty() {
            let y = placed_output(model, data, output);
            frame_jacobian(model, data, output.frame, jac);
            for (o, obstacle) in obstacles.iter().enumerate() {
                let g = obstacle.gradient(&y);
                for j in 0..nv {
                    let mut s = T::zero();
                    for (i, &axis) in output.axes.iter().enumerate() {
                        s += jac[(axis, j)] * g[i];
                    }
                    rows[(nc + o, j)] = s;
                }
            }
        }
    }

    /// The `q`-gradient of [`Self::knot_lagrangian`], `sigma` times the output cost and
    /// `lambda_t^T t(f_y(q))` (the terminal rows `t`, [`Terminal`]; none elsewhere), at `q`
    /// (runs the kinematics): `[J_phi; J_o]^T lambda` ([`Self::knot_jacobian`]) `+ J_y^T
    /// (2 sigma Q_y (y - y^f) + dt/dy^T lambda_t)`, where `J_y` is the output frame's Jacobian
    /// (position rows).
    #[allow(clippy::too_many_arguments)]
    fn knot_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        output: &OutputMap,
        obstacles: &[SmoothObstacle],
        data: &mut Data<T>,
        lambda: &[f64],
        terminal: Option<(&Terminal, &[f64])>,
        sigma: f64,
        target: &DVector<f64>,
        qy: &DVector<f64>,
        q: &DVector<T>,
    ) -> DVector<T> {
        let nv = model.nv();
        let c = |x: f64| T::from_f64(x).unwrap();
        forward_kinematics(model, data, q);
        let mut grad = DVector::zeros(nv);
        let mut jac = DMatrix::zeros(6, nv);
        if !lambda.is_empty() {
            let mut rows = DMatrix::zeros(0, nv);
            Self::knot_jacobian(
                model, contacts, output, obstacles, data, &mut jac, &mut rows,
            );
            for j in 0..nv {
                let mut s = T::zero();
                for (i, &l) in lambda.iter().enumerate() {
                    s += rows[(i, j)] * c(l);
                }
                grad[j] = s;
            }
        }
        let y = placed_output(model, data, output);
        let mut w_y = DVector::from_fn(y.len(), |i, _| {
            (y[i] - c(target[i])) * c(2.0 * sigma * qy[i])
        });
        if let Some((t, lam)) = terminal {
            w_y += t.output_gradient(lam, &y);
        }
        frame_jacobian(model, data, output.frame, &mut jac);
        for j in 0..nv {
            for (i, &axis) in output.axes.iter().enumerate() {
                grad[j] += jac[(axis, j)] * w_y[i];
            }
        }
        grad
    }

    /// The `q_N`-gradient of the rest end's rows in the Lagrangian, `lambda_e^T (S^T u_N +
    /// J_c^T F_N - g(q)) + lambda_w^T W_c(q) F_N`, from the analytic derivatives (`dg/dq` is
    /// `dtau/dq` at rest), plus [`Self::knot_gradient`] of the output cost and the terminal set.
    #[allow(clippy::too_many_arguments)]
    fn rest_gradient<T: Real>(
        &self,
        dd: &mut DerivativeData<T>,
        data: &mut Data<T>,
        lam_e: &[f64],
        lam_w: &[f64],
        lam_y: Option<(&Terminal, &[f64])>,
        sigma: f64,
        f: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let (model, contacts) = (self.model, &self.contacts[..]);
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let zero = DVector::zeros(model.nv());
        rnea_derivatives(model, dd, q, &zero, &zero);
        let (_, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        let mut d_q = -dd.dtau_dq.clone();
        let mut cone = DMatrix::zeros(w.nrows(), model.nv());
        let fl = lift(f);
        wrench_derivatives(
            model,
            contacts,
            dd,
            &w,
            fl.as_slice(),
            T::one(),
            &mut d_q,
            &mut cone,
        );
        d_q.tr_mul(&lift(lam_e))
            + cone.tr_mul(&lift(lam_w))
            + Self::knot_gradient(
                model,
                contacts,
                self.output,
                &self.obstacles,
                data,
                &[],
                lam_y,
                sigma,
                &self.targets[self.layout.n],
                &self.qy,
                q,
            )
    }

    /// The rest-end rows at `q_N`: `[S^T u_N + J_c(q)^T F_N - g(q); W_c(q) F_N]`.
    fn rest_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        q: &DVector<T>,
        u: &[f64],
        f: &[f64],
    ) -> DVector<T> {
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        let zero = DVector::zeros(q.len());
        let g = rnea(model, data, q, &zero, &zero).clone();
        let fl = lift(f);
        let eq = robots::discrete::actuation(model, &lift(u)) + jc.transpose() * &fl - g;
        let cone = w * fl;
        let mut out = DVector::zeros(eq.len() + cone.len());
        out.rows_mut(0, eq.len()).copy_from(&eq);
        out.rows_mut(eq.len(), cone.len()).copy_from(&cone);
        out
    }

    /// The gradient of `lambda_e^T (equilibrium rows) + lambda_w^T (cone rows)` with respect
    /// to `F_N`: `J_c(q) lambda_e + W_c(q)^T lambda_w`, a function of `q_N` alone.
    fn rest_wrench_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        lam_e: &[f64],
        lam_w: &[f64],
        q: &DVector<T>,
    ) -> DVector<T> {
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let (_, jc, w) = contact_kinematics(model, data, contacts, q);
        jc * lift(lam_e) + w.transpose() * lift(lam_w)
    }

    fn terminal_velocity_rows<T: Real>(
        model: &Model,
        contacts: &[Contact],
        data: &mut Data<T>,
        nv: usize,
        z: &DVector<T>,
    ) -> DVector<T> {
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let (_, jc, _) = contact_kinematics(model, data, contacts, &q);
        jc * qd
    }

    /// The cost of eqs. 34-35 and its gradient (if `grad` is given).
    fn cost(&mut self, x: &[f64], mut grad: Option<&mut [f64]>) -> f64 {
        let l = self.layout;
        let nv = l.nv;
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        let mut total = 0.0;
        for k in 0..=l.n {
            // Output error: e_y = y^f - f_y(q_k), running (k < N) and final (k = N).
            // The output frame's chain only, and its Jacobian (position rows) analytically.
            let (model, output) = (self.model, self.output);
            let q = &mut self.rows.q;
            q.copy_from_slice(&x[l.q(k)..l.q(k) + nv]);
            if grad.is_some() {
                frame_jacobian_from_q(model, &mut self.data, q, output.frame, &mut self.rows.jac);
            } else {
                place_frame_chain(model, &mut self.data, q, output.frame);
            }
            let y = placed_output(model, &self.data, output);
            let e = &self.targets[k] - &y;
            for i in 0..l.ny {
                total += self.qy[i] * e[i] * e[i];
            }
            if let Some(g) = grad.as_deref_mut() {
                let jy = &self.rows.jac;
                for j in 0..nv {
                    let mut s = 0.0;
                    for (i, &axis) in output.axes.iter().enumerate() {
                        s += -2.0 * self.qy[i] * e[i] * jy[(axis, j)];
                    }
                    g[l.q(k) + j] += s;
                }
            }
            // Wrench term: F_k for k < N; the final term uses F_N with the rest end and
            // F_{N-1} with the free end (see the module docs).
            let fk = if k < l.n || l.rest { k } else { l.n - 1 };
            for i in 0..l.nc {
                let f = x[l.f(fk) + i];
                total += self.qc[i] * f * f;
                if let Some(g) = grad.as_deref_mut() {
                    g[l.f(fk) + i] += 2.0 * self.qc[i] * f;
                }
            }
            // Final velocity term qd_N^T Q_v qd_N (not the paper's; see the module docs).
            if k == l.n {
                for i in 0..nv {
                    let v = x[l.qd(k) + i];
                    total += self.qv[i] * v * v;
                    if let Some(g) = grad.as_deref_mut() {
                        g[l.qd(k) + i] += 2.0 * self.qv[i] * v;
                    }
                }
            }
            // State term of the running cost: e_x^0 = x_0 - x_k.
            if k < l.n {
                for i in 0..2 * nv {
                    let e = self.x0[i] - x[l.q(k) + i];
                    total += self.qx[i] * e * e;
                    if let Some(g) = grad.as_deref_mut() {
                        g[l.q(k) + i] += -2.0 * self.qx[i] * e;
                    }
                }
            }
        }
        total + self.wrench_rate_cost(x, grad)
    }

    /// The Hessian entries of interval `k` (see [`Self::build_hessian_pattern`]).
    #[allow(clippy::too_many_arguments)]
    fn interval_hessian(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        k: usize,
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc) = (l.nv, l.nc);
        let (model, contacts, output, dt) = (self.model, &self.contacts[..], self.output, self.dt);
        let obstacles = &self.obstacles;
        let (target, qy) = (&self.targets[k], &self.qy);
        let lam_h = self.output_set_multipliers(lambda, k);
        let Workspace {
            data,
            jdata: jd,
            hdata: hd,
            buf: [ha, hb, hc, jb],
            ..
        } = ws;
        let q_loc = &self.q_local;
        let mut e = 0;
        let z = Self::dyn_local(&l, x, k);
        let (lam_d, lam_w, lam_knot) = l.interval_multipliers(lambda, k);
        let f = &x[l.f(k)..l.f(k) + nc];
        let qs = &x[l.q(k)..l.q(k) + nv];
        let v = z.rows(nv, nv).into_owned();
        let v1 = z.rows(l.stride(), nv).into_owned();
        // The inertial part h(q, qd) = dt lambda_d^T rnea(q, qd, (qd_{k+1} - qd) / dt):
        // q x q by scalar hyper-duals, qd x q by the q-Jacobian of the exact central
        // differences in qd (h is quadratic in qd), qd x qd by exact second differences.
        ha.resize_mut(2 * nv, nv, 0.0);
        hessian_pairs(
            qs,
            |qh| {
                let lift = |w: &DVector<f64>| w.map(HyperDual64::from);
                Self::inertial(model, hd, dt, lam_d, qh, &lift(&v), &lift(&v1))
            },
            &mut ha.view_mut((0, 0), (nv, nv)),
        );
        jacobian_columns(
            qs,
            q_loc,
            |qj| {
                let lift = |w: &DVector<f64>| w.map(DualJ::from);
                DVector::from_fn(nv, |j, _| {
                    let mut vp = v.clone();
                    let mut vm = v.clone();
                    vp[j] += 1.0;
                    vm[j] -= 1.0;
                    let hp = Self::inertial(model, jd, dt, lam_d, qj, &lift(&vp), &lift(&v1));
                    let hm = Self::inertial(model, jd, dt, lam_d, qj, &lift(&vm), &lift(&v1));
                    (hp - hm) * 0.5
                })
            },
            jb,
        );
        ha.view_mut((nv, 0), (nv, nv)).copy_from(jb);
        Self::velocity_hessian_differences(model, data, &l, dt, lam_d, &z, hb);
        hc.resize_mut(nv, nv, 0.0);
        hessian_pairs(
            qs,
            |qh| {
                let (phi, jc, w) = contact_kinematics(model, hd, contacts, qh);
                let fh = DVector::from_iterator(nc, f.iter().map(|&v| HyperDual64::from(v)));
                let wrench = dot(lam_w, &(w * &fh)) - dot(lam_d, &(jc.transpose() * &fh)) * dt;
                wrench
                    + Self::knot_lagrangian(model, contacts, output, obstacles, hd, lam_knot, &phi)
                    + Self::output_terms(
                        target,
                        qy,
                        sigma,
                        lam_h,
                        &placed_output(model, hd, output),
                    )
            },
            &mut hc.view_mut((0, 0), (nv, nv)),
        );
        jacobian_columns(
            qs,
            q_loc,
            |qd| Self::bilinear_gradient(model, contacts, jd, dt, lam_d, lam_w, qd),
            jb,
        );
        for i in 0..self.hess_rows.len() {
            for j in 0..nv.min(i + 1) {
                values[e] = if i < nv {
                    ha[(i, j)] + hc[(i, j)]
                } else if i < 2 * nv {
                    ha[(i, j)]
                } else {
                    jb[(i - 2 * nv, j)]
                };
                e += 1;
            }
        }
        for i in 0..nv {
            for j in 0..=i {
                values[e] = hb[(i, j)];
                e += 1;
            }
        }
        e += self.constant_hessian_entries(sigma, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }

    /// The Hessian entries of the last knot: `sigma (e_y^T Q_y e_y + qd_N^T Q_v qd_N +
    /// F_N^T Q_c F_N)`, the knot rows of `q_N` (free end) and the terminal rows.
    fn last_knot_hessian(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc) = (l.nv, l.nc);
        let (model, contacts, output) = (self.model, &self.contacts[..], self.output);
        let obstacles = &self.obstacles;
        let (target, qy) = (&self.targets[self.layout.n], &self.qy);
        let Workspace {
            hdata: hd,
            jdata: jd,
            dual_derivatives: ddj,
            buf: [ha, jb, hq, ..],
            ..
        } = ws;
        let mut e = 0;
        let rn = l.tail();
        let tv = self.terminal_velocity;
        let terminal = self.output_set_multipliers(lambda, l.n);
        let lam_knot: &[f64] = if l.rest {
            &[]
        } else {
            let r = l.knot_row(l.n);
            &lambda[r..r + l.knot_rows()]
        };
        let r_rest = rn + if tv { nc } else { 0 };
        let (lam_e, lam_rw): (&[f64], &[f64]) = if l.rest {
            (
                &lambda[r_rest..r_rest + nv],
                &lambda[r_rest + nv..r_rest + nv + l.nw],
            )
        } else {
            (&[], &[])
        };
        let (un, fn_) = if l.rest {
            (&x[l.u(l.n)..l.u(l.n) + l.nu], &x[l.f(l.n)..l.f(l.n) + nc])
        } else {
            (&x[0..0], &x[0..0])
        };
        let zn = &x[l.q(l.n)..l.q(l.n) + 2 * nv];
        ha.resize_mut(2 * nv, 2 * nv, 0.0);
        if self.analytic && l.rest {
            // Only q_N enters nonlinearly (qd_N = 0 is fixed, the free end's terminal rows are
            // absent): the q_N x q_N block is the Jacobian of the analytic gradient.
            let lam_y = terminal;
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qj| self.rest_gradient(ddj, jd, lam_e, lam_rw, lam_y, sigma, fn_, qj),
                hq,
            );
            ha.fill(0.0);
            ha.view_mut((0, 0), (nv, nv)).copy_from(hq);
        } else {
            hessian_pairs(
                zn,
                |zh| {
                    let q = zh.rows(0, nv).into_owned();
                    let qd = zh.rows(nv, nv).into_owned();
                    let mut s = HyperDual64::from(0.0);
                    if l.rest {
                        let rows = Self::rest_rows(model, contacts, hd, &q, un, fn_);
                        s += dot(lam_e, &rows.rows(0, nv).into_owned())
                            + dot(lam_rw, &rows.rows(nv, l.nw).into_owned());
                    }
                    let (phi, jc, _) = contact_kinematics(model, hd, contacts, &q);
                    s += Self::knot_lagrangian(
                        model, contacts, output, obstacles, hd, lam_knot, &phi,
                    );
                    if tv {
                        s += dot(&lambda[rn..rn + nc], &(jc * qd));
                    }
                    let y = placed_output(model, hd, output);
                    if let Some((t, lam)) = terminal {
                        s += dot(lam, &t.values(&y));
                    }
                    s + Self::output_cost(target, qy, &y) * sigma
                },
                &mut ha.view_mut((0, 0), (2 * nv, 2 * nv)),
            );
        }
        for i in 0..2 * nv {
            for j in 0..nv.min(i + 1) {
                values[e] = ha[(i, j)];
                e += 1;
            }
        }
        for i in 0..nv {
            values[e] = 2.0 * sigma * self.qv[i];
            e += 1;
        }
        if l.rest {
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qj| Self::rest_wrench_gradient(model, contacts, jd, lam_e, lam_rw, qj),
                jb,
            );
            for i in 0..nc {
                for j in 0..nv {
                    values[e] = jb[(i, j)];
                    e += 1;
                }
            }
            let terms = self.rate_terms(l.n);
            for i in 0..nc {
                values[e] = 2.0 * sigma * (self.qc[i] + terms * self.qr[i]);
                e += 1;
            }
        }
        debug_assert_eq!(e, values.len());
    }

    /// `G(q_k, qd_k)`: the gradient of the interval's dynamics and cone rows' part of the
    /// Lagrangian, `dt lambda_d^T (rnea(q, qd, (qd_{k+1} - qd) / dt) - J_c(q)^T F) +
    /// lambda_w^T W_c(q) F`, with respect to `[q_k, qd_k, F_k, qd_{k+1}]`, from the analytic
    /// derivatives (on any scalar, so that its Jacobian by dual numbers is the Hessian block):
    ///
    /// ```text
    /// g_q   = dt (dtau/dq - d(J_c^T F)/dq)^T lambda_d + (d(W_c F)/dq)^T lambda_w
    /// g_qd  = dt (dtau/dqd)^T lambda_d - M lambda_d
    /// g_F   = -dt J_c lambda_d + W_c^T lambda_w
    /// g_qd1 = M lambda_d
    /// ```
    #[allow(clippy::too_many_arguments)]
    fn interval_gradient<T: Real>(
        model: &Model,
        contacts: &[Contact],
        dd: &mut DerivativeData<T>,
        dt: f64,
        lam_d: &[f64],
        lam_w: &[f64],
        z: &DVector<T>,
        qd1: &DVector<f64>,
        f: &[f64],
    ) -> DVector<T> {
        let nv = model.nv();
        let lift =
            |v: &[f64]| DVector::from_iterator(v.len(), v.iter().map(|&x| T::from_f64(x).unwrap()));
        let dtt = T::from_f64(dt).unwrap();
        let q = z.rows(0, nv).into_owned();
        let qd = z.rows(nv, nv).into_owned();
        let qdd = (lift(qd1.as_slice()) - &qd) / dtt;
        let (ld, lw, fl) = (lift(lam_d), lift(lam_w), lift(f));
        rnea_derivatives_contracted(model, dd, &q, &qd, &qdd, ld.as_slice());
        let (jc, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        let mut g_dyn = dd.dtau_dq_lambda.clone();
        let mut g_cone = DVector::zeros(nv);
        wrench_derivatives_contracted(
            model,
            contacts,
            dd,
            &w,
            fl.as_slice(),
            lw.as_slice(),
            -T::one(),
            &mut g_dyn,
            &mut g_cone,
        );
        let g_q = g_dyn * dtt + g_cone;
        let m_ld = &dd.mass_lambda;
        let g_qd = &dd.dtau_dqd_lambda * dtt - m_ld;
        let g_f = w.tr_mul(&lw) - jc * &ld * dtt;
        let mut out = DVector::zeros(3 * nv + f.len());
        out.rows_mut(0, nv).copy_from(&g_q);
        out.rows_mut(nv, nv).copy_from(&g_qd);
        out.rows_mut(2 * nv, f.len()).copy_from(&g_f);
        out.rows_mut(2 * nv + f.len(), nv).copy_from(m_ld);
        out
    }

    /// [`Self::interval_hessian`] on the analytic derivatives: the block `[q_k, qd_k, F_k,
    /// qd_{k+1}] x q_k` of the dynamics and cone rows is the `q_k`-Jacobian of
    /// [`Self::interval_gradient`] by dual numbers (`ceil(nv / CHUNK)` passes); the block
    /// `qd_k x qd_k` in closed form in `f64` (RNEA is quadratic in the velocity:
    /// [`Self::velocity_hessian`]); the knot rows and the output cost of `q_k` (kinematics only) as the
    /// `q_k`-Jacobian of their analytic gradient ([`Self::knot_gradient`]) by dual numbers.
    #[allow(clippy::too_many_arguments)]
    fn interval_hessian_analytic(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        k: usize,
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc) = (l.nv, l.nc);
        let (model, contacts, output, dt) = (self.model, &self.contacts[..], self.output, self.dt);
        let obstacles = &self.obstacles;
        let (target, qy) = (&self.targets[k], &self.qy);
        let lam_h = self.output_set_multipliers(lambda, k);
        let Workspace {
            data,
            jdata: jd,
            dual_derivatives: ddj,
            buf: [hb, hc, jb, ..],
            ..
        } = ws;
        let (lam_d, lam_w, lam_knot) = l.interval_multipliers(lambda, k);
        let f = &x[l.f(k)..l.f(k) + nc];
        let zs = &x[l.q(k)..l.q(k) + 2 * nv];
        let qd1 = DVector::from_column_slice(&x[l.qd(k + 1)..l.qd(k + 1) + nv]);
        jacobian_columns(
            zs,
            &self.q_local,
            |zd| Self::interval_gradient(model, contacts, ddj, dt, lam_d, lam_w, zd, &qd1, f),
            jb,
        );
        Self::velocity_hessian(
            model,
            data,
            dt,
            lam_d,
            &DVector::from_column_slice(&zs[..nv]),
            hb,
        );
        jacobian_columns(
            &zs[..nv],
            &self.q_local,
            |qj| {
                Self::knot_gradient(
                    model, contacts, output, obstacles, jd, lam_knot, lam_h, sigma, target, qy, qj,
                )
            },
            hc,
        );
        let mut e = 0;
        // Rows [q, qd, F, qd1] of G against q (G's row order is the Hessian row order).
        for i in 0..self.hess_rows.len() {
            for j in 0..nv.min(i + 1) {
                values[e] = jb[(i, j)] + if i < nv { hc[(i, j)] } else { 0.0 };
                e += 1;
            }
        }
        for i in 0..nv {
            for j in 0..=i {
                values[e] = hb[(i, j)];
                e += 1;
            }
        }
        e += self.constant_hessian_entries(sigma, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }

    /// The constant entries of an interval's Hessian (the diagonals of `Q_x`, `Q_c` and `Q_r`,
    /// and the `F_{k+1} x F_k` pair of `Q_r`) into `values`; returns their number.
    fn constant_hessian_entries(&self, sigma: f64, k: usize, values: &mut [f64]) -> usize {
        let l = self.layout;
        let mut e = 0;
        for i in 0..2 * l.nv {
            values[e] = 2.0 * sigma * self.qx[i];
            e += 1;
        }
        // F_k; with the free end the final wrench term F_f = F_{N-1} doubles the last one.
        let w = if k + 1 == l.n && !l.rest { 4.0 } else { 2.0 };
        let terms = self.rate_terms(k);
        for i in 0..l.nc {
            values[e] = w * sigma * self.qc[i] + 2.0 * sigma * terms * self.qr[i];
            e += 1;
        }
        if self.wrench_pair(k) {
            for i in 0..l.nc {
                values[e] = -2.0 * sigma * self.qr[i];
                e += 1;
            }
        }
        e
    }

    /// [`Self::interval_jacobian`] on the analytic derivatives (the knot rows, kinematics
    /// only, stay on dual numbers).
    fn interval_jacobian_analytic(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        k: usize,
        values: &mut [f64],
    ) {
        let l = self.layout;
        let (nv, nc, nw) = (l.nv, l.nc, l.nw);
        let (model, contacts, dt) = (self.model, &self.contacts[..], self.dt);
        let Workspace {
            derivatives: dd,
            buf: [d_q, cone, ..],
            ..
        } = ws;
        let mut e = Self::position_defect_entries(nv, dt, values);
        let q = DVector::from_column_slice(&x[l.q(k)..l.q(k) + nv]);
        let qd = DVector::from_column_slice(&x[l.qd(k)..l.qd(k) + nv]);
        let qd1 = DVector::from_column_slice(&x[l.qd(k + 1)..l.qd(k + 1) + nv]);
        let f = &x[l.f(k)..l.f(k) + nc];
        let qdd = (&qd1 - &qd) / dt;
        rnea_derivatives(model, dd, &q, &qd, &qdd);
        let (jc, w) = placed_contact_jacobians(model, &dd.kinematics, contacts);
        d_q.clone_from(&dd.dtau_dq);
        cone.resize_mut(nw, nv, 0.0);
        wrench_derivatives(model, contacts, dd, &w, f, -1.0, d_q, cone);
        for i in 0..nv {
            for c in 0..nv {
                values[e] = dt * d_q[(i, c)];
                e += 1;
            }
            for c in 0..nv {
                values[e] = dt * dd.dtau_dqd[(i, c)] - dd.mass_matrix[(i, c)];
                e += 1;
            }
            for a in 0..l.nu {
                values[e] = if model.actuated[a] == i { -dt } else { 0.0 };
                e += 1;
            }
            for j in 0..nc {
                values[e] = -dt * jc[(j, i)];
                e += 1;
            }
            for j in 0..nv {
                values[e] = dd.mass_matrix[(i, j)];
                e += 1;
            }
        }
        for i in 0..nw {
            for j in 0..nv {
                values[e] = cone[(i, j)];
                e += 1;
            }
            for j in 0..nc {
                values[e] = w[(i, j)];
                e += 1;
            }
        }
        e += self.knot_jacobian_entries(ws, x, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }

    /// The position-defect entries of an interval (`-1`, `1`, `-dt` per row); returns their
    /// number.
    fn position_defect_entries(nv: usize, dt: f64, values: &mut [f64]) -> usize {
        for i in 0..nv {
            values[3 * i] = -1.0;
            values[3 * i + 1] = 1.0;
            values[3 * i + 2] = -dt;
        }
        3 * nv
    }

    /// The Jacobian entries of the knot rows of knot `k + 1` (none when interval `k` has no
    /// knot rows) by dual numbers; returns their number.
    fn knot_jacobian_entries(
        &self,
        ws: &mut Workspace,
        x: &[f64],
        k: usize,
        values: &mut [f64],
    ) -> usize {
        let l = self.layout;
        if !l.has_knot_rows(k) {
            return 0;
        }
        let (model, contacts, output, obstacles) =
            (self.model, &self.contacts[..], self.output, &self.obstacles);
        let Workspace {
            data,
            jdata: dd,
            buf: [jz, jac, ..],
            ..
        } = ws;
        let q1 = &x[l.q(k + 1)..l.q(k + 1) + l.nv];
        if self.analytic {
            forward_kinematics(model, data, &DVector::from_column_slice(q1));
            Self::knot_jacobian(model, contacts, output, obstacles, data, jac, jz);
        } else {
            jacobian_columns(
                q1,
                &self.q_local,
                |qd| Self::knot_values(model, contacts, output, obstacles, dd, qd),
                jz,
            );
        }
        let mut e = 0;
        for i in 0..l.knot_rows() {
            for j in 0..l.nv {
                values[e] = jz[(i, j)];
                e += 1;
            }
        }
        e
    }

    /// The Jacobian entries of interval `k` (see [`Self::build_pattern`]).
    fn interval_jacobian(&self, ws: &mut Workspace, x: &[f64], k: usize, values: &mut [f64]) {
        let l = self.layout;
        let (nv, nc, nw) = (l.nv, l.nc, l.nw);
        let (model, contacts, dt) = (self.model, &self.contacts[..], self.dt);
        let Workspace {
            data,
            jdata: dd,
            buf: [jz, ..],
            ..
        } = ws;
        let mut e = Self::position_defect_entries(nv, dt, values);
        let all: Vec<usize> = (0..2 * nv).collect();
        // Autodiff over [q_k, qd_k]; the rows are affine in [u_k, F_k, qd_{k+1}] with the
        // coefficients -dt S^T, -dt J_c^T (cone: W_c) and M.
        let z = Self::dyn_local(&l, x, k);
        jacobian_columns(
            z.as_slice(),
            &all,
            |zd| Self::interval_rows(model, contacts, dd, &l, dt, zd).0,
            jz,
        );
        let q = z.rows(0, nv).into_owned();
        let (_, jc, w) = contact_kinematics(model, data, contacts, &q);
        let m = crba(model, data, &q);
        for i in 0..nv {
            for c in 0..2 * nv {
                values[e] = jz[(i, c)];
                e += 1;
            }
            for a in 0..l.nu {
                values[e] = if model.actuated[a] == i { -dt } else { 0.0 };
                e += 1;
            }
            for j in 0..nc {
                values[e] = -dt * jc[(j, i)];
                e += 1;
            }
            for j in 0..nv {
                values[e] = m[(i, j)];
                e += 1;
            }
        }
        for i in 0..nw {
            for j in 0..nv {
                values[e] = jz[(nv + i, j)];
                e += 1;
            }
            for j in 0..nc {
                values[e] = w[(i, j)];
                e += 1;
            }
        }
        e += self.knot_jacobian_entries(ws, x, k, &mut values[e..]);
        debug_assert_eq!(e, values.len());
    }
}

impl NlpProblem for SegmentProblem<'_> {
    fn num_variables(&self) -> usize {
        self.layout.num_variables()
    }

    fn num_constraints(&self) -> usize {
        self.num_rows()
    }

    fn variable_bounds(&self, x_l: &mut [f64], x_u: &mut [f64]) {
        let l = self.layout;
        let nv = l.nv;
        for k in 0..=l.n {
            for j in 0..nv {
                let joint = &self.model.joints[j];
                let (lo, hi) = self
                    .margins
                    .joint_bounds(joint.lower, joint.upper, self.x0[j]);
                x_l[l.q(k) + j] = lo;
                x_u[l.q(k) + j] = hi;
                x_l[l.qd(k) + j] = -joint.velocity_limit;
                x_u[l.qd(k) + j] = joint.velocity_limit;
            }
            if k < l.n || l.rest {
                for (a, &j) in self.model.actuated.iter().enumerate() {
                    let e = self.margins.effort(self.model.joints[j].effort_limit);
                    x_l[l.u(k) + a] = -e;
                    x_u[l.u(k) + a] = e;
                }
                for i in 0..l.nc {
                    x_l[l.f(k) + i] = f64::NEG_INFINITY;
                    x_u[l.f(k) + i] = f64::INFINITY;
                }
            }
        }
        // The start state is fixed.
        for i in 0..2 * nv {
            x_l[i] = self.x0[i];
            x_u[i] = self.x0[i];
        }
        // The rest end: qd_N = 0.
        if l.rest {
            for j in 0..nv {
                x_l[l.qd(l.n) + j] = 0.0;
                x_u[l.qd(l.n) + j] = 0.0;
            }
        }
    }

    fn constraint_bounds(&self, g_l: &mut [f64], g_u: &mut [f64]) {
        let l = self.layout;
        g_l.fill(0.0);
        g_u.fill(0.0);
        for k in 0..l.n {
            let r0 = k * l.rows_per_step() + 2 * l.nv;
            for i in 0..l.nw {
                g_l[r0 + i] = f64::NEG_INFINITY;
                g_u[r0 + i] = self.cone_upper[i];
            }
            if l.has_knot_rows(k) {
                let r = l.knot_row(k + 1) + l.nc;
                for i in 0..l.no {
                    g_u[r + i] = f64::INFINITY;
                }
            }
        }
        if l.rest {
            let r = l.tail() + l.nv;
            for i in 0..l.nw {
                g_l[r + i] = f64::NEG_INFINITY;
                g_u[r + i] = self.cone_upper[i];
            }
        }
        for (r, (_, t)) in self.output_set_rows() {
            let rows = r..r + t.rows(l.ny);
            t.bounds(&mut g_l[rows.clone()], &mut g_u[rows]);
        }
    }

    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.guess);
    }

    fn objective(&mut self, x: &[f64]) -> f64 {
        self.cost(x, None)
    }

    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        self.cost(x, Some(grad));
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        let l = self.layout;
        let nv = l.nv;
        for k in 0..l.n {
            let r0 = k * l.rows_per_step();
            for i in 0..nv {
                g[r0 + i] = x[l.q(k + 1) + i] - x[l.q(k) + i] - self.dt * x[l.qd(k + 1) + i];
            }
            self.interval_rows_f64(x, k, &mut g[r0 + nv..r0 + 2 * nv + l.nw]);
            // The knot rows of knot k at the kinematics that interval_rows_f64 left.
            if k > 0 && l.has_knot_rows(k - 1) {
                let r = l.knot_row(k);
                self.placed_knot_rows(&mut g[r..r + l.knot_rows()]);
            }
        }
        if l.has_knot_rows(l.n - 1) {
            let q = self.q_at(x, l.n);
            forward_kinematics(self.model, &mut self.data, &q);
            let r = l.knot_row(l.n);
            self.placed_knot_rows(&mut g[r..r + l.knot_rows()]);
        }
        let mut r = l.tail();
        if self.terminal_velocity {
            let z = DVector::from_column_slice(&x[l.q(l.n)..l.q(l.n) + 2 * nv]);
            let v =
                Self::terminal_velocity_rows(self.model, &self.contacts, &mut self.data, nv, &z);
            g[r..r + l.nc].copy_from_slice(v.as_slice());
            r += l.nc;
        }
        if l.rest {
            let q = self.q_at(x, l.n);
            let v = Self::rest_rows(
                self.model,
                &self.contacts,
                &mut self.data,
                &q,
                &x[l.u(l.n)..l.u(l.n) + l.nu],
                &x[l.f(l.n)..l.f(l.n) + l.nc],
            );
            g[r..r + nv + l.nw].copy_from_slice(v.as_slice());
            r += nv + l.nw;
        }
        for (m, t) in &self.output_sets {
            let q = self.q_at(x, *m);
            let y = output_value(self.model, &mut self.data, self.output, &q);
            let v = t.values(&y);
            g[r..r + v.len()].copy_from_slice(v.as_slice());
            r += v.len();
        }
    }

    fn jacobian_structure(&self) -> SparsityPattern {
        self.pattern.clone()
    }

    fn hessian_structure(&self) -> Option<SparsityPattern> {
        Some(self.hess_pattern.clone())
    }

    fn hessian_values(&mut self, x: &[f64], sigma: f64, lambda: &[f64], values: &mut [f64]) {
        let per = self.hess_per_interval;
        let nc = self.layout.nc;
        let last = self.per_interval(
            values,
            |k| per + if self.wrench_pair(k) { nc } else { 0 },
            |ws, k, out| {
                if self.analytic {
                    self.interval_hessian_analytic(ws, x, sigma, lambda, k, out)
                } else {
                    self.interval_hessian(ws, x, sigma, lambda, k, out)
                }
            },
        );
        let mut ws = Pooled::take(&self.pool, self.model);
        self.last_knot_hessian(ws.get(), x, sigma, lambda, last);
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) {
        let last = self.per_interval(
            values,
            |k| self.jac_len(k),
            |ws, k, out| {
                if self.analytic {
                    self.interval_jacobian_analytic(ws, x, k, out)
                } else {
                    self.interval_jacobian(ws, x, k, out)
                }
            },
        );
        let (l, model) = (self.layout, self.model);
        let (nv, nc) = (l.nv, l.nc);
        let (contacts, output) = (&self.contacts[..], self.output);
        let (dd, jz) = (&mut self.jdata, &mut self.jac_buf);
        let values = last;
        let mut e = 0;
        let all: Vec<usize> = (0..2 * nv).collect();
        let zn = &x[l.q(l.n)..l.q(l.n) + 2 * nv];
        if self.terminal_velocity {
            jacobian_columns(
                zn,
                &all,
                |zd| Self::terminal_velocity_rows(model, contacts, dd, nv, zd),
                jz,
            );
            for i in 0..nc {
                for j in 0..2 * nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
            }
        }
        if l.rest {
            // Equilibrium: q_N by autodiff, u_N: S^T, F_N: J_c^T; cone: q_N by autodiff, F_N: W_c.
            let (un, fv) = (&x[l.u(l.n)..l.u(l.n) + l.nu], &x[l.f(l.n)..l.f(l.n) + nc]);
            jacobian_columns(
                &zn[..nv],
                &self.q_local,
                |qd| Self::rest_rows(model, contacts, dd, qd, un, fv),
                jz,
            );
            let q = DVector::from_column_slice(&zn[..nv]);
            let (_, jc, w) = contact_kinematics(model, &mut self.data, contacts, &q);
            for i in 0..nv {
                for j in 0..nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
                for a in 0..l.nu {
                    values[e] = if model.actuated[a] == i { 1.0 } else { 0.0 };
                    e += 1;
                }
                for j in 0..nc {
                    values[e] = jc[(j, i)];
                    e += 1;
                }
            }
            for i in 0..l.nw {
                for j in 0..nv {
                    values[e] = jz[(nv + i, j)];
                    e += 1;
                }
                for j in 0..nc {
                    values[e] = w[(i, j)];
                    e += 1;
                }
            }
        }
        for (m, t) in &self.output_sets {
            jacobian_columns(
                &x[l.q(*m)..l.q(*m) + nv],
                &self.q_local,
                |qd| t.values(&output_value(model, dd, output, qd)),
                jz,
            );
            for i in 0..t.rows(l.ny) {
                for j in 0..nv {
                    values[e] = jz[(i, j)];
                    e += 1;
                }
            }
        }
        debug_assert_eq!(e, values.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robots::{load_robot, RobotRequest, WrenchCone};

    /// The allocation-free `f64` constraint evaluation against the generic rows (those the
    /// autodiff path differentiates), on Draco (planar contact, an obstacle, free and rest
    /// ends) and Valkyrie (two 6-D soles), at a point off the guess.
    #[test]
    fn f64_constraints_equal_the_generic_rows() {
        let draco = load_robot(&RobotRequest::named("draco_one_leg")).unwrap();
        let valkyrie = load_robot(&RobotRequest::named("valkyrie")).unwrap();
        let q_d = DVector::from_vec(vec![0.352, 0.348, 0.0, -0.95, 2.2, -1.25]);
        let q_v = valkyrie.random_configuration(|lo, hi| 0.5 * (lo + hi) + 0.1 * (hi - lo));
        let planar = WrenchCone::Planar {
            friction: 0.4,
            half_length: 0.1,
        };
        let rectangle = WrenchCone::Rectangle {
            friction: 0.7,
            half_length: 0.135,
            half_width: 0.08,
        };
        let c_d = vec![Contact::at_configuration(&draco, "foot_sole", planar, &q_d).unwrap()];
        let c_v: Vec<Contact> = ["leftSole", "rightSole"]
            .iter()
            .map(|f| Contact::at_configuration(&valkyrie, f, rectangle, &q_v).unwrap())
            .collect();
        let o_d = OutputMap {
            frame: draco.frame_id("body").unwrap(),
            axes: vec![0, 2],
        };
        let o_v = OutputMap {
            frame: valkyrie.frame_id("leftPalm").unwrap(),
            axes: vec![0, 1, 2],
        };
        let obstacle = Obstacle::Box {
            name: "box".into(),
            min: vec![-0.3, 0.2],
            max: vec![0.3, 0.4],
        };
        let cases = [
            (
                &draco,
                &c_d,
                &o_d,
                &q_d,
                vec![obstacle.clone()],
                EndCondition::Free,
            ),
            (&draco, &c_d, &o_d, &q_d, vec![obstacle], EndCondition::Rest),
            (&valkyrie, &c_v, &o_v, &q_v, vec![], EndCondition::Rest),
        ];
        for (model, contacts, output, q0, obstacles, end) in cases {
            let nv = model.nv();
            let mut x0 = DVector::zeros(2 * nv);
            x0.rows_mut(0, nv).copy_from(q0);
            let target = output.value(model, q0);
            let settings = TrajoptSettings {
                knots: 4,
                end,
                terminal_tolerance: Some(1e-3),
                ..TrajoptSettings::default()
            };
            let guess =
                super::super::initial_guess(model, contacts, output, &x0, &target, &settings);
            let mut p = SegmentProblem::with_obstacles(
                model, contacts, output, &obstacles, &x0, &target, &settings, guess,
            )
            .unwrap();
            let mut x = vec![0.0; p.num_variables()];
            p.initial_point(&mut x);
            for (j, v) in x.iter_mut().enumerate() {
                *v += 0.05 * ((j as f64) * 0.7).sin();
            }
            let mut g = vec![0.0; p.num_constraints()];
            p.constraints(&x, &mut g);
            let l = p.layout;
            let mut data = Data::<f64>::new(model);
            let mut worst: f64 = 0.0;
            for k in 0..l.n {
                let z = SegmentProblem::dyn_local(&l, &x, k);
                let (rows, _) =
                    SegmentProblem::interval_rows(model, contacts, &mut data, &l, p.dt, &z);
                let r0 = k * l.rows_per_step() + nv;
                for (i, v) in rows.iter().enumerate() {
                    worst = worst.max((g[r0 + i] - v).abs() / v.abs().max(1.0));
                }
                if l.has_knot_rows(k) {
                    let q1 = p.q_at(&x, k + 1);
                    let knot = SegmentProblem::knot_values(
                        model,
                        contacts,
                        output,
                        &p.obstacles,
                        &mut data,
                        &q1,
                    );
                    let r = l.knot_row(k + 1);
                    for (i, v) in knot.iter().enumerate() {
                        worst = worst.max((g[r + i] - v).abs() / v.abs().max(1.0));
                    }
                }
            }
            assert!(
                worst < 1e-13,
                "{}: constraints differ by {worst:.2e}",
                model.name
            );
        }
    }
}
