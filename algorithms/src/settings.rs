//! The error of a setting out of range, one type for every settings struct of the crate
//! (the SRS's, the POMDP solvers' and the waypoint model's, reachability's): the field, as
//! written in an experiment file's section, and what is wrong with its value.

/// A setting out of range: its field and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid setting `{field}`: {reason}")]
pub struct SettingsError {
    pub field: &'static str,
    pub reason: String,
}

impl SettingsError {
    pub fn new(field: &'static str, reason: impl Into<String>) -> Self {
        Self {
            field,
            reason: reason.into(),
        }
    }
}
