//! The most balanced one-leg Draco configuration that puts the body origin at a given output:
//! the start of the flagship scene (`experiments/draco.yaml`, `robot.q_init`) is derived with
//! `cargo run --release -p algorithms --example draco_holdable_start -- 0.12 0.35`.
//!
//! It runs the static-balance sweep of `algorithms::balance` (the curve `{phi = 0, f_y = y}`,
//! the contact planned at the paper's `q_init` sole) and prints the configuration with the
//! largest centre-of-pressure margin, that margin and its certified upper bound.

use algorithms::balance::{static_balance, CurveSettings};
use algorithms::srs::OutputMap;
use nalgebra::DVector;
use robots::{load_robot, Contact, RobotRequest, WrenchCone};

const PAPER_Q_INIT: [f64; 6] = [0.352, 0.348, 0.0, -0.95, 2.2, -1.25];

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("usage: draco_holdable_start X Z"))
        .collect();
    assert_eq!(args.len(), 2, "usage: draco_holdable_start X Z");
    let model = load_robot(&RobotRequest::named("draco_one_leg")).expect("draco loads");
    let q_init = DVector::from_row_slice(&PAPER_Q_INIT);
    let cone = WrenchCone::Planar {
        friction: 0.4,
        half_length: 0.1,
    };
    let contact = Contact::at_configuration(&model, "foot_sole", cone, &q_init).expect("sole");
    let output = OutputMap::FramePosition {
        frame: model.frame_id("body").expect("body frame"),
        axes: vec![0, 2],
    };
    let m = static_balance(
        &model,
        &[contact],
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
