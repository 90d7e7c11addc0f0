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
//! The propagation uses the main job's settings plus the 4000 interior states of
//! `experiments/draco_fig5b.yaml` (the main job keeps 0; module docs of
//! `algorithms::reachability`). Prints the coverage table (`--nocapture`) and asserts the
//! issue's 0.9 at steps 5, 15 and 30 (step 30 over its replayed directions). Measured
//! 2026-12-21 (AMD EPYC): worst direction 1.000 / 0.943 / 0.966 at steps 5 / 15 / 30, seed 0;
//! over seeds 0-3, step 30 is 0.932-0.966 with them and -0.72 to 0.79 without (one seed leaves
//! no state at step 30). The regressions: without the interior states step 30 falls short,
//! and without the support states (and no interior states) step 15 does (0.820).
//! `docs/src/results/fig5b.md` gives the diagnosis and what else was tried.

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
/// `stages.reachability.interior_states` of `experiments/draco_fig5b.yaml`.
const INTERIOR_STATES: usize = 4000;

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
    // The main job's settings with the feasible sampler (whichever sampler the job names) and
    // the interior states of `experiments/draco_fig5b.yaml` (the main job's are 0).
    let settings = ReachabilitySettings {
        input_sampler: InputSampler::Feasible,
        keep_outputs_per_step: 0,
        audit_per_step: 4,
        interior_states: INTERIOR_STATES,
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
    // Issue 27's 0.9 at every step (over the directions with a replayed bound at step 30).
    assert!(worst.iter().all(|&w| w >= 0.9), "{}", lines.join("\n"));
}

/// The worst coverage of step `k` over the directions with a replayed bound, the segment
/// propagated with `settings`.
fn worst_coverage(seg: &FirstSegment, settings: &ReachabilitySettings, k: usize) -> f64 {
    let r = seg.propagate(settings);
    let y0 = r.reached.output(0).to_vec();
    let set = r.reached.of_step(k);
    seg.nlp_points(&[k])
        .iter()
        .filter_map(|p| Some(sampled_support(&set, &p.direction, &y0) / p.support(&y0)?))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn without_support_states_the_main_jobs_step_15_falls_short() {
    // The regression the support states fix: the main job's own propagation (no interior
    // states) with the hull's boundary states alone (`support_directions: 0`) covers less
    // than 0.9 in some direction at step 15 (measured 0.820).
    let seg = first_segment();
    let settings = ReachabilitySettings {
        support_directions: 0,
        interior_states: 0,
        ..seg.settings.clone()
    };
    let worst = worst_coverage(&seg, &settings, 15);
    assert!(worst < 0.9, "step 15 without supports: {worst}");
}

#[test]
fn without_interior_states_the_main_jobs_step_30_falls_short() {
    // The regression the interior states fix: the main job's own propagation
    // (`interior_states: 0`) covers less than 0.9 in some direction at step 30 (measured
    // 0.786, seed 0), so the 0.9 asserted above depends on them.
    let seg = first_segment();
    let settings = ReachabilitySettings {
        interior_states: 0,
        ..seg.settings.clone()
    };
    let worst = worst_coverage(&seg, &settings, 30);
    assert!(worst < 0.9, "step 30 without interior states: {worst}");
}
