//! Errors of model loading and of the dynamics entry points.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ModelError {
    /// The URDF could not be read or parsed.
    #[error("{source_name}: invalid URDF: {message}")]
    Urdf {
        source_name: String,
        message: String,
    },
    #[error("robot '{robot}' has no frame '{frame}'")]
    UnknownFrame { robot: String, frame: String },
    #[error("robot '{robot}' has no joint '{joint}'")]
    UnknownJoint { robot: String, joint: String },
    #[error("unknown robot '{name}': expected a URDF path or one of: {known}")]
    UnknownRobot { name: String, known: String },
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension {
        what: String,
        expected: usize,
        got: usize,
    },
    #[error("robot '{name}' needs the PyPI package example-robot-data: {detail}")]
    RobotDataNotFound { name: String, detail: String },
    /// A linear system of the dynamics is singular (for example dependent contact rows).
    #[error("{what} is singular")]
    Singular { what: String },
}

impl ModelError {
    pub(crate) fn invalid(source_name: &str, message: String) -> Self {
        ModelError::Urdf {
            source_name: source_name.to_string(),
            message: one_line(&message),
        }
    }
}

/// A message on one line: line breaks (from names or text quoted out of a file) escaped.
pub(crate) fn one_line(message: &str) -> String {
    message.replace('\r', "\\r").replace('\n', "\\n")
}
