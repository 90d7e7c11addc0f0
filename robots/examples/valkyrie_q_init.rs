//! Reconstructs the Valkyrie start configuration of the paper's Section 8.2 / Appendix E on the
//! 23-DoF reduced model (6-DoF spatial base, 12 leg joints, 5 left-arm joints; torso, neck and
//! right arm locked; the state `[q; qd]` plus the running cost then has the paper's 47 entries),
//! for `experiments/valkyrie.yaml`.
//!
//! # What Appendix E gives
//!
//! 22 initial values for 28 joints. Read against the joint order and limits of
//! `valkyrie_simple.urdf` (Appendix E's upper-limit list matches that order joint by joint), they
//! are: five zeros (torso and two neck joints), the right arm `[0.2, 1.1, 0.0, 0.4, 1.5]` (an
//! elbow of 0.4 rad is outside the left elbow's range `[-2.174, 0.12]` and inside the right
//! one's), and each leg `[0, 0, -0.6, 1.2, 0.6, 0]`. Missing: one neck value (0 here), the left
//! arm (the arm that moves) and the base pose.
//!
//! # The construction
//!
//! - Locked: torso and neck at 0, the right arm at the paper's values.
//! - Held: the pelvis level and facing `+x` (base yaw, pitch, roll 0), hip yaw, hip roll and
//!   ankle roll 0, knees at the paper's 1.2 rad.
//! - Solved, by an equality-constrained Gauss-Newton iteration: the base position, the hip and
//!   ankle pitches and the left arm, minimising `sum_j (q_j - p_j)^2` over them subject to
//!   `c(q) = 0`, where `c` stacks both sole frames at `z = 0` and level (`R[2][0] = 0`; roll and
//!   yaw are level by the held joints), the soles side by side (`x_left = x_right`) and
//!   symmetric about `y = 0`, the left palm at the paper's start output `[-0.0009, 0.3455,
//!   1.3433]`, and the COM above the support centre along x. Each step solves the KKT system of
//!   the linearised problem (`c` differentiated by forward-mode autodiff), the step capped at
//!   0.2 in the max norm.
//! - Prior `p`: hip and ankle pitch `-0.6` (the paper's ankle `+0.6` tilts each sole by 1.2 rad in
//!   this URDF, whose ankle axis is the hip and knee's `+y`: flat soles on a level pelvis need
//!   hip + knee + ankle = 0), the left arm at the mirror image of the paper's right arm,
//!   `[0.2, -1.1, 0.0, -0.4, 1.5]` (the roll and elbow axes flip sign under the y-mirror, as the
//!   limits do), the base at the origin (x and y weightless: the paper gives no base position).
//!
//! The palm of the mirrored arm hangs at `z ~ 0.77`, 0.57 m below the paper's start, and the
//! start lies only 0.10 m from the shoulder, closer than the folded arm reaches (~0.29 m at the
//! elbow limit) for a pelvis at the origin: the solution therefore stands the robot behind the
//! start point, the arm raised forward. The paper's pose cannot be recovered exactly; this is
//! the nearest one to its values under the conditions above.
//!
//! Run: `cargo run --release -p robots --example valkyrie_q_init`. It prints the locked values,
//! `q_init`, the residuals of every condition, the limits check and the contact check.

use fixtures::valkyrie::LOCKED;
use nalgebra::{DMatrix, DVector};
use num_dual::Dual64;
use robots::derivatives::jacobian;
use robots::dynamics::{center_of_mass, forward_kinematics, frame_placement};
use robots::{load_robot, Data, Model, RobotRequest};

/// Joints of the reduced model held at a value during the solve.
const HELD: [(&str, f64); 11] = [
    ("base_rz", 0.0),
    ("base_ry", 0.0),
    ("base_rx", 0.0),
    ("leftHipYaw", 0.0),
    ("leftHipRoll", 0.0),
    ("leftKneePitch", 1.2),
    ("leftAnkleRoll", 0.0),
    ("rightHipYaw", 0.0),
    ("rightHipRoll", 0.0),
    ("rightKneePitch", 1.2),
    ("rightAnkleRoll", 0.0),
];

/// The paper's initial left-hand position (Section 8.2).
const HAND_START: [f64; 3] = [-0.0009, 0.3455, 1.3433];

/// Weight of the base x prior (0): how strongly the robot is kept at the origin, against the
/// arm's distance from its prior.
const BASE_X_WEIGHT: f64 = 3.0;

/// Prior value and weight of every joint of the reduced model, by name.
fn prior(name: &str) -> (f64, f64) {
    match name {
        "base_x" => (0.0, BASE_X_WEIGHT),
        "base_y" => (0.0, 0.0),
        "base_z" => (1.0, 0.0),
        "leftHipPitch" | "rightHipPitch" => (-0.6, 1.0),
        "leftKneePitch" | "rightKneePitch" => (1.2, 1.0),
        "leftAnklePitch" | "rightAnklePitch" => (-0.6, 1.0),
        "leftShoulderPitch" => (0.2, 1.0),
        "leftShoulderRoll" => (-1.1, 1.0),
        "leftElbowPitch" => (-0.4, 1.0),
        "leftForearmYaw" => (1.5, 1.0),
        _ => (0.0, 1.0),
    }
}

const LABELS: [&str; 10] = [
    "left sole z",
    "right sole z",
    "left sole R20 (pitch)",
    "right sole R20 (pitch)",
    "sole x difference",
    "sole midpoint y",
    "palm x - start",
    "palm y - start",
    "palm z - start",
    "COM x - support centre x",
];

/// The conditions `c(q) = 0` (see the module docs), in the order of `LABELS`.
fn conditions(model: &Model, data: &mut Data<Dual64>, q: &DVector<Dual64>) -> DVector<Dual64> {
    let ids = ["leftSole", "rightSole", "leftPalm"].map(|f| model.frame_id(f).unwrap());
    forward_kinematics(model, data, q);
    let [l, r, h] = ids.map(|f| frame_placement(model, data, f));
    let com = center_of_mass(model, data, q);
    let half = Dual64::from(0.5);
    let mut c = vec![
        l.translation.z,
        r.translation.z,
        l.rotation[(2, 0)],
        r.rotation[(2, 0)],
        l.translation.x - r.translation.x,
        (l.translation.y + r.translation.y) * half,
    ];
    for (k, target) in HAND_START.iter().enumerate() {
        c.push(h.translation[k] - Dual64::from(*target));
    }
    c.push(com.x - (l.translation.x + r.translation.x) * half);
    DVector::from_vec(c)
}

/// Iterations of the prior-weighted phase.
const PHASE1: usize = 40;

/// The equality-constrained Gauss-Newton iteration: `(q, iterations)`. The first `PHASE1`
/// iterations minimise the prior distance subject to the linearised conditions (this converges
/// linearly: the conditions' curvature is left out); the rest drop the prior term, so that each
/// step is the minimum-norm correction of the conditions alone (Newton on `c = 0`, quadratic).
fn solve(model: &Model, p: &DVector<f64>, w2: &DVector<f64>) -> (DVector<f64>, usize) {
    let n = model.nq();
    let held: Vec<(usize, f64)> = HELD
        .iter()
        .map(|(name, v)| (model.joint_index(name).unwrap(), *v))
        .collect();
    let mut q = p.clone();
    for &(j, v) in &held {
        q[j] = v;
    }
    let mut data = Data::<Dual64>::new(model);
    for it in 0..PHASE1 + 20 {
        let (c, cj) = jacobian(&q, |x| conditions(model, &mut data, x));
        let polish = it >= PHASE1;
        let (mc, m) = (c.len(), c.len() + held.len());
        // KKT of min 1/2 |W (q + dq - p)|^2 s.t. c + C dq = 0 and dq_j = 0 for held joints.
        let mut kkt = DMatrix::zeros(n + m, n + m);
        let mut rhs = DVector::zeros(n + m);
        for j in 0..n {
            // A tiny floor keeps the rows of weightless coordinates regular (the conditions fix them).
            kkt[(j, j)] = w2[j].max(1e-9);
            if !polish {
                rhs[j] = -w2[j] * (q[j] - p[j]);
            }
        }
        kkt.view_mut((n, 0), (mc, n)).copy_from(&cj);
        rhs.rows_mut(n, mc).copy_from(&(-&c));
        for (k, &(j, _)) in held.iter().enumerate() {
            kkt[(n + mc + k, j)] = 1.0;
        }
        let a = kkt.view((n, 0), (m, n)).transpose();
        kkt.view_mut((0, n), (n, m)).copy_from(&a);
        let sol = kkt.lu().solve(&rhs).expect("a regular KKT system");
        let mut dq = sol.rows(0, n).into_owned();
        let big = dq.amax();
        if big > 0.2 {
            dq *= 0.2 / big;
        }
        q += &dq;
        if polish && c.norm() < 1e-14 {
            return (q, it + 1);
        }
    }
    (q, PHASE1 + 20)
}

fn main() {
    let request = RobotRequest {
        locked: LOCKED.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
        ..RobotRequest::named("valkyrie")
    };
    let model = load_robot(&request).expect("valkyrie loads");
    let n = model.nq();
    assert_eq!(n, 23, "the reduced model has 23 DoF");
    let (p, w): (Vec<f64>, Vec<f64>) = model.joints.iter().map(|j| prior(&j.name)).unzip();
    let p = DVector::from_vec(p);
    let w2 = DVector::from_iterator(n, w.iter().map(|w| w * w));
    let (q, iterations) = solve(&model, &p, &w2);
    let mut dual = Data::<Dual64>::new(&model);
    let (c, _) = jacobian(&q, |x| conditions(&model, &mut dual, x));
    println!("# Gauss-Newton iterations: {iterations}");
    println!("# residuals |c_i| (m, or rotation-matrix entries):");
    for (l, v) in LABELS.iter().zip(c.iter()) {
        println!("#   {l:<26} {:.3e}", v.abs());
    }
    println!("# max residual {:.3e}", c.amax());
    println!("locked:");
    for (name, v) in LOCKED {
        println!("  {name}: {v}");
    }
    // Ten decimals: the printed values reproduce the conditions to about 1e-10.
    let values: Vec<String> = q
        .iter()
        .map(|v| format!("{}", (v * 1e10).round() / 1e10 + 0.0))
        .collect();
    println!("q_init: [{}]", values.join(", "));
    println!("# joint, value, prior, limits, distance to the nearer limit:");
    for (j, joint) in model.joints.iter().enumerate() {
        let margin = (q[j] - joint.lower).min(joint.upper - q[j]);
        println!(
            "#   {:<20} {:>10.6} prior {:>6.3} [{:.4}, {:.4}] {:.3}{}",
            joint.name,
            q[j],
            p[j],
            joint.lower,
            joint.upper,
            margin,
            if margin < 0.0 {
                "  OUTSIDE THE LIMITS"
            } else {
                ""
            }
        );
    }
    // The sole frames sit at the bottom face centre of each foot's collision box (0.27 x 0.16 x
    // 0.064 m); level and at z = 0, the box bottoms lie on the floor.
    let mut d = Data::<f64>::new(&model);
    forward_kinematics(&model, &mut d, &q);
    for f in [
        "leftSole",
        "rightSole",
        "leftFoot",
        "rightFoot",
        "leftPalm",
        "pelvis",
    ] {
        let x = frame_placement(&model, &d, model.frame_id(f).unwrap());
        let t = x.translation;
        let r = x.rotation;
        println!(
            "# {f:<10} position [{:.6}, {:.6}, {:.6}], z axis [{:.2e}, {:.2e}, {:.6}]",
            t.x,
            t.y,
            t.z,
            r[(0, 2)],
            r[(1, 2)],
            r[(2, 2)]
        );
    }
    let com = center_of_mass(&model, &mut d, &q);
    println!("# COM [{:.6}, {:.6}, {:.6}]", com.x, com.y, com.z);
}
