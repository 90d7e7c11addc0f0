//! Contact and output kinematics of one knot, generic over the scalar: the contact
//! constraint `phi(q)` and its Jacobian `J_c` (eq. 36c), the wrench map `W_c(q)` and its
//! derivatives (eq. 6), and the output `f_y(q)`.

use super::*;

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
pub(super) fn placed_contact_kinematics<T: Real>(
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
pub(super) fn placed_contact_jacobians<T: Real>(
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
pub(super) fn wrench_derivatives<T: Real>(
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
pub(super) fn wrench_derivatives_contracted<T: Real>(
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
pub(super) fn placed_output<T: Real>(
    model: &Model,
    data: &Data<T>,
    output: &OutputMap,
) -> DVector<T> {
    let p = frame_placement(model, data, output.frame).translation;
    DVector::from_iterator(output.axes.len(), output.axes.iter().map(|&a| p[a]))
}

pub(super) fn dot<T: Real>(lambda: &[f64], v: &DVector<T>) -> T {
    let mut s = T::zero();
    for (l, x) in lambda.iter().zip(v.iter()) {
        s += *x * T::from_f64(*l).unwrap();
    }
    s
}
