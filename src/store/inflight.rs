//! Work in flight, by case hash, and a study's evaluation batches.
//!
//! `inflight` names, for each case hash being computed, the one queued or running job
//! that computes it: a case job, or a *batch* (a chunk of a study's cases, a job of kind
//! `batch` that any worker claims). Whoever else wants that hash meanwhile waits on that
//! job instead of running the case again: a case job *follows* it (`jobs.follows`; never
//! claimed, it ends when the job it follows is settled), a study's driver polls the job's
//! end ([`Store::ended_jobs`]) and reads the result by hash. When a job ends, [`Store::settle`]
//! drops its `inflight` rows and ends its followers: succeeded when the result is stored,
//! failed with the run's error, or — the job was cancelled — one follower leads instead.

use super::{now_ms, with_pool, JobStatus, Store, StoreError};

/// What queuing a batch of cases did, hash by hash.
#[derive(Debug, Default, Clone)]
pub struct Queued {
    /// The batch queued with the hashes no job computed yet (None: no hash was left).
    pub batch: Option<String>,
    /// The hashes that batch computes.
    pub mine: Vec<String>,
    /// Hashes another queued or running job computes: (hash, that job's id).
    pub joined: Vec<(String, String)>,
    /// Hashes whose result is stored already, or whose job just ended (read them).
    pub settled: Vec<String>,
}

/// A job that ended, as a waiter on the hashes it computed sees it.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Ended {
    pub id: String,
    #[sqlx(try_from = "String")]
    pub status: JobStatus,
    pub error: Option<String>,
}

/// `$from, $from+1, …` for `n` parameters.
fn placeholders(from: usize, n: usize) -> String {
    (from..from + n)
        .map(|i| format!("${i}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parameters of one `IN (…)` list at most (both drivers take far more).
const IN_LIST: usize = 500;

/// Register `$2` as the job computing hash `$1`, unless a result is stored for it or
/// another job computes it already (then nothing is written).
pub(super) const LEAD: &str = "INSERT INTO inflight (case_hash, job_id)
     SELECT $1, $2 WHERE NOT EXISTS (SELECT 1 FROM results WHERE case_hash = $1)
     ON CONFLICT (case_hash) DO NOTHING";

impl Store {
    /// Queue one batch (a job of kind `batch`) of the cases `(hash, case document)` that no
    /// job computes yet, for the study `study_id`; say which hashes it took, which another
    /// job computes, and which are settled already. One transaction.
    pub async fn queue_batch(
        &self,
        study_id: Option<&str>,
        cases: &[(String, String)],
    ) -> Result<Queued, StoreError> {
        let id = format!("batch-{}", uuid::Uuid::new_v4());
        let lock = self.dialect().for_update();
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let mut queued = Queued::default();
            let mut documents = Vec::new();
            for (hash, document) in cases {
                let led = sqlx::query(LEAD)
                    .bind(hash)
                    .bind(&id)
                    .execute(&mut *tx)
                    .await?
                    .rows_affected()
                    == 1;
                if led {
                    queued.mine.push(hash.clone());
                    documents.push(document.as_str());
                    continue;
                }
                let leader: Option<String> = sqlx::query_scalar(&format!(
                    "SELECT job_id FROM inflight WHERE case_hash = $1{lock}"
                ))
                .bind(hash)
                .fetch_optional(&mut *tx)
                .await?;
                match leader {
                    Some(leader) => queued.joined.push((hash.clone(), leader)),
                    None => queued.settled.push(hash.clone()),
                }
            }
            if !documents.is_empty() {
                let document = format!("[{}]", documents.join(","));
                sqlx::query(
                    "INSERT INTO jobs (id, kind, name, document, status, progress, created_at)
                     VALUES ($1, 'batch', $2, $3, 'queued', 0.0, $4)",
                )
                .bind(&id)
                .bind(format!(
                    "{} evaluations of {}",
                    documents.len(),
                    study_id.unwrap_or("a robustness check")
                ))
                .bind(&document)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?;
                sqlx::query("INSERT INTO batches (id, study_id, size) VALUES ($1, $2, $3)")
                    .bind(&id)
                    .bind(study_id)
                    .bind(documents.len() as i64)
                    .execute(&mut *tx)
                    .await?;
                queued.batch = Some(id);
            }
            tx.commit().await?;
            Ok(queued)
        })
    }

    /// The stored results (`RunResult` JSON) of those of `hashes` that have one.
    pub async fn stored_results(
        &self,
        hashes: &[String],
    ) -> Result<Vec<(String, String)>, StoreError> {
        let mut out = Vec::new();
        for part in hashes.chunks(IN_LIST) {
            let sql = format!(
                "SELECT case_hash, result FROM results WHERE case_hash IN ({})",
                placeholders(1, part.len())
            );
            let rows: Vec<(String, String)> = with_pool!(self, pool => {
                let mut q = sqlx::query_as(&sql);
                for h in part {
                    q = q.bind(h);
                }
                q.fetch_all(pool).await?
            });
            out.extend(rows);
        }
        Ok(out)
    }

    /// Those of the jobs `ids` that ended (succeeded, failed or cancelled).
    pub async fn ended_jobs(&self, ids: &[String]) -> Result<Vec<Ended>, StoreError> {
        let mut out = Vec::new();
        for part in ids.chunks(IN_LIST) {
            let sql = format!(
                "SELECT id, status, error FROM jobs
                 WHERE id IN ({}) AND status NOT IN ('queued', 'running')",
                placeholders(1, part.len())
            );
            let rows: Vec<Ended> = with_pool!(self, pool => {
                let mut q = sqlx::query_as(&sql);
                for id in part {
                    q = q.bind(id);
                }
                q.fetch_all(pool).await?
            });
            out.extend(rows);
        }
        Ok(out)
    }

    /// The runs of batch `id` that failed: (hash, why).
    pub async fn batch_failures(&self, id: &str) -> Result<Vec<(String, String)>, StoreError> {
        Ok(with_pool!(self, pool => sqlx::query_as(
            "SELECT case_hash, error FROM batch_failures WHERE job_id = $1",
        )
        .bind(id)
        .fetch_all(pool)
        .await?))
    }

    /// End `owner`'s running batch `id`: its failed runs recorded (the others stored their
    /// results already), succeeded, settled. False (nothing written) when it is no longer
    /// that owner's (cancelled, or its lease was taken back).
    pub async fn finish_batch(
        &self,
        id: &str,
        owner: &str,
        failures: &[(String, String)],
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let done = sqlx::query(
                "UPDATE jobs SET status = 'succeeded', progress = 1.0, finished_at = $1,
                     lease_owner = NULL, lease_expires_at = NULL
                 WHERE id = $2 AND status = 'running' AND lease_owner = $3",
            )
            .bind(now_ms())
            .bind(id)
            .bind(owner)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if done {
                for (hash, error) in failures {
                    sqlx::query(
                        "INSERT INTO batch_failures (job_id, case_hash, error) VALUES ($1, $2, $3)
                         ON CONFLICT (job_id, case_hash) DO NOTHING",
                    )
                    .bind(id)
                    .bind(hash)
                    .bind(error)
                    .execute(&mut *tx)
                    .await?;
                }
                tx.commit().await?;
            }
            done
        });
        if done {
            self.settle(id).await?;
        }
        Ok(done)
    }

    /// A job ended: drop its `inflight` rows and end the case jobs that follow it — with
    /// its result when one is stored for their hash, failed with the run's error, or (it
    /// was cancelled) led by the first of them, the others following that one.
    pub(super) async fn settle(&self, id: &str) -> Result<(), StoreError> {
        let lock = self.dialect().for_update();
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            // First: a follower registering meanwhile reads these rows FOR UPDATE, so it
            // either committed before (and is seen below) or finds no row and leads.
            sqlx::query("DELETE FROM inflight WHERE job_id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
            let followers: Vec<(String, String)> = sqlx::query_as(
                "SELECT j.id, c.case_hash FROM jobs j JOIN cases c ON c.id = j.id
                 WHERE j.follows = $1 AND j.status = 'queued'",
            )
            .bind(id)
            .fetch_all(&mut *tx)
            .await?;
            if !followers.is_empty() {
                let (status, error): (String, Option<String>) =
                    sqlx::query_as("SELECT status, error FROM jobs WHERE id = $1")
                        .bind(id)
                        .fetch_one(&mut *tx)
                        .await?;
                let now = now_ms();
                for (follower, hash) in followers {
                    let stored: bool = sqlx::query_scalar(
                        "SELECT EXISTS (SELECT 1 FROM results WHERE case_hash = $1)",
                    )
                    .bind(&hash)
                    .fetch_one(&mut *tx)
                    .await?;
                    let failure: Option<String> = sqlx::query_scalar(
                        "SELECT error FROM batch_failures WHERE job_id = $1 AND case_hash = $2",
                    )
                    .bind(id)
                    .bind(&hash)
                    .fetch_optional(&mut *tx)
                    .await?;
                    let failure = failure.or_else(|| {
                        (status == JobStatus::Failed.as_str()).then(|| error.clone()).flatten()
                    });
                    if stored || failure.is_some() {
                        sqlx::query(
                            "UPDATE jobs SET status = $1, error = $2, progress = $3,
                                 started_at = COALESCE(started_at, $4), finished_at = $4
                             WHERE id = $5 AND status = 'queued'",
                        )
                        .bind(if stored { "succeeded" } else { "failed" })
                        .bind(if stored { None } else { failure })
                        .bind(if stored { 1.0 } else { 0.0 })
                        .bind(now)
                        .bind(&follower)
                        .execute(&mut *tx)
                        .await?;
                        continue;
                    }
                    // Cancelled: the first follower of the hash leads, the others follow it.
                    sqlx::query(LEAD)
                        .bind(&hash)
                        .bind(&follower)
                        .execute(&mut *tx)
                        .await?;
                    let leader: Option<String> = sqlx::query_scalar(&format!(
                        "SELECT job_id FROM inflight WHERE case_hash = $1{lock}"
                    ))
                    .bind(&hash)
                    .fetch_optional(&mut *tx)
                    .await?;
                    sqlx::query("UPDATE jobs SET follows = $1 WHERE id = $2")
                        .bind(leader.filter(|l| *l != follower))
                        .bind(&follower)
                        .execute(&mut *tx)
                        .await?;
                }
            }
            tx.commit().await?;
        });
        Ok(())
    }

    /// Settle what a process that died between ending a job and settling it left: jobs
    /// that ended with `inflight` rows or queued followers. Any process may call this at
    /// any time (it touches only ended jobs); the number of jobs settled.
    pub async fn settle_orphans(&self) -> Result<usize, StoreError> {
        let ended: Vec<String> = with_pool!(self, pool => sqlx::query_scalar(
            "SELECT i.job_id FROM inflight i JOIN jobs l ON l.id = i.job_id
             WHERE l.status NOT IN ('queued', 'running')
             UNION
             SELECT j.follows FROM jobs j JOIN jobs l ON l.id = j.follows
             WHERE j.status = 'queued' AND l.status NOT IN ('queued', 'running')",
        )
        .fetch_all(pool)
        .await?);
        for id in &ended {
            self.settle(id).await?;
        }
        Ok(ended.len())
    }

    /// Cancel the queued and running batches of study `study_id` (it was cancelled).
    pub(super) async fn cancel_batches(&self, study_id: &str) -> Result<(), StoreError> {
        let ids: Vec<String> = with_pool!(self, pool => sqlx::query_scalar(
            "UPDATE jobs SET status = 'cancelled', finished_at = $1, lease_owner = NULL,
                 lease_expires_at = NULL, error = 'its study was cancelled'
             WHERE id IN (SELECT id FROM batches WHERE study_id = $2)
               AND status IN ('queued', 'running')
             RETURNING id",
        )
        .bind(now_ms())
        .bind(study_id)
        .fetch_all(pool)
        .await?);
        for id in &ids {
            self.settle(id).await?;
        }
        Ok(())
    }
}
