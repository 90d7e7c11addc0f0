//! `ctbench._ctbench`: the Python module over `robots`, `algorithms` and the harness's
//! experiment files (issue 22). The Python package `ctbench` (python/ctbench/) re-exports it
//! with its docstrings and type stubs.
//!
//! - [`Robot`]: a model by catalogue name or URDF path and base, and its kinematics and
//!   dynamics (forward kinematics, frame Jacobians, RNEA, CRBA, the COM).
//! - [`Segment`]: one segment NLP as the `nlp` stage poses it from an experiment file (or the
//!   same YAML as a dict) with dotted overrides: the model and contacts of the `model` stage,
//!   the start of the `start` stage, the target, obstacles, margins and settings of the `nlp`
//!   stage. [`Segment::solve`] solves it (warm-started from a previous [`Solution`] shifted by
//!   `k` knots on request) with the GIL released.
//! - [`run_experiment`]: `ctbench run` in-process; it returns the run directories.
//!
//! Errors are `ctbench.Error` (a `ValueError`) with the text the CLI prints after `error: `
//! (or, for an experiment file, its one line per problem).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use algorithms::nlp::{InteriorPoint, NlpStatus, Restart};
use algorithms::trajopt::{
    shifted_guess, solve_segment, solve_segment_from, verify, OutputMap, SegmentResult,
    TrajoptSettings,
};
use anyhow::{bail, Context};
use harness::config::Experiment;
use harness::matrix::Selection;
use harness::recorder::Recorder;
use harness::stages::model::{self, ModelStage, Output};
use harness::stages::nlp::{plan_tolerances, trajopt_output, Backend, Plan, GOAL_TOLERANCE};
use harness::stages::start::{StartStage, StartState};
use harness::stages::{RunContext, Stage};
use harness::validate::{check, Invalid};
use nalgebra::{DMatrix, DVector};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robots::contact::{contact_dim, contact_terms};
use robots::dynamics::{
    center_of_mass, crba, forward_kinematics, frame_jacobian, frame_placement, rnea,
};
use robots::{load_robot, BaseKind, Contact, Data, Model, RobotRequest};
use serde_yaml_ng::Value;

create_exception!(
    _ctbench,
    Error,
    PyValueError,
    "An error of ctbench: the message is the one the ctbench command line prints."
);

/// The CLI's one-line text of an error (`ctbench`'s `main`): its causes appended, each unless
/// the text already holds it. An experiment file's problems are one line each.
fn message(e: &anyhow::Error) -> String {
    match e.downcast_ref::<Invalid>() {
        Some(invalid) => invalid.to_string(),
        None => harness::validate::one_line(e),
    }
}

fn err(e: anyhow::Error) -> PyErr {
    Error::new_err(message(&e))
}

trait OrPy<T> {
    fn py(self) -> PyResult<T>;
}

impl<T, E: Into<anyhow::Error>> OrPy<T> for Result<T, E> {
    fn py(self) -> PyResult<T> {
        self.map_err(|e| err(e.into()))
    }
}

fn vector(name: &str, v: Vec<f64>, n: usize) -> PyResult<DVector<f64>> {
    if v.len() != n {
        return Err(Error::new_err(format!(
            "{name}: expected {n} values, got {}",
            v.len()
        )));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::new_err(format!(
            "{name}: value {i} is not finite ({})",
            v[i]
        )));
    }
    Ok(DVector::from_vec(v))
}

// Vectors and matrices cross as lists (rows of a matrix as lists): the Python package makes
// them NumPy arrays (python/ctbench/__init__.py). The `numpy` crate would do it here, but it
// changes the features of nalgebra's dependencies (num-complex, num-integer, matrixmultiply)
// in the workspace's test build, and the release binary's build would then compile nalgebra,
// faer and gemm again after the tests.
type Vector = Vec<f64>;
type Matrix = Vec<Vec<f64>>;

fn array1(v: &DVector<f64>) -> Vector {
    v.as_slice().to_vec()
}

fn array2(m: &DMatrix<f64>) -> Matrix {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Knots as the rows of a matrix (`width` columns; a missing knot is a row of NaN).
fn knots(rows: &[DVector<f64>], count: usize, width: usize) -> Matrix {
    (0..count)
        .map(|k| {
            (0..width)
                .map(|j| rows.get(k).map_or(f64::NAN, |r| r[j]))
                .collect()
        })
        .collect()
}

// --------------------------------------------------------------------------------------
// Robot
// --------------------------------------------------------------------------------------

/// A robot model: `Robot(name, base=None, locked=None)`.
#[pyclass(frozen, module = "ctbench")]
struct Robot {
    model: Model,
}

impl Robot {
    fn q(&self, q: Vec<f64>) -> PyResult<DVector<f64>> {
        vector("q", q, self.model.nq())
    }
    fn v(&self, name: &str, v: Vec<f64>) -> PyResult<DVector<f64>> {
        vector(name, v, self.model.nv())
    }
    fn frame(&self, name: &str) -> PyResult<usize> {
        self.model.frame_id(name).py()
    }
}

fn parse_base(base: Option<&str>) -> PyResult<Option<BaseKind>> {
    base.map(|b| {
        BaseKind::parse(b).ok_or_else(|| {
            Error::new_err(format!(
                "robot.base: unknown base '{b}' (expected none, planar or spatial)"
            ))
        })
    })
    .transpose()
}

/// `(R, p)` of a frame placement.
type Placement = (Matrix, Vector);

#[pymethods]
impl Robot {
    #[new]
    #[pyo3(signature = (name, base=None, locked=None))]
    fn new(
        name: &str,
        base: Option<&str>,
        locked: Option<BTreeMap<String, f64>>,
    ) -> PyResult<Self> {
        let request = RobotRequest {
            name_or_path: name.to_string(),
            base: parse_base(base)?,
            locked: locked.unwrap_or_default().into_iter().collect(),
        };
        let model = load_robot(&request).context("robot").py()?;
        Ok(Self { model })
    }

    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }
    #[getter]
    fn base(&self) -> &'static str {
        self.model.base.name()
    }
    #[getter]
    fn nq(&self) -> usize {
        self.model.nq()
    }
    #[getter]
    fn nv(&self) -> usize {
        self.model.nv()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.model.nu()
    }
    #[getter]
    fn total_mass(&self) -> f64 {
        self.model.total_mass()
    }
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joints.iter().map(|j| j.name.clone()).collect()
    }
    #[getter]
    fn actuated_joint_names(&self) -> Vec<String> {
        let j = &self.model.joints;
        self.model
            .actuated
            .iter()
            .map(|&i| j[i].name.clone())
            .collect()
    }
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frames.iter().map(|f| f.name.clone()).collect()
    }
    /// `{"lower", "upper", "velocity", "effort"}`: per joint, in q order.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let j = &self.model.joints;
        let col = |f: &dyn Fn(&robots::model::Joint) -> f64| {
            DVector::from_iterator(j.len(), j.iter().map(f))
        };
        d.set_item("lower", array1(&col(&|j| j.lower)))?;
        d.set_item("upper", array1(&col(&|j| j.upper)))?;
        d.set_item("velocity", array1(&col(&|j| j.velocity_limit)))?;
        d.set_item("effort", array1(&col(&|j| j.effort_limit)))?;
        Ok(d)
    }

    /// `(R, p)`: the world rotation (3 x 3) and position (3) of `frame` at `q`.
    fn frame_placement(&self, frame: &str, q: Vec<f64>) -> PyResult<Placement> {
        let (f, q) = (self.frame(frame)?, self.q(q)?);
        let mut data = Data::new(&self.model);
        forward_kinematics(&self.model, &mut data, &q);
        let x = frame_placement(&self.model, &data, f);
        let r = DMatrix::from_fn(3, 3, |i, j| x.rotation[(i, j)]);
        let p = DVector::from_column_slice(x.translation.as_slice());
        Ok((array2(&r), array1(&p)))
    }

    /// The world-aligned 6 x nv Jacobian of `frame`'s origin at `q` (linear rows first).
    fn frame_jacobian(&self, frame: &str, q: Vec<f64>) -> PyResult<Matrix> {
        let (f, q) = (self.frame(frame)?, self.q(q)?);
        let mut data = Data::new(&self.model);
        forward_kinematics(&self.model, &mut data, &q);
        let mut j = DMatrix::zeros(6, self.model.nv());
        frame_jacobian(&self.model, &data, f, &mut j);
        Ok(array2(&j))
    }

    /// Inverse dynamics `tau = M(q) qdd + b(q, qd)` (RNEA).
    fn rnea(&self, q: Vec<f64>, qd: Vec<f64>, qdd: Vec<f64>) -> PyResult<Vector> {
        let (q, qd, qdd) = (self.q(q)?, self.v("qd", qd)?, self.v("qdd", qdd)?);
        let mut data = Data::new(&self.model);
        Ok(array1(rnea(&self.model, &mut data, &q, &qd, &qdd)))
    }

    /// The joint-space inertia matrix `M(q)` (CRBA).
    fn mass_matrix(&self, q: Vec<f64>) -> PyResult<Matrix> {
        let q = self.q(q)?;
        let mut data = Data::new(&self.model);
        Ok(array2(crba(&self.model, &mut data, &q)))
    }

    /// The whole-body centre of mass at `q` (world frame).
    fn center_of_mass(&self, q: Vec<f64>) -> PyResult<Vector> {
        let q = self.q(q)?;
        let mut data = Data::new(&self.model);
        let c = center_of_mass(&self.model, &mut data, &q);
        Ok(array1(&DVector::from_column_slice(c.as_slice())))
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot('{}', base='{}', nq={}, nu={})",
            self.model.name,
            self.model.base.name(),
            self.model.nq(),
            self.model.nu()
        )
    }
}

// --------------------------------------------------------------------------------------
// Experiment text with overrides
// --------------------------------------------------------------------------------------

/// One step of a dotted path: a map key or a list index (`contacts[0].friction`).
fn path_steps(path: &str) -> PyResult<Vec<Result<String, usize>>> {
    let bad = || Error::new_err(format!("override '{path}': not a dotted field path"));
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, rest) = part.split_once('[').unwrap_or((part, ""));
        if key.is_empty() {
            return Err(bad());
        }
        out.push(Ok(key.to_string()));
        if !rest.is_empty() {
            for idx in rest.trim_end_matches(']').split("][") {
                out.push(Err(idx.parse().map_err(|_| bad())?));
            }
        }
    }
    Ok(out)
}

/// Sets `path` in the YAML tree to `value` (maps on the way are created).
fn set_path(tree: &mut Value, path: &str, value: Value) -> PyResult<()> {
    let mut node = tree;
    for step in path_steps(path)? {
        node = match step {
            Ok(key) => {
                if node.is_null() {
                    *node = Value::Mapping(Default::default());
                }
                let Value::Mapping(map) = node else {
                    return Err(Error::new_err(format!(
                        "override '{path}': '{key}' is under a value that is not a map"
                    )));
                };
                map.entry(Value::String(key)).or_insert(Value::Null)
            }
            Err(i) => match node {
                Value::Sequence(list) if i < list.len() => &mut list[i],
                _ => {
                    return Err(Error::new_err(format!(
                        "override '{path}': index {i} is not in a list here"
                    )))
                }
            },
        };
    }
    *node = value;
    Ok(())
}

/// The experiment text: `source` (a path, or with `is_text` a YAML or JSON document named
/// `name`) with the dotted `overrides` (a JSON object) applied.
fn experiment_text(source: &str, is_text: bool, overrides: &str) -> PyResult<(String, String)> {
    let (name, text) = if is_text {
        // A dict arrives as JSON: written out as block YAML, the text that error locations
        // and the provenance check read.
        let tree: Value = serde_yaml_ng::from_str(source).py()?;
        ("<dict>".to_string(), serde_yaml_ng::to_string(&tree).py()?)
    } else {
        let text = std::fs::read_to_string(source)
            .with_context(|| format!("reading {source}"))
            .py()?;
        (source.to_string(), text)
    };
    let overrides: BTreeMap<String, Value> = serde_json::from_str(overrides).py()?;
    if overrides.is_empty() {
        return Ok((name, text));
    }
    let mut tree: Value = serde_yaml_ng::from_str(&text)
        .with_context(|| format!("{name}: not YAML"))
        .py()?;
    for (path, value) in overrides {
        set_path(&mut tree, &path, value)?;
    }
    let text = serde_yaml_ng::to_string(&tree).py()?;
    Ok((format!("{name} (with overrides)"), text))
}

// --------------------------------------------------------------------------------------
// Segment and Solution
// --------------------------------------------------------------------------------------

/// One segment NLP posed as the `nlp` stage poses it (see the module docs).
#[pyclass(frozen, subclass, module = "ctbench")]
struct Segment {
    experiment: Experiment,
    model: Model,
    contacts: Vec<Contact>,
    output: OutputMap,
    obstacles: Vec<algorithms::waypoints::Obstacle>,
    start: DVector<f64>,
    target: DVector<f64>,
    settings: TrajoptSettings,
    joint_names: Vec<String>,
}

static SCRATCH: AtomicUsize = AtomicUsize::new(0);

/// The `model` and `start` stages of `experiment`, run as `ctbench run` runs them (their
/// recording goes to a scratch file that is removed): the model, the contacts, the output map
/// and the start state.
type Posed = (
    Model,
    Vec<Contact>,
    algorithms::srs::OutputMap,
    DVector<f64>,
);

fn model_and_start(experiment: &Experiment) -> anyhow::Result<Posed> {
    let scratch = std::env::temp_dir().join(format!(
        "ctbench-python-{}-{}.mcap",
        std::process::id(),
        SCRATCH.fetch_add(1, Ordering::Relaxed)
    ));
    let mut recorder = Recorder::create(&scratch)?;
    let dir = std::env::temp_dir();
    let seed = experiment.seeds.first().copied().unwrap_or(0);
    let mut ctx = RunContext::new(experiment, seed, &mut recorder, &dir, false);
    let mut run = || -> anyhow::Result<Posed> {
        let stages: [Box<dyn Stage>; 2] = [Box::new(ModelStage), Box::new(StartStage)];
        for mut stage in stages {
            if let Some(why) = stage.run(&mut ctx)?.message {
                bail!("{why}");
            }
        }
        let Output(output) = ctx
            .products
            .take::<Output>()
            .context("stages.nlp needs an `output:` section")?;
        let robot = ctx.products.take::<model::Robot>().context("no model")?;
        let StartState(start) = ctx
            .products
            .take::<StartState>()
            .context("no start state")?;
        Ok((robot.model, robot.contacts, output, start))
    };
    let result = run();
    drop(recorder);
    let _ = std::fs::remove_file(&scratch);
    result
}

/// A segment's solution: the trajectory as NumPy arrays and the solver's report.
#[pyclass(frozen, module = "ctbench")]
struct Solution {
    result: SegmentResult,
    target: DVector<f64>,
    verification: algorithms::trajopt::Verification,
    joint_names: Vec<String>,
}

fn status_name(s: NlpStatus) -> &'static str {
    match s {
        NlpStatus::Converged => "converged",
        NlpStatus::Infeasible => "infeasible",
        NlpStatus::IterationLimit => "iteration_limit",
        NlpStatus::Stalled => "stalled",
        NlpStatus::NumericalError => "numerical_error",
    }
}

#[pymethods]
impl Solution {
    /// `converged`, `infeasible`, `iteration_limit`, `stalled` or `numerical_error`.
    #[getter]
    fn status(&self) -> &'static str {
        status_name(self.result.status)
    }
    #[getter]
    fn converged(&self) -> bool {
        self.result.status == NlpStatus::Converged
    }
    #[getter]
    fn message(&self) -> String {
        self.result.message.clone()
    }
    #[getter]
    fn cost(&self) -> f64 {
        self.result.cost
    }
    #[getter]
    fn iterations(&self) -> usize {
        self.result.iterations
    }
    /// Wall time of the solve (s), problem setup and start check included.
    #[getter]
    fn solve_time(&self) -> f64 {
        self.result.wall_time.as_secs_f64()
    }
    #[getter]
    fn constraint_violation(&self) -> f64 {
        self.result.constraint_violation
    }
    #[getter]
    fn velocity_residual(&self) -> f64 {
        self.result.velocity_residual
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.result.dt
    }
    #[getter]
    fn knots(&self) -> usize {
        self.result.intervals()
    }
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.joint_names.clone()
    }
    #[getter]
    fn target(&self) -> Vector {
        array1(&self.target)
    }
    /// Knot times `k dt`, `k = 0..=N`.
    #[getter]
    fn t(&self) -> Vector {
        let n = self.result.intervals();
        array1(&DVector::from_fn(n + 1, |k, _| k as f64 * self.result.dt))
    }
    /// `(N + 1) x nq`.
    #[getter]
    fn q(&self) -> Matrix {
        let r = &self.result;
        knots(&r.q, r.q.len(), r.q[0].len())
    }
    /// `(N + 1) x nv`.
    #[getter]
    fn qd(&self) -> Matrix {
        let r = &self.result;
        knots(&r.qd, r.qd.len(), r.qd[0].len())
    }
    /// `(N + 1) x nu`; the last row is the holding torque with `end: rest`, NaN otherwise.
    #[getter]
    fn u(&self) -> Matrix {
        let r = &self.result;
        knots(&r.u, r.q.len(), r.u.first().map_or(0, |u| u.len()))
    }
    /// `(N + 1) x n_c` contact wrenches (the last row as for `u`).
    #[getter]
    fn f(&self) -> Matrix {
        let r = &self.result;
        knots(&r.f, r.q.len(), r.f.first().map_or(0, |f| f.len()))
    }
    /// `(N + 1) x n_y` outputs `f_y(q_k)`.
    #[getter]
    fn y(&self) -> Matrix {
        let r = &self.result;
        knots(&r.outputs, r.q.len(), r.outputs[0].len())
    }
    /// The independent check of `algorithms::trajopt::verify`, with the `nlp` stage's counter
    /// names (without the plan prefix): `verified`, `defect_max`, `phi_max`, `cone_max`, ...
    #[getter]
    fn verify<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let v = &self.verification;
        let d = PyDict::new(py);
        for (k, x) in [
            ("defect_max", v.dynamics_defect),
            ("phi_max", v.contact_error),
            ("cone_max", v.cone_violation),
            ("limits_max", v.limit_violation),
            ("obstacle_penetration", v.obstacle_penetration),
            ("end_speed", v.end_speed),
            ("hold_residual", v.hold_residual),
            ("com_margin", v.com_margin),
            ("cop_edge_min", v.margins.cop_edge_distance),
            ("friction_ratio_max", v.margins.friction_ratio),
            ("normal_force_min", v.margins.min_normal_force),
            ("joint_limit_distance_min", v.margins.joint_limit_distance),
            ("torque_use_max", v.margins.torque_use),
            ("wrench_jump_max", v.margins.wrench_jump),
        ] {
            d.set_item(k, x)?;
        }
        d.set_item("goal_error", v.goal_error)?;
        d.set_item("stops", v.stops)?;
        d.set_item("verified", v.passed())?;
        d.set_item("failures", v.failures.clone())?;
        Ok(d)
    }
    fn __repr__(&self) -> String {
        format!(
            "Solution(status='{}', cost={:.6e}, iterations={}, solve_time={:.4})",
            self.status(),
            self.result.cost,
            self.result.iterations,
            self.solve_time()
        )
    }
}

impl Segment {
    fn pose(experiment: Experiment) -> anyhow::Result<Segment> {
        let Some(nlp) = experiment.stages.nlp.clone() else {
            bail!("stages.nlp: a segment needs an `nlp` stage")
        };
        if nlp.plan != Plan::Segment {
            bail!(
                "stages.nlp.plan: a Segment poses the segment plan, not {:?}",
                nlp.plan
            );
        }
        if nlp.backend != Backend::InteriorPoint {
            bail!("stages.nlp.backend: the Python package solves with the interior point");
        }
        let (model, contacts, output, start) = model_and_start(&experiment)?;
        let output = trajopt_output(&output)?;
        let nv = model.nv();
        let y0 = output.value(&model, &start.rows(0, nv).into_owned());
        // The nlp stage's target and terminal set (harness::stages::nlp).
        let goal = experiment.goal.as_deref().map(DVector::from_column_slice);
        let target = nlp.segment_target(&y0, goal.as_ref())?;
        let mut settings = nlp.trajopt.clone();
        settings.terminal_tolerance.get_or_insert(GOAL_TOLERANCE);
        let obstacles = experiment
            .obstacles
            .iter()
            .map(|o| o.to_algorithms())
            .collect();
        let joint_names = model.joints.iter().map(|j| j.name.clone()).collect();
        Ok(Segment {
            experiment,
            model,
            contacts,
            output,
            obstacles,
            start,
            target,
            settings,
            joint_names,
        })
    }

    /// The contacts re-planned at the frames' poses at `q`, and `qd` less its contact velocity
    /// (the minimum-norm correction with `J_c qd = 0`).
    fn anchored(&self, x0: &DVector<f64>) -> anyhow::Result<(Vec<Contact>, DVector<f64>)> {
        let nv = self.model.nv();
        let q = x0.rows(0, nv).into_owned();
        let mut qd = x0.rows(nv, nv).into_owned();
        let contacts: Vec<Contact> = self
            .contacts
            .iter()
            .map(|c| {
                Contact::at_configuration(&self.model, &c.name, c.cone, &q)
                    .map_err(anyhow::Error::from)
            })
            .collect::<anyhow::Result<_>>()?;
        if contact_dim(&contacts) > 0 {
            let mut data = Data::new(&self.model);
            let terms = contact_terms(&self.model, &mut data, &contacts, &q, &qd);
            let j = terms.jacobian;
            let v = &j * &qd;
            let jjt = &j * j.transpose();
            if let Some(l) = jjt.clone().cholesky() {
                qd -= j.transpose() * l.solve(&v);
            } else {
                bail!("start: the contact Jacobian is singular; cannot anchor the contacts");
            }
        }
        let mut x = x0.clone();
        x.rows_mut(nv, nv).copy_from(&qd);
        Ok((contacts, x))
    }
}

#[pymethods]
impl Segment {
    /// `_Segment(source, is_text, overrides_json)`: see `ctbench.Segment`.
    #[new]
    fn new(py: Python<'_>, source: &str, is_text: bool, overrides: &str) -> PyResult<Self> {
        let (name, text) = experiment_text(source, is_text, overrides)?;
        py.detach(|| {
            let checked = check(&name, &text, &Selection::default())?;
            let Some(run) = checked.runs.into_iter().next() else {
                bail!("{name}: the file leaves no run");
            };
            Segment::pose(run.experiment)
        })
        .py()
    }

    /// The experiment as resolved (its YAML names), as JSON text.
    #[getter]
    fn experiment_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.experiment).py()
    }
    /// The segment's settings (`stages.nlp.trajopt`, the terminal tolerance filled in) as JSON.
    #[getter]
    fn settings_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.settings).py()
    }
    #[getter]
    fn robot(&self) -> Robot {
        Robot {
            model: self.model.clone(),
        }
    }
    /// The start state `[q_0; qd_0]` of the `start` stage.
    #[getter]
    fn start(&self) -> Vector {
        array1(&self.start)
    }
    #[getter]
    fn target(&self) -> Vector {
        array1(&self.target)
    }
    #[getter]
    fn knots(&self) -> usize {
        self.settings.knots
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.settings.dt
    }
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.joint_names.clone()
    }
    /// The output `f_y(q)`.
    fn output(&self, q: Vec<f64>) -> PyResult<Vector> {
        let q = vector("q", q, self.model.nq())?;
        Ok(array1(&self.output.value(&self.model, &q)))
    }

    /// Solves the segment; see `ctbench.Segment.solve`.
    #[pyo3(signature = (start=None, target=None, warm_start=None, shift=0, barrier=None, bound_push=None, anchor_contacts=false))]
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        py: Python<'_>,
        start: Option<Vec<f64>>,
        target: Option<Vec<f64>>,
        warm_start: Option<PyRef<'_, Solution>>,
        shift: usize,
        barrier: Option<f64>,
        bound_push: Option<f64>,
        anchor_contacts: bool,
    ) -> PyResult<Solution> {
        let nv = self.model.nv();
        let x0 = match start {
            Some(s) => vector("start", s, 2 * nv)?,
            None => self.start.clone(),
        };
        let target = match target {
            Some(t) => vector("target", t, self.target.len())?,
            None => self.target.clone(),
        };
        let guess = warm_start.map(|w| shifted_guess(&w.result, shift, &self.settings));
        let defaults = Restart::default();
        let restart = Restart {
            barrier: barrier.unwrap_or(defaults.barrier),
            bound_push: bound_push.unwrap_or(defaults.bound_push),
        };
        let s = &self.settings;
        py.detach(|| -> anyhow::Result<Solution> {
            let (contacts, x0) = if anchor_contacts {
                self.anchored(&x0)?
            } else {
                (self.contacts.clone(), x0)
            };
            let mut solver = InteriorPoint::new(s.nlp.clone())?.with_restart(restart)?;
            let (m, c, o, obs) = (&self.model, &contacts, &self.output, &self.obstacles);
            let result = match guess {
                None => solve_segment(m, c, o, obs, &x0, &target, s, &mut solver)?,
                Some(g) => solve_segment_from(m, c, o, obs, &x0, &target, s, &mut solver, g)?,
            };
            let tolerances = plan_tolerances(s, o.axes.len());
            let verification = verify(
                m,
                c,
                o,
                std::slice::from_ref(&result),
                obs,
                Some(&target),
                &tolerances,
            );
            Ok(Solution {
                result,
                target,
                verification,
                joint_names: self.joint_names.clone(),
            })
        })
        .py()
    }
}

// --------------------------------------------------------------------------------------
// Experiments
// --------------------------------------------------------------------------------------

/// Runs an experiment file as `ctbench run FILE --out OUT` does (its whole matrix, `jobs`
/// runs at a time) and returns the run directories, in the matrix's order. The sweep's
/// SIGINT/SIGTERM handlers are the interpreter's again afterwards.
#[pyfunction]
#[pyo3(signature = (source, out, is_text=false, overrides="{}", jobs=1))]
fn run_experiment(
    py: Python<'_>,
    source: &str,
    out: PathBuf,
    is_text: bool,
    overrides: &str,
    jobs: usize,
) -> PyResult<Vec<PathBuf>> {
    let (name, text) = experiment_text(source, is_text, overrides)?;
    py.detach(|| -> anyhow::Result<Vec<PathBuf>> {
        let checked = check(&name, &text, &Selection::default())?;
        let options = harness::runner::RunOptions {
            out: out.clone(),
            jobs: jobs.max(1),
            resume: false,
            progress: false,
            shard: None,
        };
        let saved = SavedSignals::save();
        let summary = harness::runner::run_sweep(&checked.runs, &options);
        drop(saved);
        let summary = summary?;
        let runs =
            harness::runner::experiment_dir(&out, &checked.file.base.experiment).join("runs");
        Ok(summary
            .records
            .iter()
            .map(|r| runs.join(&r.run_id))
            .collect())
    })
    .py()
}

/// The SIGINT and SIGTERM actions, put back when dropped.
struct SavedSignals([(libc::c_int, libc::sigaction); 2]);

impl SavedSignals {
    fn save() -> Self {
        let get = |s| unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(s, std::ptr::null(), &mut old);
            (s, old)
        };
        Self([get(libc::SIGINT), get(libc::SIGTERM)])
    }
}

impl Drop for SavedSignals {
    fn drop(&mut self) {
        for (s, old) in &self.0 {
            unsafe {
                libc::sigaction(*s, old, std::ptr::null_mut());
            }
        }
    }
}

/// The version of the package (the workspace's).
const VERSION: &str = env!("CARGO_PKG_VERSION");

#[pymodule]
fn _ctbench(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", VERSION)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add_class::<Robot>()?;
    m.add_class::<Segment>()?;
    m.add_class::<Solution>()?;
    m.add_function(wrap_pyfunction!(run_experiment, m)?)?;
    Ok(())
}
