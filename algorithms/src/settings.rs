//! The error of a setting out of range, one type for every settings struct of the crate
//! (the SRS's, the POMDP solvers' and the waypoint model's, reachability's): the field, as
//! written in an experiment file's section, and what is wrong with its value. Each settings
//! struct lists all of its problems (`problems()`, through [`Checks`]), so that a file with
//! several is told of every one at once; `validate()` is the first of them.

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

/// Collects every out-of-range setting of one settings value, rather than stopping at the
/// first.
#[derive(Debug, Default)]
pub struct Checks(Vec<SettingsError>);

impl Checks {
    /// Records `reason` at `field` unless `ok`.
    pub fn require(&mut self, ok: bool, field: &'static str, reason: &str) {
        if !ok {
            self.0.push(SettingsError::new(field, reason));
        }
    }

    /// `x` finite and `> 0`.
    pub fn positive(&mut self, field: &'static str, x: f64, reason: &str) {
        self.require(x.is_finite() && x > 0.0, field, reason);
    }

    /// `x` finite and `>= 0`.
    pub fn non_negative(&mut self, field: &'static str, x: f64, reason: &str) {
        self.require(x.is_finite() && x >= 0.0, field, reason);
    }

    /// Adds the problems of a nested settings value, each field renamed by `at`.
    pub fn nested(
        &mut self,
        problems: Vec<SettingsError>,
        at: impl Fn(&'static str) -> &'static str,
    ) {
        self.0.extend(problems.into_iter().map(|e| SettingsError {
            field: at(e.field),
            ..e
        }));
    }

    pub fn into_problems(self) -> Vec<SettingsError> {
        self.0
    }
}

/// The first of `problems`, as a `Result`.
pub fn first(problems: Vec<SettingsError>) -> Result<(), SettingsError> {
    match problems.into_iter().next() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_keep_every_problem_in_order() {
        let mut c = Checks::default();
        c.require(true, "a", "fine");
        c.positive("b", 0.0, "must be > 0");
        c.non_negative("c", f64::NAN, "must be >= 0");
        c.nested(vec![SettingsError::new("d", "bad")], |_| "inner.d");
        let p = c.into_problems();
        let fields: Vec<&str> = p.iter().map(|e| e.field).collect();
        assert_eq!(fields, ["b", "c", "inner.d"]);
        assert_eq!(first(p), Err(SettingsError::new("b", "must be > 0")));
        assert_eq!(first(Vec::new()), Ok(()));
    }
}
