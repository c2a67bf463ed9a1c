//! Studies in the service: reading a study document, the study job, and the
//! [`Evaluator`] that answers from the store's result cache and otherwise runs the cases
//! on the solver pool (all of a batch at once), storing each result as it finishes.
//!
//! A study interrupted by a restart simply runs again: the optimisers are deterministic,
//! so every evaluation it had is a cache hit.

use super::jobs::supervise;
use super::pool::{Progress, RunFailure};
use super::ServiceState;
use crate::case::{Budget, Case, FieldError, StudyPath, ValidationErrors};
use crate::optimise::{run_study, Evaluation, Evaluator, Sense, Study, StudyError, StudyHooks};
use crate::solver::{Metrics, RunResult};
use crate::store::{ClaimedJob, JobKind, JobStatus, ResultPart};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tokio::runtime::Handle;

fn field(path: impl Into<String>, message: impl Into<String>) -> FieldError {
    FieldError {
        path: path.into(),
        message: message.into(),
    }
}

/// Parse and validate a study document: serde errors name their path; the case is
/// validated against `budget` with its paths prefixed `case.`; then the variables,
/// objective, constraints and evaluation count.
pub fn parse_study(
    value: serde_json::Value,
    budget: &Budget,
    max_evaluations: usize,
) -> Result<Study, ValidationErrors> {
    let mut study: Study = serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        ValidationErrors(vec![field(path, e.into_inner().to_string())])
    })?;
    study.case.fill_defaults();
    let mut errors: Vec<FieldError> = match study.case.validate(budget) {
        Ok(()) => Vec::new(),
        Err(ValidationErrors(errs)) => errs
            .into_iter()
            .map(|e| field(format!("case.{}", e.path), e.message))
            .collect(),
    };
    check_study(&study, max_evaluations, &mut errors);
    if errors.is_empty() {
        Ok(study)
    } else {
        Err(ValidationErrors(errors))
    }
}

fn check_metric(path: String, metric: &str, errors: &mut Vec<FieldError>) {
    if !Metrics::NAMES.contains(&metric) {
        let known = Metrics::NAMES.join(", ");
        errors.push(field(path, format!("unknown metric `{metric}` (one of {known})")));
    }
}

fn check_study(study: &Study, max_evaluations: usize, errors: &mut Vec<FieldError>) {
    if study.variables.is_empty() {
        errors.push(field("variables", "needs at least one design variable"));
    }
    for (i, v) in study.variables.iter().enumerate() {
        if let Err(e) = StudyPath::parse(&study.case, &v.path) {
            errors.push(field(format!("variables[{i}].path"), e.to_string()));
        }
        if !(v.lower.is_finite() && v.upper.is_finite() && v.lower < v.upper) {
            errors.push(field(
                format!("variables[{i}].upper"),
                format!("bounds must be finite with lower < upper, got [{}, {}]", v.lower, v.upper),
            ));
        }
        if let Some(x) = v.initial.filter(|x| !(v.lower..=v.upper).contains(x)) {
            errors.push(field(
                format!("variables[{i}].initial"),
                format!("must lie in [{}, {}], got {x}", v.lower, v.upper),
            ));
        }
    }
    check_metric("objective.metric".into(), &study.objective.metric, errors);
    for (i, c) in study.constraints.iter().flatten().enumerate() {
        check_metric(format!("constraints[{i}].metric"), &c.metric, errors);
        if c.max.is_none() && c.min.is_none() {
            errors.push(field(format!("constraints[{i}]"), "needs `max` or `min`"));
        }
    }
    if study.max_evaluations == 0 || study.max_evaluations > max_evaluations {
        errors.push(field(
            "max_evaluations",
            format!(
                "must be in 1..={max_evaluations} (the service's max_study_evaluations), got {}",
                study.max_evaluations
            ),
        ));
    }
    if study.samples == Some(0) {
        errors.push(field("samples", "must be at least 1"));
    }
}

/// Whether `candidate` beats `best` on the objective in the study's sense.
fn better(sense: Sense, candidate: f64, best: f64) -> bool {
    match sense {
        Sense::Minimize => candidate < best,
        Sense::Maximize => candidate > best,
    }
}

/// Evaluations through the result cache and the solver pool.
struct CachedEvaluator<'a> {
    state: &'a ServiceState,
    runtime: Handle,
    cancel: Arc<AtomicBool>,
}

enum Pending {
    Ready(Result<RunResult, String>),
    Running(String, tokio::sync::oneshot::Receiver<super::pool::Solved>),
}

impl CachedEvaluator<'_> {
    fn cached(&self, hash: &str) -> Option<RunResult> {
        let stored = self
            .runtime
            .block_on(self.state.store.result_part(hash, ResultPart::Result));
        match stored {
            Ok(Some(Some(json))) => serde_json::from_str(&json).ok(),
            Ok(_) => None,
            Err(e) => {
                tracing::warn!(error = %e, "result cache lookup failed");
                None
            }
        }
    }

    fn wait(&self, hash: &str, outcome: tokio::sync::oneshot::Receiver<super::pool::Solved>) -> Result<RunResult, String> {
        match outcome.blocking_recv() {
            Ok(Ok((result, stored))) => {
                if let Err(e) = self.runtime.block_on(self.state.store.put_result(hash, &stored)) {
                    tracing::error!(error = %e, "storing an evaluation's result failed");
                }
                Ok(result)
            }
            Ok(Err(RunFailure::Cancelled)) => Err("cancelled".into()),
            Ok(Err(RunFailure::Failed(reason))) => Err(reason),
            Err(_) => Err("solver thread lost".into()),
        }
    }
}

impl Evaluator for CachedEvaluator<'_> {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        let pending: Vec<Pending> = cases
            .iter()
            .map(|case| {
                let hash = case.canonical_hash();
                match self.cached(&hash) {
                    Some(result) => Pending::Ready(Ok(result)),
                    None => {
                        let rx = self.state.pool.submit(
                            case.clone(),
                            self.cancel.clone(),
                            Arc::new(Progress::default()),
                        );
                        Pending::Running(hash, rx)
                    }
                }
            })
            .collect();
        pending
            .into_iter()
            .map(|p| match p {
                Pending::Ready(r) => r,
                Pending::Running(hash, rx) => self.wait(&hash, rx),
            })
            .collect()
    }
}

/// What a running study keeps as its evaluations arrive; shared by the study's thread
/// and its supervisor.
struct StudyProgress {
    state: Arc<ServiceState>,
    id: String,
    sense: Sense,
    max_evaluations: usize,
    done: AtomicUsize,
    best: Mutex<Option<Evaluation>>,
    runtime: Handle,
}

impl StudyProgress {
    fn fraction(&self) -> f64 {
        (self.done.load(Ordering::Relaxed) as f64 / self.max_evaluations.max(1) as f64).min(1.0)
    }

    fn best_objective(&self) -> Option<f64> {
        self.best
            .lock()
            .ok()
            .and_then(|b| b.as_ref().and_then(|e| e.objective))
    }

    /// Store one finished evaluation, update the best so far, broadcast both.
    fn record(&self, evaluation: &Evaluation) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        let Ok(value) = serde_json::to_value(evaluation) else {
            return;
        };
        let (store, id) = (&self.state.store, self.id.as_str());
        let index = evaluation.index as i64;
        if let Err(e) = self
            .runtime
            .block_on(store.put_evaluation(id, index, &value.to_string()))
        {
            tracing::error!(error = %e, study = id, "storing an evaluation failed");
        }
        let new_best = self.improve_best(evaluation).then(|| value.to_string());
        if let Err(e) = self
            .runtime
            .block_on(store.set_study_best(id, new_best.as_deref(), self.fraction()))
        {
            tracing::warn!(error = %e, study = id, "recording the best design failed");
        }
        self.state.events.evaluation(id, &value);
        self.state
            .events
            .study(id, "running", self.fraction(), done, self.best_objective());
    }

    fn improve_best(&self, evaluation: &Evaluation) -> bool {
        let Some(objective) = evaluation.objective.filter(|_| evaluation.feasible) else {
            return false;
        };
        let Ok(mut best) = self.best.lock() else {
            return false;
        };
        let improves = best
            .as_ref()
            .and_then(|b| b.objective)
            .is_none_or(|b| better(self.sense, objective, b));
        if improves {
            *best = Some(evaluation.clone());
        }
        improves
    }

    /// Broadcast the study's state.
    fn announce(&self, status: JobStatus) {
        self.state.events.study(
            &self.id,
            status.as_str(),
            self.fraction(),
            self.done.load(Ordering::Relaxed),
            self.best_objective(),
        );
    }
}

type StudyOutcome = Result<Result<crate::optimise::StudyResult, StudyError>, String>;

/// Run the study on a blocking thread (its evaluations go to the solver pool).
async fn run_blocking(study: Study, progress: Arc<StudyProgress>, cancel: Arc<AtomicBool>) -> StudyOutcome {
    let joined = tokio::task::spawn_blocking(move || {
        let evaluator = CachedEvaluator {
            state: &progress.state,
            runtime: progress.runtime.clone(),
            cancel: cancel.clone(),
        };
        let on_evaluation = |e: &Evaluation| progress.record(e);
        let hooks = StudyHooks {
            on_evaluation: Some(&on_evaluation),
            cancel: Some(&cancel),
        };
        run_study(&study, &evaluator, &hooks)
    })
    .await;
    joined.map_err(|e| match e.try_into_panic() {
        Ok(payload) => format!("study runner panicked: {}", super::pool::panic_message(payload.as_ref())),
        Err(_) => "study runner was stopped".to_string(),
    })
}

/// Run one claimed study to its end (or until cancelled / shutdown).
pub(super) async fn run_study_job(state: &Arc<ServiceState>, job: ClaimedJob) {
    let id = job.id.as_str();
    let study: Study = match serde_json::from_str(&job.document) {
        Ok(s) => s,
        Err(e) => {
            let reason = format!("stored study unreadable: {e}");
            finish_study(state, id, JobStatus::Failed, Some(&reason)).await;
            return;
        }
    };
    let cancel = state.running.register(id);
    let progress = Arc::new(StudyProgress {
        state: state.clone(),
        id: id.to_string(),
        sense: study.objective.sense,
        max_evaluations: study.max_evaluations,
        done: AtomicUsize::new(0),
        best: Mutex::new(None),
        runtime: Handle::current(),
    });
    progress.announce(JobStatus::Running);
    let outcome = supervise(
        state,
        JobKind::Study,
        id,
        &cancel,
        || progress.fraction(),
        |_| {},
        run_blocking(study, progress.clone(), cancel.clone()),
    )
    .await;
    state.running.remove(id);
    let status = match outcome {
        Ok(Ok(result)) => match serde_json::to_string(&result) {
            Ok(json) => match state.store.set_study_result(id, &json).await {
                Ok(()) => finish_study(state, id, JobStatus::Succeeded, None).await,
                Err(e) => {
                    tracing::error!(error = %e, study = id, "storing a study result failed");
                    None
                }
            },
            Err(e) => finish_study(state, id, JobStatus::Failed, Some(&format!("result not serialisable: {e}"))).await,
        },
        // By request (already recorded), or shutdown / lost lease (back to the queue).
        Ok(Err(StudyError::Cancelled { .. })) => None,
        Ok(Err(e)) => finish_study(state, id, JobStatus::Failed, Some(&e.to_string())).await,
        Err(reason) => finish_study(state, id, JobStatus::Failed, Some(&reason)).await,
    };
    if let Some(status) = status {
        progress.announce(status);
    }
}

/// Record the end of a study this process held; the status when it was recorded.
async fn finish_study(state: &ServiceState, id: &str, status: JobStatus, error: Option<&str>) -> Option<JobStatus> {
    match state.store.finish(JobKind::Study, id, &state.owner, status, error).await {
        Ok(true) => Some(status),
        Ok(false) => None,
        Err(e) => {
            tracing::error!(error = %e, study = id, "recording the end of a study failed");
            None
        }
    }
}
