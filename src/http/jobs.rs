//! The handlers every kind of job shares — submit, list, get, cancel — written once over
//! [`Kind`]; what differs (how a document is read, the summary's own fields, the event)
//! is the kind's (`cases::Cases`, `studies::Studies`, which use this module).

use super::{json_body, query, ApiError, AppState, ListQuery};
use crate::store::{CancelOutcome, Insert, Job, JobHeader, JobKind, JobStatus, NewJob, Payload};
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::future::Future;

/// A kind of job as the API shows it.
pub(super) trait Kind: Send + Sync + 'static {
    /// Its own columns; with the header, its summary (`CaseSummary`, `StudySummary`).
    type Payload: Payload;
    /// `case`, `study`: in messages, and the detail's document field.
    const NOUN: &'static str;
    /// `/api/v1/cases`, `/api/v1/studies`.
    const COLLECTION: &'static str;

    /// Read and validate a submitted document into a job to queue.
    fn parse(state: &AppState, value: Value) -> Result<NewJob, ApiError>;
    /// Broadcast the job's state.
    fn announce(state: &AppState, job: &Job<Self::Payload>);
    /// Broadcast a job just recorded with `status` (nothing read back).
    fn announce_new(state: &AppState, id: &str, status: JobStatus);
    /// The result shown by `GET …/{id}` (null until there is one).
    fn result(
        state: &AppState,
        job: &Job<Self::Payload>,
    ) -> impl Future<Output = Result<Value, ApiError>> + Send;
}

/// The fields of the header every summary has.
#[derive(Debug, Serialize)]
pub(super) struct HeaderView {
    id: String,
    name: String,
    status: JobStatus,
    progress: f64,
    created_at: String,
    started_at: Option<String>,
    finished_at: Option<String>,
    error: Option<String>,
}

impl From<&JobHeader> for HeaderView {
    fn from(h: &JobHeader) -> Self {
        let time = |ms: Option<i64>| ms.map(crate::store::rfc3339);
        HeaderView {
            id: h.id.clone(),
            name: h.name.clone(),
            status: h.status,
            progress: h.progress,
            created_at: crate::store::rfc3339(h.created_at),
            started_at: time(h.started_at),
            finished_at: time(h.finished_at),
            error: h.error.clone(),
        }
    }
}

/// A job's summary: the header's fields and the kind's own.
#[derive(Debug, Serialize)]
pub(super) struct Summary<'a, P> {
    #[serde(flatten)]
    header: HeaderView,
    #[serde(flatten)]
    payload: &'a P,
}

/// The summary of `job`.
pub(super) fn summary<P: Payload>(job: &Job<P>) -> Summary<'_, P> {
    Summary {
        header: HeaderView::from(&job.header),
        payload: &job.payload,
    }
}

/// A page of summaries.
#[derive(Debug, Serialize)]
struct Page<S> {
    items: Vec<S>,
    total: i64,
    limit: i64,
    offset: i64,
}

/// `GET …/{id}`: the summary, the submitted document under the kind's noun, the result.
#[derive(Debug, Serialize)]
struct Detail<S> {
    #[serde(flatten)]
    summary: S,
    #[serde(flatten)]
    document: BTreeMap<&'static str, Value>,
    result: Value,
}

/// The answer to a submit.
#[derive(Debug, Serialize)]
pub(super) struct Accepted {
    id: String,
    status: JobStatus,
    #[serde(skip_serializing_if = "Option::is_none")]
    case_hash: Option<String>,
}

/// A job to queue: a fresh id, and the validated document as stored.
pub(super) fn new_job(
    name: &str,
    document: &impl Serialize,
    payload: crate::store::NewPayload,
) -> Result<NewJob, ApiError> {
    let kind = payload.kind().as_str();
    Ok(NewJob {
        id: uuid::Uuid::new_v4().to_string(),
        name: name.to_string(),
        document: serde_json::to_string(document)
            .map_err(|e| ApiError::Internal(format!("{kind} not serialisable: {e}")))?,
        payload,
    })
}

/// A stored JSON text as a value (null when absent or unreadable).
pub(super) fn stored_json(text: Option<&str>) -> Value {
    text.and_then(|t| serde_json::from_str(t).ok())
        .unwrap_or(Value::Null)
}

/// The job `id` of kind `K`, or 404.
pub(super) async fn find<K: Kind>(state: &AppState, id: &str) -> Result<Job<K::Payload>, ApiError> {
    state
        .store
        .get::<K::Payload>(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no {} {id}", K::NOUN)))
}

/// `POST /api/v1/{cases,studies}`.
pub(super) async fn submit<K: Kind>(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if state.shutting_down() {
        return Err(ApiError::Unavailable);
    }
    let value = json_body(&state, body)?;
    let new = K::parse(&state, value)?;
    let config = &state.config;
    let insert = state
        .store
        .insert(&new, config.max_queue, config.max_new_per_hour)
        .await?;
    let status = recorded(&state, insert)?;
    if status == JobStatus::Queued {
        state.job_queued(K::Payload::KIND);
    }
    K::announce_new(&state, &new.id, status);
    let case_hash = match new.payload {
        crate::store::NewPayload::Case { case_hash, .. } => Some(case_hash),
        crate::store::NewPayload::Study { .. } => None,
    };
    let location = format!("{}/{}", K::COLLECTION, new.id);
    let body = Accepted {
        id: new.id,
        status,
        case_hash,
    };
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(body),
    )
        .into_response())
}

/// The status of a recorded insert, or 429 (queue full, or the hour's records).
fn recorded(state: &AppState, insert: Insert) -> Result<JobStatus, ApiError> {
    match insert {
        Insert::Recorded(status) => Ok(status),
        Insert::QueueFull => Err(ApiError::QueueFull(state.config.max_queue)),
        Insert::HourFull => {
            // Logged at most once a minute, however many are refused.
            use std::sync::atomic::{AtomicI64, Ordering::Relaxed};
            static LAST_LOG_MS: AtomicI64 = AtomicI64::new(0);
            let now = crate::store::now_ms();
            let last = LAST_LOG_MS.load(Relaxed);
            if now - last >= 60_000
                && LAST_LOG_MS
                    .compare_exchange(last, now, Relaxed, Relaxed)
                    .is_ok()
            {
                tracing::warn!(
                    limit = state.config.max_new_per_hour,
                    "new records per hour: cap hit, refusing new cases and studies"
                );
            }
            Err(ApiError::HourFull(state.config.max_new_per_hour))
        }
    }
}

/// `GET /api/v1/{cases,studies}`.
pub(super) async fn list<K: Kind>(
    State(state): State<AppState>,
    q: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let (status, limit, offset) = query(q)?.checked()?;
    let (rows, total) = state
        .store
        .list::<K::Payload>(status, limit, offset)
        .await?;
    Ok(Json(Page {
        items: rows.iter().map(summary).collect(),
        total,
        limit,
        offset,
    })
    .into_response())
}

/// `GET /api/v1/{cases,studies}/{id}`: the summary, the document and the result.
pub(super) async fn get_one<K: Kind>(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let job = find::<K>(&state, &id).await?;
    let result = K::result(&state, &job).await?;
    let document = stored_json(job.header.document.as_deref());
    Ok(Json(Detail {
        summary: summary(&job),
        document: BTreeMap::from([(K::NOUN, document)]),
        result,
    })
    .into_response())
}

/// `POST /api/v1/{cases,studies}/{id}/cancel`.
pub(super) async fn cancel<K: Kind>(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let kind: JobKind = K::Payload::KIND;
    match state.store.cancel(kind, &id).await? {
        CancelOutcome::NotFound => return Err(ApiError::NotFound(format!("no {} {id}", K::NOUN))),
        CancelOutcome::AlreadyFinished(st) => {
            return Err(ApiError::Conflict(format!(
                "{} {id} has already finished ({})",
                K::NOUN,
                st.as_str()
            )))
        }
        CancelOutcome::Cancelled { .. } => {
            state.running.cancel(&id);
        }
    }
    let job = find::<K>(&state, &id).await?;
    K::announce(&state, &job);
    Ok(Json(summary(&job)).into_response())
}
