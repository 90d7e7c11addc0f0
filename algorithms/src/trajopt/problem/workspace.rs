//! Per-thread scratch for the row and derivative evaluations, pooled across the rayon tasks
//! that evaluate intervals in parallel.

use super::*;

/// Scratch of [`SegmentProblem::interval_rows_f64`]: `q`, `qd`, `qdd`, the generalised
/// force `S^T u + J_c^T F`, a `6 x nv` frame Jacobian, each contact's local cone matrix and the
/// buffers of its world matrix.
pub(super) struct RowScratch {
    pub(super) q: DVector<f64>,
    pub(super) qd: DVector<f64>,
    pub(super) qdd: DVector<f64>,
    pub(super) jac: DMatrix<f64>,
    pub(super) local: Vec<DMatrix<f64>>,
    pub(super) to_local: Vec<DMatrix<f64>>,
    pub(super) cone: Vec<DMatrix<f64>>,
    pub(super) tau: DVector<f64>,
}

impl RowScratch {
    pub(super) fn new(model: &Model, contacts: &[Contact]) -> Self {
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
pub(super) const MIN_KNOTS_PER_TASK: usize = 8;

/// Scratch of one task's derivative evaluations.
pub(super) struct Workspace {
    pub(super) data: Data<f64>,
    pub(super) jdata: Data<DualJ>,
    pub(super) hdata: Data<HyperDual64>,
    /// The analytic derivatives, in `f64` (Jacobian) and on dual numbers (Hessian), of both
    /// widths.
    pub(super) derivatives: DerivativeData<f64>,
    pub(super) dual_derivatives: DerivativeData<DualJ>,
    pub(super) narrow_derivatives: DerivativeData<DualNarrow>,
    pub(super) buf: [DMatrix<f64>; 4],
}

impl Workspace {
    pub(super) fn new(model: &Model) -> Self {
        Self {
            data: Data::new(model),
            jdata: Data::new(model),
            hdata: Data::new(model),
            derivatives: DerivativeData::new(model),
            dual_derivatives: DerivativeData::new(model),
            narrow_derivatives: DerivativeData::new(model),
            buf: std::array::from_fn(|_| DMatrix::zeros(0, 0)),
        }
    }
}

/// A [`Workspace`] taken from a problem's pool, given back when dropped. The workspaces are
/// scratch only (every evaluation overwrites what it reads), so which task gets which one
/// does not change any result.
pub(super) struct Pooled<'p> {
    pub(super) ws: Option<Workspace>,
    pub(super) pool: &'p Mutex<Vec<Workspace>>,
}

impl<'p> Pooled<'p> {
    pub(super) fn take(pool: &'p Mutex<Vec<Workspace>>, model: &Model) -> Self {
        let ws = pool
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .unwrap_or_else(|| Workspace::new(model));
        Self { ws: Some(ws), pool }
    }

    pub(super) fn get(&mut self) -> &mut Workspace {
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
