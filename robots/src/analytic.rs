//! Analytic derivatives of inverse dynamics and of contact wrench terms, after Carpentier and
//! Mansard, *Analytical derivatives of rigid body dynamics algorithms* (RSS 2018).
//!
//! [`rnea_derivatives`] computes `tau = rnea(q, qd, qdd)` and its partial derivatives
//! `dtau/dq`, `dtau/dqd` and `dtau/dqdd = M(q)` in one forward and one backward pass, in
//! `O(n d)` for `n` bodies of depth at most `d`, for the trees of one-degree-of-freedom joints of
//! [`crate::model`] (planar and spatial bases are chains of such joints, locked joints are
//! fused). It is generic over the scalar, so running it on dual numbers gives the second
//! derivatives the transcription's Hessian needs.
//!
//! ## The maths (world frame, spatial vectors at the world origin)
//!
//! With `S_i` the world axis of joint `i`, `lambda(i)` its parent and `j <= i` meaning "`j` is
//! `i` or one of its ancestors": `v_i = v_lambda(i) + S_i qd_i`,
//! `a_i = a_lambda(i) + S_i qdd_i + (v_i x S_i) qd_i` (the world accelerates at `-g`),
//! `f_i = I_i a_i + v_i x* I_i v_i`, `F_i = sum of f_k over the subtree of i`, `tau_i = S_i . F_i`.
//! For `j <= k`, moving `q_j` turns the subtree of `j` about `S_j`, and the velocities and
//! accelerations of that subtree keep the parts that do not turn with it:
//!
//! ```text
//! d v_k / d q_j  = S_j x v_k - w_j,                      w_j = S_j x v_lambda(j)
//! d a_k / d q_j  = S_j x a_k - u_j - w_j x v_k,          u_j = S_j x a_lambda(j) - w_j x v_lambda(j)
//! d v_k / d qd_j = S_j,  d a_k / d qd_j = S_j x v_k + 2 psi_j,   psi_j = v_j x S_j
//! ```
//!
//! The rotating parts leave `S_i . F_i` unchanged, so only the non-rotating ones remain. They
//! enter `f_k` through `I_k` and through the operator `B_k m = I_k (m x v_k) + m x* (I_k v_k)
//! + v_k x* (I_k m)`, which depends on the angular part `b` of `m` only:
//! `B_k m = (2 b x p_k, C_k b)` with `p_k` the linear momentum of body `k` and
//! `C_k = -J_k [w_k] - [J_k w_k] + [w_k] J_k - 2 [h_k][nu_k]` (`J_k` the rotational inertia about
//! the world origin, `h_k` the first moment, `(nu_k, w_k)` the linear and angular velocity).
//! With the subtree sums `Ic_i` (composite inertia), `P_i = sum p_k` and `C_i = sum C_k`, and
//! `Bc_i` built from them:
//!
//! ```text
//! j <= i:  dtau_i/dq_j  = -(S_i . Ic_i u_j + S_i . Bc_i w_j)
//!          dtau_i/dqd_j =   S_i . Bc_i S_j + 2 S_i . Ic_i psi_j
//!          M_ij         =   S_i . Ic_i S_j
//! i < j:   dtau_i/dq_j  =   S_i . (S_j x* F_j - Ic_j u_j - Bc_j w_j)
//!          dtau_i/dqd_j =   S_i . (Bc_j S_j + 2 Ic_j psi_j)
//!          M_ij         =   S_i . Ic_j S_j
//! ```
//!
//! (Carpentier and Mansard write the same recursion with 6 x 6 matrices; the 6 x 3 form of
//! `B_k` is this module's.) [`frame_wrench_derivative`] gives `d (J^T F) / dq` for a wrench
//! `F = (f, n)` in world axes at a frame origin `p` (the transcription's contact wrenches):
//! `S_i . (f x w_j, n x w_j)_p` for `j <= i` (the wrench turned back by the joint) and
//! `S_i . (0, (nu_j + w_j x p) x f)` for `i < j` (its moment arm growing), over the
//! frame's support. [`cone_derivative`] gives `d (W_c(q) F) / dq` of eq. 6.
//!
//! `Jdot_c qd` is not differentiated here: the transcription holds `phi(q) = 0` at every knot
//! instead of the acceleration-level constraint, so it never needs it.

use nalgebra::{DMatrix, DMatrixView, DVector, Matrix3, Vector3};

use crate::contact::Contact;
use crate::dynamics::{forward_kinematics, frame_placement, joint_axis, parent_m_body, Data};
use crate::model::Model;
use crate::spatial::{
    cross, lift, lift_vec, mat_tr_vec, mat_vec, skew, Force, Inertia, Motion, Real,
};

/// The scratch space and results of [`rnea_derivatives`], sized for one model.
#[derive(Clone, Debug)]
pub struct DerivativeData<T: Real> {
    /// The kinematics of the last [`rnea_derivatives`] (`world_m_body`, `parent_m_body`), for
    /// [`crate::dynamics::frame_jacobian`] and [`crate::dynamics::frame_placement`].
    pub kinematics: Data<T>,
    /// World joint axes `S_i`.
    axis: Vec<Motion<T>>,
    velocity: Vec<Motion<T>>,
    acceleration: Vec<Motion<T>>,
    psi: Vec<Motion<T>>,
    w: Vec<Motion<T>>,
    u: Vec<Motion<T>>,
    /// Subtree sums: inertia, force, linear momentum and `C`.
    inertia: Vec<Inertia<T>>,
    force: Vec<Force<T>>,
    momentum: Vec<Vector3<T>>,
    coriolis: Vec<Matrix3<T>>,
    /// `rnea(q, qd, qdd)`.
    pub tau: DVector<T>,
    /// `dtau/dq`, `nv x nv`.
    pub dtau_dq: DMatrix<T>,
    /// `dtau/dqd`, `nv x nv`.
    pub dtau_dqd: DMatrix<T>,
    /// `dtau/dqdd = M(q)`, `nv x nv`.
    pub mass_matrix: DMatrix<T>,
    /// [`rnea_derivatives_contracted`]: `dtau/dq^T lambda`, `dtau/dqd^T lambda`, `M lambda`.
    pub dtau_dq_lambda: DVector<T>,
    pub dtau_dqd_lambda: DVector<T>,
    pub mass_lambda: DVector<T>,
    /// Its ancestor sums `Lambda_k` and subtree sums `X_j`, `Y_j`.
    lambda_sum: Vec<Motion<T>>,
    lambda_r: Vec<Force<T>>,
    lambda_s_ang: Vec<Vector3<T>>,
}

impl<T: Real> DerivativeData<T> {
    pub fn new(model: &Model) -> Self {
        let n = model.nv();
        Self {
            kinematics: Data::new(model),
            axis: vec![Motion::zero(); n],
            velocity: vec![Motion::zero(); n],
            acceleration: vec![Motion::zero(); n],
            psi: vec![Motion::zero(); n],
            w: vec![Motion::zero(); n],
            u: vec![Motion::zero(); n],
            inertia: vec![Inertia::zero(); n],
            force: vec![Force::zero(); n],
            momentum: vec![Vector3::zeros(); n],
            coriolis: vec![Matrix3::zeros(); n],
            tau: DVector::zeros(n),
            dtau_dq: DMatrix::zeros(n, n),
            dtau_dqd: DMatrix::zeros(n, n),
            mass_matrix: DMatrix::zeros(n, n),
            dtau_dq_lambda: DVector::zeros(n),
            dtau_dqd_lambda: DVector::zeros(n),
            mass_lambda: DVector::zeros(n),
            lambda_sum: vec![Motion::zero(); n],
            lambda_r: vec![Force::zero(); n],
            lambda_s_ang: vec![Vector3::zeros(); n],
        }
    }

    /// The world axis `S_i` of joint `i` from the last [`rnea_derivatives`].
    pub fn world_axis(&self, i: usize) -> &Motion<T> {
        &self.axis[i]
    }
}

fn sub_motion<T: Real>(a: &Motion<T>, b: &Motion<T>) -> Motion<T> {
    Motion {
        linear: a.linear - b.linear,
        angular: a.angular - b.angular,
    }
}

/// `Bc m = (2 b x P, C b)` for the subtree sums `P`, `C` and the angular part `b` of `m`.
#[inline(always)]
fn apply_b<T: Real>(momentum: &Vector3<T>, coriolis: &Matrix3<T>, m: &Motion<T>) -> Force<T> {
    Force {
        linear: cross(&m.angular, momentum) * lift::<T>(2.0),
        angular: mat_vec(coriolis, &m.angular),
    }
}

/// `C_k = -J [w] - [J w] + [w] J - 2 [h][nu]` of the module docs, without matrix products:
/// with `W = [w] J` (columns `w x J e_c`), `-J [w] = W^T` (`J` symmetric) and
/// `[h][nu] = nu h^T - (h . nu) 1`, `C_k = W + W^T - [J w] - 2 nu h^T + 2 (h . nu) 1`.
#[inline(always)]
fn coriolis_operator<T: Real>(
    j: &Matrix3<T>,
    om: &Vector3<T>,
    nu: &Vector3<T>,
    h: &Vector3<T>,
) -> Matrix3<T> {
    let two: T = lift(2.0);
    let w = Matrix3::from_columns(&[
        cross(om, &j.column(0).into_owned()),
        cross(om, &j.column(1).into_owned()),
        cross(om, &j.column(2).into_owned()),
    ]);
    let jw = skew(&mat_vec(j, om));
    let hn = h.dot(nu) * two;
    Matrix3::from_fn(|r, c| {
        let v = w[(r, c)] + w[(c, r)] - jw[(r, c)] - nu[r] * h[c] * two;
        if r == c {
            v + hn
        } else {
            v
        }
    })
}

/// `tau = rnea(q, qd, qdd)` and its derivatives `dtau/dq`, `dtau/dqd`, `M` (see the module docs),
/// into `data`. Also leaves the body placements of `q` in `data.kinematics`. No allocation.
pub fn rnea_derivatives<T: Real>(
    model: &Model,
    data: &mut DerivativeData<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
) {
    let two: T = lift(2.0);
    forward_pass(model, data, q, qd, qdd);
    // Backward: when body i is reached, its subtree sums are complete. Pairs that are not
    // on one path from the root stay zero.
    data.dtau_dq.fill(T::zero());
    data.dtau_dqd.fill(T::zero());
    data.mass_matrix.fill(T::zero());
    for i in (0..model.nv()).rev() {
        let s = data.axis[i];
        let BackwardTerms {
            r,
            s_ang,
            phi,
            psi_force,
        } = backward_terms(data, i);
        data.tau[i] = s.dot(&data.force[i]);
        // Entries of i against itself and its ancestors, both ways.
        let mut ancestor = Some(i);
        while let Some(j) = ancestor {
            let sj = &data.axis[j];
            data.dtau_dq[(i, j)] = -(data.u[j].dot(&r) + data.w[j].angular.dot(&s_ang));
            data.dtau_dqd[(i, j)] = sj.angular.dot(&s_ang) + data.psi[j].dot(&r) * two;
            data.mass_matrix[(i, j)] = sj.dot(&r);
            if j != i {
                data.dtau_dq[(j, i)] = sj.dot(&phi);
                data.dtau_dqd[(j, i)] = sj.dot(&psi_force);
                data.mass_matrix[(j, i)] = data.mass_matrix[(i, j)];
            }
            ancestor = model.joints[j].parent;
        }
        accumulate_subtree(model, data, i);
    }
}

/// The terms of body `i` in the backward pass, from its complete subtree sums: `r_i = Ic_i
/// S_i`, `s_ang` with `S_i . Bc_i m = m.angular . s_ang`, `phi_i = S_i x* F_i - Ic_i u_i -
/// Bc_i w_i` and `psi_force_i = Bc_i S_i + 2 Ic_i psi_i` (see the module docs).
struct BackwardTerms<T: Real> {
    r: Force<T>,
    s_ang: Vector3<T>,
    phi: Force<T>,
    psi_force: Force<T>,
}

#[inline(always)]
fn backward_terms<T: Real>(data: &DerivativeData<T>, i: usize) -> BackwardTerms<T> {
    let two: T = lift(2.0);
    let s = data.axis[i];
    let (ic, fc) = (&data.inertia[i], &data.force[i]);
    let (pc, cc) = (&data.momentum[i], &data.coriolis[i]);
    let r = ic.apply(&s);
    let s_ang = cross(pc, &s.linear) * two + mat_tr_vec(cc, &s.angular);
    let phi = {
        let a = s.cross_force(fc);
        let b = ic.apply(&data.u[i]);
        let c = apply_b(pc, cc, &data.w[i]);
        Force {
            linear: a.linear - b.linear - c.linear,
            angular: a.angular - b.angular - c.angular,
        }
    };
    let ic_psi = ic.apply(&data.psi[i]);
    let psi_force = apply_b(pc, cc, &s).add(&Force {
        linear: ic_psi.linear * two,
        angular: ic_psi.angular * two,
    });
    BackwardTerms {
        r,
        s_ang,
        phi,
        psi_force,
    }
}

/// Adds body `i`'s subtree sums into its parent's.
#[inline(always)]
fn accumulate_subtree<T: Real>(model: &Model, data: &mut DerivativeData<T>, i: usize) {
    if let Some(p) = model.joints[i].parent {
        let (ic, fc) = (data.inertia[i], data.force[i]);
        let (pc, cc) = (data.momentum[i], data.coriolis[i]);
        data.inertia[p] = data.inertia[p].add(&ic);
        data.force[p] = data.force[p].add(&fc);
        data.momentum[p] += pc;
        data.coriolis[p] += cc;
    }
}

/// The contracted derivatives `dtau/dq^T lambda`, `dtau/dqd^T lambda` and `M lambda` (into
/// `data.dtau_dq_lambda`, `data.dtau_dqd_lambda`, `data.mass_lambda`), and `tau`, in `O(n)`
/// rather than the `O(n d)` of the matrices of [`rnea_derivatives`] and their products. With
/// the ancestor sums `Lambda_k = sum_{i <= k} lambda_i S_i` and the subtree sums
/// `X_j = sum_{i >= j} lambda_i r_i`, `Y_j = sum_{i >= j} lambda_i s_ang_i` (the terms of the
/// backward pass, see the module docs), column `j` of each matrix contracted with `lambda` is
///
/// ```text
/// (dtau/dq^T lambda)_j  = -(u_j . X_j + w_j.angular . Y_j) + Lambda_lambda(j) . phi_j
/// (dtau/dqd^T lambda)_j = S_j.angular . Y_j + 2 psi_j . X_j + Lambda_lambda(j) . psi_force_j
/// (M lambda)_j          = S_j . X_j + Lambda_lambda(j) . r_j
/// ```
///
/// (rows `i >= j` through the subtree sums, rows `i < j` through the ancestor sum). Leaves
/// `Lambda_k` in `data` for [`frame_wrench_derivative_contracted`]. No allocation.
pub fn rnea_derivatives_contracted<T: Real>(
    model: &Model,
    data: &mut DerivativeData<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
    lambda: &[T],
) {
    let two: T = lift(2.0);
    forward_pass(model, data, q, qd, qdd);
    for (i, joint) in model.joints.iter().enumerate() {
        let own = data.axis[i].scale(lambda[i]);
        data.lambda_sum[i] = match joint.parent {
            Some(p) => data.lambda_sum[p].add(&own),
            None => own,
        };
        data.lambda_r[i] = Force::zero();
        data.lambda_s_ang[i] = Vector3::zeros();
    }
    for i in (0..model.nv()).rev() {
        let s = data.axis[i];
        let t = backward_terms(data, i);
        data.tau[i] = s.dot(&data.force[i]);
        let x = data.lambda_r[i].add(&Force {
            linear: t.r.linear * lambda[i],
            angular: t.r.angular * lambda[i],
        });
        let y = data.lambda_s_ang[i] + t.s_ang * lambda[i];
        let (mut g_q, mut g_qd, mut m_l) = (
            -(data.u[i].dot(&x) + data.w[i].angular.dot(&y)),
            s.angular.dot(&y) + data.psi[i].dot(&x) * two,
            s.dot(&x),
        );
        if let Some(p) = model.joints[i].parent {
            let above = &data.lambda_sum[p];
            g_q += above.dot(&t.phi);
            g_qd += above.dot(&t.psi_force);
            m_l += above.dot(&t.r);
            data.lambda_r[p] = data.lambda_r[p].add(&x);
            data.lambda_s_ang[p] += y;
        }
        data.dtau_dq_lambda[i] = g_q;
        data.dtau_dqd_lambda[i] = g_qd;
        data.mass_lambda[i] = m_l;
        accumulate_subtree(model, data, i);
    }
}

/// The forward pass of [`rnea_derivatives`]: placements, axes, velocities, accelerations and
/// the per-body terms (`psi`, `w`, `u`, inertia, force, momentum, `C`) before the subtree sums.
fn forward_pass<T: Real>(
    model: &Model,
    data: &mut DerivativeData<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
) {
    let base_acceleration = Motion {
        linear: -lift_vec::<T>(&model.gravity),
        angular: Vector3::zeros(),
    };
    for (i, joint) in model.joints.iter().enumerate() {
        let x = parent_m_body(joint, q[i]);
        let (placement, v_p, a_p) = match joint.parent {
            Some(p) => (
                data.kinematics.world_m_body[p].compose(&x),
                data.velocity[p],
                data.acceleration[p],
            ),
            None => (x, Motion::zero(), base_acceleration),
        };
        let s = placement.act_motion(&joint_axis::<T>(joint));
        let v = v_p.add(&s.scale(qd[i]));
        let psi = v_p.cross_motion(&s);
        let a = a_p.add(&s.scale(qdd[i])).add(&psi.scale(qd[i]));
        let w = s.cross_motion(&v_p);
        let u = sub_motion(&s.cross_motion(&a_p), &w.cross_motion(&v_p));
        let inertia = placement.act_inertia(&joint.inertia.lift::<T>());
        let p = inertia.apply(&v);
        let j = &inertia.rotational;
        let (om, nu) = (&v.angular, &v.linear);
        let coriolis = coriolis_operator(j, om, nu, &inertia.first_moment);
        data.kinematics.parent_m_body[i] = x;
        data.kinematics.world_m_body[i] = placement;
        data.axis[i] = s;
        data.velocity[i] = v;
        data.acceleration[i] = a;
        data.psi[i] = psi;
        data.w[i] = w;
        data.u[i] = u;
        data.force[i] = inertia.apply(&a).add(&v.cross_force(&p));
        data.momentum[i] = p.linear;
        data.coriolis[i] = coriolis;
        data.inertia[i] = inertia;
    }
}

/// The world-axes force and moment `(f, n)` of a contact's wrench components `wrench` (its
/// rows of the 6-D frame wrench, [`Contact::rows`]).
pub fn contact_wrench<T: Real>(contact: &Contact, wrench: &[T]) -> (Vector3<T>, Vector3<T>) {
    let mut six = [T::zero(); 6];
    for (k, &r) in contact.rows().iter().enumerate() {
        six[r] = wrench[k];
    }
    (
        Vector3::new(six[0], six[1], six[2]),
        Vector3::new(six[3], six[4], six[5]),
    )
}

/// For joint axis `sj` and the wrench `(f, n)` at `p`: the wrench turned by the joint, as a
/// force at the world origin, and the growing moment arm (see [`frame_wrench_derivative`]).
#[inline(always)]
fn turned_and_arm<T: Real>(
    sj: &Motion<T>,
    p: &Vector3<T>,
    f: &Vector3<T>,
    n: &Vector3<T>,
) -> (Force<T>, Force<T>) {
    let (fw, nw) = (cross(f, &sj.angular), cross(n, &sj.angular));
    let turned = Force {
        linear: fw,
        angular: nw + cross(p, &fw),
    };
    let arm = Force {
        linear: Vector3::zeros(),
        angular: cross(&(sj.linear + cross(&sj.angular, p)), f),
    };
    (turned, arm)
}

/// Adds `scale * d (J^T F) / dq` to `out` (`nv x nv`), for the world-aligned wrench
/// `F = (f, n)` applied at the origin of `frame` (`J` its world-aligned Jacobian, linear rows
/// first), at the placements and axes of the last [`rnea_derivatives`] in `data`.
pub fn frame_wrench_derivative<T: Real>(
    model: &Model,
    data: &DerivativeData<T>,
    frame: usize,
    f: &Vector3<T>,
    n: &Vector3<T>,
    scale: T,
    out: &mut DMatrix<T>,
) {
    let p = frame_placement(model, &data.kinematics, frame).translation;
    let mut j_opt = model.frames[frame].body;
    while let Some(j) = j_opt {
        let (turned, arm) = turned_and_arm(&data.axis[j], &p, f, n);
        // i = j and the descendants of j on the support: turned; the ancestors of j: arm.
        let mut i_opt = model.frames[frame].body;
        let mut below = true;
        while let Some(i) = i_opt {
            let si = &data.axis[i];
            let value = if below { si.dot(&turned) } else { si.dot(&arm) };
            out[(i, j)] += value * scale;
            if i == j {
                below = false;
            }
            i_opt = model.joints[i].parent;
        }
        j_opt = model.joints[j].parent;
    }
}

/// Adds `scale * lambda^T d (J^T F) / dq` to `out` (length `nv`), after
/// [`rnea_derivatives_contracted`] with this `lambda` (its ancestor sums `Lambda_k`): for `j` on
/// the frame's support, row `i >= j` gives `S_i . turned_j` and row `i < j` gives `S_i . arm_j`
/// (see [`frame_wrench_derivative`]), so the contraction is
/// `(Lambda_body - Lambda_lambda(j)) . turned_j + Lambda_lambda(j) . arm_j`, `O(depth)`.
pub fn frame_wrench_derivative_contracted<T: Real>(
    model: &Model,
    data: &DerivativeData<T>,
    frame: usize,
    f: &Vector3<T>,
    n: &Vector3<T>,
    scale: T,
    out: &mut DVector<T>,
) {
    let Some(body) = model.frames[frame].body else {
        return;
    };
    let p = frame_placement(model, &data.kinematics, frame).translation;
    let total = data.lambda_sum[body];
    let mut j_opt = Some(body);
    while let Some(j) = j_opt {
        let (turned, arm) = turned_and_arm(&data.axis[j], &p, f, n);
        let parent = model.joints[j].parent;
        let value = match parent {
            Some(a) => {
                let above = &data.lambda_sum[a];
                sub_motion(&total, above).dot(&turned) + above.dot(&arm)
            }
            None => total.dot(&turned),
        };
        out[j] += value * scale;
        j_opt = parent;
    }
}

/// `lambda_w^T d (W_c(q) F) / dq` of one contact, added to `out` (length `nv`): with
/// `v = W_c^T lambda_w`, column `j` of [`cone_derivative`] contracted is `v . F'_j`, `O(depth)`.
/// `world_cone` is `W_c(q)` (`rows x dim`).
pub fn cone_derivative_contracted<T: Real>(
    model: &Model,
    data: &DerivativeData<T>,
    contact: &Contact,
    world_cone: &DMatrixView<T>,
    wrench: &[T],
    lambda: &[T],
    out: &mut DVector<T>,
) {
    let (f, n) = contact_wrench(contact, wrench);
    let rows = contact.rows();
    let planar = rows.len() == 3;
    let mut v = [T::zero(); 6];
    for (c, &row) in rows.iter().enumerate() {
        let mut s = T::zero();
        for (r, &l) in lambda.iter().enumerate() {
            s += world_cone[(r, c)] * l;
        }
        v[row] = s;
    }
    let mut j_opt = model.frames[contact.frame].body;
    while let Some(j) = j_opt {
        let w = &data.axis[j].angular;
        let fw = cross(&f, w);
        let mut s = v[0] * fw.x + v[1] * fw.y + v[2] * fw.z;
        if !planar {
            let nw = cross(&n, w);
            s += v[3] * nw.x + v[4] * nw.y + v[5] * nw.z;
        }
        out[j] += s;
        j_opt = model.joints[j].parent;
    }
}

/// `d (W_c(q) F) / dq` of one contact (eq. 6; `W_c` from [`crate::WrenchCone::world_matrix`]),
/// into the columns of `out` (`cone rows x nv`, overwritten): `W_c(q) F'_j` where `F'_j` is the
/// wrench turned by joint `j`'s world axis (`(f x w_j, n x w_j)`; for the planar cone only the
/// force turns, as `W_c` keeps the pitch moment), for `j` on the support of the contact frame.
/// `world_cone` is `W_c(q)`; the placements and axes are those of the last [`rnea_derivatives`].
pub fn cone_derivative<T: Real>(
    model: &Model,
    data: &DerivativeData<T>,
    contact: &Contact,
    world_cone: &DMatrix<T>,
    wrench: &[T],
    out: &mut DMatrix<T>,
) {
    out.fill(T::zero());
    let (f, n) = contact_wrench(contact, wrench);
    let rows = contact.rows();
    let planar = rows.len() == 3;
    let mut turned = [T::zero(); 6];
    let mut j_opt = model.frames[contact.frame].body;
    while let Some(j) = j_opt {
        let w = &data.axis[j].angular;
        let fw = cross(&f, w);
        let nw = if planar {
            Vector3::zeros()
        } else {
            cross(&n, w)
        };
        for k in 0..3 {
            turned[k] = fw[k];
            turned[3 + k] = nw[k];
        }
        for r in 0..world_cone.nrows() {
            let mut s = T::zero();
            for (c, &row) in rows.iter().enumerate() {
                s += world_cone[(r, c)] * turned[row];
            }
            out[(r, j)] = s;
        }
        j_opt = model.joints[j].parent;
    }
}

/// The Hessian in `qd` of `lambda^T rnea(q, qd, qdd)` (`nv x nv`, into `out`), which depends on
/// `q` and `lambda` only: inverse dynamics is affine in `qdd` and quadratic in `qd`. Runs the
/// kinematics of `q` in `data`; no allocation.
///
/// With `Lambda_k = sum_{i <= k} lambda_i S_i` (world axes), `lambda^T tau = sum_k Lambda_k .
/// f_k`, `f_k = I_k a_k + v_k x* I_k v_k`, `v_k = sum_{j <= k} S_j qd_j` and, at `qdd = 0`
/// without gravity, `a_k = sum_{l < j <= k} (S_l x S_j) qd_l qd_j`. So, with the subtree sums
/// `P_j = sum_{k >= j} I_k Lambda_k` and `B_k(a, b) = Lambda_k . (a x* I_k b) = -(a x
/// Lambda_k) . (I_k b)`:
///
/// ```text
/// H_lj += P_j . (S_l x S_j)                         for l a strict ancestor of j (both ways)
/// H_jl += B_k(S_j, S_l) + B_k(S_l, S_j)             for every body k and j, l <= k
/// ```
///
/// `O(sum_k depth_k^2)`, against `nv (nv + 1) / 2` inverse-dynamics passes for second
/// differences.
pub fn velocity_hessian<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &DVector<T>,
    lambda: &[T],
    out: &mut DMatrix<T>,
) {
    let n = model.nv();
    forward_kinematics(model, data, q);
    for (i, joint) in model.joints.iter().enumerate() {
        let x = data.world_m_body[i];
        let s = x.act_motion(&joint_axis::<T>(joint));
        let lam = match joint.parent {
            Some(p) => data.velocity[p].add(&s.scale(lambda[i])),
            None => s.scale(lambda[i]),
        };
        let inertia = x.act_inertia(&joint.inertia.lift::<T>());
        data.world_axis[i] = s;
        data.world_inertia[i] = inertia;
        // Scratch: Lambda_k in `velocity`, I_k Lambda_k (then P_k) in `force`.
        data.velocity[i] = lam;
        data.force[i] = inertia.apply(&lam);
    }
    for i in (0..n).rev() {
        if let Some(p) = model.joints[i].parent {
            let child = data.force[i];
            data.force[p] = data.force[p].add(&child);
        }
    }
    out.fill(T::zero());
    for k in 0..n {
        let (lam, inertia) = (data.velocity[k], data.world_inertia[k]);
        let mut j_opt = Some(k);
        while let Some(j) = j_opt {
            let sj = data.world_axis[j];
            let (mj, gj) = (sj.cross_motion(&lam), inertia.apply(&sj));
            let mut l_opt = Some(j);
            while let Some(l) = l_opt {
                let sl = data.world_axis[l];
                let mut value = if l == j {
                    -(mj.dot(&gj) * lift::<T>(2.0))
                } else {
                    -(mj.dot(&inertia.apply(&sl)) + sl.cross_motion(&lam).dot(&gj))
                };
                if k == j && l != j {
                    // The acceleration term, once per pair (l, j) (here j = k).
                    value += sl.cross_motion(&sj).dot(&data.force[j]);
                }
                out[(j, l)] += value;
                if l != j {
                    out[(l, j)] += value;
                }
                l_opt = model.joints[l].parent;
            }
            j_opt = model.joints[j].parent;
        }
    }
}
