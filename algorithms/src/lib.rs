//! The paper's algorithms, independent of files and configuration formats.
//!
//! - [`qp`]: the small-QP layer (a trait, a dense dual active-set solver, a Clarabel adapter).
//! - [`pomdp`]: POMDP models, the Cassandra `.pomdp` format, point-based value iteration, QMDP.
//! - [`srs`]: the samplewise reachable set (Section 4.1: projection, eq. 14 feasibility).
//! - [`holdability`]: can a configuration be held at rest (static equilibrium under the CWC and
//!   the torque limits); [`balance`]: the best static-balance margin over the configurations
//!   with a given output.
//! - [`ellipsoid`]: the second-order output ellipsoid and chi-square quantiles (Section 4.2).
//! - [`nlp`]: the NLP solver trait and its backends.
//! - [`reachability`]: forward reachable sets (Section 6): full-state and boundary-state
//!   propagation (Algorithm 1), epsilon-RandUP, and the sequential analysis between waypoints.
//! - [`waypoints`]: the paper's waypoint POMDP (Section 5) on a grid of output cells, and its planner.
//! - [`trajopt`]: direct transcription of eq. 36, staged (Algorithm 2) and single solves.

pub mod balance;
pub mod ellipsoid;
pub mod holdability;
pub mod nlp;
pub mod pomdp;
pub mod qp;
pub mod reachability;
pub mod settings;
mod small_linalg;
pub mod srs;
pub mod trajopt;
pub mod waypoints;
