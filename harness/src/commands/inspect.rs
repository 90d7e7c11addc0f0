//! `ctbench inspect`: a machine-readable window on a model (the schema: docs/src/commands.md).
//!
//! With `--contact FRAME[:planar|rectangle]` (and `--q`) it also gives what the Python checks
//! need of the contact dynamics (`scripts/cross_check_dynamics.py`, `scripts/replay_mujoco.py`):
//! each contact's world pose, the holding torques of the paper's eq. 38
//! (`algorithms::trajopt::whole_body_torques`, at rest) and the constrained accelerations and
//! contact wrenches of `robots::discrete::constrained_forward_dynamics` (the KKT solve of
//! `M qdd + b = S^T u + J_c^T F`, `J_c qdd + Jdot_c qd = 0`, no Baumgarte term) at the torques
//! `--tau` (default: the eq. 38 torques). Each contact's planned pose is its pose at `--q`, so
//! `phi(q) = 0`; only the wrench dimension of the cone matters here (3 for `planar`, 6 for
//! `rectangle`, the default), not its friction or sizes.

use algorithms::trajopt::whole_body_torques;
use anyhow::{bail, Result};
use clap::Args;
use nalgebra::{DMatrix, DVector};
use robots::analytic::{rnea_derivatives, DerivativeData};
use robots::discrete::{constrained_forward_dynamics, Baumgarte};
use robots::dynamics::{self, Data};
use robots::spatial::Se3;
use robots::{load_robot, BaseKind, Contact, Model, RobotRequest, WrenchCone};
use serde_json::{json, Value};

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// A catalogue name (draco_one_leg, valkyrie, an example-robot-data robot) or a URDF path.
    #[arg(long)]
    robot: String,
    /// The virtual floating base: planar, spatial or none (default: the catalogue's).
    #[arg(long, value_parser = parse_base)]
    base: Option<BaseKind>,
    /// Joint positions, comma-separated, in q order (see the joint list).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
    q: Option<Numbers>,
    /// Joint velocities, comma-separated (default zero).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
    qd: Option<Numbers>,
    /// Joint accelerations, comma-separated (default zero), for the RNEA derivatives.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
    qdd: Option<Numbers>,
    /// A frame to evaluate at q (repeatable).
    #[arg(long = "frame")]
    frames: Vec<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Lock a joint at a value, as an experiment's `robot.locked` (repeatable).
    #[arg(long = "locked", value_name = "JOINT=VALUE", allow_hyphen_values = true, value_parser = parse_locked)]
    locked: Vec<(String, f64)>,
    /// A contact frame at q, with its cone kind (repeatable; needs --q).
    #[arg(long = "contact", value_name = "FRAME[:planar|rectangle]")]
    contacts: Vec<String>,
    /// Actuated torques (n_u values, actuated joints in q order) for the constrained dynamics
    /// (needs --contact; default: the eq. 38 holding torques).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vector)]
    tau: Option<Numbers>,
}

fn parse_locked(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}': expected JOINT=VALUE"))?;
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok((name.trim().to_string(), v)),
        _ => Err(format!("'{s}': '{value}' is not a finite number")),
    }
}

/// A `--contact` argument: the frame and a cone of the right dimension (the friction and sizes
/// are placeholders: nothing here evaluates the cone).
fn contact_cone(arg: &str) -> Result<(&str, WrenchCone)> {
    let (frame, kind) = arg.split_once(':').unwrap_or((arg, "rectangle"));
    let cone = match kind {
        "planar" => WrenchCone::Planar {
            friction: 1.0,
            half_length: 0.1,
        },
        "rectangle" => WrenchCone::Rectangle {
            friction: 1.0,
            half_length: 0.1,
            half_width: 0.1,
        },
        other => bail!("--contact {arg}: '{other}' is not a cone: expected planar or rectangle"),
    };
    Ok((frame, cone))
}

fn parse_base(s: &str) -> Result<BaseKind, String> {
    BaseKind::parse(s)
        .ok_or_else(|| format!("'{s}' is not a base: expected planar, spatial or none"))
}

/// A comma-separated list of numbers.
#[derive(Clone, Debug)]
struct Numbers(Vec<f64>);

fn parse_vector(s: &str) -> Result<Numbers, String> {
    s.split(',')
        .map(|t| {
            let t = t.trim();
            match t.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("'{t}' is not a finite number")),
            }
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Numbers)
}

fn limit(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

fn matrix_rows(m: &DMatrix<f64>) -> Value {
    json!((0..m.nrows())
        .map(|r| m.row(r).iter().copied().collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

fn rotation_rows(x: &Se3<f64>) -> Value {
    json!((0..3)
        .map(|r| (0..3).map(|c| x.rotation[(r, c)]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

pub fn run(args: &InspectArgs) -> Result<()> {
    let request = RobotRequest {
        name_or_path: args.robot.clone(),
        base: args.base,
        locked: args.locked.clone(),
    };
    let model = load_robot(&request)?;
    let frame_ids: Vec<usize> = args
        .frames
        .iter()
        .map(|f| model.frame_id(f))
        .collect::<Result<_, _>>()?;
    if args.q.is_none()
        && (args.qd.is_some()
            || args.qdd.is_some()
            || !args.frames.is_empty()
            || !args.contacts.is_empty())
    {
        bail!("--qd, --qdd, --frame and --contact need --q");
    }
    if args.tau.is_some() && args.contacts.is_empty() {
        bail!("--tau needs --contact");
    }
    let mut report = describe(&model);
    if let Some(Numbers(q)) = &args.q {
        model.check_len("--q", q.len())?;
        let q = DVector::from_column_slice(q);
        let velocity_like = |flag: &str, v: &Option<Numbers>| -> Result<DVector<f64>> {
            Ok(match v {
                Some(Numbers(v)) => {
                    model.check_len(flag, v.len())?;
                    DVector::from_column_slice(v)
                }
                None => DVector::zeros(model.nv()),
            })
        };
        let qd = velocity_like("--qd", &args.qd)?;
        let qdd = velocity_like("--qdd", &args.qdd)?;
        evaluate(&model, &q, &qd, &qdd, &frame_ids, &mut report);
        if !args.contacts.is_empty() {
            let contacts = args
                .contacts
                .iter()
                .map(|arg| {
                    let (frame, cone) = contact_cone(arg)?;
                    Ok(Contact::at_configuration(&model, frame, cone, &q)?)
                })
                .collect::<Result<Vec<_>>>()?;
            let tau = args.tau.as_ref().map(|t| DVector::from_column_slice(&t.0));
            contact_dynamics(&model, &contacts, &q, &qd, tau, &mut report)?;
        }
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn describe(model: &Model) -> Value {
    let joints: Vec<Value> = model
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name, "type": j.kind.name(),
                "lower": limit(j.lower), "upper": limit(j.upper),
                "velocity": limit(j.velocity_limit), "effort": limit(j.effort_limit),
                "axis": [j.axis.x, j.axis.y, j.axis.z],
                "parent_link": j.parent_link, "child_link": j.child_link, "actuated": j.actuated,
            })
        })
        .collect();
    let frames: Vec<Value> = model
        .frames
        .iter()
        .map(|f| {
            let t = &f.link_placement.translation;
            json!({
                "name": f.name, "link": f.link,
                "placement": {"translation": [t.x, t.y, t.z], "rotation": rotation_rows(&f.link_placement)},
            })
        })
        .collect();
    json!({
        "robot": model.name,
        "urdf": model.source.as_ref().map(|p| p.display().to_string()),
        "base": model.base.name(),
        "root_link": model.root_link,
        "nq": model.nq(), "nv": model.nv(),
        "mass": model.total_mass(),
        "gravity_vector": [model.gravity.x, model.gravity.y, model.gravity.z],
        "joints": joints,
        "frames": frames,
    })
}

fn evaluate(
    model: &Model,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    frame_ids: &[usize],
    report: &mut Value,
) {
    let mut data = Data::<f64>::new(model);
    let mut derivatives = DerivativeData::<f64>::new(model);
    rnea_derivatives(model, &mut derivatives, q, qd, qdd);
    report["rnea_derivatives"] = json!({
        "tau": derivatives.tau.as_slice(),
        "dtau_dq": matrix_rows(&derivatives.dtau_dq),
        "dtau_dqd": matrix_rows(&derivatives.dtau_dqd),
    });
    let mass_matrix = dynamics::crba(model, &mut data, q).clone();
    let bias = dynamics::bias(model, &mut data, q, qd).clone();
    let gravity = dynamics::gravity(model, &mut data, q).clone();
    let (com, com_jacobian) = dynamics::com_jacobian(model, &mut data, q);
    report["mass_matrix"] = matrix_rows(&mass_matrix);
    report["bias"] = json!(bias.as_slice());
    report["gravity"] = json!(gravity.as_slice());
    report["com"] = json!([com.x, com.y, com.z]);
    report["com_jacobian"] = matrix_rows(&DMatrix::from_iterator(
        3,
        model.nv(),
        com_jacobian.iter().copied(),
    ));
    let mut jacobian = DMatrix::zeros(6, model.nv());
    for &id in frame_ids {
        let jdot_qd = dynamics::frame_jdot_qd(model, &mut data, q, qd, id);
        dynamics::forward_kinematics(model, &mut data, q);
        let pose = dynamics::frame_placement(model, &data, id);
        dynamics::frame_jacobian(model, &data, id, &mut jacobian);
        let entry = &mut report["frames"][id];
        entry["position"] = json!([pose.translation.x, pose.translation.y, pose.translation.z]);
        entry["rotation"] = rotation_rows(&pose);
        entry["jacobian"] = matrix_rows(&jacobian);
        entry["jdot_qd"] = json!(jdot_qd.as_slice());
    }
}

/// `contacts`, `actuated`, `hold_torques` (eq. 38) and `constrained` {`tau`, `qdd`, `wrench`}.
fn contact_dynamics(
    model: &Model,
    contacts: &[Contact],
    q: &DVector<f64>,
    qd: &DVector<f64>,
    tau: Option<DVector<f64>>,
    report: &mut Value,
) -> Result<()> {
    let hold = whole_body_torques(model, contacts, q);
    let u = match tau {
        Some(u) if u.len() != model.nu() => {
            bail!(
                "--tau has {} values, expected n_u = {}",
                u.len(),
                model.nu()
            )
        }
        Some(u) => u,
        None => hold.clone(),
    };
    let mut data = Data::<f64>::new(model);
    let acc = constrained_forward_dynamics(model, &mut data, contacts, q, qd, &u, Baumgarte::OFF)?;
    dynamics::forward_kinematics(model, &mut data, q);
    report["contacts"] = json!(contacts
        .iter()
        .map(|c| {
            let pose = dynamics::frame_placement(model, &data, c.frame);
            let t = &pose.translation;
            json!({"frame": c.name, "dim": c.dim(), "position": [t.x, t.y, t.z],
                   "rotation": rotation_rows(&pose)})
        })
        .collect::<Vec<_>>());
    report["actuated"] = json!(model
        .actuated
        .iter()
        .map(|&j| model.joints[j].name.clone())
        .collect::<Vec<_>>());
    report["hold_torques"] = json!(hold.as_slice());
    report["constrained"] = json!({"tau": u.as_slice(), "qdd": acc.qdd.as_slice(),
                                    "wrench": acc.wrench.as_slice()});
    Ok(())
}

fn print_text(report: &Value) {
    let f = |v: &Value| match v.as_f64() {
        Some(x) => format!("{x:.6}"),
        None => "-".to_string(),
    };
    println!(
        "robot {}  base {}  root link {}  nq = nv = {}  mass {:.4} kg",
        report["robot"].as_str().unwrap_or("?"),
        report["base"].as_str().unwrap_or("?"),
        report["root_link"].as_str().unwrap_or("?"),
        report["nv"],
        report["mass"].as_f64().unwrap_or(f64::NAN)
    );
    if let Some(urdf) = report["urdf"].as_str() {
        println!("urdf {urdf}");
    }
    println!(
        "\n{:>3}  {:<28} {:<10} {:>10} {:>10} {:>10} {:>10}  actuated",
        "q", "joint", "type", "lower", "upper", "velocity", "effort"
    );
    for (i, j) in report["joints"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        println!(
            "{:>3}  {:<28} {:<10} {:>10} {:>10} {:>10} {:>10}  {}",
            i,
            j["name"].as_str().unwrap_or(""),
            j["type"].as_str().unwrap_or(""),
            f(&j["lower"]),
            f(&j["upper"]),
            f(&j["velocity"]),
            f(&j["effort"]),
            j["actuated"]
        );
    }
    let frames = report["frames"].as_array().cloned().unwrap_or_default();
    let names: Vec<&str> = frames.iter().filter_map(|f| f["name"].as_str()).collect();
    println!("\nframes ({}): {}", names.len(), names.join(" "));
    for key in ["com", "gravity", "bias", "hold_torques", "constrained"] {
        if !report[key].is_null() {
            println!("\n{key}: {}", report[key]);
        }
    }
    if let Some(rows) = report["mass_matrix"].as_array() {
        println!("\nmass_matrix:");
        for row in rows {
            let cells: Vec<String> = row
                .as_array()
                .into_iter()
                .flatten()
                .map(|v| format!("{:>9.4}", v.as_f64().unwrap_or(f64::NAN)))
                .collect();
            println!("  {}", cells.join(" "));
        }
    }
    for frame in frames.iter().filter(|f| !f["position"].is_null()) {
        println!("\nframe {}", frame["name"].as_str().unwrap_or(""));
        for key in ["position", "rotation", "jdot_qd", "jacobian"] {
            println!("  {key}: {}", frame[key]);
        }
    }
}
