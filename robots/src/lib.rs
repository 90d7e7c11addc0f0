//! Robot models and rigid-body dynamics with contacts.
//!
//! - [`model`]: URDF -> an immutable [`Model`] (one-DoF joints, virtual floating bases, locked
//!   joints, frames); [`catalogue`] resolves robots by name.
//! - [`dynamics`]: forward kinematics, RNEA, CRBA, frame Jacobians, `Jdot qd`, COM, on a
//!   [`Data`] scratch space, generic over the scalar.
//! - [`derivatives`]: exact Jacobians of any of these by dual numbers.
//! - [`analytic`]: analytic derivatives of RNEA and of contact wrench terms (Carpentier and
//!   Mansard), generic over the scalar.
//! - [`contact`]: contact pose errors, contact Jacobians and wrench cones (eqs. 4, 6, 37).
//! - [`discrete`]: the discrete contact dynamics `f_D` (eq. 3) and the contact-consistency rule.

pub mod analytic;
pub mod catalogue;
pub mod contact;
pub mod derivatives;
pub mod discrete;
pub mod dynamics;
pub mod error;
pub mod model;
pub mod spatial;

pub use catalogue::{load_robot, RobotRequest};
pub use contact::{Contact, ContactTerms, WrenchCone};
pub use dynamics::Data;
pub use error::ModelError;
pub use model::{BaseKind, FrameId, JointKind, Model, ModelOptions};
