//! `/healthz` and the example case.

use super::{ApiError, AppState};
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::Json;

/// `GET /healthz`: queued and running jobs (cases + studies, counted at most 200 ms
/// ago) and worker threads. Never waits on the database.
pub(super) async fn health(State(state): State<AppState>) -> Result<Json<Health>, ApiError> {
    use std::sync::atomic::Ordering::Relaxed;
    Ok(Json(Health {
        status: "ok",
        queued: state.queue_counts.queued.load(Relaxed),
        running: state.queue_counts.running.load(Relaxed),
        workers: if state.config.runs_jobs() {
            state.pool.workers()
        } else {
            0
        },
    }))
}

/// The body of `/healthz`.
#[derive(Debug, serde::Serialize)]
pub(super) struct Health {
    status: &'static str,
    queued: i64,
    running: i64,
    workers: usize,
}

/// `GET /api/v1/example`: the reference case.
pub(super) async fn example() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        crate::case::REFERENCE_CASE_JSON,
    )
}
