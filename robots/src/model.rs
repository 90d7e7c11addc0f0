//! The immutable kinematic tree built from a URDF.
//!
//! Like Pinocchio, a [`Model`] holds the constants and a [`crate::Data`] holds the scratch space
//! of the algorithms. Every movable joint has one degree of freedom, so a body, its joint, and
//! its index in `q` and `qd` coincide (`nq = nv`). Bodies are numbered so that a parent always
//! comes before its children.
//!
//! - Fixed joints (and locked joints, held at a given value) are fused: the child link's inertia
//!   is added to the body that carries it, and the link keeps a [`Frame`].
//! - A floating base is a chain of virtual joints, so that `nq = nv` as in the paper:
//!   [`BaseKind::Planar`] is prismatic x, prismatic z, revolute y; [`BaseKind::Spatial`] is
//!   prismatic x, y, z, then revolute z, y, x (ZYX Euler angles), each in the frame of the one
//!   before, attached to the URDF root link. A URDF may also contain its virtual joints itself
//!   (one-leg Draco); it is then loaded with [`BaseKind::None`].
//! - Links rigidly attached to the world count for the total mass and the COM only.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;

use nalgebra::{DVector, Matrix3, Vector3};

use crate::error::ModelError;
use crate::spatial::{axis_angle, rpy_matrix, Inertia, Se3};

/// Index of a frame in [`Model::frames`].
pub type FrameId = usize;

/// The kind of a one-degree-of-freedom joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    /// A revolute joint without position limits.
    Continuous,
    Prismatic,
}

impl JointKind {
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }

    pub fn is_prismatic(&self) -> bool {
        matches!(self, JointKind::Prismatic)
    }
}

/// The virtual floating base added in front of a fixed-root URDF.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BaseKind {
    /// No base: the URDF root is welded to the world (or the URDF has its own virtual joints).
    None,
    /// Sagittal plane: `base_x`, `base_z` (prismatic), `base_ry` (revolute).
    Planar,
    /// `base_x`, `base_y`, `base_z` (prismatic), `base_rz`, `base_ry`, `base_rx` (ZYX Euler).
    Spatial,
}

impl BaseKind {
    pub fn name(&self) -> &'static str {
        match self {
            BaseKind::None => "none",
            BaseKind::Planar => "planar",
            BaseKind::Spatial => "spatial",
        }
    }

    pub fn parse(s: &str) -> Option<BaseKind> {
        match s {
            "none" => Some(BaseKind::None),
            "planar" => Some(BaseKind::Planar),
            "spatial" => Some(BaseKind::Spatial),
            _ => None,
        }
    }

    /// The virtual joints of the base: name, kind, unit axis.
    fn chain(&self) -> &'static [(&'static str, JointKind, [f64; 3])] {
        const P: JointKind = JointKind::Prismatic;
        const R: JointKind = JointKind::Continuous;
        match self {
            BaseKind::None => &[],
            BaseKind::Planar => &[
                ("base_x", P, [1., 0., 0.]),
                ("base_z", P, [0., 0., 1.]),
                ("base_ry", R, [0., 1., 0.]),
            ],
            BaseKind::Spatial => &[
                ("base_x", P, [1., 0., 0.]),
                ("base_y", P, [0., 1., 0.]),
                ("base_z", P, [0., 0., 1.]),
                ("base_rz", R, [0., 0., 1.]),
                ("base_ry", R, [0., 1., 0.]),
                ("base_rx", R, [1., 0., 0.]),
            ],
        }
    }
}

/// A movable joint and the body it carries.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Parent body; `None` is the world.
    pub parent: Option<usize>,
    /// Placement of the joint frame in the parent body frame at zero joint position.
    pub placement: Se3<f64>,
    /// Unit joint axis in the joint frame.
    pub axis: Vector3<f64>,
    /// The body's inertia, with every fused fixed link, in the body (joint) frame.
    pub inertia: Inertia<f64>,
    pub lower: f64,
    pub upper: f64,
    pub velocity_limit: f64,
    pub effort_limit: f64,
    /// Whether a motor drives the joint (virtual base joints are unactuated).
    pub actuated: bool,
    pub parent_link: String,
    pub child_link: String,
}

/// A named frame rigidly attached to a body (or to the world).
#[derive(Clone, Debug)]
pub struct Frame {
    pub name: String,
    /// `None` is the world.
    pub body: Option<usize>,
    /// Placement in the body frame.
    pub placement: Se3<f64>,
    /// The URDF link the frame belongs to, and its placement in that link's frame.
    pub link: String,
    pub link_placement: Se3<f64>,
}

/// An extra frame requested on top of the URDF's links and fixed joints.
#[derive(Clone, Debug)]
pub struct FrameSpec {
    pub name: String,
    pub link: String,
    pub placement: Se3<f64>,
}

/// How to turn a URDF into a model.
#[derive(Clone, Debug)]
pub struct ModelOptions {
    pub base: BaseKind,
    /// Joints held fixed at the given positions (a reduced model).
    pub locked: Vec<(String, f64)>,
    /// URDF joints that no motor drives (for example a URDF's own virtual base joints).
    pub unactuated: Vec<String>,
    pub extra_frames: Vec<FrameSpec>,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            base: BaseKind::None,
            locked: Vec::new(),
            unactuated: Vec::new(),
            extra_frames: Vec::new(),
        }
    }
}

/// The immutable robot model.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    /// The URDF file the model came from, when it came from a file.
    pub source: Option<PathBuf>,
    pub base: BaseKind,
    pub root_link: String,
    pub joints: Vec<Joint>,
    pub frames: Vec<Frame>,
    /// Links welded to the world: they add to the total mass and the COM only.
    pub world_inertia: Inertia<f64>,
    pub gravity: Vector3<f64>,
    /// Indices of the actuated joints, in q order (the selection matrix `S`).
    pub actuated: Vec<usize>,
    frame_index: HashMap<String, FrameId>,
    /// What the URDF gets wrong without preventing its use (see [`Model::warnings`]).
    load_warnings: Vec<String>,
}

impl Model {
    /// Parses URDF text; `source_name` names it in error messages.
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        options: &ModelOptions,
    ) -> Result<Model, ModelError> {
        let robot = parse_urdf(text, source_name)?;
        Model::from_urdf_robot(&robot, source_name, options)
    }

    /// Builds the model of a parsed URDF.
    pub fn from_urdf_robot(
        robot: &urdf_rs::Robot,
        source_name: &str,
        options: &ModelOptions,
    ) -> Result<Model, ModelError> {
        Builder::new(robot, source_name, options)?.build()
    }

    pub fn nq(&self) -> usize {
        self.joints.len()
    }

    pub fn nv(&self) -> usize {
        self.joints.len()
    }

    /// Number of actuated joints, `n_u`.
    pub fn nu(&self) -> usize {
        self.actuated.len()
    }

    /// The effort limits of the actuated joints, in the order of `u` (`|u_k| <= effort_k`).
    pub fn effort_limits(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.nu(),
            self.actuated.iter().map(|&j| self.joints[j].effort_limit),
        )
    }

    /// Whether joint `j` is a world translation: prismatic, with prismatic ancestors only (a
    /// floating base's `x`, `y`, `z`). Its axis is then fixed in the world, and `q_j` moves its
    /// subtree rigidly along it, so under uniform gravity no term that depends on relative
    /// placements (inverse dynamics, contact Jacobians and wrench cones, their derivatives)
    /// changes with `q_j`.
    pub fn is_world_translation(&self, j: usize) -> bool {
        let mut joint = Some(j);
        while let Some(i) = joint {
            if !self.joints[i].kind.is_prismatic() {
                return false;
            }
            joint = self.joints[i].parent;
        }
        true
    }

    pub fn total_mass(&self) -> f64 {
        self.world_inertia.mass + self.joints.iter().map(|j| j.inertia.mass).sum::<f64>()
    }

    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frame_index
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownFrame {
                robot: self.name.clone(),
                frame: name.to_string(),
            })
    }

    pub fn joint_index(&self, name: &str) -> Result<usize, ModelError> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .ok_or_else(|| ModelError::UnknownJoint {
                robot: self.name.clone(),
                joint: name.to_string(),
            })
    }

    /// A configuration drawn by `uniform(lo, hi)`: each joint inside its position limits when
    /// they are finite and span less than 10 (radians or metres), else in `[-1, 1]` (base
    /// translations, and base angles well inside the Euler singularity at pitch +-pi/2).
    /// The caller's `uniform` brings the randomness, so this crate needs no RNG.
    pub fn random_configuration(&self, mut uniform: impl FnMut(f64, f64) -> f64) -> DVector<f64> {
        DVector::from_iterator(
            self.nq(),
            self.joints.iter().map(|j| {
                if j.lower.is_finite()
                    && j.upper.is_finite()
                    && j.upper > j.lower
                    && j.upper - j.lower < 10.0
                {
                    uniform(j.lower, j.upper)
                } else {
                    uniform(-1.0, 1.0)
                }
            }),
        )
    }

    /// Warnings about the model that do not prevent its use: link inertias that break the
    /// triangle inequality ([`check_triangle_inequality`]), and actuated joints whose effort
    /// or velocity limit is zero (URDF's default when `<limit>` is missing), which a torque-
    /// or velocity-limited plan cannot move.
    pub fn warnings(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .load_warnings
            .iter()
            .map(|w| format!("robot '{}': {w}", self.name))
            .collect();
        for j in self.joints.iter().filter(|j| j.actuated) {
            for (what, value) in [("effort", j.effort_limit), ("velocity", j.velocity_limit)] {
                if value == 0.0 {
                    out.push(format!(
                        "robot '{}': joint '{}' has a zero {what} limit",
                        self.name, j.name
                    ));
                }
            }
        }
        out
    }

    /// Checks a vector's length against `nv`.
    pub fn check_len(&self, what: &str, len: usize) -> Result<(), ModelError> {
        if len != self.nv() {
            return Err(ModelError::Dimension {
                what: what.to_string(),
                expected: self.nv(),
                got: len,
            });
        }
        Ok(())
    }
}

/// Parses URDF text. A malformed document is reported at its line and column (urdf-rs's own
/// messages carry no position, so the XML is checked with `roxmltree` first).
pub fn parse_urdf(text: &str, source_name: &str) -> Result<urdf_rs::Robot, ModelError> {
    if let Err(e) = roxmltree::Document::parse(text) {
        let pos = e.pos();
        return Err(ModelError::Urdf {
            source_name: format!("{source_name}:{}:{}", pos.row, pos.col),
            message: crate::error::one_line(&e.to_string()),
        });
    }
    urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf {
        source_name: source_name.to_string(),
        message: e
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    })
}

struct Builder<'a> {
    robot: &'a urdf_rs::Robot,
    source: &'a str,
    options: &'a ModelOptions,
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    world_inertia: Inertia<f64>,
    warnings: Vec<String>,
}

impl<'a> Builder<'a> {
    fn new(
        robot: &'a urdf_rs::Robot,
        source: &'a str,
        options: &'a ModelOptions,
    ) -> Result<Self, ModelError> {
        let mut links = HashMap::new();
        for link in &robot.links {
            if links.insert(link.name.as_str(), link).is_some() {
                return Err(ModelError::invalid(
                    source,
                    format!("link '{}' is defined twice", link.name),
                ));
            }
        }
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for joint in &robot.joints {
            for end in [&joint.parent.link, &joint.child.link] {
                if !links.contains_key(end.as_str()) {
                    return Err(ModelError::invalid(
                        source,
                        format!(
                            "joint '{}' names link '{}', which is not defined",
                            joint.name, end
                        ),
                    ));
                }
            }
            children
                .entry(joint.parent.link.as_str())
                .or_default()
                .push(joint);
        }
        Ok(Self {
            robot,
            source,
            options,
            links,
            children,
            joints: Vec::new(),
            frames: Vec::new(),
            world_inertia: Inertia::zero(),
            warnings: Vec::new(),
        })
    }

    fn root_link(&self) -> Result<&'a str, ModelError> {
        let child_links: HashSet<&str> = self
            .robot
            .joints
            .iter()
            .map(|j| j.child.link.as_str())
            .collect();
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !child_links.contains(l))
            .collect();
        match roots.as_slice() {
            [root] => Ok(root),
            [] => Err(ModelError::invalid(
                self.source,
                "no root link: the joints form a cycle".into(),
            )),
            many => Err(ModelError::invalid(
                self.source,
                format!("several root links: {}", many.join(", ")),
            )),
        }
    }

    fn build(mut self) -> Result<Model, ModelError> {
        for (name, _) in &self.options.locked {
            if !self.robot.joints.iter().any(|j| &j.name == name) {
                return Err(ModelError::invalid(
                    self.source,
                    format!("locked joint '{name}' is not in the URDF"),
                ));
            }
        }
        for name in &self.options.unactuated {
            if !self.robot.joints.iter().any(|j| &j.name == name) {
                return Err(ModelError::invalid(
                    self.source,
                    format!("unactuated joint '{name}' is not in the URDF"),
                ));
            }
        }
        let root = self.root_link()?;
        let mut root_body = None;
        for (name, kind, axis) in self.options.base.chain() {
            self.joints.push(Joint {
                name: name.to_string(),
                kind: *kind,
                parent: root_body,
                placement: Se3::identity(),
                axis: Vector3::from(*axis),
                inertia: Inertia::zero(),
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                velocity_limit: f64::INFINITY,
                effort_limit: 0.0,
                actuated: false,
                parent_link: if root_body.is_none() {
                    "world".into()
                } else {
                    self.joints.last().unwrap().child_link.clone()
                },
                child_link: format!("{name}_link"),
            });
            root_body = Some(self.joints.len() - 1);
        }
        if let Some(last) = self.joints.last_mut() {
            last.child_link = root.to_string();
        }
        self.visit_link(root, root_body, Se3::identity())?;
        self.add_extra_frames()?;

        let mut frame_index = HashMap::new();
        for (id, frame) in self.frames.iter().enumerate() {
            if frame_index.insert(frame.name.clone(), id).is_some() {
                return Err(ModelError::invalid(
                    self.source,
                    format!("frame name '{}' is used twice", frame.name),
                ));
            }
        }
        let actuated = self
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.actuated)
            .map(|(i, _)| i)
            .collect();
        Ok(Model {
            name: self.robot.name.clone(),
            source: None,
            base: self.options.base,
            root_link: root.to_string(),
            joints: self.joints,
            frames: self.frames,
            world_inertia: self.world_inertia,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            actuated,
            frame_index,
            load_warnings: self.warnings,
        })
    }

    /// Adds `link` (carried by `body` at `placement`) and everything below it.
    fn visit_link(
        &mut self,
        link_name: &'a str,
        body: Option<usize>,
        placement: Se3<f64>,
    ) -> Result<(), ModelError> {
        let link = self.links[link_name];
        let inertia = link_inertia(link).map_err(|m| ModelError::invalid(self.source, m))?;
        if let Err(w) = check_triangle_inequality(&link_rotational_inertia(link)) {
            self.warnings.push(format!("link '{}': {w}", link.name));
        }
        let moved = placement.act_inertia(&inertia);
        match body {
            Some(b) => self.joints[b].inertia = self.joints[b].inertia.add(&moved),
            None => self.world_inertia = self.world_inertia.add(&moved),
        }
        self.frames.push(Frame {
            name: link_name.to_string(),
            body,
            placement,
            link: link_name.to_string(),
            link_placement: Se3::identity(),
        });
        let children = self.children.get(link_name).cloned().unwrap_or_default();
        for joint in children {
            let origin = placement.compose(&Se3::new(
                rpy_matrix(&joint.origin.rpy.0),
                Vector3::from(joint.origin.xyz.0),
            ));
            let child = joint.child.link.as_str();
            let locked = self
                .options
                .locked
                .iter()
                .find(|(n, _)| n == &joint.name)
                .map(|(_, v)| *v);
            let kind = match joint.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
                urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
                urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                ref other => {
                    return Err(ModelError::invalid(
                        self.source,
                        format!(
                            "joint '{}': type {:?} is not supported (use virtual joint chains)",
                            joint.name, other
                        ),
                    ))
                }
            };
            let axis = Vector3::from(joint.axis.xyz.0);
            if kind.is_some() && axis.norm() < 1e-12 {
                return Err(ModelError::invalid(
                    self.source,
                    format!("joint '{}': zero axis", joint.name),
                ));
            }
            let axis = if kind.is_some() {
                axis.normalize()
            } else {
                axis
            };
            match (kind, locked) {
                (None, _) | (Some(_), Some(_)) => {
                    let motion = match (kind, locked) {
                        (Some(k), Some(value)) => joint_motion(k, &axis, value),
                        _ => Se3::identity(),
                    };
                    let child_placement = origin.compose(&motion);
                    if joint.name != child {
                        self.frames.push(Frame {
                            name: joint.name.clone(),
                            body,
                            placement: child_placement,
                            link: child.to_string(),
                            link_placement: Se3::identity(),
                        });
                    }
                    self.visit_link(child, body, child_placement)?;
                }
                (Some(kind), None) => {
                    let (lower, upper) = match kind {
                        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                        _ => (joint.limit.lower, joint.limit.upper),
                    };
                    self.joints.push(Joint {
                        name: joint.name.clone(),
                        kind,
                        parent: body,
                        placement: origin,
                        axis,
                        inertia: Inertia::zero(),
                        lower,
                        upper,
                        velocity_limit: joint.limit.velocity,
                        effort_limit: joint.limit.effort,
                        actuated: !self.options.unactuated.contains(&joint.name),
                        parent_link: joint.parent.link.clone(),
                        child_link: child.to_string(),
                    });
                    let new_body = self.joints.len() - 1;
                    self.visit_link(child, Some(new_body), Se3::identity())?;
                }
            }
        }
        Ok(())
    }

    fn add_extra_frames(&mut self) -> Result<(), ModelError> {
        for spec in &self.options.extra_frames {
            let link_frame = self
                .frames
                .iter()
                .find(|f| f.name == spec.link && f.link == spec.link)
                .cloned();
            let Some(link_frame) = link_frame else {
                return Err(ModelError::invalid(
                    self.source,
                    format!(
                        "extra frame '{}': link '{}' is not in the URDF",
                        spec.name, spec.link
                    ),
                ));
            };
            self.frames.push(Frame {
                name: spec.name.clone(),
                body: link_frame.body,
                placement: link_frame.placement.compose(&spec.placement),
                link: spec.link.clone(),
                link_placement: spec.placement,
            });
        }
        Ok(())
    }
}

/// The motion of a one-DoF joint at position `q`, as a transform of the joint frame.
pub fn joint_motion(kind: JointKind, axis: &Vector3<f64>, q: f64) -> Se3<f64> {
    if kind.is_prismatic() {
        Se3::new(Matrix3::identity(), axis * q)
    } else {
        Se3::new(axis_angle(axis, q), Vector3::zeros())
    }
}

/// Tolerance of the inertia checks: relative to the largest principal moment, with an
/// absolute floor (kg m^2) for the tiny placeholder links of CAD exports written with a few
/// digits (example-robot-data's TIAGo has an antenna at -3.5e-8). Chosen here.
pub const INERTIA_TOLERANCE: (f64, f64) = (1e-6, 1e-7);

fn principal_moments(about_com: &Matrix3<f64>) -> ([f64; 3], f64) {
    let mut m: Vec<f64> = about_com.symmetric_eigenvalues().iter().copied().collect();
    m.sort_by(f64::total_cmp);
    let tol = (INERTIA_TOLERANCE.0 * m[2].abs()).max(INERTIA_TOLERANCE.1);
    ([m[0], m[1], m[2]], tol)
}

/// Checks a link's rotational inertia about its COM (a URDF gives six values, so it is
/// symmetric by construction; the check is for callers that build a matrix): symmetric and
/// positive semi-definite within [`INERTIA_TOLERANCE`]. A negative principal moment (for
/// example a negative diagonal entry) is no rigid body's: the URDF is rejected.
pub fn check_rotational_inertia(about_com: &Matrix3<f64>) -> Result<(), String> {
    if (about_com - about_com.transpose()).abs().max() > 0.0 {
        return Err("the inertia matrix is not symmetric".into());
    }
    let (m, tol) = principal_moments(about_com);
    if m[0] < -tol {
        return Err(format!(
            "the inertia matrix is not positive semi-definite (principal moments {:.6e}, {:.6e}, {:.6e})",
            m[0], m[1], m[2]
        ));
    }
    Ok(())
}

/// The triangle inequality of the principal moments `I1 + I2 >= I3` (MuJoCo's rule: a rigid
/// body's inertia satisfies it), within [`INERTIA_TOLERANCE`]. **Departure from MuJoCo**, which
/// rejects such a body unless `balanceinertia` is set: here a violation is a warning of
/// [`Model::warnings`], because many published URDFs have one (12 of example-robot-data's 69,
/// ANYmal, Go1, PR2 and the Allegro hand among them: placeholder or CAD-rounded inertias that
/// Pinocchio loads), and the algorithms need only a positive semi-definite inertia.
pub fn check_triangle_inequality(about_com: &Matrix3<f64>) -> Result<(), String> {
    let (m, tol) = principal_moments(about_com);
    if m[0] + m[1] < m[2] - tol {
        return Err(format!(
            "the principal moments {:.6e}, {:.6e}, {:.6e} violate the triangle inequality I1 + I2 >= I3",
            m[0], m[1], m[2]
        ));
    }
    Ok(())
}

/// A link's rotational inertia about its COM, in the inertial frame, as the URDF gives it.
fn link_rotational_inertia(link: &urdf_rs::Link) -> Matrix3<f64> {
    let i = &link.inertial.inertia;
    Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    )
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia<f64>, String> {
    let inertial = &link.inertial;
    let m = inertial.mass.value;
    let i = &inertial.inertia;
    let values = [m, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if values.iter().any(|v| !v.is_finite()) || m < 0.0 {
        return Err(format!(
            "link '{}': <inertial> has a negative or non-finite value",
            link.name
        ));
    }
    let about_com = link_rotational_inertia(link);
    check_rotational_inertia(&about_com).map_err(|e| format!("link '{}': {e}", link.name))?;
    let r = rpy_matrix(&inertial.origin.rpy.0);
    Ok(Inertia::from_com(
        m,
        Vector3::from(inertial.origin.xyz.0),
        r * about_com * r.transpose(),
    ))
}
