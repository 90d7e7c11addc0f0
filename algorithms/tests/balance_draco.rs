//! The static-balance problem (algorithms::balance) on the one-leg Draco: the paper's goal
//! cannot be held (by more than 0.1 m of COM offset, with a certificate), the output of the
//! balanced start can. The margins are recomputed from the COM (`robots::dynamics`), not from
//! the holdability QP.

use algorithms::balance::{static_balance, CurveSettings};
use algorithms::srs::OutputMap;
use algorithms::trajopt::{balanced_start, BalanceSettings};
use fixtures::draco::{HALF_LENGTH as DX, Q_INIT};
use nalgebra::DVector;
use robots::dynamics::{center_of_mass, forward_kinematics, frame_placement};
use robots::{Contact, Data, Model};

fn draco() -> (Model, Vec<Contact>, OutputMap) {
    let (model, contacts) = fixtures::draco::scene();
    let output = fixtures::draco::srs_body_output(&model);
    (model, contacts, output)
}

/// `|x_com - x_sole|` and the output of `q`, recomputed.
fn offset_and_output(model: &Model, contact: &Contact, q: &DVector<f64>) -> (f64, [f64; 2]) {
    let mut data = Data::new(model);
    let com = center_of_mass(model, &mut data, q);
    forward_kinematics(model, &mut data, q);
    let body = frame_placement(model, &data, model.frame_id("body").unwrap()).translation;
    (
        (com.x - contact.target.translation.x).abs(),
        [body.x, body.z],
    )
}

fn margin_at(y: [f64; 2]) -> algorithms::balance::BalanceMargin {
    let (model, contacts, output) = draco();
    static_balance(
        &model,
        &contacts,
        &output,
        &y,
        &DVector::from_row_slice(&Q_INIT),
        &CurveSettings::default(),
    )
    .unwrap()
}

#[test]
fn the_papers_goal_cannot_be_held_by_more_than_a_tenth_of_a_metre() {
    let (model, contacts, _) = draco();
    let m = margin_at([0.51, 0.52]);
    let c = &m.certificate;
    println!(
        "goal (0.51, 0.52): margin {:.4} m, upper bound {:.4} m; free {} over {:?}, spacing {:.2e}, \
         L_m {:.3}, L_q {:.3}, {} of {} values converged, {} points, {} within limits, {} branches",
        m.margin,
        m.upper_bound,
        c.free_joint,
        c.range,
        c.spacing,
        c.lipschitz_margin,
        c.lipschitz_q,
        c.converged_points,
        c.points,
        c.curve_points,
        c.within_limits,
        c.max_branches
    );
    assert_eq!(c.free_joint, "virtual_ry");
    assert!(c.within_limits > 10, "{c:?}");
    assert!(m.margin < -0.1, "{}", m.margin);
    assert!(m.upper_bound < -0.1, "{}", m.upper_bound);
    assert!(m.certainly_unholdable() && !m.holdable());
    let best = m.best.as_ref().unwrap();
    let (offset, y) = offset_and_output(&model, &contacts[0], &best.q);
    assert!(offset > 0.2, "{offset}");
    assert!((DX - offset - m.margin).abs() < 1e-9);
    assert!(
        (y[0] - 0.51).abs() < 1e-9 && (y[1] - 0.52).abs() < 1e-9,
        "{y:?}"
    );
    // Issue 11's independent statics check: 0.230 m.
    assert!((offset - 0.230).abs() < 0.005, "{offset}");
}

#[test]
fn the_papers_initial_output_cannot_be_held_either() {
    let m = margin_at([0.384, 0.352]);
    println!(
        "start output (0.384, 0.352): margin {:.4} m, upper bound {:.4} m",
        m.margin, m.upper_bound
    );
    // Issue 11: the smallest COM offset there is 0.157 m.
    assert!((m.margin - (DX - 0.157)).abs() < 0.005, "{}", m.margin);
    assert!(m.certainly_unholdable());
}

#[test]
fn the_balanced_starts_output_is_held_with_a_positive_margin() {
    let (model, contacts, output) = draco();
    let start = balanced_start(
        &model,
        &contacts,
        &DVector::from_row_slice(&Q_INIT),
        &BalanceSettings::default(),
    )
    .unwrap();
    let (offset, y) = offset_and_output(&model, &contacts[0], &start.q);
    let m = static_balance(
        &model,
        &contacts,
        &output,
        &y,
        &DVector::from_row_slice(&Q_INIT),
        &CurveSettings::default(),
    )
    .unwrap();
    println!(
        "balanced start output ({:.4}, {:.4}): its COM offset {offset:.4} m; best margin {:.4} m",
        y[0], y[1], m.margin
    );
    assert!(m.holdable() && !m.certainly_unholdable());
    // The balanced start itself has margin >= 0.1 d_x (its cone is shrunk by 10 %); the best
    // over the curve is at least that.
    assert!(
        m.margin >= DX - offset - 1e-6 && m.margin > 0.009,
        "{}",
        m.margin
    );
    let best = m.best.as_ref().unwrap();
    let (best_offset, _) = offset_and_output(&model, &contacts[0], &best.q);
    assert!((DX - best_offset - m.margin).abs() < 1e-9);
}

/// A coarse map of the holdable body outputs (x, z): `cargo test --release --test balance_draco
/// -- --ignored --nocapture`.
#[test]
#[ignore]
fn map_of_holdable_outputs() {
    let (model, contacts, output) = draco();
    let seed = DVector::from_row_slice(&Q_INIT);
    let settings = CurveSettings {
        points: 721,
        ..CurveSettings::default()
    };
    println!("best static-balance margin (mm; '   .' no configuration within the limits)");
    let xs: Vec<f64> = (0..=15).map(|i| 0.04 + 0.02 * i as f64).collect();
    print!("  z \\ x ");
    for x in &xs {
        print!("{x:6.2}");
    }
    println!();
    for iz in (0..=18).rev() {
        let z = 0.24 + 0.02 * iz as f64;
        print!("{z:7.2} ");
        for &x in &xs {
            let m = static_balance(&model, &contacts, &output, &[x, z], &seed, &settings).unwrap();
            if m.margin.is_finite() {
                print!("{:6.0}", 1000.0 * m.margin);
            } else {
                print!("     .");
            }
        }
        println!();
    }
}
