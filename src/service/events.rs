//! Server-sent events: state changes and progress of cases and studies, fanned out to
//! every `/api/v1/events` subscriber.

use serde::Serialize;
use serde_json::Value;
use tokio::sync::broadcast;

/// One event: its SSE name (`case`, `study`, `evaluation`) and JSON data.
#[derive(Debug, Clone)]
pub struct ServerEvent {
    pub name: &'static str,
    pub data: Value,
}

/// The fan-out; a slow subscriber misses events rather than slowing the workers.
#[derive(Debug, Clone)]
pub struct Events {
    tx: broadcast::Sender<ServerEvent>,
}

impl Default for Events {
    fn default() -> Self {
        Events {
            tx: broadcast::channel(4096).0,
        }
    }
}

impl Events {
    pub fn subscribe(&self) -> broadcast::Receiver<ServerEvent> {
        self.tx.subscribe()
    }

    fn send(&self, name: &'static str, data: impl Serialize) {
        // No subscriber is not an error (and so neither is one that cannot be written).
        if let Ok(data) = serde_json::to_value(data) {
            let _ = self.tx.send(ServerEvent { name, data });
        }
    }

    /// `case` `{"id","status","progress"}`.
    pub fn case(&self, id: &str, status: &str, progress: f64) {
        self.send(
            "case",
            CaseEvent {
                id,
                status,
                progress,
            },
        );
    }

    /// `study` `{"id","status","progress","evaluations","best_objective"}`.
    pub fn study(
        &self,
        id: &str,
        status: &str,
        progress: f64,
        evaluations: usize,
        best_objective: Option<f64>,
    ) {
        self.send(
            "study",
            StudyEvent {
                id,
                status,
                progress,
                evaluations,
                best_objective,
            },
        );
    }

    /// `evaluation` `{"study_id", ...Evaluation}`.
    pub fn evaluation(&self, study_id: &str, evaluation: &Value) {
        self.send(
            "evaluation",
            EvaluationEvent {
                study_id,
                evaluation,
            },
        );
    }
}

#[derive(Serialize)]
struct CaseEvent<'a> {
    id: &'a str,
    status: &'a str,
    progress: f64,
}

#[derive(Serialize)]
struct StudyEvent<'a> {
    id: &'a str,
    status: &'a str,
    progress: f64,
    evaluations: usize,
    best_objective: Option<f64>,
}

#[derive(Serialize)]
struct EvaluationEvent<'a> {
    study_id: &'a str,
    #[serde(flatten)]
    evaluation: &'a Value,
}
