//! The batch job: a chunk of a study's cases (queued by its driver, [`super::study`]),
//! claimed by whichever worker is free. Its runs go to this process's solver pool, all
//! at once, as evaluations (results only, the cases of one launch sharing it:
//! [`super::pool::SolverPool::submit_evaluations`]); each result is stored as it arrives
//! (by case hash), the failed runs with the batch's end. A case whose result is stored
//! already (another job ran it meanwhile) is not run again.

use super::lease::supervise;
use super::pool::RunFailure;
use super::ServiceState;
use crate::case::Case;
use crate::store::{ClaimedJob, JobStatus};
use std::collections::HashSet;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The [`super::lease::Runner`] of batches.
pub(super) fn runner(
    state: Arc<ServiceState>,
    job: ClaimedJob,
) -> Pin<Box<dyn Future<Output = ()> + Send>> {
    Box::pin(async move { run(&state, job).await })
}

/// Run one claimed batch.
async fn run(state: &ServiceState, job: ClaimedJob) {
    let id = job.id.as_str();
    let cases: Vec<Case> = match serde_json::from_str(&job.document) {
        Ok(cases) => cases,
        Err(e) => {
            let reason = format!("stored batch unreadable: {e}");
            super::lease::finish(state, id, JobStatus::Failed, Some(&reason)).await;
            return;
        }
    };
    let hashes: Vec<String> = cases.iter().map(Case::canonical_hash).collect();
    let stored: HashSet<String> = match state.store.stored_results(&hashes).await {
        Ok(rows) => rows.into_iter().map(|(h, _)| h).collect(),
        Err(e) => {
            tracing::warn!(error = %e, id, "reading a batch's stored results failed");
            HashSet::new()
        }
    };
    let cancel = state.running.register(id);
    let total = cases.len().max(1);
    let done = AtomicUsize::new(0);
    let todo: Vec<(Case, String)> = cases
        .into_iter()
        .zip(hashes)
        .filter(|(_, hash)| !stored.contains(hash))
        .collect();
    let hashes: Vec<String> = todo.iter().map(|(_, hash)| hash.clone()).collect();
    let outcomes = state.pool.submit_evaluations(todo, cancel.clone());
    let runs: Vec<_> = hashes.into_iter().zip(outcomes).collect();
    done.store(total - runs.len(), Ordering::Relaxed);
    let work = async {
        let mut failures = Vec::new();
        let mut stopped = false;
        for (hash, rx) in runs {
            match rx.await {
                Ok(Ok((_, out))) => {
                    if let Err(e) = state.store.put_result(&hash, &out).await {
                        tracing::error!(error = %e, id, "storing a result failed");
                        failures.push((hash, format!("storing the result failed: {e}")));
                    }
                }
                Ok(Err(RunFailure::Cancelled)) => stopped = true,
                Ok(Err(RunFailure::Failed(reason))) => failures.push((hash, reason)),
                Err(_) => failures.push((hash, "solver thread lost".to_string())),
            }
            done.fetch_add(1, Ordering::Relaxed);
        }
        (failures, stopped)
    };
    let (failures, stopped) = supervise(
        state,
        id,
        &cancel,
        || done.load(Ordering::Relaxed) as f64 / total as f64,
        |_| {},
        work,
    )
    .await;
    state.running.remove(id);
    // Cancelled, lease lost or shutdown: nothing to record (the job is cancelled already,
    // or goes back to the queue and its stored results are cache hits there).
    if stopped {
        return;
    }
    match state.store.finish_batch(id, &state.owner, &failures).await {
        Ok(true) => state.wakes.settled().notify_waiters(),
        Ok(false) => {}
        Err(e) => tracing::error!(error = %e, id, "recording the end of a batch failed"),
    }
}
