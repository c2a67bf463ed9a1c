//! `/api/v1/studies…`: submit, list, get, evaluations, cancel.

use super::{accepted, json_body, query, stored_json, time, ApiError, AppState, ListQuery};
use crate::service::study::parse_study;
use crate::store::{CancelOutcome, JobKind, JobStatus, NewStudy, StudyRow};
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::response::Response;
use axum::Json;
use serde_json::{json, Value};

/// StudySummary of the contract.
fn summary(row: &StudyRow) -> Value {
    json!({
        "id": row.id,
        "name": row.name,
        "status": row.status,
        "method": row.method,
        "progress": row.progress,
        "evaluations": row.evaluations,
        "max_evaluations": row.max_evaluations,
        "created_at": time(Some(row.created_at)),
        "started_at": time(row.started_at),
        "finished_at": time(row.finished_at),
        "error": row.error,
        "best": stored_json(row.best.as_deref()),
    })
}

async fn find(state: &AppState, id: &str) -> Result<StudyRow, ApiError> {
    state
        .store
        .get_study(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no study {id}")))
}

/// `POST /api/v1/studies`.
pub(super) async fn submit(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if state.shutting_down() {
        return Err(ApiError::Unavailable);
    }
    let value = json_body(&state, body)?;
    let study = parse_study(
        value,
        &state.config.budget(),
        state.config.max_study_evaluations,
    )
    .map_err(ApiError::Invalid)?;
    let method = serde_json::to_value(study.method)
        .ok()
        .and_then(|m| m.as_str().map(String::from))
        .unwrap_or_default();
    let new = NewStudy {
        id: uuid::Uuid::new_v4().to_string(),
        name: study.name.clone(),
        method,
        max_evaluations: study.max_evaluations as i64,
        document: serde_json::to_string(&study)
            .map_err(|e| ApiError::Internal(format!("study not serialisable: {e}")))?,
    };
    let status = super::cases::recorded(
        &state,
        state
            .store
            .insert_study(&new, state.config.max_queue, state.config.max_new_per_hour)
            .await?,
    )?;
    state.wake.notify_waiters();
    state.events.study(&new.id, status.as_str(), 0.0, 0, None);
    Ok(accepted(
        format!("/api/v1/studies/{}", new.id),
        json!({"id": new.id, "status": status}),
    ))
}

/// `GET /api/v1/studies`.
pub(super) async fn list(
    State(state): State<AppState>,
    q: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let (status, limit, offset) = query(q)?.checked()?;
    let (rows, total) = state.store.list_studies(status, limit, offset).await?;
    let items: Vec<Value> = rows.iter().map(summary).collect();
    Ok(Json(
        json!({"items": items, "total": total, "limit": limit, "offset": offset}),
    ))
}

/// `GET /api/v1/studies/{id}`: the summary, the document and the result.
pub(super) async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let row = find(&state, &id).await?;
    let mut body = summary(&row);
    body["study"] = stored_json(row.document.as_deref());
    body["result"] = stored_json(row.result.as_deref());
    Ok(Json(body))
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EvaluationsQuery {
    after: Option<i64>,
}

/// `GET /api/v1/studies/{id}/evaluations?after=K`.
pub(super) async fn evaluations(
    State(state): State<AppState>,
    Path(id): Path<String>,
    q: Result<Query<EvaluationsQuery>, QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let after = query(q)?.after;
    find(&state, &id).await?;
    let items: Vec<Value> = state
        .store
        .evaluations(&id, after)
        .await?
        .iter()
        .map(|e| stored_json(Some(e)))
        .collect();
    Ok(Json(json!({"items": items})))
}

/// `POST /api/v1/studies/{id}/cancel`.
pub(super) async fn cancel(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    match state.store.cancel(JobKind::Study, &id).await? {
        CancelOutcome::NotFound => return Err(ApiError::NotFound(format!("no study {id}"))),
        CancelOutcome::AlreadyFinished(st) => {
            return Err(ApiError::Conflict(format!(
                "study {id} has already finished ({})",
                st.as_str()
            )))
        }
        CancelOutcome::Cancelled { .. } => {
            state.running.cancel(&id);
        }
    }
    let row = find(&state, &id).await?;
    let best = stored_json(row.best.as_deref());
    state.events.study(
        &id,
        JobStatus::Cancelled.as_str(),
        row.progress,
        row.evaluations as usize,
        best["objective"].as_f64(),
    );
    Ok(Json(summary(&row)))
}
