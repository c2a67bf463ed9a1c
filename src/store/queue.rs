//! The durable job queue: cases and studies are jobs in their own tables with the same
//! queue columns (`status`, `lease_owner`, `lease_until`, `attempts`).
//!
//! A worker claims the oldest queued job atomically (`UPDATE … RETURNING`) with a lease it
//! renews while the job runs; a job whose lease expired, or that was running when the
//! service stopped, goes back to the queue. Every write that ends a job is conditioned on
//! the lease owner, so a worker that lost its lease cannot overwrite a newer state.

use super::{now_ms, JobStatus, Store, StoreError};
use sqlx::Row;

/// Which kind of job (and so which table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JobKind {
    Case,
    Study,
}

impl JobKind {
    fn table(self) -> &'static str {
        match self {
            JobKind::Case => "cases",
            JobKind::Study => "studies",
        }
    }
}

/// A job a worker now holds.
#[derive(Debug, Clone)]
pub struct ClaimedJob {
    pub id: String,
    /// The stored (validated) document.
    pub document: String,
    /// Its process died under it before: it runs alone.
    pub suspect: bool,
}

/// Which queued jobs a claim may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suspects {
    /// Only jobs that never were running when their process died.
    Exclude,
    /// Only jobs that were (the caller runs nothing else meanwhile).
    Only,
}

/// A job that was running when its process died this many times is failed, not claimed.
pub const MAX_CRASHES: i64 = 2;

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
    /// a lease of `lease_ms`. First, a job whose process died under it [`MAX_CRASHES`]
    /// times, or that was taken back `max_attempts` times, is failed with the reason.
    pub async fn claim(
        &self,
        kind: JobKind,
        owner: &str,
        lease_ms: i64,
        max_attempts: i64,
        suspects: Suspects,
    ) -> Result<Option<ClaimedJob>, StoreError> {
        let table = kind.table();
        let now = now_ms();
        let failed = sqlx::query(&format!(
            "UPDATE {table} SET status = 'failed', finished_at = ?1, lease_owner = NULL,
                 lease_until = NULL,
                 error = CASE WHEN crashes >= ?3
                     THEN 'the run ended its process ' || crashes || ' times (it was killed, \
                           aborted or ran out of memory); not retried'
                     ELSE 'abandoned: the job was interrupted ' || attempts || ' times' END
             WHERE status = 'queued' AND (attempts >= ?2 OR crashes >= ?3)
             RETURNING id"
        ))
        .bind(now)
        .bind(max_attempts)
        .bind(MAX_CRASHES)
        .fetch_all(self.pool())
        .await?;
        for row in &failed {
            tracing::warn!(id = %row.get::<String, _>("id"), ?kind, "a job that crashed its process failed");
        }
        let row = sqlx::query(&format!(
            "UPDATE {table} SET status = 'running', lease_owner = ?1, lease_until = ?2,
                 started_at = COALESCE(started_at, ?3), attempts = attempts + 1
             WHERE id = (SELECT id FROM {table} WHERE status = 'queued'
                             AND (crashes > 0) = ?4 ORDER BY rowid LIMIT 1)
               AND status = 'queued'
             RETURNING id, document, crashes"
        ))
        .bind(owner)
        .bind(now + lease_ms)
        .bind(now)
        .bind(suspects == Suspects::Only)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|r| ClaimedJob {
            id: r.get("id"),
            document: r.get("document"),
            suspect: r.get::<i64, _>("crashes") > 0,
        }))
    }

    /// Renew the lease and record progress (0..1). False when the job is no longer this
    /// owner's running job (cancelled, or its lease was taken back).
    pub async fn renew(
        &self,
        kind: JobKind,
        id: &str,
        owner: &str,
        lease_ms: i64,
        progress: f64,
    ) -> Result<bool, StoreError> {
        let table = kind.table();
        let done = sqlx::query(&format!(
            "UPDATE {table} SET lease_until = ?1, progress = ?2
             WHERE id = ?3 AND status = 'running' AND lease_owner = ?4"
        ))
        .bind(now_ms() + lease_ms)
        .bind(progress.clamp(0.0, 1.0))
        .bind(id)
        .bind(owner)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// End this owner's running job with `status` (`succeeded` or `failed`) and an error.
    /// False when the job was no longer this owner's (e.g. cancelled meanwhile).
    pub async fn finish(
        &self,
        kind: JobKind,
        id: &str,
        owner: &str,
        status: JobStatus,
        error: Option<&str>,
    ) -> Result<bool, StoreError> {
        let table = kind.table();
        let progress = if status == JobStatus::Succeeded {
            "1.0"
        } else {
            "progress"
        };
        let done = sqlx::query(&format!(
            "UPDATE {table} SET status = ?1, error = ?2, finished_at = ?3, progress = {progress},
                 lease_owner = NULL, lease_until = NULL
             WHERE id = ?4 AND status = 'running' AND lease_owner = ?5"
        ))
        .bind(status.as_str())
        .bind(error)
        .bind(now_ms())
        .bind(id)
        .bind(owner)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Cancel a queued or running job.
    pub async fn cancel(&self, kind: JobKind, id: &str) -> Result<CancelOutcome, StoreError> {
        let table = kind.table();
        loop {
            let current: Option<String> =
                sqlx::query_scalar(&format!("SELECT status FROM {table} WHERE id = ?1"))
                    .bind(id)
                    .fetch_optional(self.pool())
                    .await?;
            let Some(was) = current.and_then(|s| s.parse::<JobStatus>().ok()) else {
                return Ok(CancelOutcome::NotFound);
            };
            if !was.is_active() {
                return Ok(CancelOutcome::AlreadyFinished(was));
            }
            // Conditioned on the status just read: a job that moved on meanwhile is read again.
            let done = sqlx::query(&format!(
                "UPDATE {table} SET status = 'cancelled', finished_at = ?1,
                     lease_owner = NULL, lease_until = NULL, error = 'cancelled by request'
                 WHERE id = ?2 AND status = ?3"
            ))
            .bind(now_ms())
            .bind(id)
            .bind(was.as_str())
            .execute(self.pool())
            .await?;
            if done.rows_affected() == 1 {
                return Ok(CancelOutcome::Cancelled { was });
            }
        }
    }

    /// Put back into the queue the running jobs whose lease ended before now; with
    /// `all_running`, every running job (start-up of the only service on this file).
    /// Those left running at start-up had their process die under them (a graceful stop
    /// releases its jobs): each counts a crash, not an attempt, and runs alone next time.
    pub async fn requeue_stale(&self, kind: JobKind, all_running: bool) -> Result<u64, StoreError> {
        let table = kind.table();
        let (cutoff, crashed) = if all_running {
            (i64::MAX, 1)
        } else {
            (now_ms(), 0)
        };
        let done = sqlx::query(&format!(
            "UPDATE {table} SET status = 'queued', lease_owner = NULL, lease_until = NULL,
                 crashes = crashes + ?2, attempts = MAX(attempts - ?2, 0)
             WHERE status = 'running' AND (lease_until IS NULL OR lease_until < ?1)"
        ))
        .bind(cutoff)
        .bind(crashed)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected())
    }

    /// Put back into the queue the running jobs of `owner` (graceful shutdown).
    pub async fn release_owned(&self, kind: JobKind, owner: &str) -> Result<u64, StoreError> {
        let table = kind.table();
        let done = sqlx::query(&format!(
            "UPDATE {table} SET status = 'queued', lease_owner = NULL, lease_until = NULL,
                 attempts = MAX(attempts - 1, 0)
             WHERE status = 'running' AND lease_owner = ?1"
        ))
        .bind(owner)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected())
    }

    /// Number of queued and running jobs of `kind`.
    pub async fn counts(&self, kind: JobKind) -> Result<(i64, i64), StoreError> {
        let table = kind.table();
        let row = sqlx::query(&format!(
            "SELECT
                 (SELECT COUNT(*) FROM {table} WHERE status = 'queued') AS queued,
                 (SELECT COUNT(*) FROM {table} WHERE status = 'running') AS running"
        ))
        .fetch_one(self.pool())
        .await?;
        Ok((row.get("queued"), row.get("running")))
    }
}
