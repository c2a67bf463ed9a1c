//! Checking a `robustness` block against its case: every offending field named by its
//! path (`robustness.parameters[1].upper`), then every scenario the block runs on the case
//! checked as a whole (`robustness.parameters`, naming the scenario's values).

use super::*;

impl Robustness {
    /// Every offending field of the block, with paths under `prefix` (`robustness`).
    /// `case` is the (defaults-filled) base case, `variables` the design variables' paths
    /// (an uncertain parameter may not be one of them).
    pub fn validate(
        &self,
        prefix: &str,
        case: &Case,
        variables: &[&str],
        budget: &Budget,
    ) -> Vec<FieldError> {
        let mut errors = Vec::new();
        let mut fail = |path: String, message: String| errors.push(FieldError { path, message });
        let k = self.parameters.len();
        if k == 0 {
            fail(
                format!("{prefix}.parameters"),
                "a robustness block needs at least one parameter".into(),
            );
        }
        for (i, p) in self.parameters.iter().enumerate() {
            let at = |field: &str| format!("{prefix}.parameters[{i}].{field}");
            if self.parameters[..i].iter().any(|q| q.path == p.path) {
                fail(at("path"), format!("`{}` is already a parameter", p.path));
                continue;
            }
            if variables.contains(&p.path.as_str()) {
                fail(
                    at("path"),
                    format!(
                        "`{}` is a design variable; it cannot also be uncertain",
                        p.path
                    ),
                );
                continue;
            }
            if let Err(e) = StudyPath::parse(case, &p.path) {
                fail(at("path"), e.to_string());
                continue;
            }
            if !(p.lower.is_finite() && p.upper.is_finite()) {
                fail(at("upper"), "bounds must be finite numbers".into());
                continue;
            }
            if p.lower >= p.upper {
                fail(
                    at("upper"),
                    format!("must be > lower ({}), got {}", p.lower, p.upper),
                );
                continue;
            }
            if let Ok(nominal) = case.number_at(&p.path) {
                if !(nominal >= p.lower && nominal <= p.upper) {
                    fail(
                        at("lower"),
                        format!(
                            "the case's own value {nominal} (the nominal scenario) is outside \
                             [{}, {}]",
                            p.lower, p.upper
                        ),
                    );
                }
            }
            for (field, x) in [("lower", p.lower), ("upper", p.upper)] {
                if let Err(e) = case.with_number(&p.path, x, budget) {
                    fail(at(field), e.to_string());
                }
            }
        }
        match self.scenarios {
            Scenarios::Corners if k > MAX_CORNER_PARAMETERS => fail(
                format!("{prefix}.scenarios"),
                format!(
                    "\"corners\" takes at most {MAX_CORNER_PARAMETERS} parameters (2^{k} corners \
                     asked for); use {{\"lhs\": N}}"
                ),
            ),
            Scenarios::Lhs { samples, .. } if !(1..=MAX_LHS_SCENARIOS).contains(&samples) => fail(
                format!("{prefix}.scenarios.lhs"),
                format!("must be in [1, {MAX_LHS_SCENARIOS}], got {samples}"),
            ),
            _ => {}
        }
        // Each range end was valid on its own; the scenarios the block runs must be valid
        // as wholes too (two ends that are each valid may not be together: a braking length
        // at its lower end and RV2's re-open length at its upper). The first invalid
        // scenario is named, with its values and the case field it breaks.
        if errors.is_empty() {
            if let Ok(nominal) = self.nominal(case) {
                if let Some(e) = self
                    .scenarios(&nominal)
                    .iter()
                    .find_map(|s| self.apply(case, s, budget).err())
                {
                    errors.push(FieldError {
                        path: format!("{prefix}.parameters"),
                        message: e,
                    });
                }
            }
        }
        errors
    }
}
