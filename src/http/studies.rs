//! `/api/v1/studies…`: what is a study's own — reading the document, its summary and
//! event, and its evaluations. Submit, list, get and cancel are [`super::jobs`].

use super::jobs::{find, new_job, stored_json, Kind};
use super::{query, ApiError, AppState};
use crate::optimise::parse_study;
use crate::store::{JobStatus, NewJob, NewPayload, StudyPayload, StudyRow};
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::Json;
use serde_json::Value;

/// Studies as a [`Kind`] of job.
pub(super) struct Studies;

/// The page of `GET /api/v1/studies/{id}/evaluations`.
#[derive(Debug, serde::Serialize)]
pub(super) struct Evaluations {
    items: Vec<Value>,
}

impl Kind for Studies {
    type Payload = StudyPayload;
    const NOUN: &'static str = "study";
    const COLLECTION: &'static str = "/api/v1/studies";

    fn parse(state: &AppState, value: Value) -> Result<NewJob, ApiError> {
        let config = &state.config;
        let study = parse_study(value, &config.budget(), config.max_study_evaluations)
            .map_err(ApiError::Invalid)?;
        let method = serde_json::to_value(study.method)
            .ok()
            .and_then(|m| m.as_str().map(String::from))
            .unwrap_or_default();
        let payload = NewPayload::Study {
            method,
            max_evaluations: study.max_evaluations as i64,
        };
        new_job(&study.name, &study, payload)
    }

    fn announce(state: &AppState, job: &StudyRow) {
        let (h, p) = (&job.header, &job.payload);
        let best = stored_json(p.best.as_deref());
        state.events.study(
            &h.id,
            h.status.as_str(),
            h.progress,
            p.evaluations.max(0) as usize,
            best["objective"].as_f64(),
        );
    }

    fn announce_new(state: &AppState, id: &str, status: JobStatus) {
        state.events.study(id, status.as_str(), 0.0, 0, None);
    }

    async fn result(_: &AppState, job: &StudyRow) -> Result<Value, ApiError> {
        Ok(stored_json(job.payload.result.as_deref()))
    }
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
) -> Result<Json<Evaluations>, ApiError> {
    let after = query(q)?.after;
    find::<Studies>(&state, &id).await?;
    let items: Vec<Value> = state
        .store
        .evaluations(&id, after)
        .await?
        .iter()
        .map(|e| stored_json(Some(e)))
        .collect();
    Ok(Json(Evaluations { items }))
}
