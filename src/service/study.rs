//! Studies in the service: the study job (the *driver*), and the [`Evaluator`] that
//! answers from the store's result cache and otherwise queues the cache misses as batch
//! jobs (`super::batch`) that every worker process claims, then waits for their ends
//! (woken when a batch of this process ends, else polling the store with a growing
//! pause). The driver holds no solver thread while it waits, so one process with its own
//! study runner and solver threads finishes a study alone, and N workers share one.
//! A robustness check (`POST /api/v1/robustness`) runs its scenarios on this process's
//! own solver pool. Reading a study document is [`crate::optimise::parse_study`].
//!
//! A study whose driver stopped (a restart, its worker killed: its lease lapses) simply
//! runs again wherever it is claimed: the optimisers are deterministic, so every
//! evaluation it had is a cache hit, and every one still in flight is joined by hash
//! (the store's `inflight`), not queued again.

use super::lease::{finish, supervise};
use super::pool::RunFailure;
use super::ServiceState;
use crate::case::{Case, Fidelity};
use crate::optimise::{
    run_study, Evaluation, Evaluator, RobustCheck, RobustnessCheck, Sense, Study, StudyError,
    StudyHooks,
};
use crate::solver::RunResult;
use crate::store::{ClaimedJob, Ended, JobKind, JobStatus};
use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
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

/// A batch job holds at most this many lumped cases: a lumped run costs about a
/// millisecond, so a full batch is tens of ms of work against the few ms a job costs the
/// queue (insert, claim, finish). An axisymmetric case (seconds) is a batch of its own.
const MAX_BATCH: usize = 32;
/// A batch of cache misses is split into at least this many jobs while each holds more
/// than one case, so that every worker gets a share of a small batch too.
const MIN_BATCHES: usize = 16;
/// A waiting driver looks at the store after this pause, doubled each time up to
/// [`WAIT_MAX`]; a batch ending in this process wakes it at once.
const WAIT_MIN: Duration = Duration::from_millis(2);
const WAIT_MAX: Duration = Duration::from_millis(100);
/// A case whose job was cancelled elsewhere (another study's batch) is queued again this
/// many times at most.
const MAX_REQUEUES: usize = 3;

/// How many of `cases` (a study's cache misses) one batch job holds.
fn batch_len(cases: &[&Case]) -> usize {
    if cases.iter().any(|c| c.solver.fidelity != Fidelity::Lumped) {
        return 1;
    }
    cases.len().div_ceil(MIN_BATCHES).clamp(1, MAX_BATCH)
}

/// Where the cache misses of a [`CachedEvaluator`] run.
enum Route {
    /// On this process's solver pool (a robustness check; a study when not distributed).
    Local,
    /// As batch jobs in the queue, for the study of this id (its driver waits on them).
    Queue { study: String },
}

/// Evaluations through the result cache, and the queue or the solver pool.
struct CachedEvaluator<'a> {
    state: &'a ServiceState,
    runtime: Handle,
    cancel: Arc<AtomicBool>,
    route: Route,
    /// Cases sent to be solved (cache misses, not joined in flight).
    solved: AtomicUsize,
}

/// The answer for each of `hashes`, in order.
fn in_order(
    hashes: &[String],
    answers: &HashMap<String, Result<RunResult, String>>,
) -> Vec<Result<RunResult, String>> {
    hashes
        .iter()
        .map(|h| {
            answers
                .get(h)
                .cloned()
                .unwrap_or_else(|| Err("no outcome".into()))
        })
        .collect()
}

/// A stored `RunResult` JSON, read.
fn parse_result(json: &str) -> Result<RunResult, String> {
    serde_json::from_str(json).map_err(|e| format!("stored result unreadable: {e}"))
}

impl CachedEvaluator<'_> {
    /// Every case on this process's solver pool (all at once, results only: see
    /// [`super::pool::Keep::Result`]; a case twice in the batch runs once), cache hits
    /// aside: the hits read in one query, the new results stored in one transaction.
    fn evaluate_locally(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        let hashes: Vec<String> = cases.iter().map(Case::canonical_hash).collect();
        // The first case of each distinct hash.
        let mut seen: HashSet<&str> = HashSet::new();
        let firsts: Vec<usize> = (0..cases.len())
            .filter(|&i| seen.insert(&hashes[i]))
            .collect();
        let unique: Vec<String> = firsts.iter().map(|&i| hashes[i].clone()).collect();
        let mut answers: HashMap<String, Result<RunResult, String>> = HashMap::new();
        self.read_results(&unique, &mut answers);
        let misses: Vec<usize> = firsts
            .into_iter()
            .filter(|&i| !answers.contains_key(&hashes[i]))
            .collect();
        self.solved.fetch_add(misses.len(), Ordering::Relaxed);
        let runs = misses
            .iter()
            .map(|&i| (cases[i].clone(), hashes[i].clone()))
            .collect();
        let outcomes = self
            .state
            .pool
            .submit_evaluations(runs, self.cancel.clone());
        let mut solved = Vec::new();
        for (&i, outcome) in misses.iter().zip(outcomes) {
            let answer = match outcome.blocking_recv() {
                Ok(Ok((result, stored))) => {
                    solved.push((hashes[i].as_str(), stored));
                    Ok(result)
                }
                Ok(Err(RunFailure::Cancelled)) => Err(CANCELLED_RUN.into()),
                Ok(Err(RunFailure::Failed(reason))) => Err(reason),
                Err(_) => Err("solver thread lost".into()),
            };
            answers.insert(hashes[i].clone(), answer);
        }
        let outputs: Vec<_> = solved.iter().map(|(hash, out)| (*hash, out)).collect();
        if let Err(e) = self
            .runtime
            .block_on(self.state.store.put_results(&outputs))
        {
            tracing::error!(error = %e, "storing evaluations' results failed");
        }
        in_order(&hashes, &answers)
    }

    /// The cache misses queued as batch jobs (those no job computes yet) and waited for.
    fn evaluate_queued(&self, study: &str, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        let hashes: Vec<String> = cases.iter().map(Case::canonical_hash).collect();
        // One case per distinct hash, in order.
        let mut case_of: HashMap<&str, &Case> = HashMap::new();
        let mut unique: Vec<String> = Vec::new();
        for (hash, case) in hashes.iter().zip(cases) {
            if case_of.insert(hash.as_str(), case).is_none() {
                unique.push(hash.clone());
            }
        }
        let mut answers: HashMap<String, Result<RunResult, String>> = HashMap::new();
        self.read_results(&unique, &mut answers);
        let mut todo: Vec<String> = unique
            .into_iter()
            .filter(|h| !answers.contains_key(h))
            .collect();
        // The job computing each hash still waited for: job id -> its hashes.
        let mut waiting: HashMap<String, Vec<String>> = HashMap::new();
        let mut requeues: HashMap<String, usize> = HashMap::new();
        loop {
            if !todo.is_empty() {
                let batch: Vec<&Case> = todo.iter().map(|h| case_of[h.as_str()]).collect();
                let again = self.enqueue(study, &todo, &batch, &mut waiting, &mut answers);
                todo = again;
                if !todo.is_empty() {
                    // Settled meanwhile without a result: queue again at once.
                    continue;
                }
            }
            if waiting.is_empty() {
                break;
            }
            if self.cancel.load(Ordering::Relaxed) {
                for hash in waiting.into_values().flatten() {
                    answers.insert(hash, Err(CANCELLED_RUN.into()));
                }
                break;
            }
            for ended in self.wait_for_ends(&waiting) {
                let Some(mine) = waiting.remove(&ended.id) else {
                    continue;
                };
                for hash in self.read_ended(&ended, mine, &mut answers) {
                    let n = requeues.entry(hash.clone()).or_default();
                    *n += 1;
                    if *n > MAX_REQUEUES {
                        answers.insert(hash, Err("its run was cancelled elsewhere".into()));
                    } else {
                        todo.push(hash);
                    }
                }
            }
        }
        in_order(&hashes, &answers)
    }

    /// Answer those of `hashes` whose result is stored.
    fn read_results(
        &self,
        hashes: &[String],
        answers: &mut HashMap<String, Result<RunResult, String>>,
    ) {
        match self
            .runtime
            .block_on(self.state.store.stored_results(hashes))
        {
            Ok(rows) => {
                for (hash, json) in rows {
                    answers.insert(hash, parse_result(&json));
                }
            }
            Err(e) => tracing::warn!(error = %e, "result cache lookup failed"),
        }
    }

    /// Queue `hashes` (their cases `batch`) in batch jobs; note which job computes each
    /// in `waiting`. The hashes settled meanwhile without a stored result come back.
    fn enqueue(
        &self,
        study: &str,
        hashes: &[String],
        batch: &[&Case],
        waiting: &mut HashMap<String, Vec<String>>,
        answers: &mut HashMap<String, Result<RunResult, String>>,
    ) -> Vec<String> {
        let len = batch_len(batch);
        let mut settled = Vec::new();
        for (hashes, cases) in hashes.chunks(len).zip(batch.chunks(len)) {
            let docs: Result<Vec<(String, String)>, String> = hashes
                .iter()
                .zip(cases)
                .map(|(h, c)| {
                    serde_json::to_string(c)
                        .map(|doc| (h.clone(), doc))
                        .map_err(|e| format!("case not serialisable: {e}"))
                })
                .collect();
            let queued = docs.and_then(|docs| {
                self.runtime
                    .block_on(self.state.store.queue_batch(Some(study), &docs))
                    .map_err(|e| format!("queuing the evaluation failed: {e}"))
            });
            let queued = match queued {
                Ok(q) => q,
                Err(reason) => {
                    for h in hashes {
                        answers.insert(h.clone(), Err(reason.clone()));
                    }
                    continue;
                }
            };
            if let Some(id) = queued.batch {
                self.solved.fetch_add(queued.mine.len(), Ordering::Relaxed);
                waiting.entry(id).or_default().extend(queued.mine);
                self.state.job_queued(JobKind::Batch);
            }
            for (hash, job) in queued.joined {
                waiting.entry(job).or_default().push(hash);
            }
            settled.extend(queued.settled);
        }
        self.read_results(&settled, answers);
        settled.retain(|h| !answers.contains_key(h));
        settled
    }

    /// Block until one of the jobs waited for ended (or the study is cancelled).
    fn wait_for_ends(&self, waiting: &HashMap<String, Vec<String>>) -> Vec<Ended> {
        let ids: Vec<String> = waiting.keys().cloned().collect();
        let mut pause = WAIT_MIN;
        let store = &self.state.store;
        while !self.cancel.load(Ordering::Relaxed) {
            let ended = self.runtime.block_on(async {
                let settled = self.state.wakes.settled().notified();
                tokio::pin!(settled);
                settled.as_mut().enable();
                match store.ended_jobs(&ids).await {
                    Ok(ended) if !ended.is_empty() => return ended,
                    Ok(_) => {}
                    Err(e) => tracing::warn!(error = %e, "reading the ends of batches failed"),
                }
                tokio::select! {
                    _ = settled => {}
                    _ = tokio::time::sleep(pause) => {}
                }
                Vec::new()
            });
            if !ended.is_empty() {
                return ended;
            }
            pause = (pause * 2).min(WAIT_MAX);
        }
        Vec::new()
    }

    /// Answer the hashes `mine` that the job `ended` computed: its stored results, its
    /// runs' failures, or its own failure. Those it left without either (it was
    /// cancelled) come back, to be queued again.
    fn read_ended(
        &self,
        ended: &Ended,
        mine: Vec<String>,
        answers: &mut HashMap<String, Result<RunResult, String>>,
    ) -> Vec<String> {
        self.read_results(&mine, answers);
        let failures: HashMap<String, String> = if mine.iter().any(|h| !answers.contains_key(h)) {
            match self
                .runtime
                .block_on(self.state.store.batch_failures(&ended.id))
            {
                Ok(rows) => rows.into_iter().collect(),
                Err(e) => {
                    tracing::warn!(error = %e, "reading a batch's failures failed");
                    HashMap::new()
                }
            }
        } else {
            HashMap::new()
        };
        let mut again = Vec::new();
        for hash in mine {
            if answers.contains_key(&hash) {
                continue;
            }
            if let Some(reason) = failures.get(&hash) {
                answers.insert(hash, Err(reason.clone()));
            } else if ended.status == JobStatus::Failed {
                let reason = ended
                    .error
                    .clone()
                    .unwrap_or_else(|| "its job failed".into());
                answers.insert(hash, Err(reason));
            } else {
                again.push(hash);
            }
        }
        again
    }
}

impl Evaluator for CachedEvaluator<'_> {
    fn evaluate(&self, cases: &[Case]) -> Vec<Result<RunResult, String>> {
        match &self.route {
            Route::Local => self.evaluate_locally(cases),
            Route::Queue { study } => self.evaluate_queued(study, cases),
        }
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
    /// The study itself: only a design on its catalogue values can be its best.
    study: Study,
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
        let counts = evaluation.feasible && self.study.on_catalogue(&evaluation.variables);
        let Some(objective) = evaluation.objective.filter(|_| counts) else {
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

/// Run the study on a blocking thread (its evaluations go to the queue as batches, or to
/// this process's solver pool: `--distribute-studies`).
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
            route: if progress
                .state
                .config
                .distributes_studies(progress.state.store.dialect())
            {
                Route::Queue {
                    study: progress.id.clone(),
                }
            } else {
                Route::Local
            },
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
        study: study.clone(),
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
            route: Route::Local,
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
