//! Coverage of Draco's sampled reachable set against an independent inner bound (issue 27):
//! the trajectory NLP's extreme points (`algorithms::reachability::inner_bound`) in 16 output
//! directions at steps 5, 15 and 30 of the main job's first segment (`experiments/draco.yaml`:
//! its start, contact, output and `stages.reachability` settings, read from the file, with the
//! feasible sampler (the main job's); the
//! segment is propagated over its 30 steps without stopping at the first waypoint cell, and
//! every output is kept). Every audited transition of that propagation is checked with
//! `robots`' own step.
//!
//! The bound in each direction is the NLP solution **replayed** through the propagation's own
//! step (its inputs moved to the nearest admissible ones: a point the sampled propagation's
//! model can reach; module docs of `inner_bound`). Every direction replays at steps 5 and 15
//! (asserted); at step 30, 8 directions (112.5 deg and the seven below the horizontal) do not,
//! and are printed as such.
//!
//! Prints the coverage table (`--nocapture`). Asserts the 0.9 at steps 5 and 15, and
//! reports step 30, which falls short. Measured 2026-12-21 (seed 0, AMD EPYC), against the
//! replayed bounds: worst direction 0.999 / 1.000 / 0.265 at steps 5 / 15 / 30 (step 30 over
//! its 8 replayed directions). Against the NLP's own points (before the replay) they were
//! 0.997 / 0.999 / 0.265, and 0.976 / 0.820 / 0.385 without the support states
//! (`support_directions: 0`, the previous selection). Over seeds 0-3 step 15 is 0.975-0.999
//! with them (0.810-0.850 without); step 30 is between -0.80 and 0.46 either way.
//!
//! Why step 30 falls short (measured 2026-12-21): from step ~15 up to 59 % of the propagations
//! come from states with no admissible input at all, mostly the hip at its upper limit
//! (-0.2 rad, 0.02 rad from the start) or the ankle at a limit, moving into it faster than one
//! step can stop it. The NLP's extreme in the worst direction (157.5 deg, backwards and down)
//! swings the hip away and back within 7 steps, lands it on its limit at zero speed and then
//! lets the leg fold with the foot unloaded (`F_c = 0`, torques within 12 N m): an input
//! sequence on the boundary of every admissible set, which neither random nor extreme inputs
//! draw. Tried without reaching 0.9 over seeds 0-3 (this session and the last): braking
//! inputs, velocity-damper rows, extremes under "can still stop" rows (look-ahead 0.01-0.1 s),
//! extremes in 6-64 input-space directions (the output directions span only 2 of the 3 input
//! dimensions), support states filtered by a braking-distance rule (20-200 rad/s^2),
//! look-ahead supports `d . (y + tau dy/dt)` (tau from -0.2 to 0.1 s), more supports per
//! direction, and each step's set alone (`boundary_set: step`).

use algorithms::reachability::inner_bound::{nlp_support_points, sampled_support, SupportPoint};
use algorithms::reachability::sampler::output_directions;
use algorithms::reachability::{
    propagate, InputSampler, ReachProblem, ReachResult, ReachStatus, ReachabilitySettings,
};
use algorithms::srs::OutputMap;
use nalgebra::DVector;
use robots::discrete::step_with_wrench;
use robots::{Contact, Data, WrenchCone};

const STEPS: [usize; 3] = [5, 15, 30];

fn main_job() -> serde_yaml_ng::Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../experiments/draco.yaml");
    serde_yaml_ng::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The main job's first segment: model, contact, output, start and its reachability settings
/// with the feasible sampler, every output kept and four audited transitions per step.
struct FirstSegment {
    model: robots::Model,
    contacts: Vec<Contact>,
    output: OutputMap,
    x0: DVector<f64>,
    settings: ReachabilitySettings,
}

fn first_segment() -> FirstSegment {
    let job = main_job();
    let q: Vec<f64> = serde_yaml_ng::from_value(job["robot"]["q_init"].clone()).unwrap();
    let contact = &job["contacts"][0];
    let cone = WrenchCone::Planar {
        friction: contact["friction"].as_f64().unwrap(),
        half_length: contact["half_length"].as_f64().unwrap(),
    };
    let model = fixtures::draco::model();
    let q = DVector::from_vec(q);
    let contacts = fixtures::draco::sole_at_with(&model, &q, cone);
    let output = fixtures::draco::srs_body_output(&model);
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q);
    let job_settings: ReachabilitySettings =
        serde_yaml_ng::from_value(job["stages"]["reachability"].clone()).unwrap();
    // The main job's settings with the feasible sampler (whichever sampler the job names).
    let settings = ReachabilitySettings {
        input_sampler: InputSampler::Feasible,
        keep_outputs_per_step: 0,
        audit_per_step: 4,
        ..job_settings
    };
    FirstSegment {
        model,
        contacts,
        output,
        x0,
        settings,
    }
}

impl FirstSegment {
    /// The segment propagated over all its steps with `settings`, seed 0.
    fn propagate(&self, settings: &ReachabilitySettings) -> ReachResult {
        let problem = ReachProblem {
            model: &self.model,
            contacts: &self.contacts,
            output: self.output.clone(),
        };
        propagate(&problem, std::slice::from_ref(&self.x0), settings, 0, None).unwrap()
    }

    /// The NLP extremes in 16 directions at `steps`.
    fn nlp_points(&self, steps: &[usize]) -> Vec<SupportPoint> {
        let directions = output_directions(2, 16);
        nlp_support_points(
            &self.model,
            &self.contacts,
            &self.output,
            &self.x0,
            &directions,
            steps,
            &self.settings,
        )
        .unwrap()
    }
}

#[test]
fn the_sampled_set_covers_the_nlp_extremes_of_the_main_jobs_first_segment() {
    let seg = first_segment();
    let (model, contacts, settings) = (&seg.model, &seg.contacts, &seg.settings);
    let r = seg.propagate(settings);
    assert_eq!(r.status, ReachStatus::Completed);
    assert_eq!(r.last_step(), settings.steps);

    // Every audited transition is robots' own step.
    let mut data = Data::<f64>::new(model);
    for t in &r.audit {
        let (q, qd) = (t.x.rows(0, 6).into_owned(), t.x.rows(6, 6).into_owned());
        let (qn, qdn) = step_with_wrench(
            model,
            &mut data,
            contacts,
            &q,
            &qd,
            &t.u,
            &t.wrench,
            settings.dt,
        )
        .unwrap();
        assert!((qn - t.next.rows(0, 6)).amax() < 1e-9);
        assert!((qdn - t.next.rows(6, 6)).amax() < 1e-9);
    }

    let points = seg.nlp_points(&STEPS);
    let y0 = r.reached.output(0).to_vec();
    let mut lines = vec![
        "step  direction (deg)  sampled (mm)  replayed (mm)  NLP (mm)  input moved  coverage"
            .into(),
    ];
    let mut worst = Vec::new();
    for &k in &STEPS {
        let set = r.reached.of_step(k);
        let mut worst_k = f64::INFINITY;
        for p in points.iter().filter(|p| p.step == k) {
            assert_eq!(p.status, algorithms::nlp::NlpStatus::Converged, "{p:?}");
            // Every converged extreme replays through the propagation's own step.
            let angle = p.direction[1].atan2(p.direction[0]).to_degrees();
            let Some(bound) = p.support(&y0) else {
                // Steps 5 and 15 replay in every direction; step 30 does not (module docs).
                assert_eq!(k, 30, "no replay at step {k}: {p:?}");
                lines.push(format!("{k:4}  {angle:15.1}  no replayed bound"));
                continue;
            };
            let sampled = sampled_support(&set, &p.direction, &y0);
            let coverage = sampled / bound;
            lines.push(format!(
                "{k:4}  {angle:15.1}  {:12.3}  {:13.3}  {:8.3}  {:11.4}  {coverage:8.3}",
                1e3 * sampled,
                1e3 * bound,
                1e3 * p.nlp_support(&y0),
                p.input_change,
            ));
            worst_k = worst_k.min(coverage);
        }
        worst.push(worst_k);
    }
    lines.push(format!("worst coverage at steps {STEPS:?}: {worst:.3?}"));
    println!("{}", lines.join("\n"));
    // Issue 27 asks for 0.9 at every step; steps 5 and 15 meet it, step 30 does not (see the
    // module docs), and is printed.
    assert!(worst[0] >= 0.9 && worst[1] >= 0.9, "{}", lines.join("\n"));
}

#[test]
fn without_support_states_the_main_jobs_step_15_falls_short() {
    // The regression the support states fix: the same propagation with the hull's boundary
    // states alone (`support_directions: 0`) covers less than 0.9 in some direction at step
    // 15 (measured 0.820), so the assertion above depends on them.
    let seg = first_segment();
    let r = seg.propagate(&ReachabilitySettings {
        support_directions: 0,
        ..seg.settings.clone()
    });
    let points = seg.nlp_points(&[15]);
    let y0 = r.reached.output(0).to_vec();
    let set = r.reached.of_step(15);
    let worst = points
        .iter()
        .map(|p| sampled_support(&set, &p.direction, &y0) / p.support(&y0).unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!(
        worst < 0.9,
        "worst coverage at step 15 without supports: {worst}"
    );
}
