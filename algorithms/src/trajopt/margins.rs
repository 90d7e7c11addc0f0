//! Margins of plans meant to be executed (issue 21, DESIGN.md 7): settings of the NLP that keep
//! an optimum of eq. 36 off the boundaries it would otherwise ride, and the margins a plan
//! achieved.
//!
//! An optimum of eq. 36 touches its constraints: the centre of pressure on the sole edge, the
//! friction ratio `|f_t| / (mu f_n)` at 1, joints on their limits. It is feasible in the model
//! and falls in a physics engine. The NLP is therefore posed on a smaller set, the same way for
//! every plan (staged, single, the peers):
//!
//! - **CoP margin `m`** and **friction scale `s`**: the cone of eq. 6 (eq. 37 for the planar
//!   foot) is written for a sole shrunk by `m` on every side and with friction `s mu`:
//!   `|tau_y| <= (d_x - m) f_z`, `|f_x| <= s mu f_z` (and the rectangle cone of Caron, Pham and
//!   Nakamura with `X - m`, `Y - m`, `s mu`);
//! - **minimum normal force `f_min`**: the wrench less a normal force `f_min` at the sole centre
//!   lies in that cone, `W (F_local - f_min e_z) <= 0`, i.e. the constant bound
//!   `W_c(q) F <= W_local f_min e_z` on the cone rows (`W_c(q) = W_local T(R_c)`, and `e_z` is
//!   the same in every frame once taken locally). It implies `f_z >= f_min` (the two friction
//!   rows add up to it), and more: the wrench is one of the cone plus `f_min` spread evenly
//!   over the sole's corners, so every corner carries at least `f_min / 2` (planar: toe and
//!   heel) or `f_min / 4` (rectangle). The centre of pressure then stays within `(d - m) (1 -
//!   f_min / f_z)` of the centre: a minimum force per corner, not only per contact (TSID's
//!   `f_z >= f_min` is the weaker one);
//! - **joint margin `m_q`**: every finite position limit moves inward by `m_q` at the knots
//!   `k >= 1`, but never past the start (a start within `m_q` of a limit keeps its value
//!   admissible: the bound is `min(L + m_q, q_0)`, resp. `max(U - m_q, q_0)`);
//! - **torque use `r`**: `|u| <= r u_max` for every torque.
//!
//! The defaults are no margin: the paper's problem. [`achieved`] measures what a plan has, with
//! the true cone and limits.

use nalgebra::DVector;
use robots::contact::Contact;
use robots::dynamics::{forward_kinematics, frame_placement, Data};
use robots::{Model, WrenchCone};
use serde::{Deserialize, Serialize};

use super::SegmentResult;

/// The margins of a plan (see the module docs). Defaults: none.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Margins {
    /// The centre of pressure stays this far inside every sole edge (m).
    pub cop: f64,
    /// Plan with friction `friction_scale * mu` (in (0, 1]).
    pub friction_scale: f64,
    /// The smallest normal force of every contact (N), spread over its sole's corners (half of
    /// it at the toe and at the heel of a planar sole, a quarter at each corner of a rectangle).
    pub min_normal_force: f64,
    /// Joint positions stay this far inside their finite limits (rad or m), from knot 1 on.
    pub joint_position: f64,
    /// The fraction of every effort limit the plan may use (in (0, 1]).
    pub torque_use: f64,
}

impl Default for Margins {
    fn default() -> Self {
        Self {
            cop: 0.0,
            friction_scale: 1.0,
            min_normal_force: 0.0,
            joint_position: 0.0,
            torque_use: 1.0,
        }
    }
}

impl Margins {
    /// Checks ranges (the CoP margin against the soles: [`Self::check_contacts`]).
    pub fn validate(&self) -> Result<(), String> {
        let finite_nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(format!("margins.{name}: must be finite and >= 0"))
            }
        };
        finite_nonneg("cop", self.cop)?;
        finite_nonneg("min_normal_force", self.min_normal_force)?;
        finite_nonneg("joint_position", self.joint_position)?;
        for (name, v) in [
            ("friction_scale", self.friction_scale),
            ("torque_use", self.torque_use),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(format!("margins.{name}: must be in (0, 1], got {v}"));
            }
        }
        Ok(())
    }

    /// The CoP margin must leave every sole a positive size.
    pub fn check_contacts(&self, contacts: &[Contact]) -> Result<(), String> {
        for c in contacts {
            self.check_sole(&format!("contact `{}`", c.name), &c.cone.half_sizes())
                .map_err(|e| format!("margins.cop: {e}"))?;
        }
        Ok(())
    }

    /// The CoP margin must leave the sole `name`, of half-sizes `half_sizes`, a positive size.
    pub fn check_sole(&self, name: &str, half_sizes: &[f64]) -> Result<(), String> {
        let smallest = half_sizes.iter().copied().fold(f64::INFINITY, f64::min);
        if self.cop >= smallest {
            return Err(format!(
                "{} m leaves no sole of {name} (half-size {smallest} m)",
                self.cop
            ));
        }
        Ok(())
    }

    /// The contacts the NLP is posed with: each cone shrunk by the CoP margin, its friction
    /// scaled.
    pub fn planning_contacts(&self, contacts: &[Contact]) -> Vec<Contact> {
        contacts
            .iter()
            .map(|c| Contact {
                cone: c.cone.shrunk(self.friction_scale, self.cop),
                ..c.clone()
            })
            .collect()
    }

    /// The upper bounds of the planning cone rows, `W_local f_min e_z` per contact, stacked
    /// (`planning` from [`Self::planning_contacts`]).
    pub fn cone_upper_bounds(&self, planning: &[Contact]) -> Vec<f64> {
        let mut out = Vec::new();
        for c in planning {
            let w = c.cone.local_matrix();
            let axis = c.cone.normal_axis();
            out.extend((0..w.nrows()).map(|r| w[(r, axis)] * self.min_normal_force));
        }
        out
    }

    /// The position bounds of a joint with limits `[lower, upper]` at the knots `k >= 1`, for
    /// a start at `q0`.
    pub fn joint_bounds(&self, lower: f64, upper: f64, q0: f64) -> (f64, f64) {
        let m = self.joint_position;
        let lo = if lower.is_finite() {
            (lower + m).min(q0).max(lower)
        } else {
            lower
        };
        let hi = if upper.is_finite() {
            (upper - m).max(q0).min(upper)
        } else {
            upper
        };
        (lo, hi)
    }

    /// The torque bound of a joint with effort limit `effort`.
    pub fn effort(&self, effort: f64) -> f64 {
        effort * self.torque_use
    }
}

/// The margins a plan achieved, measured with the true cones and limits over every knot of a
/// chain of segments (the counters `verify` reports).
#[derive(Clone, Debug, PartialEq)]
pub struct AchievedMargins {
    /// The smallest distance of a centre of pressure to its sole's edge (m; negative outside,
    /// and minus the half-size for a wrench without normal force).
    pub cop_edge_distance: f64,
    /// The largest friction ratio `max(|f_x|, |f_y|) / (mu f_z)` (the pyramid of the cone).
    pub friction_ratio: f64,
    /// The smallest normal force (N).
    pub min_normal_force: f64,
    /// The smallest distance of a joint to a finite position limit (rad or m).
    pub joint_limit_distance: f64,
    /// The largest `|u| / u_max`.
    pub torque_use: f64,
    /// The largest change of a wrench entry between consecutive wrenches of the joined plan
    /// (N or N m; the joins between segments included).
    pub wrench_jump: f64,
}

/// The margins of the plan `segments` (see [`AchievedMargins`]).
pub fn achieved(
    model: &Model,
    contacts: &[Contact],
    segments: &[SegmentResult],
) -> AchievedMargins {
    let mut a = AchievedMargins {
        cop_edge_distance: f64::INFINITY,
        friction_ratio: 0.0,
        min_normal_force: f64::INFINITY,
        joint_limit_distance: f64::INFINITY,
        torque_use: 0.0,
        wrench_jump: 0.0,
    };
    let mut data = Data::<f64>::new(model);
    let mut previous: Option<&DVector<f64>> = None;
    for seg in segments {
        for (k, q) in seg.q.iter().enumerate() {
            for (j, joint) in model.joints.iter().enumerate() {
                for d in [q[j] - joint.lower, joint.upper - q[j]] {
                    if d.is_finite() {
                        a.joint_limit_distance = a.joint_limit_distance.min(d);
                    }
                }
            }
            if let Some(u) = seg.u.get(k) {
                for (i, &j) in model.actuated.iter().enumerate() {
                    a.torque_use = a.torque_use.max(u[i].abs() / model.joints[j].effort_limit);
                }
            }
            let Some(f) = seg.f.get(k) else { continue };
            forward_kinematics(model, &mut data, q);
            contact_margins(model, &data, contacts, f, &mut a);
            if let Some(p) = previous {
                a.wrench_jump = a.wrench_jump.max((f - p).amax());
            }
            previous = Some(f);
        }
    }
    a
}

/// The CoP, friction and normal-force margins of one stacked wrench `f`, after the forward
/// kinematics of its knot.
fn contact_margins(
    model: &Model,
    data: &Data<f64>,
    contacts: &[Contact],
    f: &DVector<f64>,
    a: &mut AchievedMargins,
) {
    let mut row = 0;
    for c in contacts {
        let rotation = frame_placement(model, data, c.frame).rotation;
        let local = c
            .cone
            .local_wrench(&rotation, &f.as_slice()[row..row + c.dim()]);
        row += c.dim();
        let mu = c.cone.friction();
        let (fz, tangential, cop_edge) = match c.cone {
            WrenchCone::Planar { half_length, .. } => {
                let fz = local[1];
                (fz, local[0].abs(), edge(half_length, local[2], fz))
            }
            WrenchCone::Rectangle {
                half_length,
                half_width,
                ..
            } => {
                let fz = local[2];
                let tangential = local[0].abs().max(local[1].abs());
                let cop = edge(half_length, local[4], fz).min(edge(half_width, local[3], fz));
                (fz, tangential, cop)
            }
        };
        a.min_normal_force = a.min_normal_force.min(fz);
        a.cop_edge_distance = a.cop_edge_distance.min(cop_edge);
        let ratio = if fz > 0.0 {
            tangential / (mu * fz)
        } else {
            f64::INFINITY
        };
        a.friction_ratio = a.friction_ratio.max(ratio);
    }
}

/// The distance of the centre of pressure `|moment| / f_z` to the edge at `half_size`.
fn edge(half_size: f64, moment: f64, fz: f64) -> f64 {
    if fz > 0.0 {
        half_size - moment.abs() / fz
    } else {
        -half_size
    }
}
