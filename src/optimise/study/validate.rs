//! Reading and checking a study document: every offending field named by its path
//! (`variables[1].upper`, `case.valves.rv1.diameter`), and the case of a design.

use super::*;

impl Study {
    /// Parse and check a study document against `budget` (the work one case may ask for).
    pub fn from_json(text: &str, budget: &Budget) -> Result<Study, CaseError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| CaseError::Syntax(e.to_string()))?;
        Study::from_value(value, budget)
    }

    /// Like [`Study::from_json`] for an already-decoded document.
    pub fn from_value(value: serde_json::Value, budget: &Budget) -> Result<Study, CaseError> {
        let mut study: Study = crate::case::deserialize_document(value)?;
        study.case.fill_defaults();
        study.validate(budget).map_err(CaseError::Invalid)?;
        Ok(study)
    }

    /// Every offending field of the study, at once.
    pub fn validate(&self, budget: &Budget) -> Result<(), ValidationErrors> {
        let mut errors = Vec::new();
        let failures = std::cell::Cell::new(0usize);
        let mut fail = |path: String, message: String| {
            failures.set(failures.get() + 1);
            errors.push(FieldError { path, message })
        };
        // Its designs are named `{name}-design`: room for the suffix.
        let max_name = crate::case::MAX_NAME_CHARS - 16;
        if let Err(message) = crate::case::check_name_length(&self.name, max_name) {
            fail("name".into(), message);
        }
        let mut case = self.case.clone();
        case.fill_defaults();
        let case_ok = match case.validate(budget) {
            Ok(()) => true,
            Err(ValidationErrors(list)) => {
                for e in list {
                    fail(prefixed("case", &e.path), e.message);
                }
                false
            }
        };
        if self.variables.is_empty() {
            fail(
                "variables".into(),
                "a study needs at least one variable".into(),
            );
        }
        for (i, v) in self.variables.iter().enumerate() {
            let at = |field: &str| format!("variables[{i}].{field}");
            if self.variables[..i].iter().any(|w| w.path == v.path) {
                fail(at("path"), format!("`{}` is already a variable", v.path));
            }
            if !(v.lower.is_finite() && v.upper.is_finite()) {
                fail(at("upper"), "bounds must be finite numbers".into());
                continue;
            }
            if v.lower >= v.upper {
                fail(
                    at("upper"),
                    format!("must be > lower ({}), got {}", v.lower, v.upper),
                );
                continue;
            }
            if let Some(values) = &v.values {
                if let Err(message) = catalog::check_values(values, v.lower, v.upper) {
                    fail(at("values"), message);
                }
            }
            if let Err(e) = StudyPath::parse(&case, &v.path) {
                fail(at("path"), e.to_string());
                continue;
            }
            if !case_ok {
                continue;
            }
            let start = v.initial.or_else(|| case.number_at(&v.path).ok());
            if let Some(x) = start.filter(|&x| !(x >= v.lower && x <= v.upper)) {
                let origin = if v.initial.is_none() {
                    " (taken from the case)"
                } else {
                    ""
                };
                fail(
                    at("initial"),
                    format!(
                        "start value {x} is outside [{}, {}]{origin}",
                        v.lower, v.upper
                    ),
                );
            }
            for (field, x) in [("lower", v.lower), ("upper", v.upper)] {
                if let Err(e) = case.with_number(&v.path, x, budget) {
                    fail(at(field), e.to_string());
                }
            }
        }
        if case_ok && failures.get() == 0 {
            if let Some((path, message)) = self.check_ranges(budget) {
                fail(path, message);
            }
        }
        check_metric(&mut fail, "objective.metric", &self.objective.metric);
        for (j, c) in self.constraints.iter().flatten().enumerate() {
            let at = |field: &str| format!("constraints[{j}].{field}");
            check_metric(&mut fail, &at("metric"), &c.metric);
            if c.max.is_none() && c.min.is_none() {
                fail(at("max"), "a constraint needs `max` and/or `min`".into());
            }
            for (field, limit) in [("max", c.max), ("min", c.min)] {
                if limit.is_some_and(|l| !l.is_finite()) {
                    fail(at(field), "must be a finite number".into());
                }
            }
        }
        if let (Some(r), true) = (&self.robustness, case_ok) {
            let variables: Vec<&str> = self.variables.iter().map(|v| v.path.as_str()).collect();
            for e in r.validate("robustness", &case, &variables, budget) {
                fail(e.path, e.message);
            }
        }
        if self.max_evaluations == 0 {
            fail("max_evaluations".into(), "must be ≥ 1".into());
        }
        let catalogued = self.variables.iter().filter(|v| v.values.is_some()).count();
        if catalogued > catalog::MAX_VARIABLES {
            fail(
                "variables".into(),
                format!(
                    "at most {} variables may take catalogue values, got {catalogued}",
                    catalog::MAX_VARIABLES
                ),
            );
        } else if catalogued > 0 && self.max_evaluations < 2 * (1 << catalogued) {
            fail(
                "max_evaluations".into(),
                format!(
                    "must be ≥ {} with {catalogued} catalogue variables (half the budget \
                     searches, half tunes each of the {} bracketing combinations), got {}",
                    2 * (1 << catalogued),
                    1 << catalogued,
                    self.max_evaluations
                ),
            );
        }
        let search = self.search_evaluations();
        if let Some(n) = self.samples {
            if n == 0 || n > search {
                fail(
                    "samples".into(),
                    format!("must be in [1, {search}] (the search's evaluations), got {n}"),
                );
            }
        }
        let g = &self.gradient;
        if !(g.step > 0.0 && g.step <= 0.25) {
            fail(
                "gradient.step".into(),
                format!("must be in (0, 0.25], got {}", g.step),
            );
        }
        if !(g.margin >= 0.0 && g.margin < 1.0) {
            fail(
                "gradient.margin".into(),
                format!("must be in [0, 1), got {}", g.margin),
            );
        }
        if !(g.penalty > 0.0 && g.penalty.is_finite()) {
            fail(
                "gradient.penalty".into(),
                format!("must be > 0, got {}", g.penalty),
            );
        }
        if !(g.gradient_tolerance > 0.0 && g.gradient_tolerance.is_finite()) {
            fail(
                "gradient.gradient_tolerance".into(),
                format!("must be > 0, got {}", g.gradient_tolerance),
            );
        }
        let nm = &self.nelder_mead;
        if !(nm.initial_step > 0.0 && nm.initial_step <= 0.5) {
            fail(
                "nelder_mead.initial_step".into(),
                format!("must be in (0, 0.5], got {}", nm.initial_step),
            );
        }
        if !(nm.sd_tolerance >= 0.0 && nm.sd_tolerance.is_finite()) {
            fail(
                "nelder_mead.sd_tolerance".into(),
                format!("must be ≥ 0, got {}", nm.sd_tolerance),
            );
        }
        for (path, n) in [
            ("nelder_mead.start_samples", nm.start_samples),
            ("gradient.start_samples", g.start_samples),
        ] {
            if n >= search {
                fail(
                    path.into(),
                    format!("must be < {search} (the search's evaluations), got {n}"),
                );
            }
        }
        if errors.is_empty() {
            Ok(())
        } else {
            Err(ValidationErrors(errors))
        }
    }

    /// The constraints in force: the study's own, or the case's `limits`.
    pub fn resolved_constraints(&self) -> Vec<ConstraintSpec> {
        if let Some(list) = &self.constraints {
            return list.clone();
        }
        robust::limit_constraints(&self.case.limits)
    }

    /// The search this study asks for.
    pub fn strategy(&self) -> Strategy {
        match self.method {
            Method::NelderMead => Strategy::NelderMead(NelderMeadOptions {
                seed: self.seed,
                ..self.nelder_mead.clone()
            }),
            Method::Gradient => Strategy::Gradient(GradientOptions {
                seed: self.seed,
                ..self.gradient.clone()
            }),
            Method::Sweep => Strategy::Sweep {
                kind: self.sweep,
                samples: self.samples.unwrap_or(self.search_evaluations()),
                seed: self.seed,
            },
        }
    }

    /// Every corner of the variables' box (all of them up to 8 variables; beyond, the two
    /// opposite corners) must be a valid design, and so must its verification case: the
    /// first that is not, as (path, message).
    fn check_ranges(&self, budget: &Budget) -> Option<(String, String)> {
        let k = self.variables.len();
        let corners: Vec<Vec<f64>> = if k <= 8 {
            (0..1usize << k)
                .map(|mask| {
                    self.variables
                        .iter()
                        .enumerate()
                        .map(|(i, v)| if mask >> i & 1 == 1 { v.upper } else { v.lower })
                        .collect()
                })
                .collect()
        } else {
            vec![
                self.variables.iter().map(|v| v.lower).collect(),
                self.variables.iter().map(|v| v.upper).collect(),
            ]
        };
        for corner in corners {
            let design = match self.design_case_with(&corner, budget) {
                Ok(design) => design,
                Err(e) => {
                    return Some((
                        "variables".into(),
                        format!(
                            "the design at the corner {corner:?} of the variables' ranges is {e}"
                        ),
                    ))
                }
            };
            if let Some(fidelity) = self.verify_fidelity {
                let mut check = design;
                check.solver.fidelity = fidelity;
                if let Err(e) = check.validate(budget) {
                    return Some((
                        "verify_fidelity".into(),
                        format!(
                            "the verification of the design at {corner:?} is invalid: {}",
                            e.to_string().replace('\n', "; ")
                        ),
                    ));
                }
            }
        }
        None
    }

    /// The case of a design (`values` in the order of `variables`), validated against the
    /// default budget.
    pub fn design_case(&self, values: &[f64]) -> Result<Case, String> {
        self.design_case_with(values, &Budget::default())
    }

    /// [`Study::design_case`] against `budget`.
    pub fn design_case_with(&self, values: &[f64], budget: &Budget) -> Result<Case, String> {
        let named = |case: Case| Case {
            name: format!("{}-design", self.name),
            ..case
        };
        let changes: Vec<(&str, f64)> = self
            .variables
            .iter()
            .zip(values)
            .map(|(v, &x)| (v.path.as_str(), x))
            .collect();
        match self.case.with_numbers(&changes, budget) {
            Ok(case) => Ok(named(case)),
            Err(SetError::Invalid(e)) => Err(format!("invalid design: {e}")),
            Err(e) => Err(e.to_string()),
        }
    }
}

fn prefixed(prefix: &str, path: &str) -> String {
    if path.is_empty() {
        prefix.to_string()
    } else {
        format!("{prefix}.{path}")
    }
}

fn check_metric(fail: &mut impl FnMut(String, String), path: &str, metric: &str) {
    if !Metrics::NAMES.contains(&metric) {
        fail(
            path.to_string(),
            format!(
                "unknown metric `{metric}` (expected one of {})",
                Metrics::NAMES.join(", ")
            ),
        );
    }
}
