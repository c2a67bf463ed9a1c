//! `POST /api/v1/robustness`: one design checked over a robustness block, without a study.

use super::{json_body, ApiError, AppState};
use crate::optimise::parse_robustness_check;
use crate::service::study::check_robustness;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::State;
use axum::Json;

/// `POST /api/v1/robustness`: `{"case": …, "robustness": …, "constraints"?: […]}` → the
/// check (every scenario's metrics, each constraint's worst case, the spread).
pub(super) async fn check(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    if state.shutting_down() {
        return Err(ApiError::Unavailable);
    }
    let value = json_body(&state, body)?;
    let request =
        parse_robustness_check(value, &state.config.budget()).map_err(ApiError::Invalid)?;
    let checked = check_robustness(state.service.clone(), request)
        .await
        .map_err(ApiError::Internal)?;
    let body = serde_json::to_value(&checked)
        .map_err(|e| ApiError::Internal(format!("check not serialisable: {e}")))?;
    Ok(Json(body))
}
