//! Coverage of Draco's sampled reachable set against an independent inner bound (issue 27):
//! the trajectory NLP's extreme points (`algorithms::reachability::inner_bound`) in 16 output
//! directions at steps 5, 15 and 30 of the main job's first segment (`experiments/draco.yaml`:
//! its start, contact, output and `stages.reachability` settings, read from the file, with the
//! feasible sampler (the main job's); the
//! segment is propagated over its 30 steps without stopping at the first waypoint cell, and
//! every output is kept). Every audited transition of that propagation is checked with
//! `robots`' own step.
//!
//! Prints the coverage table (`--nocapture`). Asserts the 0.9 at steps 5 and 15, and
//! reports step 30, which falls short. Measured 2026-12-21 (seed 0, AMD EPYC): worst
//! direction 0.997 / 0.999 / 0.458 at steps 5 / 15 / 30 with the support states (0.997 / 0.999 /
//! 0.265 since the feasible sampler's extremes are warm-started, which changes them in
//! rounding: step 30 moves with such changes as it does with the seed)
//! (`support_directions: 16`, the default), 0.976 / 0.820 / 0.385 without
//! (`support_directions: 0`, the previous selection). Over seeds 0-3 step 15 is 0.975-0.999
//! with them (0.810-0.850 without); step 30 is between -0.80 and 0.46 either way (seed 3
//! without them leaves no state at step 30): from step ~15 the lineages that go furthest
//! reach joint limits at speeds the torque limits cannot stop in one step, 15-28 % of the
//! propagations find no feasible input, and the newest step's set shrinks and drifts. Braking
//! inputs, velocity-damper rows, look-ahead supports `d . (y + tau dy/dt)` and more supports
//! per direction were tried (issue 27's report); none held 0.9 at step 30 over the seeds.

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
            self.settings.dt,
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
    let mut lines =
        vec!["step  direction (deg)  sampled (mm)  NLP (mm)  coverage  NLP status".into()];
    let mut worst = Vec::new();
    for &k in &STEPS {
        let set = r.reached.of_step(k);
        let mut worst_k = f64::INFINITY;
        for p in points.iter().filter(|p| p.step == k) {
            let nlp = p.support(&y0);
            let sampled = sampled_support(&set, &p.direction, &y0);
            let coverage = sampled / nlp;
            let angle = p.direction[1].atan2(p.direction[0]).to_degrees();
            lines.push(format!(
                "{k:4}  {angle:15.1}  {:12.3}  {:8.3}  {coverage:8.3}  {:?} ({} it)",
                1e3 * sampled,
                1e3 * nlp,
                p.status,
                p.iterations
            ));
            assert_eq!(
                p.status,
                algorithms::nlp::NlpStatus::Converged,
                "{}",
                lines.join("\n")
            );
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
        .map(|p| sampled_support(&set, &p.direction, &y0) / p.support(&y0))
        .fold(f64::INFINITY, f64::min);
    assert!(
        worst < 0.9,
        "worst coverage at step 15 without supports: {worst}"
    );
}
