//! Rigid-body kinematics and dynamics on a [`Model`], generic over the scalar.
//!
//! The algorithms are free functions `fn(&Model, &mut Data<T>, ...)`, as in Pinocchio:
//!
//! - [`forward_kinematics`]: the placements `oMi` of every body.
//! - [`rnea`]: inverse dynamics `tau = M(q) qdd + b(q, qd)` (Featherstone's recursive
//!   Newton-Euler algorithm, in body frames, with gravity as a base acceleration `-g`).
//!   [`bias`] is `b(q, qd) = rnea(q, qd, 0)` (Coriolis, centrifugal and gravity terms) and
//!   [`gravity`] is `g(q) = rnea(q, 0, 0)`.
//! - [`crba`]: the joint-space inertia `M(q)` by the composite rigid-body algorithm, in world
//!   axes so that each entry is a single 6-D dot product `M_ij = S_i . (Ic_j S_j)`.
//! - [`frame_jacobian`]: the 6 x nv Jacobian of a frame's origin, world-aligned, linear rows
//!   first (Pinocchio's `LOCAL_WORLD_ALIGNED`).
//! - [`frame_jdot_qd`]: `Jdot qd`, the classical acceleration of the frame origin at `qdd = 0`
//!   (Pinocchio's `getFrameClassicalAcceleration`, MuJoCo's `mj_jacDot * qvel`).
//! - [`center_of_mass`] and [`com_jacobian`].
//!
//! Derivatives of all of these come from running them on dual numbers (see
//! [`crate::derivatives`]).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, Vector3, Vector6};

use crate::model::{Joint, JointKind, Model};
use crate::spatial::{cross, lift, lift_vec, mat_mat, mat_vec, Force, Inertia, Motion, Real, Se3};

/// The scratch space of the algorithms, sized for one model.
#[derive(Clone, Debug)]
pub struct Data<T: Real> {
    /// Placement of body `i` in its parent body's frame.
    pub parent_m_body: Vec<Se3<T>>,
    /// Placement of body `i` in the world.
    pub world_m_body: Vec<Se3<T>>,
    /// Body twists and accelerations in body frames (from the last [`rnea`] or acceleration pass).
    pub velocity: Vec<Motion<T>>,
    pub acceleration: Vec<Motion<T>>,
    pub(crate) force: Vec<Force<T>>,
    /// World-frame (composite) inertias of the last [`crba`] or [`com_jacobian`].
    pub(crate) world_inertia: Vec<Inertia<T>>,
    /// World-frame joint motion subspaces (unit twists) of the last pass that computed them.
    pub(crate) world_axis: Vec<Motion<T>>,
    pub tau: DVector<T>,
    pub mass_matrix: DMatrix<T>,
}

impl<T: Real> Data<T> {
    pub fn new(model: &Model) -> Self {
        let n = model.nv();
        Self {
            parent_m_body: vec![Se3::identity(); n],
            world_m_body: vec![Se3::identity(); n],
            velocity: vec![Motion::zero(); n],
            acceleration: vec![Motion::zero(); n],
            force: vec![Force::zero(); n],
            world_inertia: vec![Inertia::zero(); n],
            world_axis: vec![Motion::zero(); n],
            tau: DVector::zeros(n),
            mass_matrix: DMatrix::zeros(n, n),
        }
    }
}

/// The unit twist of a joint in its own frame (its motion subspace `S_i`).
#[inline(always)]
pub(crate) fn joint_axis<T: Real>(joint: &Joint) -> Motion<T> {
    let a = lift_vec(&joint.axis);
    if joint.kind == JointKind::Prismatic {
        Motion {
            linear: a,
            angular: Vector3::zeros(),
        }
    } else {
        Motion {
            linear: Vector3::zeros(),
            angular: a,
        }
    }
}

/// Rotation about a unit axis, with the common coordinate axes special-cased.
#[inline(always)]
fn joint_rotation<T: Real>(axis: &Vector3<f64>, q: T) -> Matrix3<T> {
    let (s, c) = q.sin_cos();
    let (o, z) = (T::one(), T::zero());
    match (axis.x, axis.y, axis.z) {
        (1.0, 0.0, 0.0) => Matrix3::new(o, z, z, z, c, -s, z, s, c),
        (0.0, 1.0, 0.0) => Matrix3::new(c, z, s, z, o, z, -s, z, c),
        (0.0, 0.0, 1.0) => Matrix3::new(c, -s, z, s, c, z, z, z, o),
        _ => crate::spatial::axis_angle(&lift_vec(axis), q),
    }
}

/// Placement of a body in its parent's frame at joint position `q`.
#[inline(always)]
pub(crate) fn parent_m_body<T: Real>(joint: &Joint, q: T) -> Se3<T> {
    let p = joint.placement.lift::<T>();
    if joint.kind == JointKind::Prismatic {
        Se3::new(
            p.rotation,
            mat_vec(&p.rotation, &lift_vec::<T>(&joint.axis)) * q + p.translation,
        )
    } else {
        // About a coordinate axis k, R_p R_k(q) keeps column k of R_p and turns the other two
        // (12 products instead of 27).
        let (s, c) = q.sin_cos();
        let r = &p.rotation;
        let turn = |a: usize, b: usize| {
            let (ca, cb) = (r.column(a).into_owned(), r.column(b).into_owned());
            (ca * c + cb * s, cb * c - ca * s)
        };
        let rotation = match (joint.axis.x, joint.axis.y, joint.axis.z) {
            (1.0, 0.0, 0.0) => {
                let (c1, c2) = turn(1, 2);
                Matrix3::from_columns(&[r.column(0).into_owned(), c1, c2])
            }
            (0.0, 1.0, 0.0) => {
                let (c2, c0) = turn(2, 0);
                Matrix3::from_columns(&[c0, r.column(1).into_owned(), c2])
            }
            (0.0, 0.0, 1.0) => {
                let (c0, c1) = turn(0, 1);
                Matrix3::from_columns(&[c0, c1, r.column(2).into_owned()])
            }
            _ => mat_mat(r, &joint_rotation(&joint.axis, q)),
        };
        Se3::new(rotation, p.translation)
    }
}

/// Computes the placement of every body.
pub fn forward_kinematics<T: Real>(model: &Model, data: &mut Data<T>, q: &DVector<T>) {
    for (i, joint) in model.joints.iter().enumerate() {
        let x = parent_m_body(joint, q[i]);
        data.world_m_body[i] = match joint.parent {
            Some(p) => data.world_m_body[p].compose(&x),
            None => x,
        };
        data.parent_m_body[i] = x;
    }
}

/// Velocities and accelerations of every body, in body frames, with the world accelerating at
/// `base_acceleration` (use `-g` for dynamics, zero for kinematics), at the placements
/// `parent_m_body` already in `data` (from [`forward_kinematics`]).
fn placed_velocity_acceleration_pass<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
    base_acceleration: Vector3<T>,
) {
    let world_acceleration = Motion {
        linear: base_acceleration,
        angular: Vector3::zeros(),
    };
    for (i, joint) in model.joints.iter().enumerate() {
        let x = data.parent_m_body[i];
        let s = joint_axis::<T>(joint);
        let joint_velocity = s.scale(qd[i]);
        let (v_parent, a_parent) = match joint.parent {
            Some(p) => (data.velocity[p], data.acceleration[p]),
            None => (Motion::zero(), world_acceleration),
        };
        let v = x.act_inv_motion(&v_parent).add(&joint_velocity);
        let a = x
            .act_inv_motion(&a_parent)
            .add(&s.scale(qdd[i]))
            .add(&v.cross_motion(&joint_velocity));
        data.velocity[i] = v;
        data.acceleration[i] = a;
    }
}

/// Inverse dynamics: `tau = M(q) qdd + b(q, qd)`. The result is also left in `data.tau`.
pub fn rnea<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
) -> &'d DVector<T> {
    forward_kinematics(model, data, q);
    placed_rnea(model, data, qd, qdd, -lift_vec::<T>(&model.gravity))
}

/// [`rnea`] at the placements of an earlier pass at the same `q` in `data` (no kinematics),
/// with the world accelerating at `base_acceleration` (`-g` for [`rnea`]; zero gives
/// `M qdd + C(q, qd) qd`, which is quadratic in `qd` at `qdd = 0`). Left in `data.tau`.
pub fn placed_rnea<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
    base_acceleration: Vector3<T>,
) -> &'d DVector<T> {
    placed_velocity_acceleration_pass(model, data, qd, qdd, base_acceleration);
    for (i, joint) in model.joints.iter().enumerate() {
        let inertia = joint.inertia.lift::<T>();
        let v = &data.velocity[i];
        data.force[i] = inertia
            .apply(&data.acceleration[i])
            .add(&v.cross_force(&inertia.apply(v)));
    }
    for (i, joint) in model.joints.iter().enumerate().rev() {
        data.tau[i] = joint_axis::<T>(joint).dot(&data.force[i]);
        if let Some(p) = joint.parent {
            let to_parent = data.parent_m_body[i].act_force(&data.force[i]);
            data.force[p] = data.force[p].add(&to_parent);
        }
    }
    &data.tau
}

/// `b(q, qd)`: Coriolis, centrifugal and gravity terms, `rnea(q, qd, 0)`.
pub fn bias<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
) -> &'d DVector<T> {
    let zero = DVector::zeros(model.nv());
    rnea(model, data, q, qd, &zero)
}

/// `g(q)`: the generalized gravity, `rnea(q, 0, 0)`.
pub fn gravity<'d, T: Real>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &DVector<T>,
) -> &'d DVector<T> {
    let zero = DVector::zeros(model.nv());
    rnea(model, data, q, &zero, &zero)
}

/// Fills `world_axis` (unit joint twists in world axes) from `world_m_body`.
fn world_axes<T: Real>(model: &Model, data: &mut Data<T>) {
    for (i, joint) in model.joints.iter().enumerate() {
        data.world_axis[i] = data.world_m_body[i].act_motion(&joint_axis::<T>(joint));
    }
}

/// Fills `world_inertia` with composite (subtree) inertias in world axes.
fn world_composite_inertias<T: Real>(model: &Model, data: &mut Data<T>) {
    for (i, joint) in model.joints.iter().enumerate() {
        data.world_inertia[i] = data.world_m_body[i].act_inertia(&joint.inertia.lift::<T>());
    }
    for (i, joint) in model.joints.iter().enumerate().rev() {
        if let Some(p) = joint.parent {
            let child = data.world_inertia[i];
            data.world_inertia[p] = data.world_inertia[p].add(&child);
        }
    }
}

/// The joint-space inertia matrix `M(q)` (full, symmetric). Also left in `data.mass_matrix`.
pub fn crba<'d, T: Real>(model: &Model, data: &'d mut Data<T>, q: &DVector<T>) -> &'d DMatrix<T> {
    forward_kinematics(model, data, q);
    placed_crba(model, data)
}

/// [`crba`] at the placements of an earlier pass at the same `q` in `data` (no kinematics; the
/// same arithmetic, so the same bits). Also left in `data.mass_matrix`.
pub fn placed_crba<'d, T: Real>(model: &Model, data: &'d mut Data<T>) -> &'d DMatrix<T> {
    world_axes(model, data);
    world_composite_inertias(model, data);
    for i in (0..model.nv()).rev() {
        let momentum = data.world_inertia[i].apply(&data.world_axis[i]);
        let mut ancestor = Some(i);
        while let Some(k) = ancestor {
            let m_ki = data.world_axis[k].dot(&momentum);
            data.mass_matrix[(k, i)] = m_ki;
            data.mass_matrix[(i, k)] = m_ki;
            ancestor = model.joints[k].parent;
        }
    }
    &data.mass_matrix
}

/// The world placement of a frame, after [`forward_kinematics`] (or any pass that runs it).
pub fn frame_placement<T: Real>(model: &Model, data: &Data<T>, frame: usize) -> Se3<T> {
    let f = &model.frames[frame];
    let placement = f.placement.lift::<T>();
    match f.body {
        Some(b) => data.world_m_body[b].compose(&placement),
        None => placement,
    }
}

/// The world-aligned 6 x nv Jacobian of a frame's origin (linear rows first), after
/// [`forward_kinematics`]. Writes into `jacobian`, which must be 6 x nv.
pub fn frame_jacobian<T: Real>(
    model: &Model,
    data: &Data<T>,
    frame: usize,
    jacobian: &mut DMatrix<T>,
) {
    let nr = jacobian.nrows();
    assert!(nr >= 6, "frame_jacobian writes 6 rows");
    jacobian.fill(T::zero());
    let point = frame_origin(model, data, frame);
    let columns = jacobian.as_mut_slice();
    let mut ancestor = model.frames[frame].body;
    while let Some(k) = ancestor {
        let s = data.world_m_body[k].act_motion(&joint_axis::<T>(&model.joints[k]));
        let linear = s.linear + cross(&s.angular, &point);
        let column = &mut columns[nr * k..nr * k + 6];
        for r in 0..3 {
            column[r] = linear[r];
            column[r + 3] = s.angular[r];
        }
        ancestor = model.joints[k].parent;
    }
}

/// The world position of a frame's origin: the translation of [`frame_placement`], by the same
/// operations (so the same bits), without its rotation product.
fn frame_origin<T: Real>(model: &Model, data: &Data<T>, frame: usize) -> Vector3<T> {
    let f = &model.frames[frame];
    let t = lift_vec::<T>(&f.placement.translation);
    match f.body {
        Some(b) => {
            let w = &data.world_m_body[b];
            mat_vec(&w.rotation, &t) + w.translation
        }
        None => t,
    }
}

/// [`frame_jacobian`] from `q`, with the kinematics of the frame's supporting chain only (the
/// root-to-frame bodies, as Pinocchio's `computeFrameJacobian`), not the whole tree:
/// `data.world_m_body` and `data.parent_m_body` are updated on that chain and left stale
/// elsewhere. No allocation.
pub fn frame_jacobian_from_q<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &DVector<T>,
    frame: usize,
    jacobian: &mut DMatrix<T>,
) {
    place_frame_chain(model, data, q, frame);
    frame_jacobian(model, data, frame, jacobian);
}

/// The kinematics of a frame's supporting chain only (see [`frame_jacobian_from_q`]), enough
/// for [`frame_placement`] and [`frame_jacobian`] of that frame. No allocation.
pub fn place_frame_chain<T: Real>(model: &Model, data: &mut Data<T>, q: &DVector<T>, frame: usize) {
    if let Some(body) = model.frames[frame].body {
        place_chain(model, data, q, body);
    }
}

/// The placements of body `k` and of its ancestors (parents first): the chain is collected
/// leaf to root on the stack (up to 64 bodies; deeper chains recurse), then placed root first.
fn place_chain<T: Real>(model: &Model, data: &mut Data<T>, q: &DVector<T>, k: usize) {
    let mut chain = [0usize; 64];
    let (mut len, mut at) = (0, Some(k));
    while let Some(b) = at {
        if len == chain.len() {
            place_chain(model, data, q, b);
            break;
        }
        chain[len] = b;
        len += 1;
        at = model.joints[b].parent;
    }
    for &b in chain[..len].iter().rev() {
        place_body(model, data, q[b], b);
    }
}

/// The placements of body `b` at joint position `qb`, its parent's being current.
#[inline(always)]
fn place_body<T: Real>(model: &Model, data: &mut Data<T>, qb: T, b: usize) {
    let joint = &model.joints[b];
    let x = parent_m_body(joint, qb);
    data.world_m_body[b] = match joint.parent {
        Some(p) => data.world_m_body[p].compose(&x),
        None => x,
    };
    data.parent_m_body[b] = x;
}

/// The bodies whose placements fix a frame's origin, for [`OriginChain::origin`]: the frame's
/// supporting chain without its trailing revolute joints that sit at their parent's origin
/// (a zero joint translation, and a zero frame offset below them). Such a joint turns the
/// bodies below it but moves no origin: `t_b = R_p 0 + t_p` is `t_p` (to the sign of a zero
/// component), so its `sin`/`cos` and rotation products are skipped. On the planar Draco the
/// body frame's chain (`virtual_x`, `virtual_z`, `virtual_ry`) drops `virtual_ry`: the origin
/// is two prismatic placements, no trigonometry.
#[derive(Debug, Clone, PartialEq)]
pub struct OriginChain {
    /// Root first; the frame's body last unless trailing joints were dropped.
    bodies: Vec<usize>,
    /// The frame's offset in its body when it is not zero (else `None`: the origin is the last
    /// body's translation).
    offset: Option<Vector3<f64>>,
    /// The origin when `bodies` is empty (a frame on the world, or a chain of such joints).
    fixed: Vector3<f64>,
}

impl OriginChain {
    pub fn new(model: &Model, frame: usize) -> Self {
        let f = &model.frames[frame];
        let t = f.placement.translation;
        let offset = (t != Vector3::zeros()).then_some(t);
        let mut last = f.body;
        if offset.is_none() {
            while let Some(b) = last {
                let j = &model.joints[b];
                if j.kind == JointKind::Prismatic || j.placement.translation != Vector3::zeros() {
                    break;
                }
                last = j.parent;
            }
        }
        let mut bodies = Vec::new();
        while let Some(b) = last {
            bodies.push(b);
            last = model.joints[b].parent;
        }
        bodies.reverse();
        let fixed = if f.body.is_none() {
            t
        } else {
            Vector3::zeros()
        };
        Self {
            bodies,
            offset,
            fixed,
        }
    }

    /// The bodies placed, root first.
    pub fn bodies(&self) -> &[usize] {
        &self.bodies
    }

    /// The frame's origin in the world at `q` (the translation of [`frame_placement`] after
    /// [`place_frame_chain`], to the sign of a zero component), placing only `self`'s bodies:
    /// `data`'s placements of those are updated, the others left stale, and so is the last
    /// body's when the frame has no offset (its translation is the origin: its rotation
    /// product is skipped). No allocation.
    pub fn origin<T: Real>(&self, model: &Model, data: &mut Data<T>, q: &[T]) -> Vector3<T> {
        let Some((&last, chain)) = self.bodies.split_last() else {
            return lift_vec(&self.fixed);
        };
        for &b in chain {
            place_body(model, data, q[b], b);
        }
        match &self.offset {
            None => {
                // The translation of `place_body`'s `compose`, alone.
                let joint = &model.joints[last];
                let x = parent_m_body(joint, q[last]);
                match joint.parent {
                    Some(p) => {
                        let w = &data.world_m_body[p];
                        mat_vec(&w.rotation, &x.translation) + w.translation
                    }
                    None => x.translation,
                }
            }
            Some(t) => {
                place_body(model, data, q[last], last);
                let w = &data.world_m_body[last];
                mat_vec(&w.rotation, &lift_vec(t)) + w.translation
            }
        }
    }
}

/// `Jdot qd` of a frame: the classical acceleration of its origin at `qdd = 0`, world-aligned,
/// linear part first. Runs the kinematics itself.
pub fn frame_jdot_qd<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    frame: usize,
) -> Vector6<T> {
    let zero = DVector::zeros(model.nv());
    frame_classical_acceleration(model, data, q, qd, &zero, frame)
}

/// The classical acceleration of a frame origin (world-aligned, linear first) for `(q, qd, qdd)`.
pub fn frame_classical_acceleration<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &DVector<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
    frame: usize,
) -> Vector6<T> {
    forward_kinematics(model, data, q);
    placed_frame_classical_acceleration(model, data, qd, qdd, frame)
}

/// [`frame_classical_acceleration`] at the placements of an earlier pass at the same `q` in
/// `data` (no kinematics; the same arithmetic, so the same bits).
pub fn placed_frame_classical_acceleration<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    qd: &DVector<T>,
    qdd: &DVector<T>,
    frame: usize,
) -> Vector6<T> {
    placed_velocity_acceleration_pass(model, data, qd, qdd, Vector3::zeros());
    let f = &model.frames[frame];
    let Some(body) = f.body else {
        return Vector6::zeros();
    };
    let placement = f.placement.lift::<T>();
    let v = placement.act_inv_motion(&data.velocity[body]);
    let a = placement.act_inv_motion(&data.acceleration[body]);
    let rotation = data.world_m_body[body].rotation * placement.rotation;
    let linear = rotation * (a.linear + cross(&v.angular, &v.linear));
    let angular = rotation * a.angular;
    Vector6::new(
        linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
    )
}

/// The whole-body centre of mass (links welded to the world included). Runs the kinematics.
pub fn center_of_mass<T: Real>(model: &Model, data: &mut Data<T>, q: &DVector<T>) -> Vector3<T> {
    forward_kinematics(model, data, q);
    let world = model.world_inertia.lift::<T>();
    let (mut mass, mut moment) = (world.mass, world.first_moment);
    for (i, joint) in model.joints.iter().enumerate() {
        let x = &data.world_m_body[i];
        let m: T = lift(joint.inertia.mass);
        moment += x.rotation * lift_vec::<T>(&joint.inertia.first_moment) + x.translation * m;
        mass += m;
    }
    moment / mass
}

/// The centre of mass and its 3 x nv Jacobian. Runs the kinematics.
///
/// Column `k` is `(a_k x h_k + m_k v_k) / m`, where `(v_k, a_k)` is joint `k`'s unit twist in
/// world axes and `(m_k, h_k)` the mass and first moment of the subtree it moves.
pub fn com_jacobian<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    q: &DVector<T>,
) -> (Vector3<T>, Matrix3xX<T>) {
    let com = center_of_mass(model, data, q);
    world_axes(model, data);
    world_composite_inertias(model, data);
    let total: T = lift(model.total_mass());
    let mut jacobian = Matrix3xX::zeros(model.nv());
    for k in 0..model.nv() {
        let s = &data.world_axis[k];
        let sub = &data.world_inertia[k];
        let column = (cross(&s.angular, &sub.first_moment) + s.linear * sub.mass) / total;
        jacobian.set_column(k, &column);
    }
    (com, jacobian)
}
