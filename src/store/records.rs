//! Cases, studies, evaluations and run results: inserts and reads.

use super::{now_ms, JobStatus, Store, StoreError};
use sqlx::sqlite::SqliteRow;
use sqlx::Row;

/// A validated case to queue.
#[derive(Debug, Clone)]
pub struct NewCase {
    pub id: String,
    pub name: String,
    pub case_hash: String,
    pub fidelity: String,
    /// The case document, defaults filled.
    pub document: String,
}

/// A validated study to queue.
#[derive(Debug, Clone)]
pub struct NewStudy {
    pub id: String,
    pub name: String,
    pub method: String,
    pub max_evaluations: i64,
    pub document: String,
}

/// A case as stored, with its result's headline when it succeeded.
#[derive(Debug, Clone)]
pub struct CaseRow {
    pub id: String,
    pub name: String,
    pub status: JobStatus,
    /// Fraction done, 0..1.
    pub progress: f64,
    pub fidelity: String,
    pub case_hash: String,
    /// Milliseconds since the epoch.
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<String>,
    pub feasible: Option<bool>,
    /// `Metrics` JSON.
    pub metrics: Option<String>,
    /// The submitted document (only from [`Store::get_case`]).
    pub document: Option<String>,
}

/// A study as stored.
#[derive(Debug, Clone)]
pub struct StudyRow {
    pub id: String,
    pub name: String,
    pub status: JobStatus,
    pub method: String,
    pub progress: f64,
    /// Evaluations stored so far.
    pub evaluations: i64,
    pub max_evaluations: i64,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub error: Option<String>,
    /// Best feasible `Evaluation` JSON so far.
    pub best: Option<String>,
    /// The study document (only from [`Store::get_study`]).
    pub document: Option<String>,
    /// `StudyResult` JSON (only from [`Store::get_study`], once finished).
    pub result: Option<String>,
}

/// A run's output, serialised, ready to store.
#[derive(Debug, Clone)]
pub struct StoredOutput {
    pub fidelity: String,
    pub feasible: bool,
    pub metrics: String,
    pub result: String,
    pub series: String,
    /// The frames' header (`FieldFrames` with an empty `frames` list).
    pub frames: Option<String>,
    /// Each `FieldFrame`, in order, stored one row each.
    pub frame_parts: Vec<String>,
}

/// What inserting a case or a study did.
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

/// One of the stored parts of a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResultPart {
    Result,
    Series,
    Frames,
}

impl ResultPart {
    fn column(self) -> &'static str {
        match self {
            ResultPart::Result => "result",
            ResultPart::Series => "series",
            ResultPart::Frames => "frames",
        }
    }
}

const CASE_COLUMNS: &str = "c.id, c.name, c.status, c.progress, c.fidelity, c.case_hash,
    c.created_at, c.started_at, c.finished_at, c.error, r.feasible, r.metrics";
const CASE_FROM: &str = "cases c LEFT JOIN results r
    ON r.case_hash = c.case_hash AND c.status = 'succeeded'";
const STUDY_COLUMNS: &str = "s.id, s.name, s.status, s.method, s.progress, s.max_evaluations,
    s.created_at, s.started_at, s.finished_at, s.error, s.best,
    (SELECT COUNT(*) FROM evaluations e WHERE e.study_id = s.id) AS evaluations";

fn status_of(row: &SqliteRow) -> JobStatus {
    row.get::<String, _>("status")
        .parse()
        .unwrap_or(JobStatus::Failed)
}

fn case_row(row: &SqliteRow, with_document: bool) -> CaseRow {
    CaseRow {
        id: row.get("id"),
        name: row.get("name"),
        status: status_of(row),
        progress: row.get("progress"),
        fidelity: row.get("fidelity"),
        case_hash: row.get("case_hash"),
        created_at: row.get("created_at"),
        started_at: row.get("started_at"),
        finished_at: row.get("finished_at"),
        error: row.get("error"),
        feasible: row.get("feasible"),
        metrics: row.get("metrics"),
        document: with_document.then(|| row.get("document")),
    }
}

fn study_row(row: &SqliteRow, full: bool) -> StudyRow {
    StudyRow {
        id: row.get("id"),
        name: row.get("name"),
        status: status_of(row),
        method: row.get("method"),
        progress: row.get("progress"),
        evaluations: row.get("evaluations"),
        max_evaluations: row.get("max_evaluations"),
        created_at: row.get("created_at"),
        started_at: row.get("started_at"),
        finished_at: row.get("finished_at"),
        error: row.get("error"),
        best: row.get("best"),
        document: full.then(|| row.get("document")),
        result: if full { row.get("result") } else { None },
    }
}

impl Store {
    /// Queue a case, or record it as succeeded at once when its result is stored
    /// already. Refused (nothing stored) when the queue holds `max_queued` cases or the
    /// last hour recorded `max_per_hour` new ones, cached or not.
    pub async fn insert_case(
        &self,
        case: &NewCase,
        max_queued: i64,
        max_per_hour: i64,
    ) -> Result<Insert, StoreError> {
        let now = now_ms();
        let status: Option<String> = sqlx::query_scalar(
            "INSERT INTO cases (id, name, case_hash, fidelity, document, status, progress,
                                created_at, started_at, finished_at)
             SELECT ?1, ?2, ?3, ?4, ?5,
                    CASE WHEN cached THEN 'succeeded' ELSE 'queued' END,
                    CASE WHEN cached THEN 1.0 ELSE 0.0 END,
                    ?6,
                    CASE WHEN cached THEN ?6 END,
                    CASE WHEN cached THEN ?6 END
             FROM (SELECT EXISTS (SELECT 1 FROM results WHERE case_hash = ?3) AS cached)
             WHERE (cached OR (SELECT COUNT(*) FROM cases WHERE status = 'queued') < ?7)
               AND (SELECT COUNT(*) FROM cases WHERE created_at > ?6 - ?9) < ?8
             RETURNING status",
        )
        .bind(&case.id)
        .bind(&case.name)
        .bind(&case.case_hash)
        .bind(&case.fidelity)
        .bind(&case.document)
        .bind(now)
        .bind(max_queued)
        .bind(max_per_hour)
        .bind(HOUR_MS)
        .fetch_optional(self.pool())
        .await?;
        self.insert_outcome("cases", status, now, max_per_hour)
            .await
    }

    /// Why an insert into `table` returned `status` (None = refused).
    async fn insert_outcome(
        &self,
        table: &str,
        status: Option<String>,
        now: i64,
        max_per_hour: i64,
    ) -> Result<Insert, StoreError> {
        if let Some(status) = status {
            return Ok(Insert::Recorded(
                status.parse().unwrap_or(JobStatus::Queued),
            ));
        }
        let recent: i64 = sqlx::query_scalar(&format!(
            "SELECT COUNT(*) FROM {table} WHERE created_at > ?1 - ?2"
        ))
        .bind(now)
        .bind(HOUR_MS)
        .fetch_one(self.pool())
        .await?;
        Ok(if recent >= max_per_hour {
            Insert::HourFull
        } else {
            Insert::QueueFull
        })
    }

    /// One case with its document.
    pub async fn get_case(&self, id: &str) -> Result<Option<CaseRow>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {CASE_COLUMNS}, c.document FROM {CASE_FROM} WHERE c.id = ?1"
        ))
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|r| case_row(&r, true)))
    }

    /// A page of cases, newest first, and the total matching `status`.
    pub async fn list_cases(
        &self,
        status: Option<JobStatus>,
        limit: i64,
        offset: i64,
    ) -> Result<(Vec<CaseRow>, i64), StoreError> {
        let status = status.map(JobStatus::as_str);
        let rows = sqlx::query(&format!(
            "SELECT {CASE_COLUMNS} FROM {CASE_FROM}
             WHERE (?1 IS NULL OR c.status = ?1)
             ORDER BY c.rowid DESC LIMIT ?2 OFFSET ?3"
        ))
        .bind(status)
        .bind(limit)
        .bind(offset)
        .fetch_all(self.pool())
        .await?;
        let total: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM cases WHERE (?1 IS NULL OR status = ?1)")
                .bind(status)
                .fetch_one(self.pool())
                .await?;
        Ok((rows.iter().map(|r| case_row(r, false)).collect(), total))
    }

    /// Store a run's output under its case hash (the first one stored wins), its frames
    /// one row each, in one transaction.
    pub async fn put_result(&self, case_hash: &str, out: &StoredOutput) -> Result<(), StoreError> {
        let mut tx = self.pool().begin().await?;
        let inserted = sqlx::query(
            "INSERT OR IGNORE INTO results
                 (case_hash, fidelity, feasible, metrics, result, series, frames, created_at)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
        )
        .bind(case_hash)
        .bind(&out.fidelity)
        .bind(out.feasible)
        .bind(&out.metrics)
        .bind(&out.result)
        .bind(&out.series)
        .bind(&out.frames)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        if inserted.rows_affected() == 1 {
            for (idx, frame) in out.frame_parts.iter().enumerate() {
                sqlx::query(
                    "INSERT INTO result_frames (case_hash, idx, frame) VALUES (?1, ?2, ?3)",
                )
                .bind(case_hash)
                .bind(idx as i64)
                .bind(frame)
                .execute(&mut *tx)
                .await?;
            }
        }
        tx.commit().await?;
        Ok(())
    }

    /// Length in bytes of a stored part of the result of `case_hash` (None: no result
    /// or no such part).
    pub async fn result_part_len(
        &self,
        case_hash: &str,
        part: ResultPart,
    ) -> Result<Option<i64>, StoreError> {
        let row: Option<Option<i64>> = sqlx::query_scalar(&format!(
            "SELECT LENGTH(CAST({} AS BLOB)) FROM results WHERE case_hash = ?1",
            part.column()
        ))
        .bind(case_hash)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.flatten())
    }

    /// `len` bytes of a stored part from byte `offset` (0-based): a piece to send.
    pub async fn result_part_piece(
        &self,
        case_hash: &str,
        part: ResultPart,
        offset: i64,
        len: i64,
    ) -> Result<Vec<u8>, StoreError> {
        let piece: Option<Vec<u8>> = sqlx::query_scalar(&format!(
            "SELECT SUBSTR(CAST({} AS BLOB), ?2, ?3) FROM results WHERE case_hash = ?1",
            part.column()
        ))
        .bind(case_hash)
        .bind(offset + 1)
        .bind(len)
        .fetch_optional(self.pool())
        .await?;
        Ok(piece.unwrap_or_default())
    }

    /// Number of frames stored one by one for `case_hash` (0 for a result stored whole).
    pub async fn frame_count(&self, case_hash: &str) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM result_frames WHERE case_hash = ?1")
                .bind(case_hash)
                .fetch_one(self.pool())
                .await?,
        )
    }

    /// Bytes of the stored frames a read with `every` (every N-th and the last, index
    /// `last`) selects.
    pub async fn frames_bytes(
        &self,
        case_hash: &str,
        every: i64,
        last: i64,
    ) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT COALESCE(SUM(LENGTH(frame)), 0) FROM result_frames
             WHERE case_hash = ?1 AND (idx % ?2 = 0 OR idx = ?3)",
        )
        .bind(case_hash)
        .bind(every.max(1))
        .bind(last)
        .fetch_one(self.pool())
        .await?)
    }

    /// Up to `limit` stored frames with index ≥ `from` that a read with `every` selects:
    /// (index, `FieldFrame` JSON), by index.
    pub async fn frames_page(
        &self,
        case_hash: &str,
        from: i64,
        every: i64,
        last: i64,
        limit: i64,
    ) -> Result<Vec<(i64, String)>, StoreError> {
        let rows = sqlx::query(
            "SELECT idx, frame FROM result_frames
             WHERE case_hash = ?1 AND idx >= ?2 AND (idx % ?3 = 0 OR idx = ?4)
             ORDER BY idx LIMIT ?5",
        )
        .bind(case_hash)
        .bind(from)
        .bind(every.max(1))
        .bind(last)
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        Ok(rows
            .iter()
            .map(|r| (r.get("idx"), r.get("frame")))
            .collect())
    }

    /// One stored part of the result of `case_hash`: None when there is no result;
    /// `Some(None)` when the part is absent (frames of a lumped run).
    pub async fn result_part(
        &self,
        case_hash: &str,
        part: ResultPart,
    ) -> Result<Option<Option<String>>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {} AS part FROM results WHERE case_hash = ?1",
            part.column()
        ))
        .bind(case_hash)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|r| r.get("part")))
    }

    /// Queue a study. Refused when the queue holds `max_queued` studies or the last hour
    /// recorded `max_per_hour` new ones.
    pub async fn insert_study(
        &self,
        study: &NewStudy,
        max_queued: i64,
        max_per_hour: i64,
    ) -> Result<Insert, StoreError> {
        let now = now_ms();
        let status: Option<String> = sqlx::query_scalar(
            "INSERT INTO studies (id, name, method, max_evaluations, document, status, created_at)
             SELECT ?1, ?2, ?3, ?4, ?5, 'queued', ?6
             WHERE (SELECT COUNT(*) FROM studies WHERE status = 'queued') < ?7
               AND (SELECT COUNT(*) FROM studies WHERE created_at > ?6 - ?9) < ?8
             RETURNING status",
        )
        .bind(&study.id)
        .bind(&study.name)
        .bind(&study.method)
        .bind(study.max_evaluations)
        .bind(&study.document)
        .bind(now)
        .bind(max_queued)
        .bind(max_per_hour)
        .bind(HOUR_MS)
        .fetch_optional(self.pool())
        .await?;
        self.insert_outcome("studies", status, now, max_per_hour)
            .await
    }

    /// One study with its document and result.
    pub async fn get_study(&self, id: &str) -> Result<Option<StudyRow>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {STUDY_COLUMNS}, s.document, s.result FROM studies s WHERE s.id = ?1"
        ))
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|r| study_row(&r, true)))
    }

    /// A page of studies, newest first, and the total matching `status`.
    pub async fn list_studies(
        &self,
        status: Option<JobStatus>,
        limit: i64,
        offset: i64,
    ) -> Result<(Vec<StudyRow>, i64), StoreError> {
        let status = status.map(JobStatus::as_str);
        let rows = sqlx::query(&format!(
            "SELECT {STUDY_COLUMNS} FROM studies s
             WHERE (?1 IS NULL OR s.status = ?1)
             ORDER BY s.rowid DESC LIMIT ?2 OFFSET ?3"
        ))
        .bind(status)
        .bind(limit)
        .bind(offset)
        .fetch_all(self.pool())
        .await?;
        let total: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM studies WHERE (?1 IS NULL OR status = ?1)")
                .bind(status)
                .fetch_one(self.pool())
                .await?;
        Ok((rows.iter().map(|r| study_row(r, false)).collect(), total))
    }

    /// Store one evaluation of a running study (a re-run after a restart replaces it);
    /// false, storing nothing, once the study is no longer running (e.g. cancelled).
    pub async fn put_evaluation(
        &self,
        study_id: &str,
        index: i64,
        evaluation: &str,
    ) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "INSERT OR REPLACE INTO evaluations (study_id, idx, evaluation)
             SELECT ?1, ?2, ?3
             WHERE EXISTS (SELECT 1 FROM studies WHERE id = ?1 AND status = 'running')",
        )
        .bind(study_id)
        .bind(index)
        .bind(evaluation)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Evaluations of a study with index > `after` (all when None), by index.
    pub async fn evaluations(
        &self,
        study_id: &str,
        after: Option<i64>,
    ) -> Result<Vec<String>, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT evaluation FROM evaluations
             WHERE study_id = ?1 AND idx > ?2 ORDER BY idx",
        )
        .bind(study_id)
        .bind(after.unwrap_or(-1))
        .fetch_all(self.pool())
        .await?)
    }

    /// Record the best feasible evaluation so far, and the progress.
    pub async fn set_study_best(
        &self,
        id: &str,
        best: Option<&str>,
        progress: f64,
    ) -> Result<(), StoreError> {
        sqlx::query("UPDATE studies SET best = COALESCE(?1, best), progress = ?2 WHERE id = ?3")
            .bind(best)
            .bind(progress.clamp(0.0, 1.0))
            .bind(id)
            .execute(self.pool())
            .await?;
        Ok(())
    }

    /// Record the result of `owner`'s running study (before [`Store::finish`] marks it
    /// succeeded). False when it is no longer that owner's (cancelled meanwhile).
    pub async fn set_study_result(
        &self,
        id: &str,
        owner: &str,
        result: &str,
    ) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE studies SET result = ?1
             WHERE id = ?2 AND status = 'running' AND lease_owner = ?3",
        )
        .bind(result)
        .bind(id)
        .bind(owner)
        .execute(self.pool())
        .await?;
        Ok(done.rows_affected() == 1)
    }
}
