//! What a request must look like to be served at all: a `Host` this service answers
//! for (DNS rebinding), a request target of bounded length, and on a mutating route no
//! foreign `Origin` (cross-site submission) and a JSON body (`application/json`, so a
//! page elsewhere cannot send a "simple" cross-origin POST).

use super::{ApiError, AppState};
use crate::service::ServiceConfig;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::SocketAddr;

/// The hosts and origins a service accepts.
#[derive(Debug, Clone)]
pub struct RequestGuard {
    /// Accepted `Host` values (lower case, with port); `None` = any.
    hosts: Option<Vec<String>>,
    /// Origins accepted besides the request's own host.
    origins: Vec<String>,
}

impl RequestGuard {
    /// The guard of a service listening on `bound`.
    pub fn new(config: &ServiceConfig, bound: SocketAddr) -> RequestGuard {
        let port = bound.port();
        let configured: Vec<String> = config
            .allowed_hosts
            .iter()
            .map(|h| h.trim().to_ascii_lowercase())
            .filter(|h| !h.is_empty())
            .collect();
        let hosts = if bound.ip().is_unspecified() && configured.is_empty() {
            None
        } else {
            let mut hosts = configured;
            hosts.push(bound.to_string());
            if bound.ip().is_loopback() || bound.ip().is_unspecified() {
                for name in ["localhost", "127.0.0.1", "[::1]"] {
                    hosts.push(format!("{name}:{port}"));
                }
            }
            if port == 80 {
                let bare: Vec<String> = hosts
                    .iter()
                    .filter_map(|h| h.strip_suffix(":80").map(String::from))
                    .collect();
                hosts.extend(bare);
            }
            Some(hosts)
        };
        let origins = config
            .allowed_origins
            .iter()
            .map(|o| o.trim().trim_end_matches('/').to_ascii_lowercase())
            .filter(|o| !o.is_empty())
            .collect();
        RequestGuard { hosts, origins }
    }

    /// Whether `host` (the `Host` header) is served here.
    pub fn host_ok(&self, host: Option<&str>) -> bool {
        match (&self.hosts, host) {
            (None, _) => true,
            (Some(_), None) => false,
            (Some(list), Some(host)) => {
                let host = host.trim().to_ascii_lowercase();
                list.contains(&host)
            }
        }
    }

    /// Whether a mutating request from `origin` may proceed: the request's own host
    /// (same origin) or a configured origin.
    pub fn origin_ok(&self, origin: &str, host: Option<&str>) -> bool {
        let origin = origin.trim().trim_end_matches('/').to_ascii_lowercase();
        let same = host.is_some_and(|h| {
            let h = h.trim().to_ascii_lowercase();
            origin == format!("http://{h}") || origin == format!("https://{h}")
        });
        same || self.origins.contains(&origin)
    }
}

fn header_str(headers: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    headers.get(name).and_then(|v| v.to_str().ok())
}

/// Whether the request carries a body (a length above 0, or chunked).
fn has_body(headers: &HeaderMap) -> bool {
    let length = header_str(headers, header::CONTENT_LENGTH)
        .map(|l| l.trim().parse::<u64>().map_or(true, |n| n > 0));
    length.unwrap_or_else(|| headers.contains_key(header::TRANSFER_ENCODING))
}

/// Whether a `Content-Type` is JSON (`application/json`, parameters allowed).
fn is_json(content_type: &str) -> bool {
    content_type
        .split(';')
        .next()
        .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
}

/// The middleware: 414 for a too long target, 403 for a foreign host or origin, 415 for
/// a mutating request whose body is not JSON.
pub(super) async fn check(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match verdict(&state, &request) {
        Ok(()) => next.run(request).await,
        Err(e) => {
            tracing::warn!(
                method = %request.method(),
                path = %truncated(request.uri().path()),
                reason = %e,
                "refused a request"
            );
            e.into_response()
        }
    }
}

fn truncated(s: &str) -> &str {
    match s.char_indices().nth(120) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

fn verdict(state: &AppState, request: &Request<Body>) -> Result<(), ApiError> {
    let max = state.config.max_uri_bytes;
    let target = request
        .uri()
        .path_and_query()
        .map_or(0, |pq| pq.as_str().len());
    if target > max {
        return Err(ApiError::UriTooLong(max));
    }
    let headers = request.headers();
    let host =
        header_str(headers, header::HOST).or_else(|| request.uri().authority().map(|a| a.as_str()));
    let guard = &state.guard;
    if !guard.host_ok(host) {
        return Err(ApiError::Forbidden(format!(
            "this service does not answer for host `{}`",
            truncated(host.unwrap_or(""))
        )));
    }
    if request.method() != Method::POST {
        return Ok(());
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("null");
        if !guard.origin_ok(origin, host) {
            return Err(ApiError::Forbidden(format!(
                "requests from origin `{}` may not change anything here",
                truncated(origin)
            )));
        }
    }
    match header_str(headers, header::CONTENT_TYPE) {
        Some(ct) if is_json(ct) => Ok(()),
        Some(ct) => Err(ApiError::UnsupportedMediaType(truncated(ct).to_string())),
        None if has_body(headers) => Err(ApiError::UnsupportedMediaType(String::new())),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(args: &[&str]) -> ServiceConfig {
        let mut all = vec!["serve"];
        all.extend_from_slice(args);
        <ServiceConfig as clap::Parser>::parse_from(all)
    }

    #[test]
    fn loopback_accepts_its_own_names_only() {
        let g = RequestGuard::new(&config(&[]), "127.0.0.1:8080".parse().unwrap());
        assert!(g.host_ok(Some("127.0.0.1:8080")));
        assert!(g.host_ok(Some("LOCALHOST:8080")));
        assert!(!g.host_ok(Some("evil.example:8080")));
        assert!(!g.host_ok(Some("127.0.0.1:8081")));
        assert!(!g.host_ok(None));
        assert!(g.origin_ok("http://127.0.0.1:8080", Some("127.0.0.1:8080")));
        assert!(!g.origin_ok("http://evil.example", Some("127.0.0.1:8080")));
        assert!(!g.origin_ok("null", Some("127.0.0.1:8080")));
    }

    #[test]
    fn configured_hosts_and_origins() {
        let c = config(&[
            "--allowed-hosts",
            "catapult.lan:8080,other:1",
            "--allowed-origins",
            "https://dash.example/",
        ]);
        let g = RequestGuard::new(&c, "0.0.0.0:8080".parse().unwrap());
        assert!(g.host_ok(Some("catapult.lan:8080")));
        assert!(g.host_ok(Some("localhost:8080")));
        assert!(!g.host_ok(Some("rebound.example:8080")));
        assert!(g.origin_ok("https://dash.example", Some("catapult.lan:8080")));
        // Unspecified bind with no list: any host.
        let open = RequestGuard::new(&config(&[]), "0.0.0.0:8080".parse().unwrap());
        assert!(open.host_ok(Some("anything:1")));
    }

    #[test]
    fn json_media_types() {
        assert!(is_json("application/json"));
        assert!(is_json("Application/JSON; charset=utf-8"));
        assert!(!is_json("text/plain"));
        assert!(!is_json("application/jsonp"));
    }
}
