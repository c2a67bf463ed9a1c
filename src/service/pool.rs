//! The solver worker pool: dedicated threads (never the async runtime's) that run cases,
//! catching panics, serialising the output for the store on the same thread.
//!
//! Every case the pool runs (a posted case, a study's design, scenario or verification)
//! is validated against the service's [`Budget`] first and runs under its run budget.

use super::config::SolverPriority;
use crate::case::{Budget, Case, Fidelity};
use crate::solver::batch::{self, LaunchCache, SharedRun};
use crate::solver::budget::check_result_bytes;
use crate::solver::{self, RunHooks, RunResult, SolverError};
use crate::store::StoredOutput;
use rayon::prelude::*;
use std::collections::HashSet;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::oneshot;

/// Why a run gave no result.
#[derive(Debug, Clone, PartialEq)]
pub enum RunFailure {
    /// Its cancel flag was raised.
    Cancelled,
    /// The solver failed or panicked; the reason.
    Failed(String),
}

/// A finished run: the result and its serialised parts.
pub type Solved = Result<(RunResult, StoredOutput), RunFailure>;

/// Progress of one run, fraction 0..1, shared between the solver thread and its job.
#[derive(Debug, Default)]
pub struct Progress(AtomicU64);

impl Progress {
    pub fn set(&self, fraction: f64) {
        self.0.store(fraction.to_bits(), Ordering::Relaxed);
    }
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

/// What a run stores.
#[derive(Debug, Clone, Copy)]
pub enum Keep<'a> {
    /// The result, the series and a field model's frames: a posted case.
    Everything,
    /// The result alone when the case is lumped (a study's evaluation, with its canonical
    /// hash and launch key computed once): its series is the same run's to the bit, so
    /// it is computed again when someone asks for it (`GET /api/v1/cases/{id}/series`)
    /// instead of being stored for every design and scenario. A field model's run keeps
    /// everything either way.
    Result(&'a SharedRun<'a>),
}

/// One run's request to the solver function.
pub struct Request<'a> {
    pub cancel: &'a AtomicBool,
    pub progress: &'a Progress,
    pub budget: &'a Budget,
    pub keep: Keep<'a>,
    /// Launches kept at the reed switch: a [`Keep::Result`] run resumes from the one of
    /// its launch, or keeps its own there for the cases that share it
    /// ([`batch::run_shared`]).
    pub launches: &'a LaunchCache,
}

/// What runs one case on a solver thread: [`solve`], or a wrapper of it (a test that
/// counts the runs or watches one stop).
pub type SolveFn = dyn Fn(&Case, &Request) -> Solved + Send + Sync;

/// A fixed set of solver threads with a FIFO queue.
pub struct SolverPool {
    threads: rayon::ThreadPool,
    budget: Arc<Budget>,
    solve: Arc<SolveFn>,
    launches: Arc<LaunchCache>,
}

impl SolverPool {
    pub fn new(workers: usize, budget: Budget) -> Result<SolverPool, rayon::ThreadPoolBuildError> {
        Self::with_solver(workers, budget, SolverPriority::Idle, Arc::new(solve))
    }

    /// A pool whose threads run cases with `solve`, scheduled with `priority`.
    pub fn with_solver(
        workers: usize,
        budget: Budget,
        priority: SolverPriority,
        solve: Arc<SolveFn>,
    ) -> Result<SolverPool, rayon::ThreadPoolBuildError> {
        let threads = rayon::ThreadPoolBuilder::new()
            .num_threads(workers)
            .thread_name(|i| format!("solver-{i}"))
            .start_handler(move |_| yield_to_the_api(priority))
            .build()?;
        Ok(SolverPool {
            threads,
            budget: Arc::new(budget),
            solve,
            launches: Arc::new(LaunchCache::default()),
        })
    }

    pub fn workers(&self) -> usize {
        self.threads.current_num_threads()
    }

    /// Queue a run that keeps everything; the receiver gets its outcome.
    pub fn submit(
        &self,
        case: Case,
        cancel: Arc<AtomicBool>,
        progress: Arc<Progress>,
    ) -> oneshot::Receiver<Solved> {
        let (tx, rx) = oneshot::channel();
        let (budget, solve, launches) = (
            self.budget.clone(),
            self.solve.clone(),
            self.launches.clone(),
        );
        self.threads.spawn_fifo(move || {
            let request = Request {
                cancel: &cancel,
                progress: &progress,
                budget: &budget,
                keep: Keep::Everything,
                launches: &launches,
            };
            // The job may have given up waiting; nothing to do then.
            let _ = tx.send(run_guarded(solve.as_ref(), &case, &request));
        });
        rx
    }

    /// Queue a study's evaluations ([`Keep::Result`]): each case with its canonical
    /// hash, one receiver per case in order. The first case of each launch runs first,
    /// the cases that share its launch (a design's scenarios over valve delays, designs
    /// apart only in RV1 or the re-open time) after it, so they resume from its state at
    /// the reed switch; all of them side by side on the pool's threads.
    pub fn submit_evaluations(
        &self,
        cases: Vec<(Case, String)>,
        cancel: Arc<AtomicBool>,
    ) -> Vec<oneshot::Receiver<Solved>> {
        let (senders, receivers): (Vec<_>, Vec<_>) =
            (0..cases.len()).map(|_| oneshot::channel()).unzip();
        let (budget, solve, launches) = (
            self.budget.clone(),
            self.solve.clone(),
            self.launches.clone(),
        );
        self.threads.spawn_fifo(move || {
            let mut leaders = HashSet::new();
            let (first, rest): (Vec<_>, Vec<_>) = cases
                .iter()
                .map(|(case, hash)| SharedRun::new(case, Some(hash.clone())))
                .zip(senders)
                .partition(|(run, _)| {
                    run.launch_key()
                        .is_none_or(|key| leaders.insert(key.to_string()))
                });
            let progress = Progress::default();
            for phase in [first, rest] {
                phase.into_par_iter().for_each(|(run, tx)| {
                    let request = Request {
                        cancel: &cancel,
                        progress: &progress,
                        budget: &budget,
                        keep: Keep::Result(&run),
                        launches: &launches,
                    };
                    let _ = tx.send(run_guarded(solve.as_ref(), run.case, &request));
                });
            }
        });
        receivers
    }
}

/// One run by `solve` unless already cancelled, a panic becoming a failure.
fn run_guarded(solve: &SolveFn, case: &Case, request: &Request) -> Solved {
    if request.cancel.load(Ordering::Relaxed) {
        return Err(RunFailure::Cancelled);
    }
    catch_unwind(AssertUnwindSafe(|| solve(case, request)))
        .unwrap_or_else(|payload| Err(panicked(payload.as_ref())))
}

/// Lower this solver thread's scheduling priority (Linux, this thread only), so the API's
/// threads (the async runtime, the database connections' threads) get a core at once
/// while every worker is busy. Best effort: a refusal leaves the thread as it was.
///
/// `Idle` is `SCHED_IDLE`: the scheduler preempts such a thread as soon as any other one
/// wakes (with nice +10 a woken thread may wait out the running solver's slice, ms).
fn yield_to_the_api(priority: SolverPriority) {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid, setpriority and sched_setscheduler take plain integers and a
    // pointer to a local `sched_param`; they touch no other memory of ours.
    unsafe {
        match priority {
            SolverPriority::Idle => {
                let param = libc::sched_param { sched_priority: 0 };
                // pid 0: the calling thread.
                libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
            }
            SolverPriority::Low => {
                let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
                libc::setpriority(libc::PRIO_PROCESS, tid, 10);
            }
            SolverPriority::Normal => {}
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = priority;
}

pub(super) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

fn panicked(payload: &(dyn std::any::Any + Send)) -> RunFailure {
    RunFailure::Failed(format!("solver panicked: {}", panic_message(payload)))
}

/// The case name that makes a run abort its process (`CATAPULT_TEST_ABORT_ON`): a hidden
/// trigger for the crash-recovery tests only.
fn abort_trigger() -> Option<&'static str> {
    static NAME: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    NAME.get_or_init(|| {
        std::env::var("CATAPULT_TEST_ABORT_ON")
            .ok()
            .filter(|n| !n.is_empty())
    })
    .as_deref()
}

/// Run one case on this thread under the request's budget, a panic becoming a failure
/// with its message. The case is validated against the budget first: a design, scenario
/// or verification a study builds gets the checks a posted case gets.
pub fn solve(case: &Case, request: &Request) -> Solved {
    let budget = request.budget;
    if let Err(errors) = case.validate(budget) {
        return Err(RunFailure::Failed(format!(
            "invalid case: {}",
            errors.to_string().replace('\n', "; ")
        )));
    }
    if abort_trigger() == Some(case.name.as_str()) {
        tracing::error!(name = %case.name, "CATAPULT_TEST_ABORT_ON: aborting the process");
        std::process::abort();
    }
    let report = |f: f64| request.progress.set(f);
    let hooks = RunHooks {
        progress: Some(&report),
        cancel: Some(request.cancel),
        parallel: false,
        budget: Some(&budget.run),
    };
    let failure = |e: SolverError| match e {
        SolverError::Cancelled { .. } => RunFailure::Cancelled,
        e => RunFailure::Failed(e.to_string()),
    };
    if let (Keep::Result(run), Fidelity::Lumped) = (request.keep, case.solver.fidelity) {
        let solved = catch_unwind(AssertUnwindSafe(|| {
            batch::run_shared_with(std::slice::from_ref(run), request.launches, &hooks)
        }));
        let result = match solved {
            Ok(mut results) => results
                .pop()
                .unwrap_or(Err(SolverError::Cancelled { t: 0.0 }))
                .map_err(failure)?,
            Err(payload) => return Err(panicked(payload.as_ref())),
        };
        return match serialise_result(&result, budget) {
            Ok(stored) => Ok((result, stored)),
            Err(e) => Err(RunFailure::Failed(e)),
        };
    }
    let output = match catch_unwind(AssertUnwindSafe(|| solver::run(case, &hooks))) {
        Ok(Ok(output)) => output,
        Ok(Err(e)) => return Err(failure(e)),
        Err(payload) => return Err(panicked(payload.as_ref())),
    };
    let mut output = output;
    let frames = output.frames.take();
    match serialise(&output, frames, budget) {
        Ok(stored) => Ok((output.result, stored)),
        Err(e) => Err(RunFailure::Failed(e)),
    }
}

/// A result alone as stored (no series, no frames: [`Keep::Result`]).
fn serialise_result(result: &RunResult, budget: &Budget) -> Result<StoredOutput, String> {
    let metrics = json(&result.metrics)?;
    let text = json(result)?;
    check_result_bytes(&budget.run, (metrics.len() + text.len()) as u64)
        .map_err(|e| e.to_string())?;
    Ok(StoredOutput {
        fidelity: result.fidelity.as_str().to_string(),
        feasible: result.feasible,
        metrics,
        result: text,
        series_zstd: None,
        frames: None,
        frame_parts: Vec::new(),
    })
}

/// The output's parts as stored: the frames one by one (the header apart), each part
/// counted against `max_result_bytes` as it is written.
fn serialise(
    output: &solver::RunOutput,
    frames: Option<solver::FieldFrames>,
    budget: &Budget,
) -> Result<StoredOutput, String> {
    let over = |e: SolverError| e.to_string();
    let metrics = json(&output.result.metrics)?;
    let result = json(&output.result)?;
    let series = json(&output.series)?;
    let mut bytes = (metrics.len() + result.len() + series.len()) as u64;
    check_result_bytes(&budget.run, bytes).map_err(over)?;
    let (header, frame_parts) = match frames {
        None => (None, Vec::new()),
        Some(mut frames) => {
            let list = std::mem::take(&mut frames.frames);
            let header = json(&frames)?;
            let mut parts = Vec::with_capacity(list.len());
            for frame in list {
                let part = json(&frame)?;
                bytes += part.len() as u64 + 1;
                check_result_bytes(&budget.run, bytes).map_err(over)?;
                parts.push(part);
            }
            (Some(header), parts)
        }
    };
    Ok(StoredOutput {
        fidelity: output.result.fidelity.as_str().to_string(),
        feasible: output.result.feasible,
        metrics,
        result,
        series_zstd: Some(crate::store::compress(&series)),
        frames: header,
        frame_parts,
    })
}

fn json<T: serde::Serialize>(value: &T) -> Result<String, String> {
    serde_json::to_string(value)
        .map_err(|e| format!("result not serialisable (non-finite value?): {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A design's five scenarios over the valve delays (one launch), as evaluations: each
    /// result is the case's own full run's (metrics, verdicts, events, steps), four of
    /// them resumed from the first's launch, and none stores a series.
    #[test]
    fn evaluations_share_their_launch_and_give_each_case_its_own_result() {
        let pool = SolverPool::new(2, Budget::default()).expect("pool");
        let nominal = Case::reference();
        let scenarios: Vec<Case> = [(1.0, 1.0), (0.9, 1.0), (1.1, 1.0), (1.0, 0.9), (1.0, 1.1)]
            .into_iter()
            .map(|(rv1, rv2)| {
                let mut case = nominal.clone();
                case.valves.rv1.delay *= rv1;
                case.valves.rv2.delay *= rv2;
                case
            })
            .collect();
        let cancel = Arc::new(AtomicBool::new(false));
        let batch = scenarios.iter().map(|c| (c.clone(), c.canonical_hash()));
        let outcomes = pool.submit_evaluations(batch.collect(), cancel);
        for (case, rx) in scenarios.iter().zip(outcomes) {
            let (result, stored) = rx.blocking_recv().expect("sent").expect("solved");
            let own = solver::run(case, &RunHooks::default())
                .expect("runs")
                .result;
            assert_eq!(result.metrics, own.metrics);
            assert_eq!(result.constraints, own.constraints);
            assert_eq!(result.events, own.events);
            assert_eq!(result.stats.steps, own.stats.steps);
            assert_eq!(result.case_hash, case.canonical_hash());
            assert!(stored.series_zstd.is_none() && stored.frames.is_none());
        }
        assert_eq!(pool.launches.resumed(), 4);
        // A posted case keeps its series.
        let rx = pool.submit(
            nominal,
            Arc::new(AtomicBool::new(false)),
            Default::default(),
        );
        let (_, stored) = rx.blocking_recv().expect("sent").expect("solved");
        assert!(stored.series_zstd.is_some_and(|bytes| !bytes.is_empty()));
    }
}
