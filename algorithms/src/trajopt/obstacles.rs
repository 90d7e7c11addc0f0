//! Obstacles as smooth NLP rows in output space.
//!
//! An obstacle of [`crate::waypoints::Obstacle`] (an axis-aligned box or a ball, in output
//! coordinates) becomes one inequality row per knot `k = 1..=N`,
//!
//! ```text
//! g(y) = (sum_i z_i^p + delta)^(1/p) - (1 + delta)^(1/p) >= 0,   z_i = (y_i - c_i) / a_i,
//! ```
//!
//! at `y = f_y(q_k)`: the point stays outside the super-ellipse (`L_p` ball) of centre `c`,
//! semi-axes `a` and even exponent `p`. `g >= 0` is exactly `sum_i z_i^p >= 1`; the `p`-th root
//! makes the row homogeneous of degree one (bounded gradient far from the obstacle) and the tiny
//! `delta` keeps it smooth at the centre (where `z = 0`).
//!
//! - A **ball** of radius `r` is the case `p = 2`, `a_i = r + margin`: exact up to the margin.
//! - A **box** of half-sizes `h` is not smooth; it is replaced by the super-ellipse with
//!   `a_i = (h_i + margin) n^(1/p)` (`n` the output dimension, `p` =
//!   [`ObstacleRule::exponent`]), which passes through the corners of the box grown by
//!   `margin` and contains it. This is **conservative**: along axis `i` the excluded region
//!   extends `(h_i + margin) (n^(1/p) - 1)` beyond the grown box's face, 9.05 % of the half-size
//!   for `p = 8` in 2-D (14.7 % in 3-D), and nothing at the corners.
//!
//! Rows are imposed at knots `1..=N` (the start is fixed; a start inside an obstacle's region
//! is rejected by the start check). The recorded path between knots is checked by
//! [`super::verify`] on the exact box or ball: the straight chord between consecutive outputs.
//! Two knots outside a convex region can hold a chord that cuts it; the default margin of 2 mm
//! (chosen) keeps the chords of Draco's 10 ms knots (outputs a few mm apart) clear of the box,
//! and `verify` catches the cases where it does not.

use nalgebra::DVector;
use robots::spatial::Real;
use serde::{Deserialize, Serialize};

use crate::waypoints::Obstacle;

/// The smoothing constant `delta` of the row (dimensionless).
const DELTA: f64 = 1e-12;

/// How obstacles enter the NLP.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObstacleRule {
    /// Impose the obstacle rows (default true).
    pub enabled: bool,
    /// The even exponent `p` of a box's super-ellipse (default 8).
    pub exponent: u32,
    /// Clearance added to every obstacle before the row is built (m, default 2e-3).
    pub margin: f64,
}

impl Default for ObstacleRule {
    fn default() -> Self {
        Self {
            enabled: true,
            exponent: 8,
            margin: 2e-3,
        }
    }
}

impl ObstacleRule {
    /// Checks ranges; returns the reason.
    pub fn check(&self) -> Result<(), String> {
        if self.exponent < 2 || !self.exponent.is_multiple_of(2) || self.exponent > 64 {
            return Err("obstacles.exponent: must be even and in 2..=64".into());
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err("obstacles.margin: must be finite and >= 0".into());
        }
        Ok(())
    }
}

/// One obstacle row: the super-ellipse `sum_i ((y_i - c_i) / a_i)^p = 1`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SmoothObstacle {
    pub name: String,
    centre: Vec<f64>,
    axes: Vec<f64>,
    p: i32,
}

impl SmoothObstacle {
    /// The row of `obstacle` under `rule` (the caller checks the dimension).
    pub fn new(obstacle: &Obstacle, rule: &ObstacleRule) -> Self {
        match obstacle {
            Obstacle::Box { name, min, max } => {
                let n = min.len() as f64;
                let p = rule.exponent as i32;
                let grow = n.powf(1.0 / f64::from(p));
                Self {
                    name: name.clone(),
                    centre: min.iter().zip(max).map(|(a, b)| 0.5 * (a + b)).collect(),
                    axes: min
                        .iter()
                        .zip(max)
                        .map(|(a, b)| (0.5 * (b - a) + rule.margin) * grow)
                        .collect(),
                    p,
                }
            }
            Obstacle::Ball {
                name,
                centre,
                radius,
            } => Self {
                name: name.clone(),
                centre: centre.clone(),
                axes: vec![radius + rule.margin; centre.len()],
                p: 2,
            },
        }
    }

    /// `g(y)` (positive outside).
    pub fn value<T: Real>(&self, y: &DVector<T>) -> T {
        let mut s = T::from_f64(DELTA).unwrap();
        for i in 0..self.centre.len() {
            let z =
                (y[i] - T::from_f64(self.centre[i]).unwrap()) / T::from_f64(self.axes[i]).unwrap();
            s += z.powi(self.p);
        }
        let inv = 1.0 / f64::from(self.p);
        s.powf(T::from_f64(inv).unwrap()) - T::from_f64((1.0 + DELTA).powf(inv)).unwrap()
    }
}

impl SmoothObstacle {
    /// `dg/dy`: `s^(1/p - 1) z_i^(p-1) / a_i` with `z_i = (y_i - c_i) / a_i` and `s` the sum of
    /// [`Self::value`].
    pub fn gradient<T: Real>(&self, y: &DVector<T>) -> DVector<T> {
        let n = self.centre.len();
        let mut z = DVector::zeros(n);
        let mut s = T::from_f64(DELTA).unwrap();
        for i in 0..n {
            z[i] =
                (y[i] - T::from_f64(self.centre[i]).unwrap()) / T::from_f64(self.axes[i]).unwrap();
            s += z[i].powi(self.p);
        }
        let scale = s.powf(T::from_f64(1.0 / f64::from(self.p) - 1.0).unwrap());
        DVector::from_fn(n, |i, _| {
            z[i].powi(self.p - 1) * scale / T::from_f64(self.axes[i]).unwrap()
        })
    }
}

/// The rows of `obstacles` (empty when the rule is off); `Err` names an obstacle whose
/// dimension is not `ny`.
pub(crate) fn smooth_obstacles(
    obstacles: &[Obstacle],
    rule: &ObstacleRule,
    ny: usize,
) -> Result<Vec<SmoothObstacle>, String> {
    if !rule.enabled {
        return Ok(Vec::new());
    }
    obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            if o.dim() != ny {
                Err(format!(
                    "obstacle {i} has dimension {}, the output has {ny}",
                    o.dim()
                ))
            } else {
                Ok(SmoothObstacle::new(o, rule))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(y: &[f64]) -> DVector<f64> {
        DVector::from_column_slice(y)
    }

    #[test]
    fn the_box_row_excludes_the_box_and_is_tight_at_the_corners() {
        let b = Obstacle::Box {
            name: "b".into(),
            min: vec![0.0, 0.0],
            max: vec![0.2, 0.1],
        };
        let rule = ObstacleRule {
            margin: 0.0,
            ..ObstacleRule::default()
        };
        let o = SmoothObstacle::new(&b, &rule);
        // Every point of the box (a grid, boundary included) is inside: g <= 0.
        for i in 0..=20 {
            for j in 0..=20 {
                let y = at(&[0.2 * i as f64 / 20.0, 0.1 * j as f64 / 20.0]);
                assert!(o.value(&y) <= 1e-12, "{y} {}", o.value(&y));
            }
        }
        // The corners lie on the boundary.
        assert!(o.value(&at(&[0.2, 0.1])).abs() < 1e-12);
        // The stated conservatism along the x axis: 0.1 (2^(1/8) - 1) beyond the face.
        let face = 0.1 + 0.1 * 2f64.powf(1.0 / 8.0);
        assert!(o.value(&at(&[face, 0.05])).abs() < 1e-12);
        assert!(o.value(&at(&[face + 1e-4, 0.05])) > 0.0);
        assert!(o.value(&at(&[face - 1e-4, 0.05])) < 0.0);
    }

    #[test]
    fn the_ball_row_is_exact_with_its_margin() {
        let b = Obstacle::Ball {
            name: "b".into(),
            centre: vec![1.0, 2.0, 3.0],
            radius: 0.5,
        };
        let o = SmoothObstacle::new(&b, &ObstacleRule::default());
        let r = 0.5 + ObstacleRule::default().margin;
        assert!(o.value(&at(&[1.0 + r, 2.0, 3.0])).abs() < 1e-12);
        assert!(o.value(&at(&[1.0, 2.0 - r - 1e-6, 3.0])) > 0.0);
        assert!(o.value(&at(&[1.0, 2.0, 3.0])) < -0.99);
        assert!(smooth_obstacles(std::slice::from_ref(&b), &ObstacleRule::default(), 2).is_err());
        let off = ObstacleRule {
            enabled: false,
            ..ObstacleRule::default()
        };
        assert!(smooth_obstacles(&[b], &off, 2).unwrap().is_empty());
    }
}
