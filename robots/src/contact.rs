//! Contacts: the pose error `phi(q)`, the contact Jacobian `J_c`, `Jdot_c qd`, and the contact
//! wrench cones `W_c(q) F_c <= 0` (paper eqs. 4 and 6).
//!
//! A contact is a frame at the **centre of the sole**: the point where the cone is written and
//! where the wrench `F_c` is taken. `J_c` is the world-aligned Jacobian of that point, so that
//! `J_c^T F_c` is the generalized force of a wrench `F_c = [f; tau]` given in world axes with the
//! moment about the sole centre.
//!
//! - [`WrenchCone::Planar`], the 2-D surface contact of eq. 37, for sagittal-plane models:
//!   `F_c = [f_x, f_z, tau_y]`, `|f_x| <= mu f_z`, `|tau_y| <= d_x f_z`. The paper's `f_z > 0` is
//!   implied by the two friction rows (their sum is `f_z >= 0`), so it is not repeated: a
//!   redundant row would make the small QPs degenerate.
//! - [`WrenchCone::Rectangle`], a rectangular foot of half-sizes `X`, `Y`: the closed-form
//!   16-row cone of Caron, Pham and Nakamura (ICRA 2015) for `F_c = [f; tau]`: friction
//!   `|f_x|, |f_y| <= mu f_z`, centre of pressure `|tau_x| <= Y f_z`, `|tau_y| <= X f_z`, and the
//!   yaw-moment bounds `tau_min <= tau_z <= tau_max` with
//!   `tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|` and
//!   `tau_max = mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|`.
//!   It equals the set of wrenches that pyramidal friction cones at the four corners generate.
//!
//! Both cones are written in the contact frame and brought to world axes by the contact
//! rotation `R_c(q)`: `W_c(q) = W_local blockdiag(R_c^T, R_c^T)`.
//!
//! The pose error is `phi = [p - p_d; log(R R_d^T)]` for a 3-D contact (the rotation vector of the
//! orientation error, in world axes, with angle in `[0, pi]`), and `[x - x_d, z - z_d,
//! wrap(theta - theta_d)]` for a planar one, the angle wrapped to `(-pi, pi]`. At `phi = 0` its
//! derivative is exactly `J_c qd`.

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut, Matrix3};

use crate::dynamics::{
    forward_kinematics, frame_jacobian, frame_placement, placed_frame_classical_acceleration, Data,
};
use crate::model::{FrameId, Model};
use crate::spatial::{lift, lift_mat, lift_vec, log3, Real, Se3};

/// The rows of a 6-D (linear-first) frame quantity that a planar contact keeps: x, z, pitch.
const PLANAR_ROWS: [usize; 3] = [0, 2, 4];

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WrenchCone {
    /// Sagittal-plane surface contact (eq. 37) of half-length `half_length` (`d_x`).
    Planar { friction: f64, half_length: f64 },
    /// Rectangular foot of half-length `half_length` (x) and half-width `half_width` (y).
    Rectangle {
        friction: f64,
        half_length: f64,
        half_width: f64,
    },
}

impl WrenchCone {
    /// Dimension of the wrench: 3 (planar) or 6.
    pub fn dim(&self) -> usize {
        match self {
            WrenchCone::Planar { .. } => 3,
            WrenchCone::Rectangle { .. } => 6,
        }
    }

    /// The number of rows of [`WrenchCone::local_matrix`] (4 planar, 16 rectangle), without
    /// building it.
    pub fn num_rows(&self) -> usize {
        match self {
            WrenchCone::Planar { .. } => 4,
            WrenchCone::Rectangle { .. } => 16,
        }
    }

    /// The cone in the contact frame: `W_local F_local <= 0`.
    pub fn local_matrix(&self) -> DMatrix<f64> {
        match *self {
            WrenchCone::Planar {
                friction: mu,
                half_length: d,
            } => DMatrix::from_row_slice(
                4,
                3,
                &[1.0, -mu, 0.0, -1.0, -mu, 0.0, 0.0, -d, 1.0, 0.0, -d, -1.0],
            ),
            WrenchCone::Rectangle {
                friction: mu,
                half_length: x,
                half_width: y,
            } => {
                let mut rows: Vec<[f64; 6]> = vec![
                    [1.0, 0.0, -mu, 0.0, 0.0, 0.0],
                    [-1.0, 0.0, -mu, 0.0, 0.0, 0.0],
                    [0.0, 1.0, -mu, 0.0, 0.0, 0.0],
                    [0.0, -1.0, -mu, 0.0, 0.0, 0.0],
                    [0.0, 0.0, -y, 1.0, 0.0, 0.0],
                    [0.0, 0.0, -y, -1.0, 0.0, 0.0],
                    [0.0, 0.0, -x, 0.0, 1.0, 0.0],
                    [0.0, 0.0, -x, 0.0, -1.0, 0.0],
                ];
                let g = -mu * (x + y);
                for s1 in [1.0, -1.0] {
                    for s2 in [1.0, -1.0] {
                        // tau_min <= tau_z: each sign choice of the two absolute values.
                        rows.push([s1 * y, s2 * x, g, -s1 * mu, -s2 * mu, -1.0]);
                        // tau_z <= tau_max.
                        rows.push([s1 * y, s2 * x, g, s1 * mu, s2 * mu, 1.0]);
                    }
                }
                DMatrix::from_fn(16, 6, |r, c| rows[r][c])
            }
        }
    }

    /// The cone in world axes for a contact frame of rotation `rotation`: `W_c(q)`.
    pub fn world_matrix<T: Real>(&self, rotation: &Matrix3<T>) -> DMatrix<T> {
        let local = self.local_matrix().map(lift::<T>);
        let mut to_local = DMatrix::zeros(self.dim(), self.dim());
        let mut w = DMatrix::zeros(local.nrows(), self.dim());
        self.world_matrix_into(&local, rotation, &mut to_local, &mut w.as_view_mut());
        w
    }

    /// [`WrenchCone::world_matrix`] into `out` (`local.nrows() x dim`), from this cone's
    /// [`WrenchCone::local_matrix`] (lifted) and a `dim x dim` scratch `to_local`: no allocation.
    pub fn world_matrix_into<T: Real>(
        &self,
        local: &DMatrix<T>,
        rotation: &Matrix3<T>,
        to_local: &mut DMatrix<T>,
        out: &mut DMatrixViewMut<T>,
    ) {
        self.to_local_into(rotation, to_local);
        out.gemm(T::one(), local, to_local, T::zero());
    }

    /// The map from a world-axes wrench to this cone's local one, `F_local = T(R) F` (`dim x
    /// dim`, into `to_local`): `blockdiag(R^T, R^T)` for a rectangle, its x-z-pitch rows and
    /// columns for a planar contact.
    pub fn to_local_into<T: Real>(&self, rotation: &Matrix3<T>, to_local: &mut DMatrix<T>) {
        let rt = rotation.transpose();
        to_local.fill(T::zero());
        match self {
            WrenchCone::Planar { .. } => {
                // f_local = (R^T f)_{x,z} with f = (f_x, 0, f_z); tau_y is unchanged.
                to_local[(0, 0)] = rt[(0, 0)];
                to_local[(0, 1)] = rt[(0, 2)];
                to_local[(1, 0)] = rt[(2, 0)];
                to_local[(1, 1)] = rt[(2, 2)];
                to_local[(2, 2)] = T::one();
            }
            WrenchCone::Rectangle { .. } => {
                to_local.view_mut((0, 0), (3, 3)).copy_from(&rt);
                to_local.view_mut((3, 3), (3, 3)).copy_from(&rt);
            }
        }
    }

    /// The wrench `f_world` (world axes, moment about the sole centre) in the contact frame of
    /// rotation `rotation`.
    pub fn local_wrench(&self, rotation: &Matrix3<f64>, f_world: &[f64]) -> DVector<f64> {
        let mut to_local = DMatrix::zeros(self.dim(), self.dim());
        self.to_local_into(rotation, &mut to_local);
        to_local * DVector::from_column_slice(f_world)
    }

    /// The friction coefficient `mu`.
    pub fn friction(&self) -> f64 {
        match *self {
            WrenchCone::Planar { friction, .. } | WrenchCone::Rectangle { friction, .. } => {
                friction
            }
        }
    }

    /// The sole's half-sizes: `[d_x]` (planar) or `[X, Y]`.
    pub fn half_sizes(&self) -> Vec<f64> {
        match *self {
            WrenchCone::Planar { half_length, .. } => vec![half_length],
            WrenchCone::Rectangle {
                half_length,
                half_width,
                ..
            } => vec![half_length, half_width],
        }
    }

    /// The same cone with friction `friction_scale * mu` on a sole shrunk by `inset` on every
    /// side (the planning cone of a plan with margins).
    pub fn shrunk(&self, friction_scale: f64, inset: f64) -> WrenchCone {
        match *self {
            WrenchCone::Planar {
                friction,
                half_length,
            } => WrenchCone::Planar {
                friction: friction * friction_scale,
                half_length: half_length - inset,
            },
            WrenchCone::Rectangle {
                friction,
                half_length,
                half_width,
            } => WrenchCone::Rectangle {
                friction: friction * friction_scale,
                half_length: half_length - inset,
                half_width: half_width - inset,
            },
        }
    }

    /// The normal-force axis of the local wrench (`f_z`): 1 (planar) or 2.
    pub fn normal_axis(&self) -> usize {
        match self {
            WrenchCone::Planar { .. } => 1,
            WrenchCone::Rectangle { .. } => 2,
        }
    }
}

/// One contact: a frame at the sole centre, its cone, and its planned pose.
#[derive(Clone, Debug)]
pub struct Contact {
    pub name: String,
    pub frame: FrameId,
    pub cone: WrenchCone,
    /// The planned world pose of the contact frame.
    pub target: Se3<f64>,
}

impl Contact {
    /// A contact whose planned pose is the frame's pose at configuration `q`.
    pub fn at_configuration(
        model: &Model,
        frame_name: &str,
        cone: WrenchCone,
        q: &DVector<f64>,
    ) -> Result<Contact, crate::ModelError> {
        let frame = model.frame_id(frame_name)?;
        model.check_len("q", q.len())?;
        let mut data = Data::new(model);
        crate::dynamics::forward_kinematics(model, &mut data, q);
        Ok(Contact {
            name: frame_name.to_string(),
            frame,
            cone,
            target: frame_placement(model, &data, frame),
        })
    }

    pub fn dim(&self) -> usize {
        self.cone.dim()
    }

    /// `phi(q)`, after forward kinematics.
    pub fn pose_error<T: Real>(&self, model: &Model, data: &Data<T>) -> DVector<T> {
        let mut phi = DVector::zeros(self.dim());
        self.pose_error_into(model, data, &mut phi.as_view_mut());
        phi
    }

    /// [`Contact::pose_error`] into `out` (length `dim`): no allocation.
    pub fn pose_error_into<T: Real>(
        &self,
        model: &Model,
        data: &Data<T>,
        out: &mut DVectorViewMut<T>,
    ) {
        let pose = frame_placement(model, data, self.frame);
        let target_p = lift_vec::<T>(&self.target.translation);
        let target_r = lift_mat::<T>(&self.target.rotation);
        let dp = pose.translation - target_p;
        match self.cone {
            WrenchCone::Planar { .. } => {
                // Pitch of a rotation about y: R = [[c, 0, s], [0, 1, 0], [-s, 0, c]].
                let r = pose.rotation * target_r.transpose();
                let dtheta = r[(0, 2)].atan2(r[(0, 0)]);
                out[0] = dp.x;
                out[1] = dp.z;
                out[2] = dtheta;
            }
            WrenchCone::Rectangle { .. } => {
                let w = log3(&(pose.rotation * target_r.transpose()));
                for k in 0..3 {
                    out[k] = dp[k];
                    out[3 + k] = w[k];
                }
            }
        }
    }

    /// The rows of a 6-D frame quantity (linear first) that this contact constrains.
    pub fn rows(&self) -> &'static [usize] {
        match self.cone {
            WrenchCone::Planar { .. } => &PLANAR_ROWS,
            WrenchCone::Rectangle { .. } => &[0, 1, 2, 3, 4, 5],
        }
    }
}

/// The stacked contact terms of a set of contacts at one state.
#[derive(Clone, Debug)]
pub struct ContactTerms<T: Real> {
    /// `phi(q)`, stacked.
    pub pose_error: DVector<T>,
    /// `J_c`, `n_c x nv`.
    pub jacobian: DMatrix<T>,
    /// `Jdot_c qd`.
    pub jdot_qd: DVector<T>,
    /// `W_c(q)`, block diagonal over the contacts.
    pub cone: DMatrix<T>,
    /// Scratch of [`contact_terms_into`]: per contact its local cone (lifted) and the cone's
    /// `to_local` map; a frame Jacobian and a zero `qdd`.
    local_cones: Vec<(DMatrix<T>, DMatrix<T>)>,
    frame_jac: DMatrix<T>,
    zero: DVector<T>,
}

impl<T: Real> ContactTerms<T> {
    /// Zeroed terms (and scratch) sized for `contacts` on `model`, to be filled by
    /// [`contact_terms_into`].
    pub fn zeros(model: &Model, contacts: &[Contact]) -> Self {
        let nc = contact_dim(contacts);
        let local_cones: Vec<(DMatrix<T>, DMatrix<T>)> = contacts
            .iter()
            .map(|c| {
                let local = c.cone.local_matrix().map(lift::<T>);
                (local, DMatrix::zeros(c.dim(), c.dim()))
            })
            .collect();
        let cone_rows = local_cones.iter().map(|(m, _)| m.nrows()).sum();
        Self {
            pose_error: DVector::zeros(nc),
            jacobian: DMatrix::zeros(nc, model.nv()),
            jdot_qd: DVector::zeros(nc),
            cone: DMatrix::zeros(cone_rows, nc),
            local_cones,
            frame_jac: DMatrix::zeros(6, model.nv()),
            zero: DVector::zeros(model.nv()),
        }
    }
}

/// Total wrench dimension `n_c` of a set of contacts.
pub fn contact_dim(contacts: &[Contact]) -> usize {
    contacts.iter().map(Contact::dim).sum()
}

/// Evaluates `phi`, `J_c`, `Jdot_c qd` and `W_c` for all contacts at `(q, qd)`.
pub fn contact_terms<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    contacts: &[Contact],
    q: &DVector<T>,
    qd: &DVector<T>,
) -> ContactTerms<T> {
    let mut terms = ContactTerms::zeros(model, contacts);
    contact_terms_into(model, data, contacts, q, qd, &mut terms);
    terms
}

/// [`contact_terms`] into `terms`, made by [`ContactTerms::zeros`] for the same model and
/// contacts: no allocation (for hot loops). Same arithmetic, so the same bits. Leaves the body
/// placements of `q` in `data` (with no contact, by the kinematics alone), so that
/// [`crate::dynamics::placed_rnea`] and [`crate::dynamics::placed_crba`] can follow it.
///
/// # Panics
/// When `terms` was sized for other contacts.
pub fn contact_terms_into<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    contacts: &[Contact],
    q: &DVector<T>,
    qd: &DVector<T>,
    terms: &mut ContactTerms<T>,
) {
    forward_kinematics(model, data, q);
    placed_contact_terms_into(model, data, contacts, qd, terms);
}

/// [`contact_terms_into`] at the body placements of an earlier pass at the same `q` in `data`
/// (after [`forward_kinematics`], or any pass that runs it): no kinematics, the same
/// arithmetic, so the same bits.
///
/// # Panics
/// When `terms` was sized for other contacts.
pub fn placed_contact_terms_into<T: Real>(
    model: &Model,
    data: &mut Data<T>,
    contacts: &[Contact],
    qd: &DVector<T>,
    terms: &mut ContactTerms<T>,
) {
    assert_eq!(
        terms.local_cones.len(),
        contacts.len(),
        "contact terms sized for other contacts"
    );
    terms.cone.fill(T::zero());
    let (mut row, mut cone_row) = (0, 0);
    for (c, (local, to_local)) in contacts.iter().zip(&mut terms.local_cones) {
        let jdot = placed_frame_classical_acceleration(model, data, qd, &terms.zero, c.frame);
        frame_jacobian(model, data, c.frame, &mut terms.frame_jac);
        for (k, &r) in c.rows().iter().enumerate() {
            terms
                .jacobian
                .row_mut(row + k)
                .copy_from(&terms.frame_jac.row(r));
            terms.jdot_qd[row + k] = jdot[r];
        }
        c.pose_error_into(model, data, &mut terms.pose_error.rows_mut(row, c.dim()));
        let rotation = frame_placement(model, data, c.frame).rotation;
        let d = c.dim();
        c.cone.world_matrix_into(
            local,
            &rotation,
            to_local,
            &mut terms.cone.view_mut((cone_row, row), (local.nrows(), d)),
        );
        row += d;
        cone_row += local.nrows();
    }
}
