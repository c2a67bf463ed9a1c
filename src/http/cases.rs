//! `/api/v1/cases…`: what is a case's own — reading the document, its summary and event,
//! and its output (series, frames). Submit, list, get and cancel are [`super::jobs`].

use super::jobs::{find, new_job, stored_json, Kind};
use super::{query, ApiError, AppState};
use crate::case::{Case, CaseError};
use crate::service::pool::RunFailure;
use crate::solver::{FieldFrames, Series};
use crate::store::{CasePayload, CaseRow, JobStatus, NewJob, NewPayload, ResultPart, Store};
use axum::body::{Body, Bytes};
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use serde_json::Value;

/// Cases as a [`Kind`] of job.
pub(super) struct Cases;

impl Kind for Cases {
    type Payload = CasePayload;
    const NOUN: &'static str = "case";
    const COLLECTION: &'static str = "/api/v1/cases";

    fn parse(state: &AppState, value: Value) -> Result<NewJob, ApiError> {
        let case = Case::from_value(value, &state.config.budget()).map_err(|e| match e {
            CaseError::Syntax(s) => ApiError::MalformedJson(s),
            CaseError::Invalid(errors) => ApiError::Invalid(errors),
        })?;
        let payload = NewPayload::Case {
            case_hash: case.canonical_hash(),
            fidelity: case.solver.fidelity.as_str().to_string(),
        };
        new_job(&case.name, &case, payload)
    }

    fn announce(state: &AppState, job: &CaseRow) {
        let h = &job.header;
        state.events.case(&h.id, h.status.as_str(), h.progress);
    }

    fn announce_new(state: &AppState, id: &str, status: JobStatus) {
        let progress = if status == JobStatus::Succeeded {
            1.0
        } else {
            0.0
        };
        state.events.case(id, status.as_str(), progress);
    }

    async fn result(state: &AppState, job: &CaseRow) -> Result<Value, ApiError> {
        if job.header.status != JobStatus::Succeeded {
            return Ok(Value::Null);
        }
        let result = state
            .store
            .result_part(&job.payload.case_hash, ResultPart::Result)
            .await?
            .flatten();
        Ok(stored_json(result.as_deref()))
    }
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SeriesQuery {
    format: Option<String>,
}

/// Whether the series is wanted as CSV (`?format=csv` or `Accept: text/csv`).
fn wants_csv(q: SeriesQuery, headers: &HeaderMap) -> Result<bool, ApiError> {
    match q.format.as_deref() {
        Some("csv") => Ok(true),
        Some("json") => Ok(false),
        Some(other) => Err(ApiError::BadRequest(format!(
            "format must be `json` or `csv`, got `{other}`"
        ))),
        None => Ok(headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|a| a.contains("text/csv"))),
    }
}

/// A succeeded case, or 404.
async fn succeeded(state: &AppState, id: &str) -> Result<CasePayload, ApiError> {
    let row = find::<Cases>(state, id).await?;
    if row.header.status != JobStatus::Succeeded {
        return Err(ApiError::NotFound(format!(
            "case {id} is {}: its output exists once it has succeeded",
            row.header.status.as_str()
        )));
    }
    Ok(row.payload)
}

/// Whether the request's `Accept-Encoding` accepts the content coding `coding` (RFC 9110
/// §12.5.3): named with a q-value above 0, or else `*` with one.
fn accepts_encoding(headers: &HeaderMap, coding: &str) -> bool {
    let mut named = None;
    let mut any = None;
    for item in headers
        .get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
    {
        let mut parts = item.split(';');
        let name = parts.next().unwrap_or_default().trim();
        let q = parts
            .find_map(|p| p.trim().strip_prefix("q="))
            .map_or(1.0, |q| q.trim().parse::<f64>().unwrap_or(0.0));
        if name.eq_ignore_ascii_case(coding) {
            named = Some(q > 0.0);
        } else if name == "*" {
            any = Some(q > 0.0);
        }
    }
    named.or(any).unwrap_or(false)
}

/// `GET /api/v1/cases/{id}/series`: JSON columns, or CSV. A series is stored
/// zstd-compressed: to a client that accepts zstd the JSON goes out as stored
/// (`Content-Encoding: zstd`), a piece at a time; to others it is decompressed.
pub(super) async fn series(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<SeriesQuery>, QueryRejection>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let csv = wants_csv(query(q)?, &headers)?;
    let row = succeeded(&state, &id).await?;
    if state.store.series_kept(&row.case_hash).await? == Some(false) {
        compute_series(&state, &id, &row.case_hash).await?;
    }
    let missing = || ApiError::NotFound(format!("case {id} has no stored series"));
    let vary = (header::VARY, "accept-encoding");
    if !csv {
        let compressed_len = state
            .store
            .result_part_len(&row.case_hash, ResultPart::SeriesZstd)
            .await?;
        match compressed_len {
            Some(len) if accepts_encoding(&headers, "zstd") => {
                return Ok((
                    [
                        (header::CONTENT_TYPE, "application/json"),
                        (header::CONTENT_ENCODING, "zstd"),
                        vary,
                    ],
                    Body::from_stream(pieces(
                        state.store.clone(),
                        row.case_hash,
                        ResultPart::SeriesZstd,
                        len,
                    )),
                )
                    .into_response());
            }
            Some(_) => {}
            // A row stored before series were compressed: its JSON as stored.
            None => {
                let mut response =
                    stream_part(&state, row.case_hash, ResultPart::Series, missing).await?;
                response
                    .headers_mut()
                    .insert(vary.0, header::HeaderValue::from_static(vary.1));
                return Ok(response);
            }
        }
    }
    // Decompressed (and for CSV converted) in memory: a few at once, the rest wait, so
    // memory stays bounded.
    let _permit = state
        .big_reads
        .acquire()
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let stored = state
        .store
        .series(&row.case_hash)
        .await?
        .ok_or_else(missing)?;
    let text = tokio::task::spawn_blocking(move || -> Result<String, String> {
        let json = stored.into_json().map_err(|e| e.to_string())?;
        if !csv {
            return Ok(json);
        }
        serde_json::from_str::<Series>(&json)
            .map(|s| s.to_csv())
            .map_err(|e| format!("stored series unreadable: {e}"))
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))?
    .map_err(ApiError::Internal)?;
    if csv {
        return Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], text).into_response());
    }
    Ok(([(header::CONTENT_TYPE, "application/json"), vary], text).into_response())
}

/// Run case `id` again for the series its stored result does not keep (a study stored
/// the result of the same case as an evaluation, without it: `pool::Keep::Result`), and
/// store it. The run is the same run, to the bit; on the solver pool, under the run
/// budget, a few at once (the permits of the large reads).
async fn compute_series(state: &AppState, id: &str, case_hash: &str) -> Result<(), ApiError> {
    let job = find::<Cases>(state, id).await?;
    let document = job.header.document.unwrap_or_default();
    let case: Case = serde_json::from_str(&document)
        .map_err(|e| ApiError::Internal(format!("stored case unreadable: {e}")))?;
    let _permit = state
        .big_reads
        .acquire()
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let cancel = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let outcome = state.pool.submit(case, cancel, Default::default()).await;
    let stored = match outcome {
        Ok(Ok((_, stored))) => stored,
        Ok(Err(RunFailure::Failed(reason))) => {
            return Err(ApiError::Internal(format!(
                "the series had to be computed again, and the run failed: {reason}"
            )))
        }
        Ok(Err(RunFailure::Cancelled)) | Err(_) => return Err(ApiError::Unavailable),
    };
    if let Some(bytes) = stored.series_zstd {
        state.store.put_series(case_hash, &bytes).await?;
    }
    Ok(())
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FramesQuery {
    every: Option<usize>,
}

/// `GET /api/v1/cases/{id}/frames`: field frames of an axisymmetric run; `?every=N`
/// keeps every N-th frame and the last (a browser need not load all of them). Streamed
/// frame by frame from the store; a selection over `max_response_bytes` is refused.
pub(super) async fn frames(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<FramesQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let every = query(q)?.every.unwrap_or(1);
    if every == 0 {
        return Err(ApiError::BadRequest(
            "every must be at least 1, got 0".into(),
        ));
    }
    let row = succeeded(&state, &id).await?;
    let none = || {
        ApiError::NotFound(format!(
            "case {id} has no field frames (only axisymmetric runs keep them)"
        ))
    };
    let count = state.store.frame_count(&row.case_hash).await?;
    if count > 0 {
        // Frames stored one by one: the stored part is their (small) header.
        let header = state
            .store
            .result_part(&row.case_hash, ResultPart::Frames)
            .await?
            .flatten()
            .ok_or_else(none)?;
        return stream_frames(&state, row.case_hash, &header, every, count).await;
    }
    // A result stored whole (before frames were stored one by one).
    if every == 1 {
        return stream_part(&state, row.case_hash, ResultPart::Frames, none).await;
    }
    let _permit = state
        .big_reads
        .acquire()
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let json = state
        .store
        .result_part(&row.case_hash, ResultPart::Frames)
        .await?
        .flatten()
        .ok_or_else(none)?;
    let json = tokio::task::spawn_blocking(move || thin_frames(&json, every))
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?
        .map_err(|e| ApiError::Internal(format!("stored frames unreadable: {e}")))?;
    Ok(([(header::CONTENT_TYPE, "application/json")], json).into_response())
}

/// Bytes of a stored part read from the store at a time while the body is sent.
const PIECE_BYTES: i64 = 1 << 20;

/// A stored JSON part sent as stored, a piece at a time; `missing` when there is none.
async fn stream_part(
    state: &AppState,
    case_hash: String,
    part: ResultPart,
    missing: impl FnOnce() -> ApiError,
) -> Result<Response, ApiError> {
    let len = state
        .store
        .result_part_len(&case_hash, part)
        .await?
        .ok_or_else(missing)?;
    Ok((
        [(header::CONTENT_TYPE, "application/json")],
        Body::from_stream(pieces(state.store.clone(), case_hash, part, len)),
    )
        .into_response())
}

/// A stored part of `len` bytes as a stream of pieces read one after the other.
fn pieces(
    store: Store,
    case_hash: String,
    part: ResultPart,
    len: i64,
) -> impl futures::Stream<Item = Result<Bytes, crate::store::StoreError>> {
    futures::stream::unfold(0i64, move |offset| {
        let (store, hash) = (store.clone(), case_hash.clone());
        async move {
            if offset >= len {
                return None;
            }
            let piece = store
                .result_part_piece(&hash, part, offset, PIECE_BYTES)
                .await;
            let next = match &piece {
                Ok(bytes) if !bytes.is_empty() => offset + bytes.len() as i64,
                _ => len,
            };
            Some((piece.map(Bytes::from), next))
        }
    })
}

/// Frames read from the store a page at a time while the body is sent.
const FRAMES_PAGE: i64 = 4;

/// The frames document of a result stored frame by frame: its header, then the
/// selected frames as they are read, a few at a time.
async fn stream_frames(
    state: &AppState,
    case_hash: String,
    header: &str,
    every: usize,
    count: i64,
) -> Result<Response, ApiError> {
    let every = i64::try_from(every).unwrap_or(i64::MAX);
    let last = count - 1;
    let bytes = state.store.frames_bytes(&case_hash, every, last).await?;
    let cap = state.config.max_response_bytes;
    if bytes as u64 > cap {
        let wanted = every.saturating_mul((bytes as u64).div_ceil(cap.max(1)) as i64);
        return Err(ApiError::BadRequest(format!(
            "the selected frames take {bytes} bytes, more than max_response_bytes = {cap}; \
             ask for fewer with ?every={wanted}"
        )));
    }
    // The header is a `FieldFrames` with an empty list, last: `…,"frames":[]}`.
    let head = header
        .strip_suffix("[]}")
        .filter(|h| h.ends_with("\"frames\":"))
        .ok_or_else(|| ApiError::Internal("stored frames header unreadable".into()))?
        .to_string();
    struct Cursor {
        store: Store,
        hash: String,
        from: i64,
        head: Option<String>,
        emitted: bool,
        done: bool,
    }
    let start = Cursor {
        store: state.store.clone(),
        hash: case_hash,
        from: 0,
        head: Some(head),
        emitted: false,
        done: false,
    };
    let pages = futures::stream::unfold(start, move |mut c| async move {
        if c.done {
            return None;
        }
        let page = match c
            .store
            .frames_page(&c.hash, c.from, every, last, FRAMES_PAGE)
            .await
        {
            Ok(page) => page,
            Err(e) => {
                c.done = true;
                return Some((Err(e), c));
            }
        };
        let mut chunk = String::new();
        if let Some(head) = c.head.take() {
            chunk.push_str(&head);
            chunk.push('[');
        }
        for (idx, frame) in &page {
            if c.emitted {
                chunk.push(',');
            }
            chunk.push_str(frame);
            c.emitted = true;
            c.from = idx + 1;
        }
        if (page.len() as i64) < FRAMES_PAGE {
            chunk.push_str("]}");
            c.done = true;
        }
        Some((Ok(Bytes::from(chunk)), c))
    });
    Ok((
        [(header::CONTENT_TYPE, "application/json")],
        Body::from_stream(pages),
    )
        .into_response())
}

/// Every `every`-th frame of a stored frames document, and the last one.
fn thin_frames(json: &str, every: usize) -> Result<String, serde_json::Error> {
    let mut doc: FieldFrames = serde_json::from_str(json)?;
    let last = doc.frames.len().saturating_sub(1);
    doc.frames = std::mem::take(&mut doc.frames)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % every == 0 || *i == last)
        .map(|(_, frame)| frame)
        .collect();
    serde_json::to_string(&doc)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn accepts(value: &str) -> bool {
        let mut headers = HeaderMap::new();
        headers.insert(header::ACCEPT_ENCODING, value.parse().unwrap());
        accepts_encoding(&headers, "zstd")
    }

    #[test]
    fn accept_encoding_is_read_as_rfc_9110_says() {
        assert!(accepts("zstd"));
        assert!(accepts("gzip, deflate, br, zstd"));
        assert!(accepts("deflate, ZSTD;q=0.5, br"));
        assert!(accepts("br, *"));
        assert!(!accepts("zstd;q=0"));
        assert!(!accepts("zstd; q=0.000, *"));
        assert!(!accepts("gzip, deflate, br"));
        assert!(!accepts("identity"));
        assert!(!accepts("br, *;q=0"));
        assert!(!accepts_encoding(&HeaderMap::new(), "zstd"));
    }
}
