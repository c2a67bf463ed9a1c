//! The solver worker pool: dedicated threads (never the async runtime's) that run cases,
//! catching panics, serialising the output for the store on the same thread.

use crate::case::Case;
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

/// A fixed set of solver threads with a FIFO queue.
pub struct SolverPool {
    threads: rayon::ThreadPool,
}

impl SolverPool {
    pub fn new(workers: usize) -> Result<SolverPool, rayon::ThreadPoolBuildError> {
        let threads = rayon::ThreadPoolBuilder::new()
            .num_threads(workers)
            .thread_name(|i| format!("solver-{i}"))
            .start_handler(|_| yield_to_the_api())
            .build()?;
        Ok(SolverPool { threads })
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
        self.threads.spawn_fifo(move || {
            let outcome = if cancel.load(Ordering::Relaxed) {
                Err(RunFailure::Cancelled)
            } else {
                solve(&case, &cancel, &progress)
            };
            // The job may have given up waiting; nothing to do then.
            let _ = tx.send(outcome);
        });
        rx
    }
}

/// Lower this solver thread's scheduling priority (nice +10, Linux, this thread only), so
/// the API's threads stay responsive while every worker is busy. Best effort.
fn yield_to_the_api() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and setpriority take plain integers and touch no memory of ours.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

pub(super) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Run one case on this thread, a panic becoming a failure with its message.
pub fn solve(case: &Case, cancel: &AtomicBool, progress: &Progress) -> Solved {
    let report = |f: f64| progress.set(f);
    let hooks = RunHooks {
        progress: Some(&report),
        cancel: Some(cancel),
        parallel: false,
    };
    let output = match catch_unwind(AssertUnwindSafe(|| solver::run(case, &hooks))) {
        Ok(Ok(output)) => output,
        Ok(Err(SolverError::Cancelled { .. })) => return Err(RunFailure::Cancelled),
        Ok(Err(e)) => return Err(RunFailure::Failed(e.to_string())),
        Err(payload) => {
            return Err(RunFailure::Failed(format!(
                "solver panicked: {}",
                panic_message(payload.as_ref())
            )))
        }
    };
    let serialise = || -> Result<StoredOutput, serde_json::Error> {
        Ok(StoredOutput {
            fidelity: output.result.fidelity.as_str().to_string(),
            feasible: output.result.feasible,
            metrics: serde_json::to_string(&output.result.metrics)?,
            result: serde_json::to_string(&output.result)?,
            series: serde_json::to_string(&output.series)?,
            frames: output
                .frames
                .as_ref()
                .map(serde_json::to_string)
                .transpose()?,
        })
    };
    match serialise() {
        Ok(stored) => Ok((output.result, stored)),
        Err(e) => Err(RunFailure::Failed(format!(
            "result not serialisable (non-finite value?): {e}"
        ))),
    }
}
