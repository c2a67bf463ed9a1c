//! `/healthz` and the example case.

use super::{ApiError, AppState};
use crate::store::JobKind;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::Json;
use serde_json::{json, Value};

/// `GET /healthz`: queued and running jobs (cases + studies) and worker threads.
pub(super) async fn health(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    let (cq, cr) = state.store.counts(JobKind::Case).await?;
    let (sq, sr) = state.store.counts(JobKind::Study).await?;
    Ok(Json(json!({
        "status": "ok",
        "queued": cq + sq,
        "running": cr + sr,
        "workers": state.pool.workers(),
    })))
}

/// `GET /api/v1/example`: the reference case.
pub(super) async fn example() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        crate::case::REFERENCE_CASE_JSON,
    )
}
