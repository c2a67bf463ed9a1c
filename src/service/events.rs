//! Server-sent events: state changes and progress of cases and studies, fanned out to
//! every `/api/v1/events` subscriber.

use serde_json::{json, Value};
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

    fn send(&self, name: &'static str, data: Value) {
        // No subscriber is not an error.
        let _ = self.tx.send(ServerEvent { name, data });
    }

    /// `case` `{"id","status","progress"}`.
    pub fn case(&self, id: &str, status: &str, progress: f64) {
        self.send(
            "case",
            json!({"id": id, "status": status, "progress": progress}),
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
            json!({"id": id, "status": status, "progress": progress,
                   "evaluations": evaluations, "best_objective": best_objective}),
        );
    }

    /// `evaluation` `{"study_id", ...Evaluation}`.
    pub fn evaluation(&self, study_id: &str, evaluation: &Value) {
        let mut data = evaluation.clone();
        if let Some(obj) = data.as_object_mut() {
            obj.insert("study_id".into(), json!(study_id));
        }
        self.send("evaluation", data);
    }
}
