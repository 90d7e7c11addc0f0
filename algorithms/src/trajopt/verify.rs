//! An independent feasibility check of optimised trajectories (issue 11, item 4).
//!
//! [`verify`] recomputes, from the recorded knots of a chain of [`SegmentResult`]s and with
//! code that does not share the transcription's residual functions:
//!
//! - the **dynamics** (eq. 3): one step of `f_D(x_k, u_k, F_k)` by
//!   `robots::discrete::step_with_wrench` (`M` by CRBA, `b` by RNEA, a Cholesky solve, then
//!   semi-implicit Euler), against the next knot: the defect is
//!   `max(|q+ - q_{k+1}|_inf, dt |qd+ - qd_{k+1}|_inf)` (position units, rad or m);
//! - the **chain**: each segment starts at the previous one's last state;
//! - the **contact** (eq. 4): `|phi(q_k)|_inf` at every knot (`robots::contact::contact_terms`);
//! - the **limits** (`h_i`, `h_u`): joint positions and velocities at every knot, torques of every
//!   `u_k` (the model's joint limits);
//! - the **CWC** (eq. 6): `max(W_c(q_k) F_k)` of every wrench, with robots' cone matrices;
//! - the **obstacles**, exactly (not the NLP's super-ellipses): the depth of every knot's
//!   output inside every box or ball, and of every chord between consecutive outputs (the
//!   linear interpolation of the recorded path): for a box the depth `min_i min(y_i - lo_i,
//!   hi_i - y_i)` is concave and piecewise linear along a chord, so its maximum is at an end or
//!   where two of its pieces cross; for a ball it is `r - dist(c, chord)`;
//! - the **outputs**: the recorded `f_y(q_k)` against forward kinematics;
//! - the **goal**: the Euclidean distance `|f_y(q_N) - y_goal|_2` of the last segment (a goal
//!   "within 1 mm" is a ball);
//! - the **end**: `|qd_N|_inf` and holdability. With a final wrench (the rest end) the static
//!   equilibrium residual `|S^T u_N + J_c^T F_N - g(q_N)|_inf` (its cone and torques are in the
//!   maxima above); without one, the least-squares statics QP of the start check
//!   ([`super::wrench_split`] at rest).
//!
//! - the **COM** (reported, not required): the smallest signed distance, over all knots, of the
//!   ground projection of the centre of mass to the boundary of the support polygon, the convex
//!   hull (`geo`) of the sole rectangles at their planned poses (positive inside; for planar
//!   contacts the support interval along x). Dynamic motions may leave it; a plan that ends at
//!   rest must end inside it.
//!
//! - the **margins** (reported): the smallest CoP distance to a sole edge, the largest
//!   friction ratio, the smallest normal force, the smallest distance to a joint limit, the
//!   largest torque use and the largest wrench jump between consecutive wrenches
//!   ([`super::achieved`], with the true cones and limits);
//! - the **stops**: the intermediate segments that end at rest (`|qd_N|_inf <=
//!   rest_speed`).
//!
//! With [`VerifyTolerances::require_rest`] every segment must end at rest and holdable (the
//! velocity hand-over of the staged plan is then zero), with
//! [`VerifyTolerances::require_final_rest`] the last one; otherwise the end is reported only.

#![allow(clippy::needless_range_loop)]

use geo::{Contains, ConvexHull, Distance, Euclidean, MultiPoint, Point, Polygon};
use nalgebra::{DVector, Vector3};
use robots::contact::{contact_terms, Contact};
use robots::discrete::{actuation, step_with_wrench};
use robots::dynamics::{center_of_mass, forward_kinematics, frame_placement, gravity, Data};
use robots::Model;
use robots::WrenchCone;

use super::{achieved, wrench_split, AchievedMargins, OutputMap, SegmentResult};
use crate::waypoints::Obstacle;

/// The tolerances of [`verify`].
#[derive(Clone, Debug, PartialEq)]
pub struct VerifyTolerances {
    /// On the one-step defect (rad or m).
    pub dynamics: f64,
    /// On the gap between a segment's start and the previous one's end.
    pub chain: f64,
    /// On `|phi(q_k)|_inf`.
    pub contact: f64,
    /// On the CWC rows `W_c F` (N, N m).
    pub cone: f64,
    /// On joint position, velocity and torque limit excesses.
    pub limits: f64,
    /// On the depth inside an obstacle (m).
    pub obstacle: f64,
    /// On the recorded outputs against forward kinematics (m).
    pub output: f64,
    /// On the goal error (m), when a goal is given.
    pub goal: f64,
    /// On `|qd_N|_inf` (required at rest).
    pub rest_speed: f64,
    /// On the static-equilibrium residual at a segment's end (N, N m).
    pub hold: f64,
    /// Every segment must end at rest and holdable.
    pub require_rest: bool,
    /// The last segment must end at rest and holdable (a staged plan with moving hand-overs).
    pub require_final_rest: bool,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        Self {
            dynamics: 1e-6,
            chain: 1e-12,
            contact: 1e-6,
            cone: 1e-6,
            limits: 1e-6,
            obstacle: 1e-9,
            output: 1e-9,
            goal: 1e-3 + 1e-8,
            rest_speed: 1e-8,
            hold: 1e-6,
            require_rest: true,
            require_final_rest: true,
        }
    }
}

/// The maxima found by [`verify`] and the failed checks.
#[derive(Clone, Debug, PartialEq)]
pub struct Verification {
    /// The largest one-step defect.
    pub dynamics_defect: f64,
    /// The largest gap between consecutive segments.
    pub chain_gap: f64,
    /// The largest `|phi(q_k)|_inf`.
    pub contact_error: f64,
    /// The largest CWC row (positive: outside the cone).
    pub cone_violation: f64,
    /// The largest limit excess (positions, velocities, torques).
    pub limit_violation: f64,
    /// The deepest point of the recorded path (knots and chords) inside an obstacle (0 when
    /// clear).
    pub obstacle_penetration: f64,
    /// Knots whose output is inside an obstacle.
    pub knots_in_obstacles: usize,
    /// Chords between consecutive knots that enter an obstacle.
    pub chords_in_obstacles: usize,
    /// The largest difference between recorded and recomputed outputs.
    pub output_mismatch: f64,
    /// `|f_y(q_N) - y_goal|_2` of the last segment (when a goal is given).
    pub goal_error: Option<f64>,
    /// `|qd_N|_inf` of the last segment.
    pub end_speed: f64,
    /// The largest `|qd_N|_inf` of the other segments (the staged plan's hand-over speeds).
    pub hand_over_speed: f64,
    /// The largest static-equilibrium residual of the checked ends (every segment's with
    /// `require_rest`, else the last one's).
    pub hold_residual: f64,
    /// The smallest signed distance of the COM's ground projection to the support polygon's
    /// boundary over all knots (m, positive inside; see the module docs).
    pub com_margin: f64,
    /// The margins the plan achieved.
    pub margins: AchievedMargins,
    /// The intermediate segments that end at rest.
    pub stops: usize,
    /// One line per failed check.
    pub failures: Vec<String>,
}

impl Verification {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// The support region of the contacts at their planned poses, on the ground plane.
#[derive(Clone, Debug)]
pub enum SupportRegion {
    /// Planar contacts: the interval `[lo, hi]` of the soles along x.
    Interval(f64, f64),
    /// The convex hull of the sole rectangles' corners (x, y).
    Polygon(Polygon<f64>),
}

/// The ground-plane corners `(x, y)` of a contact's sole at its planned pose: the two ends of a
/// planar sole, the four corners of a rectangle, in order around it.
pub fn sole_corners(contact: &Contact) -> Vec<(f64, f64)> {
    let local: Vec<(f64, f64)> = match contact.cone {
        WrenchCone::Planar { half_length, .. } => vec![(-half_length, 0.0), (half_length, 0.0)],
        WrenchCone::Rectangle {
            half_length,
            half_width,
            ..
        } => vec![
            (-half_length, -half_width),
            (half_length, -half_width),
            (half_length, half_width),
            (-half_length, half_width),
        ],
    };
    local
        .into_iter()
        .map(|(x, y)| {
            let p = contact.target.transform_point(&Vector3::new(x, y, 0.0));
            (p.x, p.y)
        })
        .collect()
}

impl SupportRegion {
    pub fn of(contacts: &[Contact]) -> SupportRegion {
        let planar = contacts
            .iter()
            .all(|c| matches!(c.cone, WrenchCone::Planar { .. }));
        let corners: Vec<(f64, f64)> = contacts.iter().flat_map(sole_corners).collect();
        if planar {
            let (lo, hi) = corners
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.0), hi.max(p.0))
                });
            SupportRegion::Interval(lo, hi)
        } else {
            let points: Vec<Point<f64>> = corners.iter().map(|&(x, y)| Point::new(x, y)).collect();
            SupportRegion::Polygon(MultiPoint::from(points).convex_hull())
        }
    }

    /// The signed distance of `(x, y)` to the boundary (positive inside).
    pub fn margin(&self, x: f64, y: f64) -> f64 {
        match self {
            SupportRegion::Interval(lo, hi) => (x - lo).min(hi - x),
            SupportRegion::Polygon(hull) => {
                let p = Point::new(x, y);
                let d = Euclidean.distance(&p, hull.exterior());
                if hull.contains(&p) {
                    d
                } else {
                    -d
                }
            }
        }
    }

    /// The polygon's closed boundary `(x, y)` (empty for an interval).
    pub fn outline(&self) -> Vec<(f64, f64)> {
        match self {
            SupportRegion::Interval(..) => Vec::new(),
            SupportRegion::Polygon(hull) => {
                hull.exterior().points().map(|p| (p.x(), p.y())).collect()
            }
        }
    }
}

/// The depth of `y` inside `o` (positive inside).
fn depth_at(o: &Obstacle, y: &[f64]) -> f64 {
    match o {
        Obstacle::Box { min, max, .. } => (0..y.len())
            .map(|i| (y[i] - min[i]).min(max[i] - y[i]))
            .fold(f64::INFINITY, f64::min),
        Obstacle::Ball { centre, radius, .. } => {
            let d2: f64 = (0..y.len()).map(|i| (y[i] - centre[i]).powi(2)).sum();
            radius - d2.sqrt()
        }
    }
}

/// The largest depth of the chord `a + t (b - a)`, `t in [0, 1]`, inside `o`.
pub(crate) fn chord_depth(o: &Obstacle, a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let point = |t: f64| -> Vec<f64> { (0..n).map(|i| a[i] + t * (b[i] - a[i])).collect() };
    match o {
        Obstacle::Box { min, max, .. } => {
            // The pieces d_j(t) = s_j + r_j t of the depth: y_i - lo_i and hi_i - y_i.
            let mut lines = Vec::with_capacity(2 * n);
            for i in 0..n {
                lines.push((a[i] - min[i], b[i] - a[i]));
                lines.push((max[i] - a[i], a[i] - b[i]));
            }
            let mut ts = vec![0.0, 1.0];
            for j in 0..lines.len() {
                for l in 0..j {
                    let dr = lines[j].1 - lines[l].1;
                    if dr != 0.0 {
                        let t = (lines[l].0 - lines[j].0) / dr;
                        if t > 0.0 && t < 1.0 {
                            ts.push(t);
                        }
                    }
                }
            }
            ts.into_iter()
                .map(|t| depth_at(o, &point(t)))
                .fold(f64::NEG_INFINITY, f64::max)
        }
        Obstacle::Ball { centre, .. } => {
            let d2: f64 = (0..n).map(|i| (b[i] - a[i]).powi(2)).sum();
            let t = if d2 > 0.0 {
                ((0..n)
                    .map(|i| (centre[i] - a[i]) * (b[i] - a[i]))
                    .sum::<f64>()
                    / d2)
                    .clamp(0.0, 1.0)
            } else {
                0.0
            };
            depth_at(o, &point(t))
        }
    }
}

/// Checks a chain of segments (a staged plan, or the single NLP's one segment) against the
/// model, the contacts, the obstacles and the goal; see the module docs.
pub fn verify(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    segments: &[SegmentResult],
    obstacles: &[Obstacle],
    goal: Option<&DVector<f64>>,
    tol: &VerifyTolerances,
) -> Verification {
    let mut v = Verification {
        dynamics_defect: 0.0,
        chain_gap: 0.0,
        contact_error: 0.0,
        cone_violation: f64::NEG_INFINITY,
        limit_violation: 0.0,
        obstacle_penetration: 0.0,
        knots_in_obstacles: 0,
        chords_in_obstacles: 0,
        output_mismatch: 0.0,
        goal_error: None,
        end_speed: 0.0,
        hand_over_speed: 0.0,
        hold_residual: 0.0,
        com_margin: f64::INFINITY,
        margins: achieved(model, contacts, segments),
        stops: 0,
        failures: Vec::new(),
    };
    if segments.is_empty() {
        v.failures.push("no segments".into());
        return v;
    }
    let mut check = Checker {
        model,
        contacts,
        data: Data::<f64>::new(model),
        zero: DVector::zeros(model.nv()),
        support: SupportRegion::of(contacts),
    };
    let mut previous: Option<&SegmentResult> = None;
    for (si, seg) in segments.iter().enumerate() {
        if let Some(p) = previous {
            let gap = (&seg.q[0] - p.q.last().expect("knots"))
                .amax()
                .max((&seg.qd[0] - p.qd.last().expect("knots")).amax());
            v.chain_gap = v.chain_gap.max(gap);
        }
        previous = Some(seg);
        check.dynamics(&mut v, si, seg);
        let ys = check.knots(&mut v, output, seg);
        for o in obstacles {
            check_obstacle(&mut v, o, &ys, tol);
        }
        check.end(&mut v, si, seg, si + 1 == segments.len(), tol);
    }
    if v.cone_violation == f64::NEG_INFINITY {
        v.cone_violation = 0.0;
    }
    if let Some(goal) = goal {
        let q = segments.last().expect("segments").q.last().expect("knots");
        let y = check.output_at(output, q);
        let e = y
            .iter()
            .zip(goal.iter())
            .map(|(p, g)| (p - g).powi(2))
            .sum::<f64>()
            .sqrt();
        v.goal_error = Some(e);
    }
    judge(&mut v, tol);
    v
}

/// What every check of [`verify`] reads: the model and contacts, with their buffers.
struct Checker<'a> {
    model: &'a Model,
    contacts: &'a [Contact],
    data: Data<f64>,
    zero: DVector<f64>,
    support: SupportRegion,
}

impl Checker<'_> {
    /// The dynamics, one `step_with_wrench` per interval of segment `si`.
    fn dynamics(&mut self, v: &mut Verification, si: usize, seg: &SegmentResult) {
        for k in 0..seg.intervals() {
            match step_with_wrench(
                self.model,
                &mut self.data,
                self.contacts,
                &seg.q[k],
                &seg.qd[k],
                &seg.u[k],
                &seg.f[k],
                seg.dt,
            ) {
                Ok((q1, qd1)) => {
                    let d = (&q1 - &seg.q[k + 1])
                        .amax()
                        .max((&qd1 - &seg.qd[k + 1]).amax() * seg.dt);
                    v.dynamics_defect = v.dynamics_defect.max(d);
                }
                Err(e) => v.failures.push(format!("segment {si}, interval {k}: {e}")),
            }
        }
    }

    /// The output of `output` at `q`, from the frame placement.
    fn output_at(&mut self, output: &OutputMap, q: &DVector<f64>) -> Vec<f64> {
        forward_kinematics(self.model, &mut self.data, q);
        let p = frame_placement(self.model, &self.data, output.frame).translation;
        output.axes.iter().map(|&a| p[a]).collect()
    }

    /// The knots: the COM margin, the contact pose, the joint limits, the cone and the
    /// torques of their wrenches and inputs, and the outputs, which it returns.
    fn knots(
        &mut self,
        v: &mut Verification,
        output: &OutputMap,
        seg: &SegmentResult,
    ) -> Vec<Vec<f64>> {
        let model = self.model;
        let mut ys: Vec<Vec<f64>> = Vec::with_capacity(seg.intervals() + 1);
        for k in 0..=seg.intervals() {
            let com = center_of_mass(model, &mut self.data, &seg.q[k]);
            v.com_margin = v.com_margin.min(self.support.margin(com.x, com.y));
            let terms = contact_terms(model, &mut self.data, self.contacts, &seg.q[k], &self.zero);
            v.contact_error = v.contact_error.max(terms.pose_error.amax());
            for (j, joint) in model.joints.iter().enumerate() {
                let (q, qd) = (seg.q[k][j], seg.qd[k][j]);
                let excess = (joint.lower - q)
                    .max(q - joint.upper)
                    .max(qd.abs() - joint.velocity_limit);
                v.limit_violation = v.limit_violation.max(excess);
            }
            if let Some(f) = seg.f.get(k) {
                v.cone_violation = v.cone_violation.max((&terms.cone * f).max());
            }
            if let Some(u) = seg.u.get(k) {
                for (a, &j) in model.actuated.iter().enumerate() {
                    let excess = u[a].abs() - model.joints[j].effort_limit;
                    v.limit_violation = v.limit_violation.max(excess);
                }
            }
            let y = self.output_at(output, &seg.q[k]);
            let mismatch = seg.outputs.get(k).map_or(f64::INFINITY, |r| {
                (0..y.len())
                    .map(|i| (r[i] - y[i]).abs())
                    .fold(0.0, f64::max)
            });
            v.output_mismatch = v.output_mismatch.max(mismatch);
            ys.push(y);
        }
        ys
    }

    /// The end of segment `si`: its speed (at a hand-over or at the end), its statics
    /// residual, and rest where it is required.
    fn end(
        &mut self,
        v: &mut Verification,
        si: usize,
        seg: &SegmentResult,
        last: bool,
        tol: &VerifyTolerances,
    ) {
        let (model, contacts, n) = (self.model, self.contacts, seg.intervals());
        let speed = seg.qd[n].amax();
        if last {
            v.end_speed = speed;
        } else {
            v.hand_over_speed = v.hand_over_speed.max(speed);
            v.stops += usize::from(speed <= tol.rest_speed);
        }
        if !(tol.require_rest || last) {
            return;
        }
        let hold = if seg.u.len() > n {
            let terms = contact_terms(model, &mut self.data, contacts, &seg.q[n], &self.zero);
            let g = gravity(model, &mut self.data, &seg.q[n]).clone();
            (actuation(model, &seg.u[n]) + terms.jacobian.transpose() * &seg.f[n] - g).amax()
        } else {
            wrench_split(model, contacts, &seg.q[n], &self.zero, false).residual
        };
        v.hold_residual = v.hold_residual.max(hold);
        if tol.require_rest || (last && tol.require_final_rest) {
            if speed > tol.rest_speed {
                v.failures.push(format!(
                    "segment {si} ends moving: |qd_N| = {speed:.3e} > {:.1e}",
                    tol.rest_speed
                ));
            }
            if hold > tol.hold {
                v.failures.push(format!(
                    "segment {si} ends unholdable: statics residual {hold:.3e} > {:.1e}",
                    tol.hold
                ));
            }
        }
    }
}

/// Obstacle `o` at the knots' outputs `ys` and on the chords between them.
fn check_obstacle(v: &mut Verification, o: &Obstacle, ys: &[Vec<f64>], tol: &VerifyTolerances) {
    for y in ys {
        let d = depth_at(o, y);
        if d > tol.obstacle {
            v.knots_in_obstacles += 1;
        }
        v.obstacle_penetration = v.obstacle_penetration.max(d);
    }
    for pair in ys.windows(2) {
        let d = chord_depth(o, &pair[0], &pair[1]);
        if d > tol.obstacle {
            v.chords_in_obstacles += 1;
        }
        v.obstacle_penetration = v.obstacle_penetration.max(d);
    }
}

/// Every measured violation against its tolerance (NaN fails too), and the obstacle counts.
fn judge(v: &mut Verification, tol: &VerifyTolerances) {
    let checks = [
        ("dynamics defect", v.dynamics_defect, tol.dynamics),
        ("chain gap", v.chain_gap, tol.chain),
        ("contact pose error", v.contact_error, tol.contact),
        ("CWC violation", v.cone_violation, tol.cone),
        ("limit violation", v.limit_violation, tol.limits),
        ("obstacle penetration", v.obstacle_penetration, tol.obstacle),
        ("output mismatch", v.output_mismatch, tol.output),
        ("goal error", v.goal_error.unwrap_or(0.0), tol.goal),
    ];
    for (what, value, bound) in checks {
        if value.is_nan() || value > bound {
            v.failures.push(format!("{what} {value:.3e} > {bound:.1e}"));
        }
    }
    let (knots, chords) = (v.knots_in_obstacles, v.chords_in_obstacles);
    if knots + chords > 0 {
        v.failures.push(format!(
            "{knots} knots and {chords} chords inside obstacles"
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chord depth against dense sampling of the depth along the chord.
    #[test]
    fn chord_depth_matches_dense_sampling() {
        let obstacles = [
            Obstacle::Box {
                name: "b".into(),
                min: vec![0.0, 0.0],
                max: vec![0.3, 0.1],
            },
            Obstacle::Ball {
                name: "c".into(),
                centre: vec![0.1, 0.2],
                radius: 0.05,
            },
        ];
        let chords = [
            ([-0.1, 0.05], [0.4, 0.05]),
            ([-0.1, -0.1], [0.4, 0.3]),
            ([0.29, 0.12], [0.32, 0.09]),
            ([0.0, 0.25], [0.2, 0.18]),
            ([0.5, 0.5], [0.6, 0.5]),
            ([0.2, 0.05], [0.2, 0.05]),
        ];
        for o in &obstacles {
            for (a, b) in &chords {
                let exact = chord_depth(o, a, b);
                let sampled = (0..=20000)
                    .map(|s| {
                        let t = s as f64 / 20000.0;
                        depth_at(o, &[a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
                    })
                    .fold(f64::NEG_INFINITY, f64::max);
                assert!(
                    exact >= sampled - 1e-12 && exact - sampled < 1e-4,
                    "{o:?} {a:?} {b:?}: exact {exact} sampled {sampled}"
                );
            }
        }
        // A chord whose ends are outside the box but which cuts its corner.
        let b = &obstacles[0];
        let (a, c) = ([0.28, 0.11], [0.32, 0.07]);
        assert!(depth_at(b, &a) < 0.0 && depth_at(b, &c) < 0.0);
        assert!(chord_depth(b, &a, &c) > 0.0);
    }

    #[test]
    fn the_support_margin_is_signed_and_spans_both_feet() {
        use robots::spatial::Se3;
        let sole = |y: f64, cone: WrenchCone| Contact {
            name: String::new(),
            frame: 0,
            cone,
            target: Se3::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, y, 0.0)),
        };
        let rect = WrenchCone::Rectangle {
            friction: 0.7,
            half_length: 0.1,
            half_width: 0.05,
        };
        let feet = SupportRegion::of(&[sole(0.2, rect), sole(-0.2, rect)]);
        // Between the feet: the hull spans y in [-0.25, 0.25], x in [-0.1, 0.1].
        assert!((feet.margin(0.0, 0.0) - 0.1).abs() < 1e-12);
        assert!((feet.margin(0.0, 0.22) - 0.03).abs() < 1e-12);
        assert!((feet.margin(0.15, 0.0) + 0.05).abs() < 1e-12);
        // Its outline is the closed rectangle of the outer corners.
        let outline = feet.outline();
        assert_eq!(outline.len(), 5);
        assert_eq!(outline.first(), outline.last());
        for &(x, y) in &outline {
            assert!((x.abs() - 0.1).abs() < 1e-12 && (y.abs() - 0.25).abs() < 1e-12);
        }
        let planar = WrenchCone::Planar {
            friction: 0.4,
            half_length: 0.1,
        };
        let foot = SupportRegion::of(&[sole(0.0, planar)]);
        assert!((foot.margin(0.07, 3.0) - 0.03).abs() < 1e-12);
        assert!((foot.margin(-0.12, 0.0) + 0.02).abs() < 1e-12);
    }
}
