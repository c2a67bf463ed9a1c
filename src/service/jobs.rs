//! The job loops: claim a job from the queue, run it on the solver pool while renewing
//! its lease and reporting progress, and record how it ended.

use super::pool::{Progress, RunFailure};
use super::ServiceState;
use crate::case::Case;
use crate::store::{ClaimedJob, JobKind, JobStatus, ResultPart, StoreError, Suspects};
use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Progress is written and broadcast at most this often (the ~5 per second of the contract).
const TICK: Duration = Duration::from_millis(200);
/// A job whose lease was taken back this many times fails.
const MAX_ATTEMPTS: i64 = 5;

/// Jobs this process holds, and whether one of them is a suspect (its process died
/// under it before): a suspect runs alone, so that a second crash is surely its own.
#[derive(Debug, Default)]
pub struct Claims {
    held: std::sync::atomic::AtomicUsize,
    suspect: AtomicBool,
    gate: tokio::sync::Mutex<()>,
}

/// Claim a job of `kind` unless a suspect runs here: a suspect only when nothing else
/// runs here, else a job that is not one.
async fn claim(state: &ServiceState, kind: JobKind) -> Result<Option<ClaimedJob>, StoreError> {
    let claims = &state.claims;
    let _gate = claims.gate.lock().await;
    if claims.suspect.load(Ordering::Acquire) {
        return Ok(None);
    }
    let lease = state.config.lease_ms();
    let store = &state.store;
    let mut job = None;
    if claims.held.load(Ordering::Acquire) == 0 {
        job = store
            .claim(kind, &state.owner, lease, MAX_ATTEMPTS, Suspects::Only)
            .await?;
    }
    if job.is_none() {
        job = store
            .claim(kind, &state.owner, lease, MAX_ATTEMPTS, Suspects::Exclude)
            .await?;
    }
    if let Some(job) = &job {
        claims.held.fetch_add(1, Ordering::AcqRel);
        if job.suspect {
            tracing::warn!(id = %job.id, ?kind, "running alone a job whose process died under it");
            claims.suspect.store(true, Ordering::Release);
        }
    }
    Ok(job)
}

/// Claim and run jobs of `kind` until shutdown.
pub(super) async fn job_loop(state: Arc<ServiceState>, kind: JobKind) {
    while !state.shutting_down() {
        match claim(&state, kind).await {
            Ok(Some(job)) => {
                let suspect = job.suspect;
                match kind {
                    JobKind::Case => run_case(&state, job).await,
                    JobKind::Study => super::study::run_study_job(&state, job).await,
                }
                state.claims.held.fetch_sub(1, Ordering::AcqRel);
                if suspect {
                    state.claims.suspect.store(false, Ordering::Release);
                    state.wake.notify_waiters();
                }
            }
            Ok(None) => {
                tokio::select! {
                    _ = state.wake.notified() => {}
                    _ = tokio::time::sleep(Duration::from_millis(500)) => {}
                    _ = state.on_shutdown() => {}
                }
            }
            Err(e) => {
                tracing::error!(error = %e, ?kind, "claiming a job failed");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

/// Take back, now and then, running jobs whose lease lapsed.
pub(super) async fn reaper(state: Arc<ServiceState>) {
    let period = Duration::from_millis((state.config.lease_ms() / 3).max(100) as u64);
    loop {
        tokio::select! {
            _ = tokio::time::sleep(period) => {}
            _ = state.on_shutdown() => return,
        }
        for kind in [JobKind::Case, JobKind::Study] {
            match state.store.requeue_stale(kind, false).await {
                Ok(n) if n > 0 => {
                    tracing::warn!(?kind, jobs = n, "re-queued jobs whose lease lapsed");
                    state.wake.notify_waiters();
                }
                Ok(_) => {}
                Err(e) => tracing::error!(error = %e, "re-queueing lapsed jobs failed"),
            }
        }
    }
}

/// Drive `work` to its end while renewing the job's lease every tick (or when progress
/// moves) and calling `on_progress`. Raises `cancel` when the job stops being ours
/// (cancelled by request, lease taken back) or the service shuts down.
pub(super) async fn supervise<T>(
    state: &ServiceState,
    kind: JobKind,
    id: &str,
    cancel: &AtomicBool,
    progress: impl Fn() -> f64,
    on_progress: impl Fn(f64),
    work: impl Future<Output = T>,
) -> T {
    let lease = state.config.lease_ms();
    let renew_every = Duration::from_millis((lease / 4).max(50) as u64);
    let mut ticker = tokio::time::interval(TICK);
    let mut last_progress = f64::NAN;
    let mut last_renew = Instant::now();
    tokio::pin!(work);
    loop {
        tokio::select! {
            out = &mut work => return out,
            _ = ticker.tick() => {
                if state.shutting_down() {
                    cancel.store(true, Ordering::Relaxed);
                }
                let p = progress();
                let moved = p != last_progress;
                if !moved && last_renew.elapsed() < renew_every {
                    continue;
                }
                match state.store.renew(kind, id, &state.owner, lease, p).await {
                    Ok(true) => last_renew = Instant::now(),
                    Ok(false) => cancel.store(true, Ordering::Relaxed),
                    Err(e) => tracing::warn!(error = %e, id, "renewing a lease failed"),
                }
                if moved {
                    last_progress = p;
                    on_progress(p);
                }
            }
        }
    }
}

/// Record the end of a job this process held; a failure to write is logged (the lease
/// will lapse and the job run again).
async fn finish(
    state: &ServiceState,
    kind: JobKind,
    id: &str,
    status: JobStatus,
    error: Option<&str>,
) -> bool {
    match state
        .store
        .finish(kind, id, &state.owner, status, error)
        .await
    {
        Ok(ours) => ours,
        Err(e) => {
            tracing::error!(error = %e, id, "recording the end of a job failed");
            false
        }
    }
}

/// Run one claimed case: from the stored result when one exists, else on the pool.
async fn run_case(state: &ServiceState, job: ClaimedJob) {
    let id = job.id.as_str();
    let case: Case = match serde_json::from_str(&job.document) {
        Ok(case) => case,
        Err(e) => {
            let reason = format!("stored case unreadable: {e}");
            if finish(state, JobKind::Case, id, JobStatus::Failed, Some(&reason)).await {
                state.events.case(id, "failed", 0.0);
            }
            return;
        }
    };
    let hash = case.canonical_hash();
    if let Ok(Some(_)) = state.store.result_part(&hash, ResultPart::Result).await {
        if finish(state, JobKind::Case, id, JobStatus::Succeeded, None).await {
            state.events.case(id, "succeeded", 1.0);
        }
        return;
    }
    state.events.case(id, "running", 0.0);
    let cancel = state.running.register(id);
    let progress = Arc::new(Progress::default());
    let outcome = state.pool.submit(case, cancel.clone(), progress.clone());
    let outcome = supervise(
        state,
        JobKind::Case,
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
                if finish(state, JobKind::Case, id, JobStatus::Failed, Some(&reason)).await {
                    state.events.case(id, "failed", progress.get());
                }
                return;
            }
            if finish(state, JobKind::Case, id, JobStatus::Succeeded, None).await {
                state.events.case(id, "succeeded", 1.0);
            }
        }
        // Cancelled by request (the store says so already), lease lost or shutdown (the
        // job goes back to the queue): nothing to record here.
        Err(RunFailure::Cancelled) => {}
        Err(RunFailure::Failed(reason)) => {
            tracing::info!(id, %reason, "case failed");
            if finish(state, JobKind::Case, id, JobStatus::Failed, Some(&reason)).await {
                state.events.case(id, "failed", progress.get());
            }
        }
    }
}
