//! Leases, one code path for every kind of job: claim a job from the queue, hold it while
//! it runs (the heartbeat renews the lease and reports progress), record how it ended,
//! and take back jobs whose lease lapsed. What a job *does* is its kind's [`Runner`]
//! (`case.rs`, `study.rs`, which use this module).

use super::ServiceState;
use crate::store::{now_ms, ClaimedJob, JobKind, JobStatus, StoreError, Suspects};
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// Progress is written and broadcast at most this often (the ~5 per second of the contract).
const TICK: Duration = Duration::from_millis(200);
/// A job whose lease was taken back this many times fails.
const MAX_ATTEMPTS: i64 = 5;
/// A loop with nothing to claim looks again this often even when not woken.
const POLL: Duration = Duration::from_millis(500);

/// Jobs this process holds, and whether one of them is a suspect (its process died
/// under it before): a suspect runs alone, so that a second crash is surely its own.
#[derive(Debug, Default)]
pub struct Claims {
    held: AtomicUsize,
    suspect: AtomicBool,
    gate: tokio::sync::Mutex<()>,
}

/// One wake-up per kind: queuing a case wakes a case loop, never a study runner; and one
/// for the drivers waiting on batches, when a job of this process ended.
#[derive(Debug, Default)]
pub struct Wakes {
    case: Notify,
    study: Notify,
    batch: Notify,
    settled: Notify,
}

impl Wakes {
    pub fn of(&self, kind: JobKind) -> &Notify {
        match kind {
            JobKind::Case => &self.case,
            JobKind::Study => &self.study,
            JobKind::Batch => &self.batch,
        }
    }

    /// Notified (every waiter) when a job of this process ended: a study's driver waiting
    /// on its batches looks at once instead of at its next poll.
    pub fn settled(&self) -> &Notify {
        &self.settled
    }

    /// Wake every waiting loop of every kind (jobs came back to the queue).
    pub fn all(&self) {
        for kind in JobKind::ALL {
            self.of(kind).notify_waiters();
        }
    }
}

/// Claim a job of `kind` unless a suspect runs here: a suspect only when nothing else
/// runs here, else a job that is not one. A study (its driver runs no solver: its
/// evaluations are batches) is claimed whatever runs here and does not count: a process
/// running a suspect must still drive a study, or a study could wait forever on batches
/// that no process may claim.
async fn claim(state: &ServiceState, kind: JobKind) -> Result<Option<ClaimedJob>, StoreError> {
    let lease = state.config.lease_ms();
    if !kind.runs_solver() {
        let job = state
            .store
            .claim(kind, &state.owner, lease, MAX_ATTEMPTS, Suspects::Any)
            .await?;
        if let Some(job) = &job {
            tracing::debug!(id = %job.id, ?kind, expires = now_ms() + lease, "claimed");
        }
        return Ok(job);
    }
    let claims = &state.claims;
    let _gate = claims.gate.lock().await;
    if claims.suspect.load(Ordering::Acquire) {
        return Ok(None);
    }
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
        tracing::debug!(id = %job.id, ?kind, expires = now_ms() + lease, "claimed");
        claims.held.fetch_add(1, Ordering::AcqRel);
        if job.suspect.0 {
            tracing::warn!(id = %job.id, ?kind, "running alone a job whose process died under it");
            claims.suspect.store(true, Ordering::Release);
        }
    }
    Ok(job)
}

/// What runs a claimed job of one kind to its end.
pub type Runner = fn(Arc<ServiceState>, ClaimedJob) -> Pin<Box<dyn Future<Output = ()> + Send>>;

/// Claim and run jobs of `kind` with `run` until shutdown.
pub(super) async fn job_loop(state: Arc<ServiceState>, kind: JobKind, run: Runner) {
    while !state.shutting_down() {
        match claim(&state, kind).await {
            Ok(Some(job)) => {
                let suspect = job.suspect.0 && kind.runs_solver();
                run(state.clone(), job).await;
                if kind.runs_solver() {
                    state.claims.held.fetch_sub(1, Ordering::AcqRel);
                }
                if suspect {
                    state.claims.suspect.store(false, Ordering::Release);
                    state.wakes.all();
                }
            }
            Ok(None) => {
                tokio::select! {
                    _ = state.wakes.of(kind).notified() => {}
                    _ = tokio::time::sleep(POLL) => {}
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

/// Take back, now and then, running jobs whose lease lapsed, and settle the jobs a dead
/// process ended without settling.
pub(super) async fn reaper(state: Arc<ServiceState>) {
    let period = Duration::from_millis((state.config.lease_ms() / 3).max(100) as u64);
    loop {
        tokio::select! {
            _ = tokio::time::sleep(period) => {}
            _ = state.on_shutdown() => return,
        }
        let started = Instant::now();
        let now = now_ms();
        let requeued = state.store.requeue_stale().await;
        tracing::debug!(
            now,
            took_ms = started.elapsed().as_millis() as u64,
            ?requeued,
            "reaper: took back lapsed leases"
        );
        match requeued {
            Ok(n) if n > 0 => {
                tracing::warn!(jobs = n, "re-queued jobs whose lease lapsed");
                state.wakes.all();
            }
            Ok(_) => {}
            Err(e) => tracing::error!(error = %e, "re-queueing lapsed jobs failed"),
        }
        let started = Instant::now();
        let settled = state.store.settle_orphans().await;
        tracing::debug!(
            took_ms = started.elapsed().as_millis() as u64,
            ?settled,
            "reaper: settled orphans"
        );
        match settled {
            Ok(n) if n > 0 => {
                tracing::warn!(jobs = n, "settled jobs whose process died as they ended");
                state.wakes.settled().notify_waiters();
            }
            Ok(_) => {}
            Err(e) => tracing::error!(error = %e, "settling ended jobs failed"),
        }
    }
}

/// Drive `work` to its end while renewing the job's lease every tick (or when progress
/// moves) and calling `on_progress`. Raises `cancel` when the job stops being ours
/// (cancelled by request, lease taken back) or the service shuts down.
///
/// The heartbeat is a future of its own beside `work`, both polled by one `select!`:
/// a renewal waiting on the database never stops `work` from being polled. (Awaiting the
/// renewal in a `select!` arm did: `work` could hold a write transaction — a batch
/// stores its results as they arrive — while the renewal waited for that very write
/// lock, SQLite's 30 s busy timeout and then the busy retries, and every other process's
/// writes waited behind it, the reapers' take-back of a dead worker's lease included.)
pub(super) async fn supervise<T>(
    state: &ServiceState,
    id: &str,
    cancel: &AtomicBool,
    progress: impl Fn() -> f64,
    on_progress: impl Fn(f64),
    work: impl Future<Output = T>,
) -> T {
    let lease = state.config.lease_ms();
    let renew_every = Duration::from_millis((lease / 4).max(50) as u64);
    let heartbeat = async {
        let mut ticker = tokio::time::interval(TICK);
        let mut last_progress = f64::NAN;
        let mut last_renew = Instant::now();
        loop {
            ticker.tick().await;
            if state.shutting_down() {
                cancel.store(true, Ordering::Relaxed);
            }
            let p = progress();
            let moved = p != last_progress;
            if !moved && last_renew.elapsed() < renew_every {
                continue;
            }
            let asked = Instant::now();
            let renewed = state.store.renew(id, &state.owner, lease, p).await;
            tracing::debug!(
                id,
                expires = now_ms() + lease,
                took_ms = asked.elapsed().as_millis() as u64,
                ?renewed,
                "renewed"
            );
            match renewed {
                Ok(true) => last_renew = Instant::now(),
                Ok(false) => cancel.store(true, Ordering::Relaxed),
                Err(e) => tracing::warn!(error = %e, id, "renewing a lease failed"),
            }
            if moved {
                last_progress = p;
                on_progress(p);
            }
        }
    };
    tokio::pin!(work, heartbeat);
    tokio::select! {
        out = &mut work => out,
        _ = &mut heartbeat => unreachable!("the heartbeat loops for ever"),
    }
}

/// Record the end of a job this process held: the status when it was recorded, None
/// when the job was no longer ours (cancelled meanwhile) or the write failed (logged; the
/// lease will lapse and the job run again).
pub(super) async fn finish(
    state: &ServiceState,
    id: &str,
    status: JobStatus,
    error: Option<&str>,
) -> Option<JobStatus> {
    match state.store.finish(id, &state.owner, status, error).await {
        Ok(true) => {
            state.wakes.settled().notify_waiters();
            Some(status)
        }
        Ok(false) => None,
        Err(e) => {
            tracing::error!(error = %e, id, "recording the end of a job failed");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use futures::FutureExt;

    /// A job whose work holds a SQLite write transaction across an await (a batch storing
    /// a result) while the heartbeat renews its lease: the renewal waits for that lock, and
    /// must not keep the work from being polled, or both wait out the busy timeout (30 s)
    /// and the busy retries, holding every other process's writes.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_renewal_waiting_on_the_write_lock_does_not_stall_the_work_holding_it() {
        use crate::store::{NewJob, NewPayload, Pool};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lease.db");
        let mut config = crate::service::ServiceConfig::with_database(path.to_str().unwrap());
        config.workers = Some(0);
        config.lease_seconds = 2.0;
        let service = crate::service::Service::start(config).await.unwrap();
        let state = service.state();
        let job = NewJob {
            id: "held".into(),
            name: "held".into(),
            document: "{}".into(),
            payload: NewPayload::Case {
                case_hash: "h".into(),
                fidelity: "lumped".into(),
            },
        };
        state.store.insert(&job, 100, 100_000).await.unwrap();
        let claimed = state
            .store
            .claim(JobKind::Case, &state.owner, 2_000, 5, Suspects::Exclude)
            .await
            .unwrap();
        assert_eq!(claimed.map(|j| j.id).as_deref(), Some("held"));
        let Pool::Sqlite(pool) = state.store.backend() else {
            panic!("a SQLite store")
        };
        let ticks = std::sync::atomic::AtomicU32::new(0);
        let cancel = AtomicBool::new(false);
        // The work: a write transaction held over three heartbeat ticks.
        let work = async {
            let mut tx = pool.begin().await.unwrap();
            sqlx::query("UPDATE jobs SET name = 'writing' WHERE id = 'held'")
                .execute(&mut *tx)
                .await
                .unwrap();
            tokio::time::sleep(TICK * 3).await;
            tx.commit().await.unwrap();
        };
        let started = Instant::now();
        let supervised = supervise(
            &state,
            "held",
            &cancel,
            // Progress moves at every tick, so every tick renews.
            || ticks.fetch_add(1, Ordering::Relaxed) as f64 / 1000.0,
            |_| {},
            work,
        );
        tokio::time::timeout(Duration::from_secs(5), supervised)
            .await
            .expect("the work waited on its own renewal");
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "{:?}",
            started.elapsed()
        );
        assert!(!cancel.load(Ordering::Relaxed), "the lease stayed ours");
        // The renewal behind the lock went through once the work committed.
        let (name, expires): (String, i64) =
            sqlx::query_as("SELECT name, lease_expires_at FROM jobs WHERE id = 'held'")
                .fetch_one(pool)
                .await
                .unwrap();
        assert_eq!(name, "writing");
        assert!(expires > now_ms() + 1_000, "renewed: {expires}");
        service.shutdown().await;
    }

    #[tokio::test]
    async fn queuing_a_case_wakes_a_case_loop_and_no_study_runner() {
        let wakes = Wakes::default();
        let case = wakes.of(JobKind::Case).notified();
        let study = wakes.of(JobKind::Study).notified();
        tokio::pin!(case, study);
        case.as_mut().enable();
        study.as_mut().enable();
        wakes.of(JobKind::Case).notify_one();
        assert!(case.now_or_never().is_some(), "the case loop is woken");
        assert!(study.now_or_never().is_none(), "the study runner sleeps on");
        // Jobs back in the queue wake every waiting loop of every kind.
        let (case, study) = (
            wakes.of(JobKind::Case).notified(),
            wakes.of(JobKind::Study).notified(),
        );
        tokio::pin!(case, study);
        case.as_mut().enable();
        study.as_mut().enable();
        wakes.all();
        assert!(case.now_or_never().is_some() && study.now_or_never().is_some());
    }
}
