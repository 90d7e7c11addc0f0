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
//! # The replay: points the propagation's own step can reach
//!
//! Those departures matter more than their size suggests, because the NLP's extremes sit on
//! the constraint boundaries: every one of the main job's step-30 extremes rides the CWC (the
//! foot unloaded, `F_c = 0`, or the centre of pressure on the sole's edge) or the hip's upper
//! limit, which the start lies 0.02 rad from. Replayed open loop through the propagation's
//! step ([`super::step::StateMap`]), their inputs break the CWC by up to 34 N, or the hip's
//! position row by `3e-5` rad, from the first knots on (measured 2026-12-21). An NLP point is
//! thus not, as such, a point the sampled propagation could reach. So each converged NLP
//! solution is **replayed**: from `x_0`, through the propagation's own step, each NLP input
//! replaced by the admissible input nearest it in the sampler's scaled metric
//! ([`super::sampler::SamplerBuilder::nearest_admissible`]: itself when it is admissible). The
//! replay's state at step `k` is reached by admissible inputs only, so its output `r_k(d)` is
//! a reachable point of the propagation's own model: that is the bound
//! ([`SupportPoint::replayed`]). [`SupportPoint::input_change`] says how far the replay moved
//! the NLP's inputs. A replay that reaches a state with no admissible input (a joint driven
//! into its limit faster than the next step can stop it) leaves its point without a bound:
//! at the main job's step 30, 8 of the 16 directions (112.5 deg and the seven below the horizontal), with or without
//! small NLP margins (1-5 mm, 1-5 N tried); every direction replays at steps 5 and 15.
//!
//! **Coverage** of a sampled output set `S` in direction `d` at step `k` is the ratio of the
//! support values measured from the start output,
//! `(max_{y in S} d . y - d . y_0) / (d . r_k(d) - d . y_0)`, over the directions with a
//! replayed bound.

use nalgebra::DVector;
use robots::{Contact, Data, Model};

use super::sampler::SamplerBuilder;
use super::step::MapBuilder;
use super::ReachabilitySettings;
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
    /// `f_y(q_k)` of the NLP's solution.
    pub output: Vec<f64>,
    /// The output at step `k` of the solution's replay through the propagation's own step
    /// (module docs): the bound. `None`: the NLP did not converge, or a replayed state had no
    /// admissible input.
    pub replayed: Option<Vec<f64>>,
    /// The largest change the replay made to an NLP input, as a fraction of its effort limit
    /// (NaN without a replay).
    pub input_change: f64,
    pub iterations: usize,
    pub seconds: f64,
}

impl SupportPoint {
    /// `d . r_k(d) - d . y_0` of the replayed point (`None` without one).
    pub fn support(&self, y0: &[f64]) -> Option<f64> {
        let r = self.replayed.as_ref()?;
        Some(dot(&self.direction, r) - dot(&self.direction, y0))
    }

    /// `d . p_k(d) - d . y_0` of the NLP's own point.
    pub fn nlp_support(&self, y0: &[f64]) -> f64 {
        dot(&self.direction, &self.output) - dot(&self.direction, y0)
    }
}

/// The NLP extremes of every `(direction, step)`, each with its replay (see the module docs);
/// `reach` the propagation's settings (its `dt`, contact rule and tolerance). The output map
/// must be a frame position (the NLP's output).
pub fn nlp_support_points(
    model: &Model,
    contacts: &[Contact],
    output: &OutputMap,
    x0: &DVector<f64>,
    directions: &[Vec<f64>],
    steps: &[usize],
    reach: &ReachabilitySettings,
) -> Result<Vec<SupportPoint>, String> {
    let dt = reach.dt;
    let mut replay = Replay::new(model, contacts, output, reach);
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
            let replayed = (r.status == NlpStatus::Converged)
                .then(|| replay.run(x0, &r.u[..k]))
                .flatten();
            let input_change = replayed.as_ref().map_or(f64::NAN, |p| p.1);
            points.push(SupportPoint {
                direction: d.clone(),
                step: k,
                status: r.status,
                output: r.outputs[k].as_slice().to_vec(),
                replayed: replayed.map(|p| p.0),
                input_change,
                iterations: r.iterations,
                seconds: r.wall_time.as_secs_f64(),
            });
        }
    }
    Ok(points)
}

/// The propagation's own step, for replaying an NLP solution (module docs).
struct Replay<'a> {
    model: &'a Model,
    output: &'a OutputMap,
    maps: MapBuilder<'a>,
    sampler: SamplerBuilder,
    data: Data<f64>,
    effort: DVector<f64>,
    dt: f64,
}

impl<'a> Replay<'a> {
    fn new(
        model: &'a Model,
        contacts: &'a [Contact],
        output: &'a OutputMap,
        s: &ReachabilitySettings,
    ) -> Self {
        let baumgarte = (s.baumgarte_omega, s.baumgarte_zeta);
        let maps = MapBuilder::new(model, contacts, s.dt, baumgarte, s.constraint_tolerance);
        let effort = model.effort_limits();
        Self {
            model,
            output,
            maps,
            sampler: SamplerBuilder::new(&effort, output.dim(), 0),
            data: Data::new(model),
            effort,
            dt: s.dt,
        }
    }

    /// The output after `inputs` from `x0`, each moved to the nearest admissible input, and the
    /// largest move (a fraction of the effort limit); `None` if a state has no admissible input.
    fn run(&mut self, x0: &DVector<f64>, inputs: &[DVector<f64>]) -> Option<(Vec<f64>, f64)> {
        let nv = self.model.nv();
        let mut x = x0.clone();
        let (mut q, mut qd) = (vec![0.0; nv], vec![0.0; nv]);
        let mut change: f64 = 0.0;
        for u_nlp in inputs {
            let map = self.maps.build(&x).ok()?;
            let u = self.sampler.nearest_admissible(&map, u_nlp)?;
            for ((a, b), e) in u.iter().zip(u_nlp.iter()).zip(self.effort.iter()) {
                change = change.max((a - b).abs() / e);
            }
            map.next_state(&u, self.dt, &mut q, &mut qd);
            x.rows_mut(0, nv).copy_from_slice(&q);
            x.rows_mut(nv, nv).copy_from_slice(&qd);
        }
        let y = self
            .output
            .eval(self.model, &mut self.data, &x.rows(0, nv).into_owned());
        Some((y.as_slice().to_vec(), change))
    }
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
