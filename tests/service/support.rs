//! Shared by the `service_*` tests: a real server on an ephemeral loopback port with a
//! real SQLite file in a temporary directory, and helpers to drive it over HTTP.
#![allow(dead_code)]

use catapult::service::ServiceConfig;
use serde_json::Value;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

pub struct TestServer {
    pub base: String,
    pub client: reqwest::Client,
    pub database: PathBuf,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
    _dir: tempfile::TempDir,
}

/// Start a server; `configure` adjusts the defaults (workers, limits, token).
pub async fn start(configure: impl FnOnce(&mut ServiceConfig)) -> TestServer {
    let dir = tempfile::tempdir().expect("tempdir");
    let database = dir.path().join("catapult.db");
    let mut config = ServiceConfig::with_database(database.to_str().expect("utf-8 path"));
    config.workers = Some(2);
    config.token = None;
    configure(&mut config);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", listener.local_addr().expect("addr"));
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        catapult::http::serve(config, listener, async {
            let _ = stopped.await;
        })
        .await
        .expect("server runs");
    });
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .expect("client");
    let server = TestServer {
        base,
        client,
        database,
        stop: Some(stop),
        task: Some(task),
        _dir: dir,
    };
    server.wait_healthy().await;
    server
}

impl TestServer {
    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    async fn wait_healthy(&self) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(r) = self.client.get(self.url("/healthz")).send().await {
                if r.status().is_success() {
                    return;
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        panic!("server did not become healthy");
    }

    /// Graceful stop.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.expect("server task");
        }
    }

    pub async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self.client.get(self.url(path)).send().await.expect("GET");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("POST");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Submit a case; panics unless 202. Returns the id.
    pub async fn submit(&self, case: &Value) -> String {
        let (status, body) = self.post_json("/api/v1/cases", case).await;
        assert_eq!(status, 202, "submit: {body}");
        body["id"].as_str().expect("id").to_string()
    }

    /// Poll a case (or study) until `done(status)` holds, up to `timeout`.
    pub async fn wait_for(
        &self,
        path: &str,
        done: impl Fn(&str) -> bool,
        timeout: Duration,
    ) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let (code, body) = self.get_json(path).await;
            assert_eq!(code, 200, "GET {path}: {body}");
            if done(body["status"].as_str().unwrap_or("")) {
                return body;
            }
            assert!(
                Instant::now() < deadline,
                "{path} still {} after {timeout:?}",
                body["status"]
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }

    pub async fn wait_finished(&self, id: &str, timeout: Duration) -> Value {
        self.wait_for(
            &format!("/api/v1/cases/{id}"),
            |s| matches!(s, "succeeded" | "failed" | "cancelled"),
            timeout,
        )
        .await
    }

    /// Total of the case list (optionally by status).
    pub async fn case_total(&self, status: Option<&str>) -> i64 {
        let q = status.map(|s| format!("?status={s}")).unwrap_or_default();
        let (_, body) = self.get_json(&format!("/api/v1/cases{q}")).await;
        body["total"].as_i64().expect("total")
    }
}

/// The reference case document.
pub fn reference() -> Value {
    serde_json::from_str(catapult::case::REFERENCE_CASE_JSON).expect("reference")
}

/// The reference case with another reed-switch position (a distinct canonical hash).
pub fn with_braking_length(braking_length: f64) -> Value {
    let mut case = reference();
    case["control"]["braking_length"] = braking_length.into();
    case
}

/// A lumped case that takes seconds: 10 s simulated (the default budget's longest).
/// Measured: about 2.3 s of one core (`catapult run` on the reference with
/// `t_end = 10`).
pub fn slow_case(braking_length: f64) -> Value {
    let mut case = with_braking_length(braking_length);
    case["solver"]["t_end"] = 10.0.into();
    case
}

/// A sweep study named `name` over the reed-switch position of `case`, `samples` designs.
pub fn sweep_study(name: &str, case: Value, samples: usize) -> Value {
    serde_json::json!({
        "name": name,
        "case": case,
        "variables": [{"path": "control.braking_length", "lower": 0.5, "upper": 1.5}],
        "objective": {"metric": "uav_exit_speed", "sense": "maximize"},
        "method": "sweep", "samples": samples, "max_evaluations": samples
    })
}
