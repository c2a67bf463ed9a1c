//! `/healthz` and the example case.

use super::{ApiError, AppState};
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::Json;
use serde_json::{json, Value};

/// `GET /healthz`: queued and running jobs (cases + studies, counted at most 200 ms
/// ago) and worker threads. Never waits on the database.
pub(super) async fn health(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    use std::sync::atomic::Ordering::Relaxed;
    Ok(Json(json!({
        "status": "ok",
        "queued": state.queue_counts.queued.load(Relaxed),
        "running": state.queue_counts.running.load(Relaxed),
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
