//! `/api/v1/cases…`: submit, list, get, cancel, series, frames.

use super::{accepted, json_body, query, stored_json, time, ApiError, AppState, ListQuery};
use crate::case::{Case, CaseError};
use crate::solver::{FieldFrames, Series};
use crate::store::{CancelOutcome, CaseRow, JobKind, JobStatus, NewCase, ResultPart};
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};

/// CaseSummary of the contract.
fn summary(row: &CaseRow) -> Value {
    json!({
        "id": row.id,
        "name": row.name,
        "status": row.status,
        "progress": row.progress,
        "fidelity": row.fidelity,
        "case_hash": row.case_hash,
        "created_at": time(Some(row.created_at)),
        "started_at": time(row.started_at),
        "finished_at": time(row.finished_at),
        "error": row.error,
        "feasible": row.feasible,
        "metrics": stored_json(row.metrics.as_deref()),
    })
}

async fn find(state: &AppState, id: &str) -> Result<CaseRow, ApiError> {
    state
        .store
        .get_case(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no case {id}")))
}

/// `POST /api/v1/cases`.
pub(super) async fn submit(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if state.shutting_down() {
        return Err(ApiError::Unavailable);
    }
    let value = json_body(&state, body)?;
    let case = Case::from_value(value, &state.config.budget()).map_err(|e| match e {
        CaseError::Syntax(s) => ApiError::MalformedJson(s),
        CaseError::Invalid(errors) => ApiError::Invalid(errors),
    })?;
    let new = NewCase {
        id: uuid::Uuid::new_v4().to_string(),
        name: case.name.clone(),
        case_hash: case.canonical_hash(),
        fidelity: case.solver.fidelity.as_str().to_string(),
        document: serde_json::to_string(&case)
            .map_err(|e| ApiError::Internal(format!("case not serialisable: {e}")))?,
    };
    let status = state
        .store
        .insert_case(&new, state.config.max_queue)
        .await?
        .ok_or(ApiError::QueueFull(state.config.max_queue))?;
    if status == JobStatus::Queued {
        state.wake.notify_one();
    }
    let progress = if status == JobStatus::Succeeded {
        1.0
    } else {
        0.0
    };
    state.events.case(&new.id, status.as_str(), progress);
    Ok(accepted(
        format!("/api/v1/cases/{}", new.id),
        json!({"id": new.id, "status": status, "case_hash": new.case_hash}),
    ))
}

/// `GET /api/v1/cases`.
pub(super) async fn list(
    State(state): State<AppState>,
    q: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let (status, limit, offset) = query(q)?.checked()?;
    let (rows, total) = state.store.list_cases(status, limit, offset).await?;
    let items: Vec<Value> = rows.iter().map(summary).collect();
    Ok(Json(
        json!({"items": items, "total": total, "limit": limit, "offset": offset}),
    ))
}

/// `GET /api/v1/cases/{id}`: the summary, the document and the result.
pub(super) async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = find(&state, &id).await?;
    let result = if row.status == JobStatus::Succeeded {
        state
            .store
            .result_part(&row.case_hash, ResultPart::Result)
            .await?
            .flatten()
    } else {
        None
    };
    let mut body = summary(&row);
    body["case"] = stored_json(row.document.as_deref());
    body["result"] = stored_json(result.as_deref());
    Ok(Json(body))
}

/// `POST /api/v1/cases/{id}/cancel`.
pub(super) async fn cancel(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    match state.store.cancel(JobKind::Case, &id).await? {
        CancelOutcome::NotFound => return Err(ApiError::NotFound(format!("no case {id}"))),
        CancelOutcome::AlreadyFinished(st) => {
            return Err(ApiError::Conflict(format!(
                "case {id} has already finished ({})",
                st.as_str()
            )))
        }
        CancelOutcome::Cancelled { .. } => {
            state.running.cancel(&id);
        }
    }
    let row = find(&state, &id).await?;
    state.events.case(&id, row.status.as_str(), row.progress);
    Ok(Json(summary(&row)))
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

/// A stored part of a succeeded case's result.
async fn part(state: &AppState, id: &str, part: ResultPart) -> Result<Option<String>, ApiError> {
    let row = find(state, id).await?;
    if row.status != JobStatus::Succeeded {
        return Err(ApiError::NotFound(format!(
            "case {id} is {}: its output exists once it has succeeded",
            row.status.as_str()
        )));
    }
    Ok(state
        .store
        .result_part(&row.case_hash, part)
        .await?
        .flatten())
}

/// `GET /api/v1/cases/{id}/series`: JSON columns, or CSV.
pub(super) async fn series(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<SeriesQuery>, QueryRejection>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let csv = wants_csv(query(q)?, &headers)?;
    let json = part(&state, &id, ResultPart::Series)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("case {id} has no stored series")))?;
    if !csv {
        return Ok(([(header::CONTENT_TYPE, "application/json")], json).into_response());
    }
    let text = tokio::task::spawn_blocking(move || {
        serde_json::from_str::<Series>(&json).map(|s| s.to_csv())
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))?
    .map_err(|e| ApiError::Internal(format!("stored series unreadable: {e}")))?;
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], text).into_response())
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FramesQuery {
    every: Option<usize>,
}

/// `GET /api/v1/cases/{id}/frames`: field frames of an axisymmetric run; `?every=N`
/// keeps every N-th frame and the last (a browser need not load all of them).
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
    let json = part(&state, &id, ResultPart::Frames)
        .await?
        .ok_or_else(|| {
            ApiError::NotFound(format!(
                "case {id} has no field frames (only axisymmetric runs keep them)"
            ))
        })?;
    let json = if every == 1 {
        json
    } else {
        tokio::task::spawn_blocking(move || thin_frames(&json, every))
            .await
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .map_err(|e| ApiError::Internal(format!("stored frames unreadable: {e}")))?
    };
    Ok(([(header::CONTENT_TYPE, "application/json")], json).into_response())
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
