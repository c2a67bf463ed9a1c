//! Reading study and robustness-check documents: serde errors name their path, the
//! case's paths are prefixed `case.`, and every offending field is reported at once.

use super::{robust, ConstraintSpec, Robustness, Study};
use crate::case::{Budget, Case, CaseError, FieldError, ValidationErrors};

fn field(path: impl Into<String>, message: impl Into<String>) -> FieldError {
    FieldError {
        path: path.into(),
        message: message.into(),
    }
}

/// Parse and validate a study document ([`Study::from_value`]: serde errors name their
/// path, the case's paths are prefixed `case.`), then the service's evaluation limit.
pub fn parse_study(
    value: serde_json::Value,
    budget: &Budget,
    max_evaluations: usize,
) -> Result<Study, ValidationErrors> {
    let study = Study::from_value(value, budget).map_err(|e| match e {
        CaseError::Invalid(errors) => errors,
        CaseError::Syntax(message) => ValidationErrors(vec![field("", message)]),
    })?;
    if study.max_evaluations > max_evaluations {
        return Err(ValidationErrors(vec![field(
            "max_evaluations",
            format!(
                "exceeds the service's max_study_evaluations = {max_evaluations}, got {}",
                study.max_evaluations
            ),
        )]));
    }
    Ok(study)
}

/// The body of `POST /api/v1/robustness`: one design over a robustness block.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RobustnessRequest {
    case: Case,
    robustness: Robustness,
    /// Defaults to the case's `limits`.
    #[serde(default)]
    constraints: Option<Vec<ConstraintSpec>>,
}

/// A checked robustness request: the case, the block, the constraints in force.
pub struct RobustnessCheck {
    pub case: Case,
    pub robustness: Robustness,
    pub constraints: Vec<ConstraintSpec>,
}

/// Parse and validate a robustness request (every offending field with its path:
/// `case.…`, `robustness.parameters[1].upper`, `constraints[0].metric`).
pub fn parse_robustness_check(
    value: serde_json::Value,
    budget: &Budget,
) -> Result<RobustnessCheck, ValidationErrors> {
    let request: RobustnessRequest =
        crate::case::deserialize_document(value).map_err(|e| match e {
            CaseError::Invalid(errors) => errors,
            CaseError::Syntax(message) => ValidationErrors(vec![field("", message)]),
        })?;
    let mut case = request.case;
    case.fill_defaults();
    let mut errors = Vec::new();
    match case.validate(budget) {
        Ok(()) => errors.extend(
            request
                .robustness
                .validate("robustness", &case, &[], budget),
        ),
        Err(ValidationErrors(list)) => errors.extend(list.into_iter().map(|e| {
            field(
                if e.path.is_empty() {
                    "case".to_string()
                } else {
                    format!("case.{}", e.path)
                },
                e.message,
            )
        })),
    }
    for (j, c) in request.constraints.iter().flatten().enumerate() {
        if !crate::solver::Metrics::NAMES.contains(&c.metric.as_str()) {
            errors.push(field(
                format!("constraints[{j}].metric"),
                format!("unknown metric `{}`", c.metric),
            ));
        }
        if c.max.is_none() && c.min.is_none() {
            errors.push(field(
                format!("constraints[{j}].max"),
                "a constraint needs `max` and/or `min`",
            ));
        }
        for (name, limit) in [("max", c.max), ("min", c.min)] {
            if limit.is_some_and(|l| !l.is_finite()) {
                errors.push(field(
                    format!("constraints[{j}].{name}"),
                    "must be a finite number",
                ));
            }
        }
    }
    if !errors.is_empty() {
        return Err(ValidationErrors(errors));
    }
    let constraints = request
        .constraints
        .unwrap_or_else(|| robust::limit_constraints(&case.limits));
    Ok(RobustnessCheck {
        case,
        robustness: request.robustness,
        constraints,
    })
}
