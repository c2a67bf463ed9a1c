//! Shared by the `service_*` tests: the app called in process ([`app`]: the router's
//! `oneshot` over an in-memory SQLite, no socket), or a real server on an ephemeral
//! loopback port with a real SQLite file in a temporary directory ([`start`]); both
//! driven through [`Api`].
#![allow(dead_code)]

use axum::body::Body;
use catapult::service::{Service, ServiceConfig, SolveFn};
use serde_json::Value;
use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tower::ServiceExt;

/// An answer: status, headers (names lower-case), body.
pub struct Answer {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or(Value::Null)
    }

    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// The API as the tests drive it.
pub trait Api: Sync {
    /// One request: `headers` beside a JSON content type when there is a body.
    fn send(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<Vec<u8>>,
    ) -> impl Future<Output = Answer> + Send;

    fn get_json(&self, path: &str) -> impl Future<Output = (u16, Value)> + Send {
        async move {
            let a = self.send("GET", path, &[], None).await;
            (a.status, a.json())
        }
    }

    fn post_json(&self, path: &str, body: &Value) -> impl Future<Output = (u16, Value)> + Send {
        let bytes = body.to_string().into_bytes();
        async move {
            let a = self
                .send(
                    "POST",
                    path,
                    &[("content-type", "application/json")],
                    Some(bytes),
                )
                .await;
            (a.status, a.json())
        }
    }

    /// Submit a case; panics unless 202. Returns the id.
    fn submit(&self, case: &Value) -> impl Future<Output = String> + Send {
        async move {
            let (status, body) = self.post_json("/api/v1/cases", case).await;
            assert_eq!(status, 202, "submit: {body}");
            body["id"].as_str().expect("id").to_string()
        }
    }

    /// Poll a case (or study) until `done(status)` holds, up to `timeout`.
    fn wait_for(
        &self,
        path: &str,
        done: impl Fn(&str) -> bool + Send,
        timeout: Duration,
    ) -> impl Future<Output = Value> + Send {
        async move {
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
    }

    fn wait_finished(&self, id: &str, timeout: Duration) -> impl Future<Output = Value> + Send {
        let path = format!("/api/v1/cases/{id}");
        async move {
            self.wait_for(
                &path,
                |s| matches!(s, "succeeded" | "failed" | "cancelled"),
                timeout,
            )
            .await
        }
    }

    /// Total of the case list (optionally by status).
    fn case_total(&self, status: Option<&str>) -> impl Future<Output = i64> + Send {
        let q = status.map(|s| format!("?status={s}")).unwrap_or_default();
        async move {
            let (_, body) = self.get_json(&format!("/api/v1/cases{q}")).await;
            body["total"].as_i64().expect("total")
        }
    }
}

/// The app in process: the router over an in-memory SQLite, called with `oneshot`.
pub struct TestApp {
    pub service: Option<Service>,
    router: axum::Router,
}

/// The address the in-process app believes it is bound to (its `Host`).
const IN_PROCESS: &str = "127.0.0.1:8080";

/// The app in process on an in-memory database; `configure` adjusts the defaults.
pub async fn app(configure: impl FnOnce(&mut ServiceConfig)) -> TestApp {
    app_with(configure, Arc::new(catapult::service::pool::solve)).await
}

/// [`app`] with the solver threads running cases through `solve` (a wrapper of the
/// real solver that counts runs, watches a stop, or fails).
pub async fn app_with(configure: impl FnOnce(&mut ServiceConfig), solve: Arc<SolveFn>) -> TestApp {
    // The server's warnings and errors go to the test's captured output (shown when it
    // fails): a 500's cause is in the log, not in the reply.
    let _ = tracing_subscriber::fmt()
        .with_env_filter("catapult=warn")
        .with_test_writer()
        .try_init();
    let mut config = ServiceConfig::with_database("sqlite::memory:");
    config.workers = Some(2);
    config.token = None;
    configure(&mut config);
    let service = Service::start_with(config, solve)
        .await
        .expect("service starts");
    let state = catapult::http::AppState::new(service.state(), IN_PROCESS.parse().expect("addr"));
    TestApp {
        router: catapult::http::app(state),
        service: Some(service),
    }
}

impl TestApp {
    /// Graceful stop (running jobs go back to the queue).
    pub async fn stop(mut self) {
        if let Some(service) = self.service.take() {
            service.shutdown().await;
        }
    }
}

impl Api for TestApp {
    async fn send(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<Vec<u8>>,
    ) -> Answer {
        let mut request = axum::http::Request::builder()
            .method(method)
            .uri(path)
            .header("host", IN_PROCESS);
        for (name, value) in headers {
            request = request.header(*name, *value);
        }
        let request = request
            .body(body.map(Body::from).unwrap_or_else(Body::empty))
            .expect("request");
        let response = self
            .router
            .clone()
            .oneshot(request)
            .await
            .expect("infallible");
        let status = response.status().as_u16();
        let headers = response
            .headers()
            .iter()
            .map(|(n, v)| (n.as_str().to_string(), v.to_str().unwrap_or("").to_string()))
            .collect();
        let body = axum::body::to_bytes(response.into_body(), usize::MAX)
            .await
            .expect("body")
            .to_vec();
        Answer {
            status,
            headers,
            body,
        }
    }
}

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
}

impl Api for TestServer {
    async fn send(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<Vec<u8>>,
    ) -> Answer {
        send_to(&self.client, &self.url(path), method, headers, body).await
    }
}

/// A server that something else runs (a spawned `catapult serve`), at `base`.
pub struct Remote {
    pub client: reqwest::Client,
    pub base: String,
}

impl Api for Remote {
    async fn send(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<Vec<u8>>,
    ) -> Answer {
        let url = format!("{}{path}", self.base);
        send_to(&self.client, &url, method, headers, body).await
    }
}

/// One request over loopback, its whole answer.
async fn send_to(
    client: &reqwest::Client,
    url: &str,
    method: &str,
    headers: &[(&str, &str)],
    body: Option<Vec<u8>>,
) -> Answer {
    let method = reqwest::Method::from_bytes(method.as_bytes()).expect("method");
    let mut request = client.request(method, url);
    for (name, value) in headers {
        request = request.header(*name, *value);
    }
    if let Some(body) = body {
        request = request.body(body);
    }
    let r = request.send().await.expect("request");
    let status = r.status().as_u16();
    let headers = r
        .headers()
        .iter()
        .map(|(n, v)| (n.as_str().to_string(), v.to_str().unwrap_or("").to_string()))
        .collect();
    let body = r.bytes().await.expect("body").to_vec();
    Answer {
        status,
        headers,
        body,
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

/// How one solver run ended, as a [`Watched`] solver saw it.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    Solved,
    Cancelled,
    Failed(String),
}

/// The real solver, watched: every run's case name and how it ended, in order.
#[derive(Clone, Default)]
pub struct Watched {
    pub runs: Arc<std::sync::Mutex<Vec<(String, RunEnd)>>>,
}

impl Watched {
    /// The solver the service runs: [`catapult::service::pool::solve`], with each run
    /// recorded as it ends; a case named `panic` panics inside the solver thread instead.
    pub fn solver(&self) -> Arc<SolveFn> {
        let runs = self.runs.clone();
        Arc::new(move |case, request| {
            if case.name == "panic" {
                panic!("the test's solver panics on `panic`");
            }
            let solved = catapult::service::pool::solve(case, request);
            let end = match &solved {
                Ok(_) => RunEnd::Solved,
                Err(catapult::service::pool::RunFailure::Cancelled) => RunEnd::Cancelled,
                Err(catapult::service::pool::RunFailure::Failed(why)) => {
                    RunEnd::Failed(why.clone())
                }
            };
            runs.lock().expect("runs").push((case.name.clone(), end));
            solved
        })
    }

    pub fn ends(&self) -> Vec<(String, RunEnd)> {
        self.runs.lock().expect("runs").clone()
    }

    pub fn count(&self) -> usize {
        self.runs.lock().expect("runs").len()
    }
}

/// The reference case named `name`.
pub fn named(name: &str, case: Value) -> Value {
    let mut case = case;
    case["name"] = name.into();
    case
}

/// POST each case document to `{base}/api/v1/cases` (202 expected); the ids, in order.
pub async fn submit_cases(client: &reqwest::Client, base: &str, docs: &[Value]) -> Vec<String> {
    let mut ids = Vec::new();
    for doc in docs {
        let r = client
            .post(format!("{base}/api/v1/cases"))
            .json(doc)
            .send()
            .await
            .expect("submit reaches the server");
        assert_eq!(r.status(), 202);
        let body: Value = r.json().await.expect("submit answers JSON");
        ids.push(body["id"].as_str().expect("an id").to_string());
    }
    ids
}

/// The first line a spawned `catapult` process prints on stdout ("catapult listening on
/// URL" or "catapult worker OWNER ready"), trimmed; the rest of stdout is dropped.
pub fn first_line(child: &mut std::process::Child) -> String {
    use std::io::{BufRead, BufReader};
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout is piped"))
        .read_line(&mut line)
        .expect("read stdout");
    line.trim().to_string()
}
