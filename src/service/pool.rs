//! The solver worker pool: dedicated threads (never the async runtime's) that run cases,
//! catching panics, serialising the output for the store on the same thread.
//!
//! Every case the pool runs (a posted case, a study's design, scenario or verification)
//! is validated against the service's [`Budget`] first and runs under its run budget.

use super::config::SolverPriority;
use crate::case::{Budget, Case};
use crate::solver::budget::check_result_bytes;
use crate::solver::{self, RunHooks, RunResult, SolverError};
use crate::store::StoredOutput;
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

/// What runs one case on a solver thread: [`solve`], or a wrapper of it (a test that
/// counts the runs or watches one stop).
pub type SolveFn = dyn Fn(&Case, &AtomicBool, &Progress, &Budget) -> Solved + Send + Sync;

/// A fixed set of solver threads with a FIFO queue.
pub struct SolverPool {
    threads: rayon::ThreadPool,
    budget: Arc<Budget>,
    solve: Arc<SolveFn>,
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
        })
    }

    pub fn workers(&self) -> usize {
        self.threads.current_num_threads()
    }

    /// Queue a run; the receiver gets its outcome.
    pub fn submit(
        &self,
        case: Case,
        cancel: Arc<AtomicBool>,
        progress: Arc<Progress>,
    ) -> oneshot::Receiver<Solved> {
        let (tx, rx) = oneshot::channel();
        let (budget, solve) = (self.budget.clone(), self.solve.clone());
        self.threads.spawn_fifo(move || {
            let outcome = if cancel.load(Ordering::Relaxed) {
                Err(RunFailure::Cancelled)
            } else {
                catch_unwind(AssertUnwindSafe(|| {
                    solve(&case, &cancel, &progress, &budget)
                }))
                .unwrap_or_else(|payload| Err(panicked(payload.as_ref())))
            };
            // The job may have given up waiting; nothing to do then.
            let _ = tx.send(outcome);
        });
        rx
    }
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

/// Run one case on this thread under `budget`, a panic becoming a failure with its
/// message. The case is validated against `budget` first: a design, scenario or
/// verification a study builds gets the checks a posted case gets.
pub fn solve(case: &Case, cancel: &AtomicBool, progress: &Progress, budget: &Budget) -> Solved {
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
    let report = |f: f64| progress.set(f);
    let hooks = RunHooks {
        progress: Some(&report),
        cancel: Some(cancel),
        parallel: false,
        budget: Some(&budget.run),
    };
    let output = match catch_unwind(AssertUnwindSafe(|| solver::run(case, &hooks))) {
        Ok(Ok(output)) => output,
        Ok(Err(SolverError::Cancelled { .. })) => return Err(RunFailure::Cancelled),
        Ok(Err(e)) => return Err(RunFailure::Failed(e.to_string())),
        Err(payload) => return Err(panicked(payload.as_ref())),
    };
    let mut output = output;
    let frames = output.frames.take();
    match serialise(&output, frames, budget) {
        Ok(stored) => Ok((output.result, stored)),
        Err(e) => Err(RunFailure::Failed(e)),
    }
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
        series_zstd: crate::store::compress(&series),
        frames: header,
        frame_parts,
    })
}

fn json<T: serde::Serialize>(value: &T) -> Result<String, String> {
    serde_json::to_string(value)
        .map_err(|e| format!("result not serialisable (non-finite value?): {e}"))
}
