//! The NLP inner-bound extremes of the main job's first reachability segment (issue 27), as CSV
//! for `scripts/plot_fig5b.py`: for 16 evenly spread output directions `d` and each step `k`,
//! the trajectory NLP that pushes `d . y(t_k)` as far as it goes from the main job's start
//! (`algorithms::reachability::inner_bound`; the scene, contact, output and `dt` read from
//! `experiments/draco.yaml`).
//!
//! ```text
//! cargo run --release -p algorithms --example inner_bound -- [--steps 5,10,15,20,25,30] \
//!     [--directions 16] > inner_bound.csv
//! ```
//!
//! Columns: `step,angle_deg,d.0,d.1,y.0,y.1,y0.0,y0.1,r.0,r.1,input_change,status,iterations,
//! seconds` (`y` the NLP's output at step `k`, `y0` the start's, `r` the output of the NLP's
//! replay through the propagation's own step, the bound, empty without a replay, and
//! `input_change` the largest move of an NLP input by the replay, a fraction of its limit).

use algorithms::reachability::inner_bound::nlp_support_points;
use algorithms::reachability::sampler::output_directions;
use algorithms::reachability::ReachabilitySettings;
use nalgebra::DVector;
use robots::WrenchCone;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
    };
    let steps: Vec<usize> = value("--steps")
        .map_or("5,10,15,20,25,30", |s| s.as_str())
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("--steps: integers separated by commas")
        })
        .collect();
    let n_directions: usize =
        value("--directions").map_or(16, |s| s.parse().expect("--directions: an integer"));

    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../experiments/draco.yaml");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let job: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    let q: Vec<f64> = serde_yaml_ng::from_value(job["robot"]["q_init"].clone())
        .unwrap_or_else(|e| panic!("{path}: robot.q_init: {e}"));
    let contact = &job["contacts"][0];
    let cone = WrenchCone::Planar {
        friction: contact["friction"].as_f64().expect("contacts[0].friction"),
        half_length: contact["half_length"]
            .as_f64()
            .expect("contacts[0].half_length"),
    };
    let reach: ReachabilitySettings =
        serde_yaml_ng::from_value(job["stages"]["reachability"].clone())
            .unwrap_or_else(|e| panic!("{path}: stages.reachability: {e}"));
    let model = fixtures::draco::model();
    let q = DVector::from_vec(q);
    let contacts = fixtures::draco::sole_at_with(&model, &q, cone);
    let output = fixtures::draco::srs_body_output(&model);
    let mut x0 = DVector::zeros(2 * model.nv());
    x0.rows_mut(0, model.nq()).copy_from(&q);

    let directions = output_directions(2, n_directions);
    let points = nlp_support_points(&model, &contacts, &output, &x0, &directions, &steps, &reach)
        .unwrap_or_else(|e| panic!("inner bound: {e}"));
    let y0 = output.eval(&model, &mut robots::Data::new(&model), &q);
    println!(
        "step,angle_deg,d.0,d.1,y.0,y.1,y0.0,y0.1,r.0,r.1,input_change,status,iterations,seconds"
    );
    for p in &points {
        let angle = p.direction[1].atan2(p.direction[0]).to_degrees();
        let replayed = p.replayed.as_ref().map_or(",,".to_string(), |r| {
            format!("{},{},{}", r[0], r[1], p.input_change)
        });
        println!(
            "{},{angle:.1},{},{},{},{},{},{},{replayed},{:?},{},{:.3}",
            p.step,
            p.direction[0],
            p.direction[1],
            p.output[0],
            p.output[1],
            y0[0],
            y0[1],
            p.status,
            p.iterations,
            p.seconds
        );
    }
}
