//! One yardstick for every plan (issue 26): the staged plan, the single NLP and every peer's
//! trajectory scored by the same numbers, so that a faster method that finds a worse trajectory
//! shows it in the same row.
//!
//! A plan is a chain of segments; the **joined trajectory** takes every segment's knots
//! `0..N_i - 1` with their running torques and wrenches, and the last segment's final knot: a
//! join is counted once, with the running wrench of the segment that starts there. On it, with
//! `N = sum_i N_i` intervals, the plan's start state `x_0` and the final goal `y^f`:
//!
//! - **objective**: the single NLP's cost of eqs. 34-35 toward the final goal,
//!   `sum_{k<N} [e_y^T Q_y e_y + F_k^T Q_c F_k + e_x^T Q_x e_x] +
//!   e_y(x_N)^T Q_y e_y(x_N) + F_f^T Q_c F_f`, `e_y = y^f - f_y(q_k)`, `e_x = x_0 - x_k`, `F_f` the final knot's
//!   (holding) wrench with the rest end, else `F_{N-1}`. Only the paper's terms: the `Q_v` and
//!   wrench-rate terms of a plan meant to be executed are not in it, so on a segment posed
//!   without them it equals the NLP's own cost;
//! - **effort**: `sum_{k<N} |u_k|^2 dt` (the running torques; N^2 m^2 s);
//! - **duration**: `N dt` (s);
//! - **path length**: `sum_k |f_y(q_{k+1}) - f_y(q_k)|` (m, output space);
//! - the **margins** of [`super::achieved`] (issue 21) with the true cones and limits: the
//!   smallest CoP distance to a sole edge, the largest friction ratio, the smallest joint-limit
//!   distance.

use nalgebra::DVector;
use robots::contact::Contact;
use robots::Model;

use super::{achieved, SegmentResult, TrajoptSettings};

/// The yardstick of a plan (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Yardstick {
    /// eqs. 34-35 toward the final goal over the joined trajectory.
    pub objective: f64,
    /// `sum |u_k|^2 dt`.
    pub effort: f64,
    /// `N dt` (s).
    pub duration: f64,
    /// The output path's length (m).
    pub path_length: f64,
    /// The smallest CoP distance to a sole edge (m).
    pub cop_edge_distance: f64,
    /// The largest friction ratio `|f_t| / (mu f_n)`.
    pub friction_ratio: f64,
    /// The smallest distance of a joint to a finite position limit.
    pub joint_limit_distance: f64,
}

/// One knot of the joined trajectory: state, running wrench (none at the last knot of a free
/// end) and output.
struct Knot<'a> {
    q: &'a DVector<f64>,
    qd: &'a DVector<f64>,
    f: Option<&'a DVector<f64>>,
    y: &'a DVector<f64>,
}

fn joined(segments: &[SegmentResult]) -> Vec<Knot<'_>> {
    let mut knots = Vec::new();
    for (i, seg) in segments.iter().enumerate() {
        let last = i + 1 == segments.len();
        let end = if last { seg.q.len() } else { seg.q.len() - 1 };
        knots.extend((0..end).map(|k| Knot {
            q: &seg.q[k],
            qd: &seg.qd[k],
            f: seg.f.get(k),
            y: &seg.outputs[k],
        }));
    }
    knots
}

/// The yardstick of the plan `segments` from the start state `start` toward `goal`, with the
/// weights of `settings` (the single NLP's).
pub fn yardstick(
    model: &Model,
    contacts: &[Contact],
    segments: &[SegmentResult],
    start: &DVector<f64>,
    goal: &DVector<f64>,
    settings: &TrajoptSettings,
) -> Yardstick {
    let knots = joined(segments);
    let n = knots.len().saturating_sub(1);
    let ny = goal.len();
    let nc = knots.iter().find_map(|k| k.f).map_or(0, |f| f.len());
    let (qy, qc, qx) = (
        settings.q_y.diagonal(ny),
        settings.q_c.diagonal(nc),
        settings.q_x.diagonal(start.len()),
    );
    let quad = |w: &DVector<f64>, e: &DVector<f64>| w.component_mul(e).dot(e);
    let mut objective = 0.0;
    for (k, knot) in knots.iter().enumerate() {
        objective += quad(&qy, &(goal - knot.y));
        // F_f: the final knot's own wrench (rest end), else F_{N-1}.
        let f = knot.f.or_else(|| knots[..k].iter().rev().find_map(|p| p.f));
        if let Some(f) = f {
            objective += quad(&qc, f);
        }
        if k < n {
            let x =
                DVector::from_iterator(start.len(), knot.q.iter().chain(knot.qd.iter()).copied());
            objective += quad(&qx, &(start - x));
        }
    }
    let effort = segments
        .iter()
        .map(|s| {
            let running = &s.u[..s.intervals().min(s.u.len())];
            running.iter().map(|u| u.norm_squared()).sum::<f64>() * s.dt
        })
        .sum();
    let path_length = knots.windows(2).map(|w| (w[1].y - w[0].y).norm()).sum();
    let margins = achieved(model, contacts, segments);
    Yardstick {
        objective,
        effort,
        duration: segments.iter().map(|s| s.intervals() as f64 * s.dt).sum(),
        path_length,
        cop_edge_distance: margins.cop_edge_distance,
        friction_ratio: margins.friction_ratio,
        joint_limit_distance: margins.joint_limit_distance,
    }
}

impl Yardstick {
    /// `(name, value)` of every figure, the counters' suffixes
    /// (`<plan>_yardstick_objective`, ...).
    pub fn entries(&self) -> [(&'static str, f64); 7] {
        [
            ("yardstick_objective", self.objective),
            ("yardstick_effort", self.effort),
            ("yardstick_duration", self.duration),
            ("yardstick_path_length", self.path_length),
            ("yardstick_cop_edge_min", self.cop_edge_distance),
            ("yardstick_friction_ratio_max", self.friction_ratio),
            (
                "yardstick_joint_limit_distance_min",
                self.joint_limit_distance,
            ),
        ]
    }
}
