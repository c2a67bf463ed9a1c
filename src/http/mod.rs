//! The REST API (`/api/v1/…`), server-sent events, `/healthz`, and the dashboard, as one
//! axum [`Router`]. Errors are `application/problem+json` ([`ApiError`]).

mod cases;
mod connections;
mod error;
mod events;
mod guard;
mod jobs;
mod preview;
mod robust;
mod studies;
mod system;

pub use error::ApiError;
pub use guard::RequestGuard;

use crate::service::{Service, ServiceConfig, ServiceError, ServiceState};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::handler::Handler;
use axum::http::{header, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{on, MethodFilter, MethodRouter};
use axum::Router;
use std::ops::Deref;
use std::sync::Arc;
use tower_http::trace::TraceLayer;

/// The state every handler gets: the service, and what requests must look like.
#[derive(Clone)]
pub struct AppState {
    pub service: Arc<ServiceState>,
    pub guard: Arc<RequestGuard>,
}

impl AppState {
    /// The state of an app whose listener is bound to `bound` (its `Host` is accepted).
    pub fn new(service: Arc<ServiceState>, bound: std::net::SocketAddr) -> AppState {
        let guard = Arc::new(RequestGuard::new(&service.config, bound));
        AppState { service, guard }
    }
}

impl Deref for AppState {
    type Target = ServiceState;
    fn deref(&self) -> &ServiceState {
        &self.service
    }
}

/// Serve the API and dashboard on `listener` until `stop` resolves, then shut down
/// gracefully (open event streams end, running jobs go back to the queue).
pub async fn serve(
    config: ServiceConfig,
    listener: tokio::net::TcpListener,
    stop: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServiceError> {
    let bound = listener.local_addr()?;
    let service = Service::start(config).await?;
    let app = app(AppState::new(service.state(), bound));
    let handle = service.shutdown_handle();
    let graceful = async move {
        stop.await;
        tracing::info!("shutting down");
        handle.begin();
    };
    let served = connections::serve(listener, app, &service.state().config, graceful).await;
    service.shutdown().await;
    Ok(served?)
}

/// The HTTP methods the API uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verb {
    Get,
    Post,
}

impl Verb {
    pub fn as_str(self) -> &'static str {
        match self {
            Verb::Get => "get",
            Verb::Post => "post",
        }
    }
    fn filter(self) -> MethodFilter {
        match self {
            Verb::Get => MethodFilter::GET,
            Verb::Post => MethodFilter::POST,
        }
    }
}

struct Route {
    verb: Verb,
    path: &'static str,
    handler: MethodRouter<AppState>,
}

fn route<H, T>(verb: Verb, path: &'static str, handler: H) -> Route
where
    H: Handler<T, AppState>,
    T: 'static,
{
    Route {
        verb,
        path,
        handler: on(verb.filter(), handler),
    }
}

/// The API's routes: the single table the router is built from.
fn api_routes() -> Vec<Route> {
    use cases::Cases;
    use studies::Studies;
    use Verb::{Get, Post};
    vec![
        route(Get, "/healthz", system::health),
        route(Get, "/api/v1/example", system::example),
        route(Post, "/api/v1/cases", jobs::submit::<Cases>),
        route(Get, "/api/v1/cases", jobs::list::<Cases>),
        route(Get, "/api/v1/cases/{id}", jobs::get_one::<Cases>),
        route(Post, "/api/v1/cases/{id}/cancel", jobs::cancel::<Cases>),
        route(Get, "/api/v1/cases/{id}/series", cases::series),
        route(Get, "/api/v1/cases/{id}/frames", cases::frames),
        route(Post, "/api/v1/preview", preview::preview),
        route(Post, "/api/v1/studies", jobs::submit::<Studies>),
        route(Get, "/api/v1/studies", jobs::list::<Studies>),
        route(Get, "/api/v1/studies/{id}", jobs::get_one::<Studies>),
        route(
            Get,
            "/api/v1/studies/{id}/evaluations",
            studies::evaluations,
        ),
        route(Post, "/api/v1/studies/{id}/cancel", jobs::cancel::<Studies>),
        route(Post, "/api/v1/robustness", robust::check),
        route(Get, "/api/v1/events", events::stream),
    ]
}

/// The dashboard's routes (served by [`crate::dashboard::router`]).
const DASHBOARD_ROUTES: [(Verb, &str); 2] = [(Verb::Get, "/"), (Verb::Get, "/assets/{*path}")];

/// Every (method, path template) the app serves, in axum's syntax (`{id}`, `{*path}`).
pub fn routes() -> Vec<(Verb, &'static str)> {
    api_routes()
        .into_iter()
        .map(|r| (r.verb, r.path))
        .chain(DASHBOARD_ROUTES)
        .collect()
}

/// The whole app: API, events, health and dashboard, with body limit, bearer-token
/// check on every POST, the request guard (host, origin, media type, target length),
/// problem+json for every error answer and tracing.
pub fn app(state: AppState) -> Router {
    let mut api = Router::new();
    for r in api_routes() {
        api = api.route(r.path, r.handler);
    }
    let limit = state.config.max_body_bytes;
    api.merge(crate::dashboard::router())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(middleware::from_fn_with_state(state.clone(), require_token))
        .layer(middleware::from_fn_with_state(state.clone(), guard::check))
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn(problem_json))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

async fn not_found(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("no route {method} {}", uri.path()))
}

async fn method_not_allowed(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::MethodNotAllowed(format!("{method} is not allowed on {}", uri.path()))
}

/// Every mutating request (POST) needs the bearer token when one is configured.
async fn require_token(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if let (Some(token), &Method::POST) = (&state.config.token, request.method()) {
        // The scheme is case-insensitive (RFC 9110 §11.1): `Bearer`, `bearer`, `BEARER`.
        let presented = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, token)| token.trim());
        if !presented.is_some_and(|p| token.matches(p)) {
            return ApiError::Unauthorized.into_response();
        }
    }
    next.run(request).await
}

/// Error answers made outside the handlers (extractor rejections such as a path that is
/// not UTF-8, the body limit) become problem+json like every other error.
/// The dashboard's assets answer in plain text, as documented.
async fn problem_json(request: Request, next: Next) -> Response {
    let asset = request.uri().path().starts_with("/assets/");
    let response = next.run(request).await;
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| ct.starts_with("application/problem+json"));
    if !(status.is_client_error() || status.is_server_error()) || is_problem || asset {
        return response;
    }
    let detail = match axum::body::to_bytes(response.into_body(), 16 << 10).await {
        Ok(bytes) if !bytes.is_empty() => String::from_utf8_lossy(&bytes).into_owned(),
        _ => status.canonical_reason().unwrap_or("error").to_string(),
    };
    ApiError::Other(status, detail).into_response()
}

/// The body of a POST as JSON: 413 past the limit, 400 when it is not JSON.
fn json_body(
    state: &AppState,
    body: Result<Bytes, BytesRejection>,
) -> Result<serde_json::Value, ApiError> {
    let bytes = body.map_err(|rejection| {
        if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge(state.config.max_body_bytes)
        } else {
            ApiError::BadRequest(rejection.body_text())
        }
    })?;
    serde_json::from_slice(&bytes).map_err(|e| ApiError::MalformedJson(e.to_string()))
}

/// Paging and status filter of the list routes.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ListQuery {
    status: Option<String>,
    limit: Option<i64>,
    offset: Option<i64>,
}

/// Largest page of a list route.
const MAX_LIMIT: i64 = 500;

impl ListQuery {
    /// (status filter, limit, offset), checked.
    fn checked(self) -> Result<(Option<crate::store::JobStatus>, i64, i64), ApiError> {
        let status = self
            .status
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse()
                    .map_err(|e: crate::store::UnknownStatus| ApiError::BadRequest(e.to_string()))
            })
            .transpose()?;
        let limit = self.limit.unwrap_or(50);
        if !(1..=MAX_LIMIT).contains(&limit) {
            return Err(ApiError::BadRequest(format!(
                "limit must be in 1..={MAX_LIMIT}, got {limit}"
            )));
        }
        let offset = self.offset.unwrap_or(0);
        if offset < 0 {
            return Err(ApiError::BadRequest(format!(
                "offset must be ≥ 0, got {offset}"
            )));
        }
        Ok((status, limit, offset))
    }
}

/// A query string, or 400 naming what is wrong with it.
fn query<T: serde::de::DeserializeOwned>(
    q: Result<axum::extract::Query<T>, axum::extract::rejection::QueryRejection>,
) -> Result<T, ApiError> {
    q.map(|axum::extract::Query(v)| v)
        .map_err(|e| ApiError::BadRequest(e.body_text()))
}
