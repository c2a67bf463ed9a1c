//! The case job: from the stored result when one exists, else on the solver pool.

use super::lease::{finish, supervise};
use super::pool::{Progress, RunFailure};
use super::ServiceState;
use crate::case::Case;
use crate::store::{ClaimedJob, JobStatus, ResultPart};
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

/// The [`super::lease::Runner`] of cases.
pub(super) fn runner(
    state: Arc<ServiceState>,
    job: ClaimedJob,
) -> Pin<Box<dyn Future<Output = ()> + Send>> {
    Box::pin(async move { run(&state, job).await })
}

/// End the case with `status`, announcing it when it was ours to end.
async fn end(
    state: &ServiceState,
    id: &str,
    status: JobStatus,
    error: Option<&str>,
    progress: f64,
) {
    if finish(state, id, status, error).await.is_some() {
        state.events.case(id, status.as_str(), progress);
    }
}

/// Run one claimed case.
async fn run(state: &ServiceState, job: ClaimedJob) {
    let id = job.id.as_str();
    let case: Case = match serde_json::from_str(&job.document) {
        Ok(case) => case,
        Err(e) => {
            let reason = format!("stored case unreadable: {e}");
            return end(state, id, JobStatus::Failed, Some(&reason), 0.0).await;
        }
    };
    let hash = case.canonical_hash();
    if let Ok(Some(_)) = state.store.result_part(&hash, ResultPart::Result).await {
        return end(state, id, JobStatus::Succeeded, None, 1.0).await;
    }
    state.events.case(id, "running", 0.0);
    let cancel = state.running.register(id);
    let progress = Arc::new(Progress::default());
    let outcome = state.pool.submit(case, cancel.clone(), progress.clone());
    let outcome = supervise(
        state,
        id,
        &cancel,
        || progress.get(),
        |p| state.events.case(id, "running", p),
        async {
            outcome
                .await
                .unwrap_or(Err(RunFailure::Failed("solver thread lost".into())))
        },
    )
    .await;
    state.running.remove(id);
    match outcome {
        Ok((_, stored)) => {
            if let Err(e) = state.store.put_result(&hash, &stored).await {
                // Not run again: the same run would meet the same storage error.
                tracing::error!(error = %e, id, "storing a result failed");
                let reason = format!("storing the result failed: {e}");
                return end(state, id, JobStatus::Failed, Some(&reason), progress.get()).await;
            }
            end(state, id, JobStatus::Succeeded, None, 1.0).await;
        }
        // Cancelled by request (the store says so already), lease lost or shutdown (the
        // job goes back to the queue): nothing to record here.
        Err(RunFailure::Cancelled) => {}
        Err(RunFailure::Failed(reason)) => {
            tracing::info!(id, %reason, "case failed");
            end(state, id, JobStatus::Failed, Some(&reason), progress.get()).await;
        }
    }
}
