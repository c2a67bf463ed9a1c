//! The durable job queue over the `jobs` header table, one code path for every kind.
//!
//! A worker claims the best queued job of a kind (priority, then age) atomically
//! (`UPDATE … WHERE id = (SELECT …) RETURNING`) with a lease (`lease_owner`,
//! `lease_expires_at`) it renews while the job runs (the heartbeat, [`Store::renew`]); a
//! job whose lease expired goes back to the queue (a graceful stop returns its own at
//! once). Every write that ends a job is conditioned on the lease owner, so a worker that
//! lost its lease cannot overwrite a newer state. On PostgreSQL the inner `SELECT` takes
//! `FOR UPDATE SKIP LOCKED` (concurrent claims skip each other's row); on SQLite the one
//! statement runs under the single writer lock (with the busy timeout).

use super::dialect::retry_busy;
use super::{now_ms, with_pool, JobStatus, Store, StoreError};

/// Which kind of job (the `kind` of its header, and the table of its payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobKind {
    Case,
    Study,
    /// A chunk of a study's evaluations (queued by its driver, `store/inflight.rs`).
    Batch,
}

impl JobKind {
    pub const ALL: [JobKind; 3] = [JobKind::Case, JobKind::Study, JobKind::Batch];

    pub fn as_str(self) -> &'static str {
        match self {
            JobKind::Case => "case",
            JobKind::Study => "study",
            JobKind::Batch => "batch",
        }
    }

    /// Whether its runs use the solver (a study's driver only queues batches and waits).
    pub fn runs_solver(self) -> bool {
        self != JobKind::Study
    }

    /// A job of this kind that was running when its process died this many times is
    /// failed, not claimed: [`MAX_CRASHES`] for what runs the solver (a second crash is
    /// surely the run's own), [`MAX_DRIVER_CRASHES`] for a study's driver (it runs no
    /// solver: its worker died of something else).
    pub fn max_crashes(self) -> i64 {
        if self.runs_solver() {
            MAX_CRASHES
        } else {
            MAX_DRIVER_CRASHES
        }
    }
}

/// A job a worker now holds.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct ClaimedJob {
    pub id: String,
    /// The stored (validated) document.
    pub document: String,
    /// Its process died under it before: it runs alone.
    #[sqlx(rename = "crashes", try_from = "i64")]
    pub suspect: Crashed,
}

/// Whether a job's process died under it before (it then runs alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crashed(pub bool);

impl From<i64> for Crashed {
    fn from(crashes: i64) -> Self {
        Crashed(crashes > 0)
    }
}

/// Which queued jobs a claim may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suspects {
    /// Only jobs that never were running when their process died.
    Exclude,
    /// Only jobs that were (the caller runs nothing else meanwhile).
    Only,
    /// Either (a study: its driver runs no solver).
    Any,
}

impl Suspects {
    /// The claim's condition on `crashes`.
    fn condition(self) -> &'static str {
        match self {
            Suspects::Exclude => " AND crashes = 0",
            Suspects::Only => " AND crashes > 0",
            Suspects::Any => "",
        }
    }
}

/// A job that runs the solver and was running when its process died this many times is
/// failed, not claimed.
pub const MAX_CRASHES: i64 = 2;
/// The same for a study's driver.
pub const MAX_DRIVER_CRASHES: i64 = 5;

/// What cancelling a job did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CancelOutcome {
    /// It was queued or running and is now cancelled.
    Cancelled {
        was: JobStatus,
    },
    /// It had already finished with this status.
    AlreadyFinished(JobStatus),
    NotFound,
}

impl Store {
    /// Claim the oldest queued job of `kind` (of those `suspects` admits) for `owner` with
    /// a lease of `lease_ms`; a case job that follows another (same hash in flight) is
    /// never claimed. First, a job whose process died under it
    /// [`JobKind::max_crashes`] times, or that was taken back `max_attempts` times, is
    /// failed with the reason (and settled).
    pub async fn claim(
        &self,
        kind: JobKind,
        owner: &str,
        lease_ms: i64,
        max_attempts: i64,
        suspects: Suspects,
    ) -> Result<Option<ClaimedJob>, StoreError> {
        let now = now_ms();
        // `attempts > 0 OR crashes > 0` (implied by the bounds, both at least 1) is the
        // condition of the partial index `jobs_requeued` (migration 0005): with it, this
        // pass reads only the jobs that went back to the queue, not every queued one.
        let failed: Vec<String> = retry_busy(|| async move {
            Ok::<_, StoreError>(with_pool!(self, pool => sqlx::query_scalar(
            "UPDATE jobs SET status = 'failed', finished_at = $1, lease_owner = NULL,
                 lease_expires_at = NULL,
                 error = CASE WHEN crashes >= $3
                     THEN 'the run ended its process ' || crashes || ' times (it was killed, \
                           aborted or ran out of memory); not retried'
                     ELSE 'abandoned: the job was interrupted ' || attempts || ' times' END
             WHERE kind = $4 AND status = 'queued' AND (attempts > 0 OR crashes > 0)
               AND (attempts >= $2 OR crashes >= $3)
             RETURNING id",
        )
        .bind(now)
        .bind(max_attempts.max(1))
        .bind(kind.max_crashes())
        .bind(kind.as_str())
        .fetch_all(pool)
        .await?))
        })
        .await?;
        for id in &failed {
            tracing::warn!(%id, ?kind, "a job that crashed its process failed");
            self.settle(id).await?;
        }
        let dialect = self.dialect();
        let sql = format!(
            "UPDATE jobs SET status = 'running', lease_owner = $1, lease_expires_at = $2,
                 started_at = COALESCE(started_at, $3), attempts = attempts + 1
             WHERE id = (SELECT id FROM jobs WHERE kind = $4 AND status = 'queued'
                             AND follows IS NULL{}
                             ORDER BY priority DESC, created_at, {} LIMIT 1{})
               AND status = 'queued'
             RETURNING id, document, crashes",
            suspects.condition(),
            dialect.arrival(),
            dialect.skip_locked()
        );
        let sql = &sql;
        retry_busy(|| async move {
            Ok(with_pool!(self, pool => sqlx::query_as(sql)
        .bind(owner)
        .bind(now + lease_ms)
        .bind(now)
        .bind(kind.as_str())
        .fetch_optional(pool)
        .await?))
        })
        .await
    }

    /// The heartbeat: renew the lease and record progress (0..1). False when the job is no
    /// longer this owner's running job (cancelled, or its lease was taken back).
    pub async fn renew(
        &self,
        id: &str,
        owner: &str,
        lease_ms: i64,
        progress: f64,
    ) -> Result<bool, StoreError> {
        let done = retry_busy(|| async move {
            Ok::<_, StoreError>(with_pool!(self, pool => sqlx::query(
            "UPDATE jobs SET lease_expires_at = $1, progress = $2
             WHERE id = $3 AND status = 'running' AND lease_owner = $4",
        )
        .bind(now_ms() + lease_ms)
        .bind(progress.clamp(0.0, 1.0))
        .bind(id)
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected()))
        })
        .await?;
        Ok(done == 1)
    }

    /// End this owner's running job with `status` (`succeeded` or `failed`) and an error,
    /// and settle it (the case jobs following it end with it). False when the job was no
    /// longer this owner's (e.g. cancelled meanwhile).
    pub async fn finish(
        &self,
        id: &str,
        owner: &str,
        status: JobStatus,
        error: Option<&str>,
    ) -> Result<bool, StoreError> {
        let done = retry_busy(|| async move {
            Ok::<_, StoreError>(with_pool!(self, pool => sqlx::query(
            "UPDATE jobs SET status = $1, error = $2, finished_at = $3,
                 progress = CASE WHEN $1 = 'succeeded' THEN 1.0 ELSE progress END,
                 lease_owner = NULL, lease_expires_at = NULL
             WHERE id = $4 AND status = 'running' AND lease_owner = $5",
        )
        .bind(status.as_str())
        .bind(error)
        .bind(now_ms())
        .bind(id)
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected()))
        })
        .await?;
        if done == 1 {
            self.settle(id).await?;
        }
        Ok(done == 1)
    }

    /// Cancel a queued or running job of `kind`, and settle it (a study's batches are
    /// cancelled with it).
    pub async fn cancel(&self, kind: JobKind, id: &str) -> Result<CancelOutcome, StoreError> {
        loop {
            let current: Option<String> = with_pool!(self, pool => sqlx::query_scalar("SELECT status FROM jobs WHERE id = $1 AND kind = $2")
                    .bind(id)
                    .bind(kind.as_str())
                    .fetch_optional(pool)
                    .await?);
            let Some(was) = current.map(|s| s.parse::<JobStatus>()).transpose()? else {
                return Ok(CancelOutcome::NotFound);
            };
            if !was.is_active() {
                return Ok(CancelOutcome::AlreadyFinished(was));
            }
            // Conditioned on the status just read: a job that moved on meanwhile is read again.
            let done = with_pool!(self, pool => sqlx::query(
                "UPDATE jobs SET status = 'cancelled', finished_at = $1,
                     lease_owner = NULL, lease_expires_at = NULL, error = 'cancelled by request'
                 WHERE id = $2 AND status = $3",
            )
            .bind(now_ms())
            .bind(id)
            .bind(was.as_str())
            .execute(pool)
            .await?
            .rows_affected());
            if done == 1 {
                self.settle(id).await?;
                if kind == JobKind::Study {
                    self.cancel_batches(id).await?;
                }
                return Ok(CancelOutcome::Cancelled { was });
            }
        }
    }

    /// Put back into the queue the running jobs whose lease expired before now, whichever
    /// process held them. A lease lapses only when its owner stopped renewing it (its
    /// process died, was killed, or lost the database): each counts a crash, not an
    /// attempt, and runs alone next time. Jobs with a live lease are never touched, so
    /// any number of processes may share the database and call this at any time.
    pub async fn requeue_stale(&self) -> Result<u64, StoreError> {
        let done = retry_busy(|| async move {
            Ok::<_, StoreError>(with_pool!(self, pool => sqlx::query(
            "UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_at = NULL,
                 crashes = crashes + 1,
                 attempts = CASE WHEN attempts > 1 THEN attempts - 1 ELSE 0 END
             WHERE status = 'running' AND (lease_expires_at IS NULL OR lease_expires_at < $1)",
        )
        .bind(now_ms())
        .execute(pool)
        .await?
        .rows_affected()))
        })
        .await?;
        if done > 0 {
            self.announce_queued(&JobKind::ALL).await;
        }
        Ok(done)
    }

    /// Put back into the queue the running jobs of `owner` (graceful shutdown).
    pub async fn release_owned(&self, owner: &str) -> Result<u64, StoreError> {
        let done = retry_busy(|| async move {
            Ok::<_, StoreError>(with_pool!(self, pool => sqlx::query(
            "UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_at = NULL,
                 attempts = CASE WHEN attempts > 1 THEN attempts - 1 ELSE 0 END
             WHERE status = 'running' AND lease_owner = $1",
        )
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected()))
        })
        .await?;
        if done > 0 {
            self.announce_queued(&JobKind::ALL).await;
        }
        Ok(done)
    }

    /// Number of queued and running jobs, every kind together.
    pub async fn counts(&self) -> Result<(i64, i64), StoreError> {
        Ok(with_pool!(self, pool => sqlx::query_as(
            "SELECT
                 (SELECT COUNT(*) FROM jobs WHERE status = 'queued'),
                 (SELECT COUNT(*) FROM jobs WHERE status = 'running')",
        )
        .fetch_one(pool)
        .await?))
    }
}
