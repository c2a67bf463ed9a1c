//! A study document as a [`Problem`]: reading and checking it (every offending field named
//! by its path: `variables[1].upper`, `case.valves.rv1.diameter`), building the case of a
//! design, scoring a run, and summarising the search as a [`StudyResult`].

use super::problem::{Bounds, Problem, Score, Stop};
use super::robust::{self, RobustObjective, Robustness, ScenarioRun, Spread};
use super::{
    search, BestDesign, ConstraintSpec, Evaluation, Evaluator, GradientOptions, Method,
    NelderMeadOptions, Sense, Strategy, Study, StudyError, StudyHooks, StudyResult,
};
use crate::case::{Budget, Case, CaseError, FieldError, StudyPath, ValidationErrors};
use crate::solver::{Metrics, RunResult};
use std::sync::Mutex;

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
        if let Some(n) = self.samples {
            if n == 0 || n > self.max_evaluations {
                fail(
                    "samples".into(),
                    format!(
                        "must be in [1, max_evaluations = {}], got {n}",
                        self.max_evaluations
                    ),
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
            if n >= self.max_evaluations {
                fail(
                    path.into(),
                    format!(
                        "must be < max_evaluations = {}, got {n}",
                        self.max_evaluations
                    ),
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
                samples: self.samples.unwrap_or(self.max_evaluations),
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
        let mut doc = serde_json::to_value(&self.case).map_err(|e| e.to_string())?;
        for (v, &x) in self.variables.iter().zip(values) {
            let pointer = format!("/{}", v.path.replace('.', "/"));
            let slot = doc
                .pointer_mut(&pointer)
                .ok_or_else(|| format!("`{}` is not a field of the case", v.path))?;
            *slot = serde_json::Number::from_f64(x)
                .map(serde_json::Value::Number)
                .ok_or_else(|| format!("{} = {x} is not a finite number", v.path))?;
        }
        Case::from_value(doc, budget)
            .map_err(|e| format!("invalid design: {e}"))
            .map(|mut case| {
                case.name = format!("{}-design", self.name);
                case
            })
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

/// Normalised value of one constraint: `(value − max)/|max|`, `(min − value)/|min|`
/// (the larger of both when both are set; the limit's magnitude 1 when it is 0); +∞ when
/// the metric is missing.
pub fn normalised_violation(spec: &ConstraintSpec, value: Option<f64>) -> f64 {
    let Some(v) = value.filter(|v| v.is_finite()) else {
        return f64::INFINITY;
    };
    let scale = |l: f64| if l != 0.0 { l.abs() } else { 1.0 };
    let above = spec.max.map(|m| (v - m) / scale(m));
    let below = spec.min.map(|m| (m - v) / scale(m));
    match (above, below) {
        (Some(a), Some(b)) => a.max(b),
        (Some(a), None) => a,
        (None, Some(b)) => b,
        (None, None) => f64::NEG_INFINITY,
    }
}

/// A study as a problem: designs become cases, cases go to the evaluator.
struct CaseProblem<'a> {
    study: &'a Study,
    bounds: Vec<Bounds>,
    initial: Vec<f64>,
    constraints: Vec<ConstraintSpec>,
    evaluator: &'a dyn Evaluator,
    hooks: StudyHooks<'a>,
    evaluations: Mutex<Vec<Evaluation>>,
}

impl<'a> CaseProblem<'a> {
    fn new(
        study: &'a Study,
        evaluator: &'a dyn Evaluator,
        hooks: StudyHooks<'a>,
    ) -> Result<Self, StudyError> {
        let initial = study
            .variables
            .iter()
            .map(|v| match v.initial {
                Some(x) => Ok(x),
                None => study.case.number_at(&v.path),
            })
            .collect::<Result<Vec<f64>, _>>()
            .map_err(|e| StudyError::Optimiser(e.to_string()))?;
        Ok(CaseProblem {
            study,
            bounds: study
                .variables
                .iter()
                .map(|v| Bounds::new(v.lower, v.upper))
                .collect(),
            initial,
            constraints: study.resolved_constraints(),
            evaluator,
            hooks,
            evaluations: Mutex::new(Vec::new()),
        })
    }

    /// Score a design's scenario runs (nominal first) and record them as an evaluation.
    fn assess_robust(
        &self,
        robustness: &Robustness,
        design: &[f64],
        runs: Vec<ScenarioRun>,
    ) -> Evaluation {
        let objective_metric = &self.study.objective.metric;
        let judged = robust::assess(&self.constraints, &runs);
        let objectives: Vec<Option<f64>> = runs
            .iter()
            .map(|r| r.metrics.as_ref().and_then(|m| m.get(objective_metric)))
            .collect();
        let objective = match robustness.objective {
            RobustObjective::Nominal => objectives.first().copied().flatten(),
            RobustObjective::Worst => objectives
                .iter()
                .map(|o| o.ok_or(()))
                .collect::<Result<Vec<f64>, ()>>()
                .ok()
                .and_then(|all| {
                    all.into_iter()
                        .reduce(|a, b| match self.study.objective.sense {
                            Sense::Maximize => a.min(b),
                            Sense::Minimize => a.max(b),
                        })
                }),
        };
        let error = judged.failure.or_else(|| {
            objective
                .is_none()
                .then(|| format!("objective metric `{objective_metric}` has no value"))
        });
        let names = robust::spread_metrics(objective_metric, &self.constraints);
        let metrics: Vec<Option<&Metrics>> = runs.iter().map(|r| r.metrics.as_ref()).collect();
        let spread = Spread::of(&names, &metrics);
        let score = robust_score(
            self.study.objective.sense,
            objective,
            judged.constraints,
            error.is_some(),
        );
        let nominal = runs.first();
        Evaluation {
            index: 0,
            variables: design.to_vec(),
            case_hash: nominal.map(|r| r.case_hash.clone()).unwrap_or_default(),
            metrics: nominal.and_then(|r| r.metrics.clone()),
            objective,
            feasible: score.feasible(),
            violation: score.violation(),
            error,
            scenarios: runs,
            spread: Some(spread),
        }
    }

    /// Score a finished (or failed) run and record it as an evaluation.
    fn assess(&self, design: &[f64], hash: String, run: Result<RunResult, String>) -> Evaluation {
        let objective_metric = &self.study.objective.metric;
        let (metrics, error) = match run {
            Ok(r) => (Some(r.metrics), None),
            Err(e) => (None, Some(e)),
        };
        let objective = metrics.as_ref().and_then(|m| m.get(objective_metric));
        let error = error.or_else(|| {
            objective
                .is_none()
                .then(|| format!("objective metric `{objective_metric}` has no value"))
        });
        let score = self.score(metrics.as_ref(), objective, error.is_some());
        Evaluation {
            index: 0,
            variables: design.to_vec(),
            case_hash: hash,
            metrics,
            objective,
            feasible: score.feasible(),
            violation: score.violation(),
            error,
            scenarios: Vec::new(),
            spread: None,
        }
    }

    fn score(&self, metrics: Option<&Metrics>, objective: Option<f64>, failed: bool) -> Score {
        let (Some(metrics), Some(objective), false) = (metrics, objective, failed) else {
            return Score::failure(self.constraints.len());
        };
        // A design that never launches the UAV is never feasible, whatever the
        // constraints say (a supply valve too small to move the piston meets them all).
        let launched = metrics.release_time.is_some();
        Score {
            objective: match self.study.objective.sense {
                Sense::Minimize => objective,
                Sense::Maximize => -objective,
            },
            constraints: self
                .constraints
                .iter()
                .map(|c| match launched {
                    true => normalised_violation(c, metrics.get(&c.metric)),
                    false => f64::INFINITY,
                })
                .collect(),
            failed: !launched && self.constraints.is_empty(),
        }
    }

    fn score_of(&self, e: &Evaluation) -> Score {
        if !e.scenarios.is_empty() {
            let judged = robust::assess(&self.constraints, &e.scenarios);
            return robust_score(
                self.study.objective.sense,
                e.objective,
                judged.constraints,
                e.error.is_some(),
            );
        }
        self.score(e.metrics.as_ref(), e.objective, e.error.is_some())
    }

    /// The cases to run for each design: the design's case, or its scenario cases
    /// (nominal first) in a robust study.
    fn cases_of(&self, design: &[f64]) -> Result<Vec<Case>, String> {
        let case = self.study.design_case(design)?;
        match &self.study.robustness {
            None => Ok(vec![case]),
            Some(r) => r.scenario_cases(&case, &Budget::default()),
        }
    }
}

impl Problem for CaseProblem<'_> {
    fn bounds(&self) -> &[Bounds] {
        &self.bounds
    }

    fn initial(&self) -> Vec<f64> {
        self.initial.clone()
    }

    fn evaluate(&self, designs: &[Vec<f64>]) -> Vec<Score> {
        let cases: Vec<Result<Vec<Case>, String>> =
            designs.iter().map(|d| self.cases_of(d)).collect();
        // Every run of the batch (each design's scenarios too) in one parallel batch.
        let runnable: Vec<Case> = cases
            .iter()
            .filter_map(|c| c.as_ref().ok())
            .flatten()
            .cloned()
            .collect();
        let mut runs = self.evaluator.evaluate(&runnable).into_iter();
        let mut next_run = || {
            runs.next()
                .unwrap_or_else(|| Err("the evaluator returned no result".into()))
        };
        let mut evaluations = self.evaluations.lock().unwrap_or_else(|e| e.into_inner());
        designs
            .iter()
            .zip(cases)
            .map(|(design, cases)| {
                let mut evaluation = match (cases, &self.study.robustness) {
                    (Ok(cases), Some(r)) => {
                        let results: Vec<_> = cases.iter().map(|_| next_run()).collect();
                        let nominal = r.nominal(&cases[0]).unwrap_or_default();
                        let scenarios = r.scenarios(&nominal);
                        let runs = robust::scenario_runs(&scenarios, &cases, results);
                        self.assess_robust(r, design, runs)
                    }
                    (Ok(cases), None) => {
                        let hash = cases.first().map(Case::canonical_hash).unwrap_or_default();
                        self.assess(design, hash, next_run())
                    }
                    (Err(e), _) => self.assess(design, String::new(), Err(e)),
                };
                evaluation.index = evaluations.len();
                if let Some(hook) = self.hooks.on_evaluation {
                    hook(&evaluation);
                }
                let score = self.score_of(&evaluation);
                evaluations.push(evaluation);
                score
            })
            .collect()
    }
}

/// The score of a robust design: its objective (nominal or worst) and each constraint's
/// worst normalised value.
fn robust_score(
    sense: Sense,
    objective: Option<f64>,
    constraints: Vec<f64>,
    failed: bool,
) -> Score {
    match (objective, failed) {
        (Some(f), false) => Score {
            objective: match sense {
                Sense::Minimize => f,
                Sense::Maximize => -f,
            },
            constraints,
            failed: false,
        },
        _ => Score::failure(constraints.len()),
    }
}

/// [`super::run_study`]'s body.
pub(super) fn run(
    study: &Study,
    evaluator: &dyn Evaluator,
    hooks: &StudyHooks,
) -> Result<StudyResult, StudyError> {
    study
        .validate(&Budget::default())
        .map_err(StudyError::Invalid)?;
    let runs_before = evaluator.solver_runs();
    let problem = CaseProblem::new(study, evaluator, *hooks)?;
    let outcome = search(
        &problem,
        &study.strategy(),
        study.max_evaluations,
        hooks.cancel,
    )
    .map_err(StudyError::Optimiser)?;
    let best = outcome.best_index();
    let evaluations = problem
        .evaluations
        .into_inner()
        .unwrap_or_else(|e| e.into_inner());
    if outcome.stopped == Some(Stop::Cancelled) {
        return Err(StudyError::Cancelled {
            evaluations: evaluations.len(),
        });
    }
    let mut result = summarise(study, evaluator, evaluations, best, outcome.stopped);
    result.solver_runs = evaluator
        .solver_runs()
        .map(|n| n.saturating_sub(runs_before.unwrap_or(0)));
    Ok(result)
}

fn summarise(
    study: &Study,
    evaluator: &dyn Evaluator,
    evaluations: Vec<Evaluation>,
    best: Option<usize>,
    stopped: Option<Stop>,
) -> StudyResult {
    let count = evaluations.len();
    let capped = if stopped == Some(Stop::Budget) {
        " (evaluation cap reached)"
    } else {
        ""
    };
    let chosen = best.and_then(|i| evaluations.get(i)).cloned();
    match chosen {
        Some(e) if e.feasible => {
            let message = format!(
                "best feasible design after {count} evaluations{capped}: {} = {}",
                study.objective.metric,
                e.objective.unwrap_or(f64::NAN)
            );
            let best = best_design(study, evaluator, e);
            StudyResult {
                evaluations,
                best,
                closest: None,
                message,
                solver_runs: None,
            }
        }
        closest => StudyResult {
            message: match &closest {
                Some(c) if c.violation.is_finite() => format!(
                    "no feasible design in {count} evaluations{capped}; the closest violates \
                     the constraints by {:.4} (sum of violations relative to the limits)",
                    c.violation
                ),
                _ => format!("no feasible design in {count} evaluations{capped}; every run failed"),
            },
            evaluations,
            best: None,
            closest,
            solver_runs: None,
        },
    }
}

fn best_design(
    study: &Study,
    evaluator: &dyn Evaluator,
    evaluation: Evaluation,
) -> Option<BestDesign> {
    let case = study.design_case(&evaluation.variables).ok()?;
    let worst_case = (!evaluation.scenarios.is_empty())
        .then(|| robust::assess(&study.resolved_constraints(), &evaluation.scenarios).margins);
    let (verification, verification_error) = match study.verify_fidelity {
        None => (None, None),
        Some(fidelity) => {
            let mut check = case.clone();
            check.solver.fidelity = fidelity;
            if let Err(e) = check.validate(&Budget::default()) {
                return Some(BestDesign {
                    evaluation,
                    case,
                    verification: None,
                    verification_error: Some(format!("invalid verification case: {e}")),
                    worst_case,
                });
            }
            match evaluator.evaluate(&[check]).pop() {
                Some(Ok(r)) => (Some(r), None),
                Some(Err(e)) => (None, Some(e)),
                None => (None, Some("the evaluator returned no result".into())),
            }
        }
    };
    Some(BestDesign {
        evaluation,
        case,
        verification,
        verification_error,
        worst_case,
    })
}
