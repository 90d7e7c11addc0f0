//! The `peers` stage (issue 15): the NLPs of the `nlp` stage solved again by other tools, side
//! by side with ctbench, in the same run.
//!
//! For every plan the `nlp` stage posed (`segment` and `single` NLPs: start, target, settings;
//! the `staged` plan: start, waypoints, settings, and ctbench's hand-over states;
//! `nlp::PosedNlp`), the stage writes `peers/problem.json` (the run's resolved problem: the
//! robot's URDF, locked joints, joint order, limits, actuated joints and the frames it uses,
//! the contacts with their cones and planned poses, the output map, the obstacles, and per
//! plan the start state, target, `TrajoptSettings` and ctbench's initial guess
//! `algorithms::trajopt::initial_guess`; for the staged plan each segment as
//! `algorithms::trajopt::staged_segment` poses it, with ctbench's guess from ctbench's hand-over
//! state), then, `repeats` times in turn, solves each plan with ctbench (`solve_segment`, or
//! `solve_staged`, with the `nlp` stage's backend) and with each peer:
//!
//! - `casadi`: `scripts/peers/casadi_transcription.py`, the same NLP in CasADi (exact Hessian)
//!   solved by IPOPT with ctbench's tolerances (the staged plan segment by segment, each from
//!   the peer's own previous end state and wrench, as `solve_staged` hands over);
//! - `crocoddyl`: `scripts/peers/crocoddyl_reach.py`, the same reach (robot, start, horizon,
//!   `dt`, contacts, limits, target, obstacles) as Crocoddyl poses it: contact forward dynamics
//!   (a planar sole as three 1-D contacts, a rectangular one as a 6-D contact with Crocoddyl's
//!   wrench cone; `scripts/peers/crocoddyl_contacts.py`), a different NLP (see the script),
//!   solved by Box-FDDP with the cone and the obstacles as penalties;
//! - `csqp` (issue 26): `scripts/peers/crocoddyl_csqp.py`, the same Crocoddyl shooting problem
//!   with ctbench's constraints hard (cone with its margins, torque, joint and velocity limits,
//!   obstacles, rest end, terminal output set) as `ConstraintModelResidual` rows, solved by
//!   mim-solvers' `SolverCSQP`.
//!
//! The Crocoddyl family takes every plan; its iteration caps are `max_iterations` (per peer and
//! per NLP: on the staged plan per segment, written to `problem.json`). On the staged plan it
//! poses each segment as ctbench does (the window's hand-over set a hard row in CSQP, a penalty
//! in Box-FDDP) and, unlike `solve_staged`, which stops after a segment that does not converge,
//! **continues** from its own end state of every segment, converged or not, so that the whole
//! chain gets one yardstick and one verify; the row counts as converged only when every
//! segment converged (`S_staged_converged_segments` of `S_staged_segments`) and verify passed,
//! and the stage's message names a chain that went on past an unconverged segment.
//!
//! Every peer runs in its own process, killed after `timeout_s` (an infeasible CSQP instance
//! can end its process): a peer that returns no trajectory is a row with `S_P_failed = 1` and
//! its reason in the stage's message. A failure of ctbench or of the CasADi peer (which solve
//! the same NLP) fails the stage; the Crocoddyl family's rows report theirs.
//!
//! The CasADi peer's Python is `python:` if set, else `$CTBENCH_PYTHON`, else the project venv
//! (`<repo>/.venv/bin/python`, `scripts/setup_venv.sh`); the Crocoddyl peer's is
//! `crocoddyl_python:`, `$CTBENCH_CROCODDYL_PYTHON` or `<repo>/.venv-crocoddyl/bin/python` (its
//! wheels need pin 4.0.0, the main venv has 4.1.0). Each peer writes its trajectory per
//! knot (`q`, `qd`, `u`, `F`); the stage recomputes the outputs and runs the **same independent
//! check** as the `nlp` stage (`algorithms::trajopt::verify`, same tolerances) on it.
//!
//! Counters, per solver `S` (`ctbench`, `casadi`, `crocoddyl`, `csqp`) and plan `P`: `S_P_converged`
//! (the solver's own status **and** verify), `S_P_verified`, `S_P_iterations`, `S_P_cost`,
//! `S_P_violation` (the solver's NLP violation), `S_P_check_max` (the largest excess of verify's
//! hard residuals: dynamics defect, contact pose, CWC, limits, obstacle depth, end speed and
//! hold residual with a rest end), the verify maxima `S_P_defect_max`, `S_P_phi_max`,
//! `S_P_cone_max`, `S_P_limits_max`, `S_P_obstacle_max` (the deepest obstacle penetration
//! of the output path), `S_P_goal_error`, and for the CasADi peer `casadi_P_cost_gap`
//! (`|J_casadi - J_ctbench| / max(1, |J_ctbench|)`), and every row's yardstick `S_P_yardstick_*`
//! (`algorithms::trajopt::yardstick`: eqs. 34-35 toward the plan's target on the trajectory,
//! effort, duration, output path length, CoP distance, friction ratio, joint-limit distance; the
//! numbers that score every solver's trajectory alike). Metrics (median over the repeats):
//! `S_P_seconds` (one solve; `S_P_worst_seconds` the slowest of the repeats; ctbench's includes its problem setup and start check, a few ms),
//! `S_P_setup_seconds` (CasADi: building the expressions and the solver, paid once),
//! `casadi_P_callback_seconds` (the part of a solve in CasADi's function evaluations; the rest
//! is IPOPT's own), `S_P_jacobian_eval_seconds` and `S_P_hessian_eval_seconds` (ctbench and
//! CasADi: one evaluation of the rows with their Jacobian, and of the Lagrangian's Hessian, at
//! the solution, median of 21; ctbench's on the rayon pool, CasADi's on one thread),
//! `S_P_per_iteration_seconds`, and `S_P_over_ctbench` (solve time ratio). A staged plan's
//! row is the whole plan's: iterations, cost and times summed over its segments, the violation
//! their largest, verify and the yardstick on the joined trajectory (its callbacks are not
//! timed), with `S_P_segments` and `S_P_converged_segments`. The peers'
//! trajectories go to `peers_trajectory.parquet`, in the schema of `trajectory.parquet`, with
//! `plan` = `S/P`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::model::{Output, Robot};
use super::nlp::{self, Backend, PosedNlp, Trajectory};
use super::{Need, RunContext, SettingsError, Stage, StageKind, StageReport, StagesConfig};
use crate::config::Experiment;
use crate::records::StageStatus;
use algorithms::nlp::NlpProblem;
use algorithms::nlp::{InteriorPoint, NlpSolver, NlpStatus};
use algorithms::trajopt::{
    holding_wrench, initial_guess, solve_segment, solve_staged, staged_segment, verify, yardstick,
    EndCondition, MultiResult, OutputMap, SegmentProblem, SegmentResult, Verification,
};
use algorithms::waypoints::Obstacle;
use robots::contact::WrenchCone;

/// A peer solver.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Peer {
    /// CasADi + IPOPT on the same NLP.
    Casadi,
    /// Crocoddyl (Box-FDDP) on the same reach.
    Crocoddyl,
    /// Crocoddyl's shooting problem with hard constraints, solved by mim-solvers' SolverCSQP.
    Csqp,
}

impl Peer {
    pub fn name(self) -> &'static str {
        match self {
            Peer::Casadi => "casadi",
            Peer::Crocoddyl => "crocoddyl",
            Peer::Csqp => "csqp",
        }
    }

    fn script(self) -> &'static str {
        match self {
            Peer::Casadi => "casadi_transcription.py",
            Peer::Crocoddyl => "crocoddyl_reach.py",
            Peer::Csqp => "crocoddyl_csqp.py",
        }
    }

    /// Whether the peer solves ctbench's own NLP (its failure fails the stage) rather than its
    /// own transcription of the reach (the Crocoddyl family: its failure is a row).
    fn same_nlp(self) -> bool {
        self == Peer::Casadi
    }
}

fn default_solvers() -> Vec<Peer> {
    vec![Peer::Casadi, Peer::Crocoddyl]
}

fn default_repeats() -> usize {
    3
}

fn default_timeout() -> f64 {
    600.0
}

/// `stages.peers`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PeersConfig {
    /// The peers to run (default: both).
    #[serde(default = "default_solvers")]
    pub solvers: Vec<Peer>,
    /// Solves per solver and NLP, interleaved (timings are medians).
    #[serde(default = "default_repeats")]
    pub repeats: usize,
    /// The CasADi peer's Python (default: `$CTBENCH_PYTHON`, else the project venv).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub python: Option<String>,
    /// The Crocoddyl peer's Python (default: `$CTBENCH_CROCODDYL_PYTHON`, else the project's
    /// crocoddyl venv, `.venv-crocoddyl`: its wheels need pin 4.0.0, see setup_venv.sh).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crocoddyl_python: Option<String>,
    /// Seconds a peer's process may take for one plan (all its repeats); past it the process
    /// is killed and the row records the failure (an infeasible CSQP instance can also end its
    /// process).
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Iteration caps of the Crocoddyl family per peer and NLP (per segment on the staged plan;
    /// `crocoddyl`: Box-FDDP's iterations, `csqp`: SQP iterations; default the scripts' own,
    /// 100 and 200), written to
    /// `problem.json`: a CSQP iteration on Valkyrie costs seconds (its inner ADMM QP runs to
    /// its 1000-iteration cap), too many for CI.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub max_iterations: BTreeMap<Peer, usize>,
}

impl Default for PeersConfig {
    fn default() -> Self {
        Self {
            solvers: default_solvers(),
            repeats: default_repeats(),
            python: None,
            crocoddyl_python: None,
            timeout_s: default_timeout(),
            max_iterations: BTreeMap::new(),
        }
    }
}

pub struct PeersStage {
    settings: PeersConfig,
}

impl StageKind for PeersStage {
    const NAME: &'static str = "peers";
    type Settings = PeersConfig;

    fn settings(stages: &StagesConfig) -> Option<&PeersConfig> {
        stages.peers.as_ref()
    }

    fn requires(_experiment: &Experiment) -> Vec<Need> {
        vec![
            Need::product::<Robot>(),
            Need::product::<Output>(),
            Need::product::<Trajectory>(),
        ]
    }

    fn validate(settings: &PeersConfig, _experiment: &Experiment) -> Vec<SettingsError> {
        let mut problems = Vec::new();
        if settings.solvers.is_empty() {
            problems.push(SettingsError::new("solvers", "expected at least one peer"));
        }
        if !(1..=100).contains(&settings.repeats) {
            problems.push(SettingsError::new("repeats", "expected 1..=100"));
        }
        if !(settings.timeout_s.is_finite() && settings.timeout_s > 0.0) {
            problems.push(SettingsError::new(
                "timeout_s",
                "expected a positive number of seconds",
            ));
        }
        for (peer, n) in &settings.max_iterations {
            if !settings.solvers.contains(peer) {
                problems.push(SettingsError::new(
                    "max_iterations",
                    format!("{}: not one of this file's solvers", peer.name()),
                ));
            } else if peer.same_nlp() {
                problems.push(SettingsError::new(
                    "max_iterations",
                    format!(
                        "{}: this peer takes ctbench's nlp max_iterations (caps are for \
                         crocoddyl and csqp)",
                        peer.name()
                    ),
                ));
            } else if !(1..=10_000).contains(n) {
                problems.push(SettingsError::new(
                    "max_iterations",
                    format!("{}: expected 1..=10000", peer.name()),
                ));
            }
        }
        problems
    }

    fn build(experiment: &Experiment) -> Self {
        Self {
            settings: experiment.stages.peers.clone().unwrap_or_default(),
        }
    }
}

/// The repository root (the scripts and the default venv live there).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the harness crate lives in the workspace")
        .to_path_buf()
}

/// The interpreter of `peer`: the setting, else the environment variable, else the venv that
/// `scripts/setup_venv.sh` makes.
fn python(config: &PeersConfig, peer: Peer) -> PathBuf {
    let (setting, var, venv) = match peer {
        Peer::Casadi => (&config.python, "CTBENCH_PYTHON", ".venv"),
        Peer::Crocoddyl | Peer::Csqp => (
            &config.crocoddyl_python,
            "CTBENCH_CROCODDYL_PYTHON",
            ".venv-crocoddyl",
        ),
    };
    if let Some(p) = setting {
        return PathBuf::from(p);
    }
    if let Ok(p) = std::env::var(var) {
        return PathBuf::from(p);
    }
    repo_root().join(venv).join("bin").join("python")
}

fn vector(v: &DVector<f64>) -> Value {
    json!(v.as_slice())
}

/// A rotation as its rows.
fn matrix_rows(r: &nalgebra::Matrix3<f64>) -> Value {
    json!((0..3)
        .map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]])
        .collect::<Vec<_>>())
}

/// `peers/problem.json`: the resolved problem of every posed NLP.
fn problem_json(
    ctx: &RunContext,
    output: &OutputMap,
    obstacles: &[Obstacle],
    posed: &[PosedNlp],
    max_iterations: &BTreeMap<Peer, usize>,
) -> Result<Value> {
    let robot = ctx.products.get::<Robot>()?;
    let model = &robot.model;
    let source = model
        .source
        .as_ref()
        .context("stages.peers: the model has no URDF file")?;
    // A built-in robot's path is the robots crate's at compile time; a binary built elsewhere
    // finds the same file in this repository.
    let builtin = source
        .file_name()
        .map(|f| repo_root().join("robots").join("urdf").join(f));
    let urdf = match builtin {
        Some(b) if !source.exists() && b.exists() => b,
        _ => source.clone(),
    };
    let contacts = contacts_json(model, &robot.contacts);
    let obstacles = obstacles_json(obstacles);
    let problems: Vec<Value> = posed
        .iter()
        .map(|p| {
            let guess = initial_guess(
                model,
                &robot.contacts,
                output,
                &p.start,
                &p.target,
                &p.settings,
            );
            // The wrench before the plan, which `q_wrench_rate` joins the first one to.
            let previous = holding_wrench(model, &robot.contacts, &p.start).map(|f| vector(&f));
            // The output at the start, by ctbench's kinematics: the peers check their own
            // model (and its joint order) against it.
            let y0 = output.value(model, &p.start.rows(0, model.nq()).into_owned());
            Ok(json!({
                "plan": p.plan,
                "x0": vector(&p.start),
                "y0": vector(&y0),
                "target": vector(&p.target),
                "settings": serde_json::to_value(&p.settings)?,
                "previous_wrench": previous,
                "guess": guess,
                "segments": staged_segments_json(model, &robot.contacts, output, p)?,
            }))
        })
        .collect::<Result<_>>()?;
    let joints = &model.joints;
    // The frames the peers use, as ctbench defines them (a link and a placement in it): a
    // frame ctbench adds to the URDF (Valkyrie's soles) is added by the peer's loader.
    let frames: Vec<Value> = robot
        .contacts
        .iter()
        .map(|c| c.frame)
        .chain(std::iter::once(output.frame))
        .map(|f| {
            let f = &model.frames[f];
            json!({
                "name": f.name,
                "link": f.link,
                "rotation": matrix_rows(&f.link_placement.rotation),
                "translation": f.link_placement.translation.as_slice(),
            })
        })
        .collect();
    Ok(json!({
        "robot": {
            "urdf": urdf,
            "base": model.base.name(),
            "locked": ctx.experiment.robot.locked,
            "joints": joints.iter().map(|j| &j.name).collect::<Vec<_>>(),
            "actuated": model.actuated,
            "lower": joints.iter().map(|j| j.lower).collect::<Vec<_>>(),
            "upper": joints.iter().map(|j| j.upper).collect::<Vec<_>>(),
            "velocity": joints.iter().map(|j| j.velocity_limit).collect::<Vec<_>>(),
            "effort": joints.iter().map(|j| j.effort_limit).collect::<Vec<_>>(),
            "gravity": model.gravity.as_slice(),
            "frames": frames,
        },
        "contacts": contacts,
        "output": {"frame": model.frames[output.frame].name, "axes": output.axes},
        "obstacles": obstacles,
        "problems": problems,
        "max_iterations": max_iterations,
    }))
}

/// The planned contacts as the peers read them (frame, cone, target pose).
fn contacts_json(model: &robots::Model, contacts: &[robots::Contact]) -> Vec<Value> {
    contacts
        .iter()
        .map(|c| {
            let (cone, friction, half_length, half_width) = match c.cone {
                WrenchCone::Planar {
                    friction,
                    half_length,
                } => ("planar", friction, half_length, None),
                WrenchCone::Rectangle {
                    friction,
                    half_length,
                    half_width,
                } => ("rectangle", friction, half_length, Some(half_width)),
            };
            json!({
                "frame": model.frames[c.frame].name,
                "cone": cone,
                "friction": friction,
                "half_length": half_length,
                "half_width": half_width,
                "target_rotation": matrix_rows(&c.target.rotation),
                "target_translation": c.target.translation.as_slice(),
            })
        })
        .collect()
}

/// The obstacles as the peers read them.
fn obstacles_json(obstacles: &[Obstacle]) -> Vec<Value> {
    obstacles
        .iter()
        .map(|o| match o {
            Obstacle::Box { name, min, max } => {
                json!({"shape": "box", "name": name, "min": min, "max": max})
            }
            Obstacle::Ball {
                name,
                centre,
                radius,
            } => json!({"shape": "ball", "name": name, "centre": centre, "radius": radius}),
        })
        .collect()
}

/// A staged plan's segments as `algorithms::trajopt::staged_segment` poses them (settings,
/// target, window) with ctbench's initial guess from ctbench's hand-over state of each; `null`
/// for a segment or single NLP. A peer chains its own hand-overs: segment `i + 1` starts from
/// its segment `i`'s last state, with that segment's last wrench as the wrench-rate join.
fn staged_segments_json(
    model: &robots::Model,
    contacts: &[robots::Contact],
    output: &OutputMap,
    p: &PosedNlp,
) -> Result<Value> {
    if p.waypoints.is_empty() {
        return Ok(Value::Null);
    }
    if p.handovers.len() != p.waypoints.len() {
        bail!(
            "stages.peers: ctbench's staged plan has {} segments, its waypoints {}",
            p.handovers.len(),
            p.waypoints.len()
        );
    }
    let segments: Vec<Value> = p
        .handovers
        .iter()
        .enumerate()
        .map(|(i, start)| {
            let seg = staged_segment(&p.settings, &p.waypoints, i);
            let guess = initial_guess(model, contacts, output, start, seg.target, &seg.settings);
            let window = seg.window.map(|w| {
                json!({"knot": w.knot, "waypoint": vector(w.waypoint), "tolerance": w.tolerance})
            });
            Ok(json!({
                "target": vector(seg.target),
                "settings": serde_json::to_value(&seg.settings)?,
                "window": window,
                "guess": guess,
            }))
        })
        .collect::<Result<_>>()?;
    Ok(Value::Array(segments))
}

/// What a peer reports (the JSON its script writes).
#[derive(Clone, Debug, Deserialize)]
struct PeerResult {
    status: String,
    converged: bool,
    iterations: usize,
    cost: f64,
    constraint_violation: f64,
    #[serde(default)]
    setup_seconds: f64,
    solve_seconds: Vec<f64>,
    /// The part of each solve in the peer's function evaluations (CasADi).
    #[serde(default)]
    callback_seconds: Vec<f64>,
    /// One evaluation of the rows with their Jacobian, and of the Lagrangian's Hessian, at the
    /// solution (CasADi).
    #[serde(default)]
    eval_seconds: Option<EvalSeconds>,
    dt: f64,
    /// The trajectory of a segment or single NLP.
    #[serde(default)]
    knots: Option<PeerKnots>,
    /// A staged plan's segments, in order (then `knots` is absent and the totals above sum
    /// them).
    #[serde(default)]
    segments: Vec<PeerSegment>,
}

/// One segment of a peer's staged plan.
#[derive(Clone, Debug, Deserialize)]
struct PeerSegment {
    status: String,
    converged: bool,
    iterations: usize,
    cost: f64,
    constraint_violation: f64,
    /// Each repeat's solve of this segment.
    solve_seconds: Vec<f64>,
    knots: PeerKnots,
}

#[derive(Clone, Copy, Debug, Deserialize)]
struct EvalSeconds {
    jacobian: f64,
    hessian: f64,
}

#[derive(Clone, Debug, Deserialize)]
struct PeerKnots {
    q: Vec<Vec<f64>>,
    qd: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
    f: Vec<Vec<f64>>,
}

/// Runs `peer` on `plan` in its own process, killed after `timeout` (its stderr goes to
/// `<out>.stderr`). An interpreter that cannot be started is an error; a process that crashes,
/// times out or writes no result is the peer's failure on that plan (the inner `Err`, one
/// line).
fn run_peer(
    python: &Path,
    peer: Peer,
    problem: &Path,
    plan: &str,
    out: &Path,
    timeout: Duration,
) -> Result<std::result::Result<PeerResult, String>> {
    let script = repo_root()
        .join("scripts")
        .join("peers")
        .join(peer.script());
    let stderr_path = out.with_extension("stderr");
    let stderr = std::fs::File::create(&stderr_path)
        .with_context(|| format!("creating {}", stderr_path.display()))?;
    let _ = std::fs::remove_file(out);
    let mut child = Command::new(python)
        .arg(&script)
        .arg(problem)
        .args(["--plan", plan, "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .with_context(|| {
            format!(
                "stages.peers: cannot run {} (set stages.peers.python or CTBENCH_PYTHON, or run \
                 scripts/setup_venv.sh)",
                python.display()
            )
        })?;
    let t0 = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if t0.elapsed() > timeout {
            child.kill()?;
            child.wait()?;
            return Ok(Err(format!(
                "timed out after {:.0} s",
                timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if !status.success() {
        let err = std::fs::read_to_string(&stderr_path).unwrap_or_default();
        let last = err.lines().last().unwrap_or("").trim();
        return Ok(Err(format!(
            "{} ended with {status} on plan {plan}: {last}",
            peer.script()
        )));
    }
    let parsed = std::fs::read_to_string(out)
        .map_err(|e| format!("reading {}: {e}", out.display()))
        .and_then(|text| {
            serde_json::from_str(&text).map_err(|e| format!("parsing {}: {e}", out.display()))
        });
    Ok(parsed)
}

/// The peer's trajectory as [`SegmentResult`]s (outputs and velocity residual recomputed): one,
/// or a staged plan's segments.
fn segments_of(
    model: &robots::Model,
    contacts: &[robots::Contact],
    output: &OutputMap,
    r: &PeerResult,
) -> Result<Vec<SegmentResult>> {
    let one =
        |status: &str, converged, iterations, cost, violation, seconds: &[f64], k: &PeerKnots| {
            segment_of(model, contacts, output, r.dt, k).map(|mut seg| {
                seg.status = if converged {
                    NlpStatus::Converged
                } else {
                    NlpStatus::Stalled
                };
                seg.message = status.to_string();
                seg.iterations = iterations;
                seg.cost = cost;
                seg.constraint_violation = violation;
                seg.wall_time = Duration::from_secs_f64(median(seconds));
                seg
            })
        };
    match (&r.knots, r.segments.as_slice()) {
        (Some(k), []) => Ok(vec![one(
            &r.status,
            r.converged,
            r.iterations,
            r.cost,
            r.constraint_violation,
            &r.solve_seconds,
            k,
        )?]),
        (None, segments) if !segments.is_empty() => segments
            .iter()
            .map(|s| {
                one(
                    &s.status,
                    s.converged,
                    s.iterations,
                    s.cost,
                    s.constraint_violation,
                    &s.solve_seconds,
                    &s.knots,
                )
            })
            .collect(),
        _ => bail!("a peer returned neither one trajectory (knots) nor a staged plan's segments"),
    }
}

/// One trajectory of a peer (its status and figures are set by [`segments_of`]).
fn segment_of(
    model: &robots::Model,
    contacts: &[robots::Contact],
    output: &OutputMap,
    dt: f64,
    k: &PeerKnots,
) -> Result<SegmentResult> {
    let nv = model.nv();
    if k.q.len() < 2 || k.qd.len() != k.q.len() || k.q.iter().chain(&k.qd).any(|v| v.len() != nv) {
        bail!("a peer returned a trajectory of the wrong shape");
    }
    let col = |v: &Vec<f64>| DVector::from_column_slice(v);
    let q: Vec<DVector<f64>> = k.q.iter().map(col).collect();
    let mut data = robots::Data::new(model);
    let mut residual: f64 = 0.0;
    for (qk, qdk) in q.iter().zip(&k.qd) {
        let t = robots::contact::contact_terms(model, &mut data, contacts, qk, &col(qdk));
        residual = residual.max((&t.jacobian * col(qdk)).amax());
    }
    Ok(SegmentResult {
        status: NlpStatus::Stalled,
        message: String::new(),
        iterations: 0,
        cost: f64::NAN,
        constraint_violation: f64::NAN,
        wall_time: Duration::ZERO,
        dt,
        outputs: q.iter().map(|qk| output.value(model, qk)).collect(),
        q,
        qd: k.qd.iter().map(col).collect(),
        u: k.u.iter().map(col).collect(),
        f: k.f.iter().map(col).collect(),
        velocity_residual: residual,
        size: (0, 0),
    })
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// A peer's runs on one plan: its last result (or why it failed) and its solve, setup and
/// callback times over the repeats.
struct PeerRuns {
    peer: Peer,
    last: Option<PeerResult>,
    error: Option<String>,
    solve: Vec<f64>,
    setup: Vec<f64>,
    callbacks: Vec<f64>,
}

/// One solver's row for one plan.
struct Row {
    solver: &'static str,
    plan: &'static str,
    /// The plan's result (one segment, or a staged plan's).
    plan_result: MultiResult,
    solve_seconds: Vec<f64>,
    setup_seconds: Vec<f64>,
    callback_seconds: Vec<f64>,
    evals: Option<EvalSeconds>,
}

/// A peer that returned no trajectory on a plan (crashed, timed out or refused it).
struct FailedRow {
    peer: Peer,
    plan: &'static str,
    message: String,
}

/// Evaluations per derivative callback timed at the solution.
const EVALS: usize = 21;

/// The median seconds of one evaluation of ctbench's rows with their Jacobian and of its
/// Lagrangian Hessian (unit multipliers: the work does not depend on them) at the trajectory
/// `seg`, as the solver calls them (the per-interval blocks on the current rayon pool).
fn time_callbacks(
    model: &robots::Model,
    contacts: &[robots::Contact],
    output: &OutputMap,
    obstacles: &[Obstacle],
    p: &PosedNlp,
    seg: &SegmentResult,
) -> Result<EvalSeconds> {
    let guess = initial_guess(model, contacts, output, &p.start, &p.target, &p.settings);
    let mut prob = SegmentProblem::with_obstacles(
        model,
        contacts,
        output,
        obstacles,
        &p.start,
        &p.target,
        &p.settings,
        guess,
    )?;
    let mut x = Vec::with_capacity(prob.num_variables());
    for k in 0..seg.q.len() {
        x.extend(seg.q[k].iter().chain(seg.qd[k].iter()));
        if let (Some(u), Some(f)) = (seg.u.get(k), seg.f.get(k)) {
            x.extend(u.iter().chain(f.iter()));
        }
    }
    if x.len() != prob.num_variables() {
        bail!("stages.peers: the trajectory does not fill the NLP's variables");
    }
    let m = prob.num_constraints();
    let mut g = vec![0.0; m];
    let mut jac = vec![0.0; prob.jacobian_structure().nnz()];
    let mut hess = vec![0.0; prob.hessian_structure().map_or(0, |h| h.nnz())];
    let lambda = vec![1.0; m];
    let time = |f: &mut dyn FnMut()| {
        let t: Vec<f64> = (0..EVALS)
            .map(|_| {
                let t0 = Instant::now();
                f();
                t0.elapsed().as_secs_f64()
            })
            .collect();
        median(&t)
    };
    let jacobian = time(&mut || {
        prob.constraints(&x, &mut g);
        prob.jacobian_values(&x, &mut jac);
    });
    let hessian = time(&mut || prob.hessian_values(&x, 1.0, &lambda, &mut hess));
    Ok(EvalSeconds { jacobian, hessian })
}

/// A staged row's segment counts (`S_P_segments`, `S_P_converged_segments`); a Crocoddyl row
/// whose chain went on past an unconverged segment is named in the stage's message.
fn staged_counters(
    mut report: StageReport,
    row: &Row,
    expected: usize,
    held_to_it: bool,
) -> StageReport {
    let segments = &row.plan_result.segments;
    let done = segments
        .iter()
        .filter(|s| s.status == NlpStatus::Converged)
        .count();
    let key = |k: &str| format!("{}_{}_{k}", row.solver, row.plan);
    report = report
        .counter(&key("segments"), segments.len() as f64)
        .counter(&key("converged_segments"), done as f64);
    if !held_to_it && done < expected {
        let line = format!(
            "{}/{}: {done} of {expected} segments converged; the chain went on from its own end \
             states (segment statuses in peers/{}_{}.json)",
            row.solver, row.plan, row.solver, row.plan
        );
        append_message(&mut report, line);
    }
    report
}

/// `line` appended to the stage's message (`; `-separated).
fn append_message(report: &mut StageReport, line: String) {
    report.message = Some(match report.message.take() {
        Some(m) => format!("{m}; {line}"),
        None => line,
    });
}

fn check_max(v: &Verification, rest: bool) -> f64 {
    let mut m = v
        .dynamics_defect
        .max(v.contact_error)
        .max(v.cone_violation.max(0.0))
        .max(v.limit_violation)
        .max(v.obstacle_penetration);
    if rest {
        m = m.max(v.end_speed).max(v.hold_residual);
    }
    m
}

/// The run's robot, contacts, output map and obstacles.
struct Scene<'a> {
    model: &'a robots::Model,
    contacts: &'a [robots::Contact],
    output: &'a OutputMap,
    obstacles: &'a [Obstacle],
}

/// ctbench's solve of `p` as the `nlp` stage posed it: the staged plan segment by segment
/// (`solve_staged`), else one NLP.
fn solve_posed(scene: &Scene, p: &PosedNlp, solver: &mut dyn NlpSolver) -> Result<MultiResult> {
    if !p.waypoints.is_empty() {
        return Ok(solve_staged(
            scene.model,
            scene.contacts,
            scene.output,
            scene.obstacles,
            &p.start,
            &p.waypoints,
            &p.settings,
            solver,
        )?);
    }
    let seg = solve_segment(
        scene.model,
        scene.contacts,
        scene.output,
        scene.obstacles,
        &p.start,
        &p.target,
        &p.settings,
        solver,
    )?;
    Ok(plan_of(vec![seg], 1))
}

/// The totals of a plan of `segments` that should have `expected` (converged: all there and
/// converged).
fn plan_of(segments: Vec<SegmentResult>, expected: usize) -> MultiResult {
    MultiResult {
        converged: segments.len() == expected
            && segments.iter().all(|s| s.status == NlpStatus::Converged),
        total_time: segments.iter().map(|s| s.wall_time).sum(),
        total_iterations: segments.iter().map(|s| s.iterations).sum(),
        total_cost: segments.iter().map(|s| s.cost).sum(),
        segments,
    }
}

impl PeersStage {
    /// `repeats` times in turn: ctbench's solve of `p`, then each peer's. Returns ctbench's
    /// row and every peer's runs; a peer that fails once is not run again on `p`.
    fn solve_interleaved(
        &self,
        scene: &Scene,
        p: &PosedNlp,
        problem: &Path,
        dir: &Path,
    ) -> Result<(Row, Vec<PeerRuns>)> {
        let mut ours: Option<MultiResult> = None;
        let mut ours_t = Vec::new();
        let mut theirs: Vec<PeerRuns> = self
            .settings
            .solvers
            .iter()
            .map(|&peer| PeerRuns {
                peer,
                last: None,
                error: None,
                solve: Vec::new(),
                setup: Vec::new(),
                callbacks: Vec::new(),
            })
            .collect();
        let timeout = Duration::from_secs_f64(self.settings.timeout_s);
        for _ in 0..self.settings.repeats {
            let mut solver: Box<dyn NlpSolver> = match p.backend {
                Backend::InteriorPoint => Box::new(InteriorPoint::new(p.settings.nlp.clone())?),
                #[cfg(feature = "ipopt")]
                Backend::Ipopt => Box::new(algorithms::nlp::Ipopt::new(p.settings.nlp.clone())?),
                #[cfg(not(feature = "ipopt"))]
                Backend::Ipopt => bail!("stages.nlp.backend: ipopt needs --features ipopt"),
            };
            let t0 = Instant::now();
            let result = solve_posed(scene, p, solver.as_mut())?;
            ours_t.push(t0.elapsed().as_secs_f64());
            ours = Some(result);
            for r in theirs.iter_mut().filter(|r| r.error.is_none()) {
                let out = dir.join(format!("{}_{}.json", r.peer.name(), p.plan));
                let py = python(&self.settings, r.peer);
                match run_peer(&py, r.peer, problem, p.plan, &out, timeout)? {
                    Ok(result) => {
                        r.solve.extend(&result.solve_seconds);
                        r.setup.push(result.setup_seconds);
                        r.callbacks.extend(&result.callback_seconds);
                        r.last = Some(result);
                    }
                    Err(e) => r.error = Some(e),
                }
            }
        }
        let ours = ours.expect("repeats >= 1");
        // A staged plan's NLPs are many: its callbacks are not timed.
        let evals = match ours.segments.as_slice() {
            [one] if p.waypoints.is_empty() => Some(time_callbacks(
                scene.model,
                scene.contacts,
                scene.output,
                scene.obstacles,
                p,
                one,
            )?),
            _ => None,
        };
        let row = Row {
            solver: "ctbench",
            plan: p.plan,
            plan_result: ours,
            solve_seconds: ours_t,
            setup_seconds: Vec::new(),
            callback_seconds: Vec::new(),
            evals,
        };
        Ok((row, theirs))
    }
}

/// The counters and metrics of one row: its status, verify's check of its trajectory, its
/// yardstick, and its times against ctbench's. A row of a peer that solves ctbench's own NLP
/// (or of ctbench) that does not converge and verify is a failure of the stage.
#[allow(clippy::too_many_arguments)]
fn row_report(
    mut report: StageReport,
    failures: &mut Vec<String>,
    ctx: &RunContext,
    output: &OutputMap,
    obstacles: &[Obstacle],
    p: &PosedNlp,
    row: &Row,
    rows: &[Row],
) -> StageReport {
    let Robot {
        model, contacts, ..
    } = ctx
        .products
        .get::<Robot>()
        .expect("the peers stage has a model");
    let ctbench = rows
        .iter()
        .find(|r| r.solver == "ctbench" && r.plan == row.plan);
    let rest = p.settings.end == EndCondition::Rest;
    let tol = nlp::plan_tolerances(&p.settings, output.axes.len());
    let segments = &row.plan_result.segments;
    let v = verify(
        model,
        contacts,
        output,
        segments,
        obstacles,
        Some(&p.target),
        &tol,
    );
    let prefix = format!("{}_{}", row.solver, row.plan);
    let key = |k: &str| format!("{prefix}_{k}");
    let s = &row.plan_result;
    let solved = s.converged;
    let held_to_it = row.solver == "ctbench" || row.solver == Peer::Casadi.name();
    if held_to_it && !(solved && v.passed()) {
        let messages: Vec<&str> = segments.iter().map(|s| s.message.as_str()).collect();
        failures.push(format!(
            "{}/{}: {} ({})",
            row.solver,
            row.plan,
            messages.join(" | "),
            v.failures.join(", ")
        ));
    }
    let violation = segments
        .iter()
        .map(|s| s.constraint_violation)
        .fold(0.0, f64::max);
    report = report
        .counter(&key("converged"), f64::from(u8::from(solved && v.passed())))
        .counter(&key("solver_converged"), f64::from(u8::from(solved)))
        .counter(&key("verified"), f64::from(u8::from(v.passed())))
        .counter(&key("iterations"), s.total_iterations as f64)
        .counter(&key("cost"), s.total_cost)
        .counter(&key("violation"), violation)
        .counter(&key("check_max"), check_max(&v, rest))
        .counter(&key("defect_max"), v.dynamics_defect)
        .counter(&key("phi_max"), v.contact_error)
        .counter(&key("cone_max"), v.cone_violation)
        .counter(&key("limits_max"), v.limit_violation)
        .counter(&key("obstacle_max"), v.obstacle_penetration)
        .counter(&key("end_speed"), v.end_speed)
        .counter(&key("goal_error"), v.goal_error.unwrap_or(f64::NAN));
    if !p.waypoints.is_empty() {
        report = staged_counters(report, row, p.waypoints.len(), held_to_it);
    }
    let y = yardstick(model, contacts, segments, &p.start, &p.target, &p.settings);
    report = nlp::yardstick_counters(report, &prefix, &y);
    if row.solver == Peer::Casadi.name() {
        if let Some(c) = ctbench.map(|r| r.plan_result.total_cost) {
            report = report.counter(
                &key("cost_gap"),
                (s.total_cost - c).abs() / c.abs().max(1.0),
            );
        }
    }
    let t = median(&row.solve_seconds);
    let metrics = &mut report.metrics;
    metrics.insert(key("seconds"), t);
    metrics.insert(
        key("worst_seconds"),
        row.solve_seconds.iter().copied().fold(f64::NAN, f64::max),
    );
    metrics.insert(
        key("per_iteration_seconds"),
        t / (s.total_iterations.max(1) as f64),
    );
    if let Some(e) = row.evals {
        metrics.insert(key("jacobian_eval_seconds"), e.jacobian);
        metrics.insert(key("hessian_eval_seconds"), e.hessian);
    }
    if !row.callback_seconds.is_empty() {
        metrics.insert(key("callback_seconds"), median(&row.callback_seconds));
    }
    if !row.setup_seconds.is_empty() {
        metrics.insert(key("setup_seconds"), median(&row.setup_seconds));
    }
    if row.solver != "ctbench" {
        if let Some(c) = ctbench.map(|r| median(&r.solve_seconds)) {
            metrics.insert(key("over_ctbench"), t / c.max(1e-12));
        }
    }
    report
}

impl Stage for PeersStage {
    fn run(&mut self, ctx: &mut RunContext) -> Result<StageReport> {
        let Robot {
            model, contacts, ..
        } = ctx.products.get::<Robot>()?;
        let traj = ctx.products.get::<Trajectory>()?;
        if traj.posed.is_empty() {
            bail!("stages.peers: the nlp stage posed no plan");
        }
        let output = match &ctx.products.get::<Output>()?.0 {
            algorithms::srs::OutputMap::FramePosition { frame, axes } => OutputMap {
                frame: *frame,
                axes: axes.clone(),
            },
            _ => bail!("stages.peers needs a frame_position output"),
        };
        let obstacles: Vec<Obstacle> = ctx
            .experiment
            .obstacles
            .iter()
            .map(|o| o.to_algorithms())
            .collect();
        let dir = ctx.run_dir.join("peers");
        std::fs::create_dir_all(&dir)?;
        let problem = dir.join("problem.json");
        let posed = traj.posed.clone();
        std::fs::write(
            &problem,
            serde_json::to_string_pretty(&problem_json(
                ctx,
                &output,
                &obstacles,
                &posed,
                &self.settings.max_iterations,
            )?)?,
        )?;
        let mut rows: Vec<Row> = Vec::new();
        let mut failed: Vec<FailedRow> = Vec::new();
        for p in &posed {
            let scene = Scene {
                model,
                contacts,
                output: &output,
                obstacles: &obstacles,
            };
            let (ours, theirs) = self.solve_interleaved(&scene, p, &problem, &dir)?;
            rows.push(ours);
            for r in theirs {
                match (r.last, r.error) {
                    (Some(last), None) => rows.push(Row {
                        solver: r.peer.name(),
                        plan: p.plan,
                        plan_result: plan_of(
                            segments_of(model, contacts, &output, &last)?,
                            p.waypoints.len().max(1),
                        ),
                        solve_seconds: r.solve,
                        setup_seconds: r.setup,
                        callback_seconds: r.callbacks,
                        evals: last.eval_seconds,
                    }),
                    (_, error) => failed.push(FailedRow {
                        peer: r.peer,
                        plan: p.plan,
                        message: error.unwrap_or_default(),
                    }),
                }
            }
        }
        let mut report = StageReport::ok();
        let mut failures = Vec::new();
        for row in &rows {
            let p = posed.iter().find(|p| p.plan == row.plan).expect("posed");
            report = row_report(
                report,
                &mut failures,
                ctx,
                &output,
                &obstacles,
                p,
                row,
                &rows,
            );
        }
        for f in &failed {
            let key = |k: &str| format!("{}_{}_{k}", f.peer.name(), f.plan);
            for k in ["converged", "solver_converged", "verified"] {
                report = report.counter(&key(k), 0.0);
            }
            report = report.counter(&key("failed"), 1.0);
            let line = format!("{}/{}: {}", f.peer.name(), f.plan, f.message);
            if f.peer.same_nlp() {
                failures.push(line);
            } else {
                append_message(&mut report, line);
            }
        }
        let joint_names: Vec<String> = model.joints.iter().map(|j| j.name.clone()).collect();
        let peer_runs: Vec<(String, MultiResult)> = rows
            .iter()
            .filter(|r| r.solver != "ctbench")
            .map(|r| (format!("{}/{}", r.solver, r.plan), r.plan_result.clone()))
            .collect();
        if !peer_runs.is_empty() {
            let tables: Vec<(&str, &MultiResult)> =
                peer_runs.iter().map(|(p, r)| (p.as_str(), r)).collect();
            nlp::write_table(ctx, &tables, &joint_names, "peers_trajectory.parquet")?;
        }
        if !failures.is_empty() {
            let mut stage = StageReport::failed(StageStatus::SolverFailure, failures.join("; "));
            stage.counters = report.counters;
            stage.metrics = report.metrics;
            return Ok(stage);
        }
        Ok(report)
    }
}
