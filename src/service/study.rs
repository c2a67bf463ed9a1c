//! Studies in the service: the study job, and the [`Evaluator`] that answers from the
//! store's result cache and otherwise runs the cases on the solver pool (all of a batch
//! at once), storing each result as it finishes. Reading a study document is
//! [`crate::optimise::parse_study`].
//!
//! A study interrupted by a restart simply runs again: the optimisers are deterministic,
//! so every evaluation it had is a cache hit.

use super::lease::{finish, supervise};
use super::pool::{Progress, RunFailure};
use super::ServiceState;
use crate::case::Case;
use crate::optimise::{
    run_study, Evaluation, Evaluator, RobustCheck, RobustnessCheck, Sense, Study, StudyError,
    StudyHooks,
};
use crate::solver::RunResult;
use crate::store::{ClaimedJob, JobStatus, ResultPart};
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tokio::runtime::Handle;

/// The [`super::lease::Runner`] of studies.
pub(super) fn runner(
    state: Arc<ServiceState>,
    job: ClaimedJob,
) -> Pin<Box<dyn Future<Output = ()> + Send>> {
    Box::pin(async move { run(&state, job).await })
}

/// The error of an evaluation whose run was cancelled with its study: not a result, so
/// it is not stored (a restarted study runs it again).
const CANCELLED_RUN: &str = crate::optimise::robust::CANCELLED;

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
    /// Cases sent to the solver pool (cache misses).
    solved: AtomicUsize,
}

enum Pending {
    Ready(Box<Result<RunResult, String>>),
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

    fn wait(
        &self,
        hash: &str,
        outcome: tokio::sync::oneshot::Receiver<super::pool::Solved>,
    ) -> Result<RunResult, String> {
        match outcome.blocking_recv() {
            Ok(Ok((result, stored))) => {
                if let Err(e) = self
                    .runtime
                    .block_on(self.state.store.put_result(hash, &stored))
                {
                    tracing::error!(error = %e, "storing an evaluation's result failed");
                }
                Ok(result)
            }
            Ok(Err(RunFailure::Cancelled)) => Err(CANCELLED_RUN.into()),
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
                    Some(result) => Pending::Ready(Box::new(Ok(result))),
                    None => {
                        self.solved.fetch_add(1, Ordering::Relaxed);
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
                Pending::Ready(r) => *r,
                Pending::Running(hash, rx) => self.wait(&hash, rx),
            })
            .collect()
    }

    fn solver_runs(&self) -> Option<usize> {
        Some(self.solved.load(Ordering::Relaxed))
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
        if evaluation.error.as_deref() == Some(CANCELLED_RUN) {
            return;
        }
        let Ok(value) = serde_json::to_value(evaluation) else {
            return;
        };
        let (store, id) = (&self.state.store, self.id.as_str());
        let index = evaluation.index as i64;
        match self
            .runtime
            .block_on(store.put_evaluation(id, index, &value.to_string()))
        {
            // The study is no longer running (cancelled): it adds no evaluations.
            Ok(false) => return,
            Ok(true) => {}
            Err(e) => tracing::error!(error = %e, study = id, "storing an evaluation failed"),
        }
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        let new_best = self.improve_best(evaluation).then(|| value.to_string());
        if let Err(e) =
            self.runtime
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
async fn run_blocking(
    study: Study,
    progress: Arc<StudyProgress>,
    cancel: Arc<AtomicBool>,
) -> StudyOutcome {
    let joined = tokio::task::spawn_blocking(move || {
        let evaluator = CachedEvaluator {
            state: &progress.state,
            runtime: progress.runtime.clone(),
            cancel: cancel.clone(),
            solved: AtomicUsize::new(0),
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
        Ok(payload) => format!(
            "study runner panicked: {}",
            super::pool::panic_message(payload.as_ref())
        ),
        Err(_) => "study runner was stopped".to_string(),
    })
}

/// Run one claimed study to its end (or until cancelled / shutdown).
async fn run(state: &Arc<ServiceState>, job: ClaimedJob) {
    let id = job.id.as_str();
    let study: Study = match serde_json::from_str(&job.document) {
        Ok(s) => s,
        Err(e) => {
            let reason = format!("stored study unreadable: {e}");
            finish(state, id, JobStatus::Failed, Some(&reason)).await;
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
        id,
        &cancel,
        || progress.fraction(),
        |_| {},
        run_blocking(study, progress.clone(), cancel.clone()),
    )
    .await;
    state.running.remove(id);
    let status = match outcome {
        Ok(Ok(result)) if all_failed(&result).is_some() => {
            let reason = all_failed(&result).unwrap_or_default();
            finish(state, id, JobStatus::Failed, Some(&reason)).await
        }
        Ok(Ok(result)) => match serde_json::to_string(&result) {
            Ok(json) => match state.store.set_study_result(id, &state.owner, &json).await {
                Ok(true) => finish(state, id, JobStatus::Succeeded, None).await,
                Ok(false) => None,
                Err(e) => {
                    tracing::error!(error = %e, study = id, "storing a study result failed");
                    None
                }
            },
            Err(e) => {
                finish(
                    state,
                    id,
                    JobStatus::Failed,
                    Some(&format!("result not serialisable: {e}")),
                )
                .await
            }
        },
        // By request (already recorded), or shutdown / lost lease (back to the queue).
        Ok(Err(StudyError::Cancelled { .. })) => None,
        Ok(Err(e)) => finish(state, id, JobStatus::Failed, Some(&e.to_string())).await,
        Err(reason) => finish(state, id, JobStatus::Failed, Some(&reason)).await,
    };
    if let Some(status) = status {
        progress.announce(status);
    }
}

/// When every evaluation of a study failed: the reason, naming the commonest error.
fn all_failed(result: &crate::optimise::StudyResult) -> Option<String> {
    let errors: Vec<&str> = result
        .evaluations
        .iter()
        .map(|e| e.error.as_deref())
        .collect::<Option<Vec<_>>>()?;
    let mut counts: std::collections::BTreeMap<&str, usize> = Default::default();
    for e in &errors {
        *counts.entry(e).or_default() += 1;
    }
    let (commonest, n) = counts.into_iter().max_by_key(|&(_, n)| n)?;
    Some(format!(
        "every evaluation failed ({} of them); the commonest reason ({n} of {}): {commonest}",
        errors.len(),
        errors.len()
    ))
}

/// Run a checked robustness request: every scenario through the result cache and the
/// solver pool (in parallel), judged against the constraints.
pub async fn check_robustness(
    state: Arc<ServiceState>,
    check: RobustnessCheck,
) -> Result<RobustCheck, String> {
    let runtime = Handle::current();
    tokio::task::spawn_blocking(move || {
        let evaluator = CachedEvaluator {
            state: &state,
            runtime,
            cancel: Arc::new(AtomicBool::new(false)),
            solved: AtomicUsize::new(0),
        };
        let budget = state.config.budget();
        crate::optimise::robust::check(
            &check.case,
            &check.robustness,
            &check.constraints,
            &evaluator,
            &budget,
        )
    })
    .await
    .map_err(|e| format!("robustness check stopped: {e}"))?
}
