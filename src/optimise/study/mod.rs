//! A study document as a [`Problem`]: scoring a design's run (or its scenario runs) and
//! summarising the search as a [`StudyResult`]. Reading and checking the document, and
//! building the case of a design, are in `validate`.

use super::problem::{best_of, Bounds, Problem, Score, Scored, Stop};
use super::robust::{self, RobustObjective, Robustness, ScenarioRun, Spread};
use super::{
    case_hash_of, search, BestDesign, ConstraintSpec, Evaluation, Evaluator, GradientOptions,
    Method, NelderMeadOptions, Sense, Strategy, Study, StudyError, StudyHooks, StudyResult,
};
use crate::case::{Budget, Case, CaseError, FieldError, SetError, StudyPath, ValidationErrors};
use crate::solver::{Metrics, RunResult};
use std::sync::Mutex;

pub mod catalog;
mod validate;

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
    /// The evaluations recorded so far.
    fn evaluations(&self) -> std::sync::MutexGuard<'_, Vec<Evaluation>> {
        self.evaluations.lock().unwrap_or_else(|e| e.into_inner())
    }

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
            judged.parts,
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
                    true => c.normalised_violation(metrics.get(&c.metric)),
                    false => f64::INFINITY,
                })
                .collect(),
            failed: !launched && self.constraints.is_empty(),
            parts: Vec::new(),
        }
    }

    fn score_of(&self, e: &Evaluation) -> Score {
        if !e.scenarios.is_empty() {
            let judged = robust::assess(&self.constraints, &e.scenarios);
            return robust_score(
                self.study.objective.sense,
                e.objective,
                judged.constraints,
                judged.parts,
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
                        let run = next_run();
                        let hash = cases
                            .first()
                            .map(|case| case_hash_of(case, &run))
                            .unwrap_or_default();
                        self.assess(design, hash, run)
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
    parts: Vec<f64>,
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
            parts,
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
    let searched = study.search_evaluations();
    let outcome = search(&problem, &study.strategy(), searched, hooks.cancel)
        .map_err(StudyError::Optimiser)?;
    let mut best = outcome.best_index();
    let mut cancelled = outcome.stopped == Some(Stop::Cancelled);
    // Catalogue variables: tune each bracketing combination around the search's best,
    // and take the best of those (every evaluation from `tuned` on is on the catalogue).
    let mut off_catalogue = None;
    let tuned = problem.evaluations().len();
    if let (Some(i), false, true) = (best, cancelled, searched < study.max_evaluations) {
        let design = outcome.scored[i].design.clone();
        cancelled = catalog::tune(
            &problem,
            &design,
            study.max_evaluations - searched,
            hooks.cancel,
        )?;
        let evaluations = problem.evaluations();
        off_catalogue = evaluations.get(i).cloned();
        let on: Vec<Scored> = evaluations[tuned..]
            .iter()
            .map(|e| Scored {
                design: e.variables.clone(),
                score: problem.score_of(e),
            })
            .collect();
        best = best_of(&on).and_then(|b| on.iter().position(|s| std::ptr::eq(s, b)));
        best = best.map(|b| b + tuned);
    }
    let evaluations = problem
        .evaluations
        .into_inner()
        .unwrap_or_else(|e| e.into_inner());
    if cancelled {
        return Err(StudyError::Cancelled {
            evaluations: evaluations.len(),
        });
    }
    let mut result = summarise(study, evaluator, evaluations, best, outcome.stopped);
    if let Some(off) = off_catalogue {
        result.message = format!(
            "{} (on the catalogue values; the search's own best, off them: {} = {}{})",
            result.message,
            study.objective.metric,
            off.objective.unwrap_or(f64::NAN),
            if off.feasible { "" } else { ", infeasible" }
        );
        result.off_catalogue = Some(off);
    }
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
                off_catalogue: None,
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
            off_catalogue: None,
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
