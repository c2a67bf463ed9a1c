//! Jobs: one header for every kind (the `jobs` table: life cycle, queue, lease), each
//! kind's own columns beside it (`cases`, `studies`). Reads are generic over the kind's
//! [`Payload`]; rows are read with [`sqlx::FromRow`].

use super::Dialect;
use super::{now_ms, with_pool, JobKind, JobStatus, Store, StoreError};
use sqlx::postgres::PgRow;
use sqlx::sqlite::SqliteRow;
use sqlx::FromRow;

/// What every job has, whatever its kind.
#[derive(Debug, Clone, FromRow)]
pub struct JobHeader {
    pub id: String,
    pub name: String,
    #[sqlx(try_from = "String")]
    pub status: JobStatus,
    /// Fraction done, 0..1.
    pub progress: f64,
    /// Higher is claimed first.
    pub priority: i64,
    /// Milliseconds since the epoch.
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<String>,
    /// The worker holding it while it runs, and until when.
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    /// Times it was claimed.
    pub attempts: i64,
    /// The submitted document (only from [`Store::get`]).
    #[sqlx(default)]
    pub document: Option<String>,
}

/// A job as stored: the header and its kind's payload.
#[derive(Debug, Clone)]
pub struct Job<P> {
    pub header: JobHeader,
    pub payload: P,
}

impl<'r, R: sqlx::Row, P: FromRow<'r, R>> FromRow<'r, R> for Job<P>
where
    JobHeader: FromRow<'r, R>,
{
    fn from_row(row: &'r R) -> Result<Self, sqlx::Error> {
        Ok(Job {
            header: JobHeader::from_row(row)?,
            payload: P::from_row(row)?,
        })
    }
}

/// A kind's own columns, read beside the header (`jobs j`); serialised, they are the
/// kind's part of its summary (stored JSON texts as the JSON they hold).
pub trait Payload:
    for<'r> FromRow<'r, SqliteRow>
    + for<'r> FromRow<'r, PgRow>
    + serde::Serialize
    + Send
    + Sync
    + Unpin
    + 'static
{
    const KIND: JobKind;
    /// The payload's columns in a list, in the store's dialect.
    fn columns(dialect: Dialect) -> String;
    /// Further columns of a single job ([`Store::get`]); empty or starting with `,`.
    const DETAIL: &'static str;
    /// The joins that give the columns.
    const JOIN: &'static str;
}

/// A stored JSON text as the JSON it holds (null when absent or unreadable).
fn json_text<S: serde::Serializer>(text: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
    use serde::Serialize;
    let value: Option<serde_json::Value> =
        text.as_deref().and_then(|t| serde_json::from_str(t).ok());
    value.serialize(s)
}

/// A case's own columns, with its result's headline once it succeeded.
#[derive(Debug, Clone, FromRow, serde::Serialize)]
pub struct CasePayload {
    pub fidelity: String,
    pub case_hash: String,
    pub feasible: Option<bool>,
    /// `Metrics` JSON.
    #[serde(serialize_with = "json_text")]
    pub metrics: Option<String>,
}

impl Payload for CasePayload {
    const KIND: JobKind = JobKind::Case;
    fn columns(_: Dialect) -> String {
        "c.fidelity, c.case_hash, r.feasible, r.metrics".to_string()
    }
    const DETAIL: &'static str = "";
    const JOIN: &'static str = "JOIN cases c ON c.id = j.id
        LEFT JOIN results r ON r.case_hash = c.case_hash AND j.status = 'succeeded'";
}

/// A study's own columns.
#[derive(Debug, Clone, FromRow, serde::Serialize)]
pub struct StudyPayload {
    pub method: String,
    /// The metric the study optimises (from its document), for the objective's unit.
    pub objective_metric: String,
    /// Evaluations stored so far.
    pub evaluations: i64,
    pub max_evaluations: i64,
    /// Best feasible `Evaluation` JSON so far.
    #[serde(serialize_with = "json_text")]
    pub best: Option<String>,
    /// `StudyResult` JSON (only from [`Store::get`], once finished; not in a summary).
    #[sqlx(default)]
    #[serde(skip)]
    pub result: Option<String>,
}

impl Payload for StudyPayload {
    const KIND: JobKind = JobKind::Study;
    fn columns(dialect: Dialect) -> String {
        format!(
            "s.method, s.max_evaluations, s.best, {} AS objective_metric,
             (SELECT COUNT(*) FROM evaluations e WHERE e.study_id = j.id) AS evaluations",
            dialect.json_text("j.document", &["objective", "metric"])
        )
    }
    const DETAIL: &'static str = ", s.result";
    const JOIN: &'static str = "JOIN studies s ON s.id = j.id";
}

pub type CaseRow = Job<CasePayload>;
pub type StudyRow = Job<StudyPayload>;

/// A validated job to queue.
#[derive(Debug, Clone)]
pub struct NewJob {
    pub id: String,
    pub name: String,
    /// The validated document, defaults filled.
    pub document: String,
    pub payload: NewPayload,
}

/// The kind's own columns of a job to queue.
#[derive(Debug, Clone)]
pub enum NewPayload {
    Case {
        case_hash: String,
        fidelity: String,
    },
    Study {
        method: String,
        max_evaluations: i64,
    },
}

impl NewPayload {
    pub fn kind(&self) -> JobKind {
        match self {
            NewPayload::Case { .. } => JobKind::Case,
            NewPayload::Study { .. } => JobKind::Study,
        }
    }

    /// The result that, stored already, makes the job succeed at once.
    fn result_key(&self) -> Option<&str> {
        match self {
            NewPayload::Case { case_hash, .. } => Some(case_hash),
            NewPayload::Study { .. } => None,
        }
    }
}

/// What inserting a job did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Insert {
    /// Recorded with this status.
    Recorded(JobStatus),
    /// Not recorded: the queue holds its most jobs.
    QueueFull,
    /// Not recorded: the hour's most new records are there already.
    HourFull,
}

/// One hour (ms).
const HOUR_MS: i64 = 3_600_000;

const HEADER_COLUMNS: &str = "j.id, j.name, j.status, j.progress, j.priority, j.created_at,
    j.started_at, j.finished_at, j.error, j.lease_owner, j.lease_expires_at, j.attempts";

impl Store {
    /// Queue a job, or record it as succeeded at once when its result is stored already.
    /// A case whose hash a queued or running job computes already follows that job: it is
    /// never claimed, and ends when that job ends, with its result (`store/inflight.rs`).
    /// Refused (nothing stored) when the queue holds `max_queued` jobs of its kind or the
    /// last hour recorded `max_per_hour` new ones of its kind, cached or not.
    pub async fn insert(
        &self,
        job: &NewJob,
        max_queued: i64,
        max_per_hour: i64,
    ) -> Result<Insert, StoreError> {
        let now = now_ms();
        let kind = job.payload.kind().as_str();
        // The write comes first, so the transaction holds the write lock from its start.
        // SQLite busy past the timeout: the transaction did nothing; run it again.
        let inserted = super::dialect::retry_busy(|| async move { with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            let status: Option<String> = sqlx::query_scalar(
                "INSERT INTO jobs (id, kind, name, document, status, progress,
                                   created_at, started_at, finished_at)
                 SELECT $1, $2, $3, $4,
                        CASE WHEN cached THEN 'succeeded' ELSE 'queued' END,
                        CASE WHEN cached THEN 1.0 ELSE 0.0 END,
                        $6,
                        CASE WHEN cached THEN $6 END,
                        CASE WHEN cached THEN $6 END
                 FROM (SELECT EXISTS (SELECT 1 FROM results WHERE case_hash = $5) AS cached) AS q
                 WHERE (cached OR (SELECT COUNT(*) FROM jobs
                                   WHERE kind = $2 AND status = 'queued') < $7)
                   AND (SELECT COUNT(*) FROM jobs WHERE kind = $2 AND created_at > $6 - $9) < $8
                 RETURNING status",
            )
            .bind(&job.id)
            .bind(kind)
            .bind(&job.name)
            .bind(&job.document)
            .bind(job.payload.result_key())
            .bind(now)
            .bind(max_queued)
            .bind(max_per_hour)
            .bind(HOUR_MS)
            .fetch_optional(&mut *tx)
            .await?;
            let Some(status) = status else {
                let recent: i64 = sqlx::query_scalar(
                    "SELECT COUNT(*) FROM jobs WHERE kind = $1 AND created_at > $2 - $3",
                )
                .bind(kind)
                .bind(now)
                .bind(HOUR_MS)
                .fetch_one(&mut *tx)
                .await?;
                return Ok(if recent >= max_per_hour {
                    Insert::HourFull
                } else {
                    Insert::QueueFull
                });
            };
            match &job.payload {
                NewPayload::Case {
                    case_hash,
                    fidelity,
                } => {
                    sqlx::query("INSERT INTO cases (id, case_hash, fidelity) VALUES ($1, $2, $3)")
                        .bind(&job.id)
                        .bind(case_hash)
                        .bind(fidelity)
                        .execute(&mut *tx)
                        .await?;
                    // Queued: it computes its hash, or follows the job that does.
                    let led = status != "queued"
                        || sqlx::query(super::inflight::LEAD)
                            .bind(case_hash)
                            .bind(&job.id)
                            .execute(&mut *tx)
                            .await?
                            .rows_affected()
                            == 1;
                    if !led {
                        let leader: Option<String> = sqlx::query_scalar(&format!(
                            "SELECT job_id FROM inflight WHERE case_hash = $1{}",
                            self.dialect().for_update()
                        ))
                        .bind(case_hash)
                        .fetch_optional(&mut *tx)
                        .await?;
                        // None: its result was stored just now (the run finds it).
                        if let Some(leader) = leader {
                            sqlx::query("UPDATE jobs SET follows = $1 WHERE id = $2")
                                .bind(leader)
                                .bind(&job.id)
                                .execute(&mut *tx)
                                .await?;
                        }
                    }
                }
                NewPayload::Study {
                    method,
                    max_evaluations,
                } => {
                    sqlx::query(
                        "INSERT INTO studies (id, method, max_evaluations) VALUES ($1, $2, $3)",
                    )
                    .bind(&job.id)
                    .bind(method)
                    .bind(max_evaluations)
                    .execute(&mut *tx)
                    .await?;
                }
            }
            tx.commit().await?;
            Ok::<_, StoreError>(Insert::Recorded(status.parse()?))
        }) })
        .await?;
        if inserted == Insert::Recorded(JobStatus::Queued) {
            self.announce_queued(&[job.payload.kind()]).await;
        }
        Ok(inserted)
    }

    /// One job of the payload's kind, with its document.
    pub async fn get<P: Payload>(&self, id: &str) -> Result<Option<Job<P>>, StoreError> {
        Ok(with_pool!(self, pool => sqlx::query_as(&format!(
            "SELECT {HEADER_COLUMNS}, j.document, {}{} FROM jobs j {}
             WHERE j.id = $1 AND j.kind = $2",
            P::columns(self.dialect()),
            P::DETAIL,
            P::JOIN
        ))
        .bind(id)
        .bind(P::KIND.as_str())
        .fetch_optional(pool)
        .await?))
    }

    /// A page of jobs of the payload's kind, newest first, and the total matching `status`.
    ///
    /// The page's ids are chosen on `jobs` alone, by the index on (kind, created_at,
    /// arrival) read backward, and only those rows are joined: a planner that believes
    /// the table small (PostgreSQL before its first analyze of a freshly filled table)
    /// would otherwise join every job of the kind and sort them all, 5–7 ms for 1 000
    /// jobs and growing with the table. Each filter is its own statement, so that a
    /// prepared (generic) plan never holds a `$2 IS NULL OR …` it cannot index.
    pub async fn list<P: Payload>(
        &self,
        status: Option<JobStatus>,
        limit: i64,
        offset: i64,
    ) -> Result<(Vec<Job<P>>, i64), StoreError> {
        let kind = P::KIND.as_str();
        let arrival = self.dialect().arrival();
        let (filter, page_params) = match status {
            None => ("kind = $1", "LIMIT $2 OFFSET $3"),
            Some(_) => ("kind = $1 AND status = $2", "LIMIT $3 OFFSET $4"),
        };
        let sql = format!(
            "SELECT {HEADER_COLUMNS}, {} FROM
               (SELECT id AS page_id, created_at AS page_at, {arrival} AS page_seq FROM jobs
                WHERE {filter} ORDER BY created_at DESC, {arrival} DESC {page_params}) p
             JOIN jobs j ON j.id = p.page_id {}
             ORDER BY p.page_at DESC, p.page_seq DESC",
            P::columns(self.dialect()),
            P::JOIN,
        );
        let count = format!("SELECT COUNT(*) FROM jobs WHERE {filter}");
        let status = status.map(JobStatus::as_str);
        let (rows, total) = with_pool!(self, pool => {
            let mut page = sqlx::query_as(&sql).bind(kind);
            let mut total = sqlx::query_scalar(&count).bind(kind);
            if let Some(status) = status {
                page = page.bind(status);
                total = total.bind(status);
            }
            let rows: Vec<Job<P>> = page.bind(limit).bind(offset).fetch_all(pool).await?;
            let total: i64 = total.fetch_one(pool).await?;
            (rows, total)
        });
        Ok((rows, total))
    }

    /// Store one evaluation of a running study (a re-run after a restart replaces it);
    /// false, storing nothing, once the study is no longer running (e.g. cancelled).
    pub async fn put_evaluation(
        &self,
        study_id: &str,
        index: i64,
        evaluation: &str,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => sqlx::query(
            "INSERT INTO evaluations (study_id, idx, evaluation)
             SELECT $1, $2, $3
             WHERE EXISTS (SELECT 1 FROM jobs WHERE id = $1 AND status = 'running')
             ON CONFLICT (study_id, idx) DO UPDATE SET evaluation = excluded.evaluation",
        )
        .bind(study_id)
        .bind(index)
        .bind(evaluation)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }

    /// Evaluations of a study with index > `after` (all when None), by index.
    pub async fn evaluations(
        &self,
        study_id: &str,
        after: Option<i64>,
    ) -> Result<Vec<String>, StoreError> {
        Ok(with_pool!(self, pool => sqlx::query_scalar(
            "SELECT evaluation FROM evaluations
             WHERE study_id = $1 AND idx > $2 ORDER BY idx",
        )
        .bind(study_id)
        .bind(after.unwrap_or(-1))
        .fetch_all(pool)
        .await?))
    }

    /// Record the best feasible evaluation so far, and the progress.
    pub async fn set_study_best(
        &self,
        id: &str,
        best: Option<&str>,
        progress: f64,
    ) -> Result<(), StoreError> {
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            sqlx::query("UPDATE jobs SET progress = $1 WHERE id = $2")
                .bind(progress.clamp(0.0, 1.0))
                .bind(id)
                .execute(&mut *tx)
                .await?;
            sqlx::query("UPDATE studies SET best = COALESCE($1, best) WHERE id = $2")
                .bind(best)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(())
        })
    }

    /// Record the result of `owner`'s running study (before [`Store::finish`] marks it
    /// succeeded). False when it is no longer that owner's (cancelled meanwhile).
    pub async fn set_study_result(
        &self,
        id: &str,
        owner: &str,
        result: &str,
    ) -> Result<bool, StoreError> {
        let done = with_pool!(self, pool => sqlx::query(
            "UPDATE studies SET result = $1
             WHERE id = $2 AND EXISTS (SELECT 1 FROM jobs WHERE id = $2
                                       AND status = 'running' AND lease_owner = $3)",
        )
        .bind(result)
        .bind(id)
        .bind(owner)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }
}
