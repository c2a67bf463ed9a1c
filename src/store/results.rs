//! Run results, keyed by the canonical case hash (identical cases share one), and their
//! field frames, stored one row each and read a piece at a time.

use super::{now_ms, with_pool, Store, StoreError};

/// A run's output, serialised, ready to store.
#[derive(Debug, Clone)]
pub struct StoredOutput {
    pub fidelity: String,
    pub feasible: bool,
    pub metrics: String,
    pub result: String,
    /// The series JSON, zstd-compressed ([`compress`]); None: not kept (a study's
    /// lumped evaluation, whose series is computed again on request and then stored by
    /// [`Store::put_series`]).
    pub series_zstd: Option<Vec<u8>>,
    /// The frames' header (`FieldFrames` with an empty `frames` list).
    pub frames: Option<String>,
    /// Each `FieldFrame`, in order, stored one row each.
    pub frame_parts: Vec<String>,
}

/// One of the stored parts of a result. All are JSON text but [`ResultPart::SeriesZstd`],
/// which is bytes: read it by [`Store::result_part_len`] and [`Store::result_part_piece`],
/// or whole, decompressed, by [`Store::series`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResultPart {
    Result,
    /// The series as JSON text: a row stored before series were compressed (empty in a
    /// newer row, whose series is [`ResultPart::SeriesZstd`]).
    Series,
    /// The series JSON, zstd-compressed (absent in a row stored before).
    SeriesZstd,
    Frames,
}

impl ResultPart {
    fn column(self) -> &'static str {
        match self {
            ResultPart::Result => "result",
            ResultPart::Series => "series",
            ResultPart::SeriesZstd => "series_zstd",
            ResultPart::Frames => "frames",
        }
    }
}

/// A stored series as it is stored: JSON text (a row stored before series were
/// compressed) or zstd-compressed JSON.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StoredSeries {
    Json(String),
    Zstd(Vec<u8>),
}

impl StoredSeries {
    /// The series JSON, decompressed when stored compressed.
    pub fn into_json(self) -> Result<String, StoreError> {
        match self {
            StoredSeries::Json(json) => Ok(json),
            StoredSeries::Zstd(bytes) => decompress(&bytes),
        }
    }
}

/// `text` zstd-compressed at level 1. A series' full-precision numbers compress 2.8–3.5
/// to 1 (the reference case's 0.93 MB, a 3 s run's 3.5 MB) in 1.5–6.3 ms; gzip took three
/// times as long for a smaller ratio (level 3: 2.6–3.3 to 1), and zstd's higher levels
/// gain nothing on these numbers.
pub fn compress(text: &str) -> Vec<u8> {
    // Into memory, only an allocation failure could fail it, which aborts anyway.
    zstd::bulk::compress(text.as_bytes(), 1).expect("zstd into memory")
}

/// The text of zstd-compressed `bytes`.
pub fn decompress(bytes: &[u8]) -> Result<String, StoreError> {
    let corrupt = |e: String| StoreError::Corrupt(format!("stored series unreadable: {e}"));
    let raw = zstd::stream::decode_all(bytes).map_err(|e| corrupt(e.to_string()))?;
    String::from_utf8(raw).map_err(|e| corrupt(e.to_string()))
}

impl Store {
    /// Store a run's output under its case hash (the first one stored wins), its frames
    /// one row each, in one transaction.
    pub async fn put_result(&self, case_hash: &str, out: &StoredOutput) -> Result<(), StoreError> {
        self.put_results(&[(case_hash, out)]).await
    }

    /// [`Store::put_result`] of several outputs, all in one transaction (a study's batch
    /// of evaluations: one commit, not one per run).
    pub async fn put_results(&self, outputs: &[(&str, &StoredOutput)]) -> Result<(), StoreError> {
        if outputs.is_empty() {
            return Ok(());
        }
        with_pool!(self, pool => {
            let mut tx = pool.begin().await?;
            for (case_hash, out) in outputs {
                let inserted = sqlx::query(
                    "INSERT INTO results
                         (case_hash, fidelity, feasible, metrics, result, series, series_zstd,
                          frames, created_at)
                     VALUES ($1, $2, $3, $4, $5, '', $6, $7, $8)
                     ON CONFLICT (case_hash) DO NOTHING",
                )
                .bind(case_hash)
                .bind(&out.fidelity)
                .bind(out.feasible)
                .bind(&out.metrics)
                .bind(&out.result)
                .bind(&out.series_zstd)
                .bind(&out.frames)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?;
                if inserted.rows_affected() == 1 {
                    for (idx, frame) in out.frame_parts.iter().enumerate() {
                        sqlx::query(
                            "INSERT INTO result_frames (case_hash, idx, frame) VALUES ($1, $2, $3)",
                        )
                        .bind(case_hash)
                        .bind(idx as i64)
                        .bind(frame)
                        .execute(&mut *tx)
                        .await?;
                    }
                }
            }
            tx.commit().await?;
        });
        Ok(())
    }

    /// Length in bytes of a stored part of the result of `case_hash` (None: no result
    /// or no such part).
    pub async fn result_part_len(
        &self,
        case_hash: &str,
        part: ResultPart,
    ) -> Result<Option<i64>, StoreError> {
        let sql = format!(
            "SELECT {} FROM results WHERE case_hash = $1",
            self.dialect().byte_length(part.column())
        );
        let row: Option<Option<i64>> = with_pool!(self, pool => {
            sqlx::query_scalar(&sql)
                .bind(case_hash)
                .fetch_optional(pool)
                .await?
        });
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
        let dialect = self.dialect();
        let column = part.column();
        let sql = format!(
            "SELECT {} FROM results WHERE case_hash = $1",
            if part == ResultPart::SeriesZstd {
                dialect.blob_substr(column, "$2", "$3")
            } else {
                dialect.byte_substr(column, "$2", "$3")
            }
        );
        let piece: Option<Vec<u8>> = with_pool!(self, pool => {
            sqlx::query_scalar(&sql)
                .bind(case_hash)
                .bind(offset + 1)
                .bind(len)
                .fetch_optional(pool)
                .await?
        });
        Ok(piece.unwrap_or_default())
    }

    /// Number of frames stored one by one for `case_hash` (0 for a result stored whole).
    pub async fn frame_count(&self, case_hash: &str) -> Result<i64, StoreError> {
        Ok(
            with_pool!(self, pool => sqlx::query_scalar("SELECT COUNT(*) FROM result_frames WHERE case_hash = $1")
                .bind(case_hash)
                .fetch_one(pool)
                .await?),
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
        Ok(with_pool!(self, pool => sqlx::query_scalar(
            "SELECT COALESCE(SUM(LENGTH(frame)), 0) FROM result_frames
             WHERE case_hash = $1 AND (idx % $2 = 0 OR idx = $3)",
        )
        .bind(case_hash)
        .bind(every.max(1))
        .bind(last)
        .fetch_one(pool)
        .await?))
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
        let rows: Vec<(i64, String)> = with_pool!(self, pool => sqlx::query_as(
            "SELECT idx, frame FROM result_frames
             WHERE case_hash = $1 AND idx >= $2 AND (idx % $3 = 0 OR idx = $4)
             ORDER BY idx LIMIT $5",
        )
        .bind(case_hash)
        .bind(from)
        .bind(every.max(1))
        .bind(last)
        .bind(limit)
        .fetch_all(pool)
        .await?);
        Ok(rows)
    }

    /// Whether the result of `case_hash` keeps its series (None: no result). A row stored
    /// without one (see [`StoredOutput::series_zstd`]) has neither the compressed bytes
    /// nor the JSON text of a row stored before series were compressed.
    pub async fn series_kept(&self, case_hash: &str) -> Result<Option<bool>, StoreError> {
        let kept: Option<bool> = with_pool!(self, pool => sqlx::query_scalar(
            "SELECT series_zstd IS NOT NULL OR series <> '' FROM results WHERE case_hash = $1",
        )
        .bind(case_hash)
        .fetch_optional(pool)
        .await?);
        Ok(kept)
    }

    /// Store the series of a result stored without one (the first one stored wins).
    pub async fn put_series(&self, case_hash: &str, series_zstd: &[u8]) -> Result<(), StoreError> {
        with_pool!(self, pool => {
            sqlx::query(
                "UPDATE results SET series_zstd = $2
                 WHERE case_hash = $1 AND series_zstd IS NULL AND series = ''",
            )
            .bind(case_hash)
            .bind(series_zstd)
            .execute(pool)
            .await?;
        });
        Ok(())
    }

    /// The stored series of the result of `case_hash`, as stored (None: no result).
    pub async fn series(&self, case_hash: &str) -> Result<Option<StoredSeries>, StoreError> {
        let row: Option<(String, Option<Vec<u8>>)> = with_pool!(self, pool => sqlx::query_as(
            "SELECT series, series_zstd FROM results WHERE case_hash = $1",
        )
        .bind(case_hash)
        .fetch_optional(pool)
        .await?);
        Ok(row.map(|(json, gz)| match gz {
            Some(bytes) => StoredSeries::Zstd(bytes),
            None => StoredSeries::Json(json),
        }))
    }

    /// One stored text part of the result of `case_hash`: None when there is no result;
    /// `Some(None)` when the part is absent (frames of a lumped run). The series'
    /// compressed bytes are not text: read them by [`Store::series`].
    pub async fn result_part(
        &self,
        case_hash: &str,
        part: ResultPart,
    ) -> Result<Option<Option<String>>, StoreError> {
        Ok(with_pool!(self, pool => sqlx::query_scalar(&format!(
            "SELECT {} FROM results WHERE case_hash = $1",
            part.column()
        ))
        .bind(case_hash)
        .fetch_optional(pool)
        .await?))
    }
}
