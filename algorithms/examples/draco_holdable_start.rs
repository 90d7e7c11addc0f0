//! The most balanced one-leg Draco configuration that puts the body origin at a given output:
//! the start of the flagship scene (`experiments/draco.yaml`, `robot.q_init`) is derived with
//! `cargo run --release -p algorithms --example draco_holdable_start -- 0.12 0.35 0.02`.
//!
//! It runs the static-balance sweep of `algorithms::balance` (the curve `{phi = 0, f_y = y}`,
//! the contact planned at the paper's `q_init` sole) and prints the configuration with the
//! largest centre-of-pressure margin, that margin and its certified upper bound. The optional
//! third argument is a joint margin (rad): the sweep then keeps every actuated joint that far
//! inside its limits (a plan posed with `margins.joint_position` starts there with room).

use algorithms::balance::{static_balance, CurveSettings};

fn main() {
    let usage = "usage: draco_holdable_start X Z [JOINT_MARGIN]";
    let mut args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect(usage))
        .collect();
    assert!(matches!(args.len(), 2 | 3), "{usage}");
    let joint_margin = if args.len() == 3 {
        args.pop().unwrap_or(0.0)
    } else {
        0.0
    };
    let mut model = fixtures::draco::model();
    for &j in &model.actuated.clone() {
        model.joints[j].lower += joint_margin;
        model.joints[j].upper -= joint_margin;
    }
    let q_init = fixtures::draco::q_init();
    let contacts = fixtures::draco::sole_at(&model, &q_init);
    let output = fixtures::draco::srs_body_output(&model);
    let m = static_balance(
        &model,
        &contacts,
        &output,
        &args,
        &q_init,
        &CurveSettings::default(),
    )
    .expect("a one-dimensional curve");
    let Some(best) = &m.best else {
        println!(
            "no configuration within the limits holds ({}, {})",
            args[0], args[1]
        );
        std::process::exit(1);
    };
    let q: Vec<String> = best.q.iter().map(|v| format!("{v:.6}")).collect();
    println!("q = [{}]", q.join(", "));
    println!(
        "centre-of-pressure margin {:.4} m (certified upper bound {:.4} m)",
        m.margin, m.upper_bound
    );
}
