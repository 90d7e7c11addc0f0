//! Spatial algebra: rigid transforms, motion and force 6-vectors, and rigid-body inertias.
//!
//! Everything is generic over the scalar `T` so that the dynamics can run on dual numbers
//! (`num-dual`) for exact derivatives. The conventions follow Featherstone and Pinocchio:
//!
//! - An [`Se3`] `X = (R, p)` maps coordinates in a child frame to its parent frame:
//!   `x_parent = R x_child + p`.
//! - A [`Motion`] is a twist `(v, w)`: the linear velocity of the point at the frame origin and
//!   the angular velocity, both in the frame's axes. A [`Force`] is a wrench `(f, n)`: the
//!   force and the moment about the frame origin. Linear parts come first everywhere.
//! - An [`Inertia`] is stored in origin form `(m, h = m c, I_o)`, with `I_o` the rotational
//!   inertia about the frame origin. Composite inertias are then plain sums, with no division
//!   by a mass that may be zero (massless virtual bodies).
//!
//! nalgebra has isometries, but no spatial vectors or spatial inertias; these few types are
//! written here, on nalgebra's fixed-size matrices.

use nalgebra::{Matrix3, RealField, Vector3};

/// The scalar of every dynamics routine: `f64`, or a `num-dual` number for derivatives.
pub trait Real: RealField + Copy {}
impl<T: RealField + Copy> Real for T {}

/// Converts an `f64` model constant into the working scalar.
#[inline(always)]
pub fn lift<T: Real>(x: f64) -> T {
    nalgebra::convert(x)
}

/// Converts a fixed-size `f64` vector into the working scalar.
#[inline(always)]
pub fn lift_vec<T: Real>(v: &Vector3<f64>) -> Vector3<T> {
    Vector3::new(lift(v.x), lift(v.y), lift(v.z))
}

/// Converts a fixed-size `f64` matrix into the working scalar.
#[inline(always)]
pub fn lift_mat<T: Real>(m: &Matrix3<f64>) -> Matrix3<T> {
    m.map(lift)
}

/// `m v`, written out: on dual numbers nalgebra's generic product loop costs several times
/// the arithmetic, and these 3 x 3 products are most of the dynamics.
#[inline(always)]
pub fn mat_vec<T: Real>(m: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(0, 1)] * v.y + m[(0, 2)] * v.z,
        m[(1, 0)] * v.x + m[(1, 1)] * v.y + m[(1, 2)] * v.z,
        m[(2, 0)] * v.x + m[(2, 1)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `a x b`, written out (see [`mat_vec`]; nalgebra's `cross` checks the shapes at run time
/// and is often not inlined). The same products in the same order as nalgebra's.
#[inline(always)]
pub fn cross<T: Real>(a: &Vector3<T>, b: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

/// `m^T v`, written out (see [`mat_vec`]).
#[inline(always)]
pub fn mat_tr_vec<T: Real>(m: &Matrix3<T>, v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(
        m[(0, 0)] * v.x + m[(1, 0)] * v.y + m[(2, 0)] * v.z,
        m[(0, 1)] * v.x + m[(1, 1)] * v.y + m[(2, 1)] * v.z,
        m[(0, 2)] * v.x + m[(1, 2)] * v.y + m[(2, 2)] * v.z,
    )
}

/// `a b`, written out (see [`mat_vec`]).
#[inline(always)]
pub fn mat_mat<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    Matrix3::from_fn(|r, c| a[(r, 0)] * b[(0, c)] + a[(r, 1)] * b[(1, c)] + a[(r, 2)] * b[(2, c)])
}

/// The skew-symmetric matrix of `v`: `skew(v) x = v x x`.
#[inline(always)]
pub fn skew<T: Real>(v: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -v.z, v.y, v.z, z, -v.x, -v.y, v.x, z)
}

/// Rotation about the unit axis `axis` by `angle` (Rodrigues' formula).
#[inline(always)]
pub fn axis_angle<T: Real>(axis: &Vector3<T>, angle: T) -> Matrix3<T> {
    let (s, c) = angle.sin_cos();
    let k = skew(axis);
    Matrix3::identity() + k * s + k * k * (T::one() - c)
}

/// The URDF `rpy` convention: `R = Rz(yaw) Ry(pitch) Rx(roll)`, fixed axes.
pub fn rpy_matrix(rpy: &[f64; 3]) -> Matrix3<f64> {
    let rx = axis_angle(&Vector3::x(), rpy[0]);
    let ry = axis_angle(&Vector3::y(), rpy[1]);
    let rz = axis_angle(&Vector3::z(), rpy[2]);
    rz * ry * rx
}

/// The rotation vector `log(R)`, with angle in `[0, pi]` (so the error wraps into `(-pi, pi]`).
pub fn log3<T: Real>(r: &Matrix3<T>) -> Vector3<T> {
    let one = T::one();
    let half: T = lift(0.5);
    let cos = ((r.trace() - one) * half).clamp(-one, one);
    let angle = cos.acos();
    let axis_times_2sin = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let small: T = lift(1e-6);
    if angle < small {
        // sin(t)/t ~ 1 - t^2/6: first order is exact enough below 1e-6.
        return axis_times_2sin * half;
    }
    let near_pi: T = lift(std::f64::consts::PI - 1e-6);
    if angle > near_pi {
        // Near pi the antisymmetric part vanishes: read the axis from the symmetric part.
        let b = (r + r.transpose()) * half - Matrix3::identity() * cos;
        let (mut k, mut best) = (0, b[(0, 0)]);
        for i in 1..3 {
            if b[(i, i)] > best {
                best = b[(i, i)];
                k = i;
            }
        }
        let mut axis = b.column(k).into_owned();
        let n = axis.norm();
        axis /= n;
        // Fix the sign with the (small) antisymmetric part when it is informative.
        if axis.dot(&axis_times_2sin) < T::zero() {
            axis = -axis;
        }
        return axis * angle;
    }
    axis_times_2sin * (angle / (angle.sin() * lift::<T>(2.0)))
}

/// A rigid transform from a child frame to its parent frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3<T: Real> {
    pub rotation: Matrix3<T>,
    pub translation: Vector3<T>,
}

impl<T: Real> Se3<T> {
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn new(rotation: Matrix3<T>, translation: Vector3<T>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// `self * other`: first `other`, then `self`.
    #[inline(always)]
    pub fn compose(&self, other: &Se3<T>) -> Se3<T> {
        Se3 {
            rotation: mat_mat(&self.rotation, &other.rotation),
            translation: mat_vec(&self.rotation, &other.translation) + self.translation,
        }
    }

    pub fn inverse(&self) -> Se3<T> {
        let rt = self.rotation.transpose();
        Se3 {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// Maps a point from the child frame to the parent frame.
    #[inline(always)]
    pub fn transform_point(&self, p: &Vector3<T>) -> Vector3<T> {
        mat_vec(&self.rotation, p) + self.translation
    }

    /// Expresses a child-frame motion in the parent frame.
    #[inline(always)]
    pub fn act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let angular = mat_vec(&self.rotation, &m.angular);
        Motion {
            linear: mat_vec(&self.rotation, &m.linear) + cross(&self.translation, &angular),
            angular,
        }
    }

    /// Expresses a parent-frame motion in the child frame.
    #[inline(always)]
    pub fn act_inv_motion(&self, m: &Motion<T>) -> Motion<T> {
        let r = &self.rotation;
        Motion {
            linear: mat_tr_vec(r, &(m.linear - cross(&self.translation, &m.angular))),
            angular: mat_tr_vec(r, &m.angular),
        }
    }

    /// Expresses a child-frame force in the parent frame.
    #[inline(always)]
    pub fn act_force(&self, f: &Force<T>) -> Force<T> {
        let linear = mat_vec(&self.rotation, &f.linear);
        Force {
            linear,
            angular: mat_vec(&self.rotation, &f.angular) + cross(&self.translation, &linear),
        }
    }

    /// Expresses a child-frame inertia in the parent frame.
    #[inline(always)]
    pub fn act_inertia(&self, i: &Inertia<T>) -> Inertia<T> {
        let r = &self.rotation;
        let p = &self.translation;
        let rh = mat_vec(r, &i.first_moment);
        // I_o' = R I_o R^T - [p][Rh] - [Rh][p] - m [p][p]   (parallel-axis theorem, origin form),
        // with [a][b] = b a^T - (a . b) 1: R I_o R^T - (Rh p^T + p Rh^T) - m p p^T
        // + (2 p . Rh + m p . p) 1. Symmetric: the upper triangle is computed and mirrored (on
        // dual numbers every product counts).
        let a = mat_mat(r, &i.rotational);
        let diag = p.dot(&rh) * lift::<T>(2.0) + p.dot(p) * i.mass;
        let mut rot_inertia = Matrix3::zeros();
        for row in 0..3 {
            for col in row..3 {
                let rir = a[(row, 0)] * r[(col, 0)]
                    + a[(row, 1)] * r[(col, 1)]
                    + a[(row, 2)] * r[(col, 2)];
                let mut v = rir - rh[row] * p[col] - p[row] * rh[col] - p[row] * p[col] * i.mass;
                if row == col {
                    v += diag;
                }
                rot_inertia[(row, col)] = v;
                rot_inertia[(col, row)] = v;
            }
        }
        Inertia {
            mass: i.mass,
            first_moment: rh + p * i.mass,
            rotational: rot_inertia,
        }
    }
}

impl Se3<f64> {
    /// The same transform in the working scalar.
    #[inline(always)]
    pub fn lift<T: Real>(&self) -> Se3<T> {
        Se3 {
            rotation: lift_mat(&self.rotation),
            translation: lift_vec(&self.translation),
        }
    }
}

/// A spatial motion (twist): linear velocity at the frame origin, then angular velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion<T: Real> {
    pub linear: Vector3<T>,
    pub angular: Vector3<T>,
}

impl<T: Real> Motion<T> {
    pub fn zero() -> Self {
        Self {
            linear: Vector3::zeros(),
            angular: Vector3::zeros(),
        }
    }

    /// The motion cross product `self x m` (the derivative of `m` in a frame moving with `self`).
    #[inline(always)]
    pub fn cross_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            linear: cross(&self.angular, &m.linear) + cross(&self.linear, &m.angular),
            angular: cross(&self.angular, &m.angular),
        }
    }

    /// The dual cross product `self x* f`.
    #[inline(always)]
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            linear: cross(&self.angular, &f.linear),
            angular: cross(&self.angular, &f.angular) + cross(&self.linear, &f.linear),
        }
    }

    /// The power pairing `self . f`.
    #[inline(always)]
    pub fn dot(&self, f: &Force<T>) -> T {
        self.linear.dot(&f.linear) + self.angular.dot(&f.angular)
    }

    #[inline(always)]
    pub fn scale(&self, s: T) -> Motion<T> {
        Motion {
            linear: self.linear * s,
            angular: self.angular * s,
        }
    }

    #[inline(always)]
    pub fn add(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            linear: self.linear + m.linear,
            angular: self.angular + m.angular,
        }
    }
}

/// A spatial force (wrench): force, then moment about the frame origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Force<T: Real> {
    pub linear: Vector3<T>,
    pub angular: Vector3<T>,
}

impl<T: Real> Force<T> {
    pub fn zero() -> Self {
        Self {
            linear: Vector3::zeros(),
            angular: Vector3::zeros(),
        }
    }

    #[inline(always)]
    pub fn add(&self, f: &Force<T>) -> Force<T> {
        Force {
            linear: self.linear + f.linear,
            angular: self.angular + f.angular,
        }
    }
}

/// A rigid-body inertia in origin form: mass, first moment `m c`, and the rotational inertia
/// about the frame origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia<T: Real> {
    pub mass: T,
    pub first_moment: Vector3<T>,
    pub rotational: Matrix3<T>,
}

impl<T: Real> Inertia<T> {
    pub fn zero() -> Self {
        Self {
            mass: T::zero(),
            first_moment: Vector3::zeros(),
            rotational: Matrix3::zeros(),
        }
    }

    /// From a mass, a centre of mass `c` and the rotational inertia about `c`.
    pub fn from_com(mass: T, com: Vector3<T>, inertia_about_com: Matrix3<T>) -> Self {
        let sc = skew(&com);
        Self {
            mass,
            first_moment: com * mass,
            rotational: inertia_about_com - sc * sc * mass,
        }
    }

    /// The momentum `I v` of a body moving with twist `v`.
    #[inline(always)]
    pub fn apply(&self, v: &Motion<T>) -> Force<T> {
        Force {
            linear: v.linear * self.mass - cross(&self.first_moment, &v.angular),
            angular: mat_vec(&self.rotational, &v.angular) + cross(&self.first_moment, &v.linear),
        }
    }

    #[inline(always)]
    pub fn add(&self, o: &Inertia<T>) -> Inertia<T> {
        Inertia {
            mass: self.mass + o.mass,
            first_moment: self.first_moment + o.first_moment,
            rotational: self.rotational + o.rotational,
        }
    }
}

impl Inertia<f64> {
    #[inline(always)]
    pub fn lift<T: Real>(&self) -> Inertia<T> {
        Inertia {
            mass: lift(self.mass),
            first_moment: lift_vec(&self.first_moment),
            rotational: lift_mat(&self.rotational),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log3_inverts_axis_angle_across_the_range() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for &angle in &[0.0, 1e-8, 0.3, 2.0, 3.1, std::f64::consts::PI - 1e-9] {
            let r = axis_angle(&axis, angle);
            let w = log3(&r);
            assert!((w - axis * angle).norm() < 1e-7, "angle {angle}: {w:?}");
        }
    }

    #[test]
    fn inertia_transform_matches_point_masses() {
        // Two point masses; compare the transformed origin-form inertia with a direct sum.
        let pts = [
            (1.5, Vector3::new(0.1, 0.2, -0.3)),
            (0.7, Vector3::new(-0.4, 0.0, 0.25)),
        ];
        let direct = |points: &[(f64, Vector3<f64>)]| {
            let mut i = Inertia::zero();
            for (m, p) in points {
                i = i.add(&Inertia::from_com(*m, *p, Matrix3::zeros()));
            }
            i
        };
        let x = Se3::new(rpy_matrix(&[0.3, -0.2, 1.1]), Vector3::new(0.5, -0.1, 0.2));
        let moved: Vec<_> = pts
            .iter()
            .map(|(m, p)| (*m, x.transform_point(p)))
            .collect();
        let a = x.act_inertia(&direct(&pts));
        let b = direct(&moved);
        assert!((a.rotational - b.rotational).norm() < 1e-12);
        assert!((a.first_moment - b.first_moment).norm() < 1e-12);
    }

    #[test]
    fn force_and_motion_transforms_preserve_power() {
        let x = Se3::new(rpy_matrix(&[0.1, 0.7, -0.4]), Vector3::new(0.2, 0.3, -0.5));
        let v = Motion {
            linear: Vector3::new(1.0, -2.0, 0.5),
            angular: Vector3::new(0.3, 0.1, -0.7),
        };
        let f = Force {
            linear: Vector3::new(-0.2, 0.4, 1.0),
            angular: Vector3::new(0.9, -0.3, 0.2),
        };
        let p_child = v.dot(&f);
        let p_parent = x.act_motion(&v).dot(&x.act_force(&f));
        assert!((p_child - p_parent).abs() < 1e-12);
        let back = x.act_inv_motion(&x.act_motion(&v));
        assert!(
            (back.linear - v.linear).norm() < 1e-12 && (back.angular - v.angular).norm() < 1e-12
        );
    }
}
