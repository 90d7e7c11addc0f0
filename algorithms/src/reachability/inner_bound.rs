//! An inner bound of the reachable set found by a method unrelated to sampling (issue 27).
//!
//! For an output direction `d` and a step `k`, the trajectory NLP of Section 7
//! ([`crate::trajopt`], the transcription of eq. 36: the same dynamics `f_D`, torque limits,
//! CWC, joint limits and contact) over `k` intervals of the propagation's `dt`, from the same
//! start, with a free end and no margins or obstacles (the propagation has neither), is pushed
//! as far as it goes in `d`: its output target is `y* = y_0 + L d` (`L = FAR`, far outside any
//! reachable set of a segment), with `Q_x = 0`, `Q_y = 1` and a negligible wrench weight. The
//! solution is a reachable point `p_k(d)` whatever the objective; it is the maximiser of
//! `d . y(t_k)` to first order in `|y - y_0| / L`, **but** the transcription's output cost is
//! summed over every knot, not the last alone, so the NLP maximises (to that order)
//! `sum_{i<=k} d . y(t_i)`. Where the extreme inputs are held all along (the point mass exactly,
//! Draco away from its joint limits) the two maximisers agree; elsewhere `d . p_k(d)` is below
//! the true support value, so a coverage against it is an upper estimate.
//!
//! Two departures from the propagation remain, both small at the main job's sizes: the NLP
//! imposes the contact at position level at every knot (`phi(q_i) = 0`), the propagation at
//! acceleration level (`robots::discrete`; its position drift is `O(dt^2)` per step), and the
//! NLP's joint limits are its variable bounds, the propagation's the next-state rows of the SRS
//! kernel.
//!
//! **Coverage** of a sampled output set `S` in direction `d` at step `k` is the ratio of the
//! support values measured from the start output,
//! `(max_{y in S} d . y - d . y_0) / (d . p_k(d) - d . y_0)`.

use nalgebra::DVector;
use robots::{Contact, Model};

use crate::nlp::{InteriorPoint, NlpStatus};
use crate::srs::OutputMap;
use crate::trajopt::{self, EndCondition, ObstacleRule, TrajoptSettings, Weight};

/// How far the target is pushed in `d` (m).
pub const FAR: f64 = 10.0;

/// The NLP's extreme point in one direction at one step.
#[derive(Debug, Clone)]
pub struct SupportPoint {
    pub direction: Vec<f64>,
    pub step: usize,
    pub status: NlpStatus,
    /// `f_y(q_k)` of the solution (only a converged solution is used as a bound).
    pub output: Vec<f64>,
    pub iterations: usize,
    pub seconds: f64,
}

impl SupportPoint {
    /// `d . p_k(d) - d . y_0`.
    pub fn support(&self, y0: &[f64]) -> f64 {
        dot(&self.direction, &self.output) - dot(&self.direction, y0)
    }
}

/// The NLP extremes of every `(direction, step)` (see the module docs), `dt` that of the
/// propagation. The output map must be a frame position (the NLP's output).
pub fn nlp_support_points(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    x0: &DVector<f64>,
    directions: &[Vec<f64>],
    steps: &[usize],
    dt: f64,
) -> Result<Vec<SupportPoint>, String> {
    let OutputMap::FramePosition { frame, axes } = output else {
        return Err("the NLP inner bound needs a frame-position output".into());
    };
    let nlp_output = trajopt::OutputMap {
        frame: *frame,
        axes: axes.clone(),
    };
    let y0 = nlp_output.value(model, &x0.rows(0, model.nq()).into_owned());
    let mut points = Vec::new();
    for &k in steps {
        let settings = TrajoptSettings {
            knots: k,
            dt,
            q_y: Weight::Scalar(1.0),
            q_c: Weight::Scalar(1e-9),
            q_x: Weight::Scalar(0.0),
            end: EndCondition::Free,
            obstacles: ObstacleRule {
                enabled: false,
                ..ObstacleRule::default()
            },
            ..TrajoptSettings::default()
        };
        for d in directions {
            let target = &y0 + DVector::from_column_slice(d) * FAR;
            let mut solver = InteriorPoint::new(settings.nlp.clone()).map_err(|e| e.to_string())?;
            let r = trajopt::solve_segment(
                model,
                contacts,
                &nlp_output,
                &[],
                x0,
                &target,
                &settings,
                &mut solver,
            )
            .map_err(|e| e.to_string())?;
            points.push(SupportPoint {
                direction: d.clone(),
                step: k,
                status: r.status,
                output: r.outputs[k].as_slice().to_vec(),
                iterations: r.iterations,
                seconds: r.wall_time.as_secs_f64(),
            });
        }
    }
    Ok(points)
}

/// `max_{y in set} d . y - d . y_0`.
pub fn sampled_support(set: &[&[f64]], d: &[f64], y0: &[f64]) -> f64 {
    set.iter()
        .map(|y| dot(d, y))
        .fold(f64::NEG_INFINITY, f64::max)
        - dot(d, y0)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
