use algorithms::nlp::InteriorPoint;
use algorithms::trajopt::{
    balanced_start, solve_segment, BalanceSettings, OutputMap, TrajoptSettings,
};
use nalgebra::DVector;
use robots::{load_robot, Contact, RobotRequest, WrenchCone};
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(50);
    let model = load_robot(&RobotRequest::named("draco_one_leg")).unwrap();
    let q_init = DVector::from_vec(vec![0.352, 0.348, 0.0, -0.95, 2.2, -1.25]);
    let cone = WrenchCone::Planar {
        friction: 0.4,
        half_length: 0.1,
    };
    let contacts = vec![Contact::at_configuration(&model, "foot_sole", cone, &q_init).unwrap()];
    let output = OutputMap {
        frame: model.frame_id("body").unwrap(),
        axes: vec![0, 2],
    };
    let q = balanced_start(&model, &contacts, &q_init, &BalanceSettings::default())
        .unwrap()
        .q;
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q);
    let target = output.value(&model, &q) + DVector::from_vec(vec![0.02, 0.0]);
    let settings = TrajoptSettings {
        knots: n,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    let mut rust = InteriorPoint::new(settings.nlp.clone()).unwrap();
    let a = solve_segment(
        &model, &contacts, &output, &x0, &target, &settings, &mut rust,
    )
    .unwrap();
    println!(
        "{:?} {} it {:.3} s cost {:.10e}",
        a.status,
        a.iterations,
        a.wall_time.as_secs_f64(),
        a.cost
    );
}
