//! Numeric fields of a case addressed by dot path (`valves.rv1.diameter`): the design
//! variables of a study.

use super::{Budget, Case, CaseError};

/// A dot path that does not name a numeric field of the case.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("`{0}` is not a field of the case")]
    Unknown(String),
    #[error("`{0}` is not a number")]
    NotNumeric(String),
    #[error("setting `{path}` to {value} gives an invalid case: {reason}")]
    Invalid {
        path: String,
        value: f64,
        reason: String,
    },
}

/// A validated dot path to a numeric case field.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct StudyPath(String);

impl StudyPath {
    /// Check that `path` names a numeric field of `case`.
    pub fn parse(case: &Case, path: &str) -> Result<StudyPath, PathError> {
        case.number_at(path)?;
        Ok(StudyPath(path.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

fn pointer(path: &str) -> String {
    path.split('.').fold(String::new(), |mut acc, part| {
        acc.push('/');
        acc.push_str(part);
        acc
    })
}

impl Case {
    /// The value of the numeric field at `path`.
    pub fn number_at(&self, path: &str) -> Result<f64, PathError> {
        let value = serde_json::to_value(self).map_err(|_| PathError::Unknown(path.into()))?;
        match value.pointer(&pointer(path)) {
            None => Err(PathError::Unknown(path.into())),
            Some(v) => v.as_f64().ok_or_else(|| PathError::NotNumeric(path.into())),
        }
    }

    /// A copy of the case with the numeric field at `path` set to `value`, validated
    /// against `budget`.
    pub fn with_number(&self, path: &str, value: f64, budget: &Budget) -> Result<Case, PathError> {
        let mut doc = serde_json::to_value(self).map_err(|_| PathError::Unknown(path.into()))?;
        let slot = doc
            .pointer_mut(&pointer(path))
            .ok_or_else(|| PathError::Unknown(path.into()))?;
        if !(slot.is_number() || slot.is_null()) {
            return Err(PathError::NotNumeric(path.into()));
        }
        *slot = serde_json::Number::from_f64(value)
            .map(serde_json::Value::Number)
            .ok_or_else(|| PathError::Invalid {
                path: path.into(),
                value,
                reason: "not a finite number".into(),
            })?;
        Case::from_value(doc, budget).map_err(|e| PathError::Invalid {
            path: path.into(),
            value,
            reason: match e {
                CaseError::Syntax(s) => s,
                CaseError::Invalid(errs) => errs.to_string(),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn get_and_set() {
        let c = Case::reference();
        assert_eq!(c.number_at("valves.rv1.diameter").unwrap(), 0.03);
        let d = c
            .with_number("valves.rv1.diameter", 0.04, &Budget::default())
            .unwrap();
        assert_eq!(d.valves.rv1.diameter, Some(0.04));
        assert_eq!(c.number_at("mechanics.tackle_ratio").unwrap(), 8.0);
        assert!(matches!(
            c.number_at("valves.rv9.diameter"),
            Err(PathError::Unknown(_))
        ));
        assert!(matches!(
            c.number_at("cylinder.drive_side"),
            Err(PathError::NotNumeric(_))
        ));
        assert!(matches!(
            c.with_number("control.braking_length", -1.0, &Budget::default()),
            Err(PathError::Invalid { .. })
        ));
    }
}
