//! Errors of the HTTP layer, answered as RFC 9457 `application/problem+json`.

use crate::case::ValidationErrors;
use crate::store::StoreError;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// Everything a request can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON.
    #[error("malformed JSON: {0}")]
    MalformedJson(String),
    /// A query parameter or the request itself is unusable.
    #[error("{0}")]
    BadRequest(String),
    /// The bearer token is missing or wrong.
    #[error("this route needs `Authorization: Bearer <token>`")]
    Unauthorized,
    /// A foreign `Host` or `Origin`.
    #[error("{0}")]
    Forbidden(String),
    /// A mutating request whose body is not `application/json` (the type it had).
    #[error("the body must be `application/json`, got `{0}`")]
    UnsupportedMediaType(String),
    #[error("the request target exceeds the limit of {0} bytes")]
    UriTooLong(usize),
    #[error("more than {0} new records in the last hour; try again later")]
    HourFull(i64),
    /// An error answer made elsewhere (an extractor, the server), as problem+json.
    #[error("{1}")]
    Other(axum::http::StatusCode, String),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    MethodNotAllowed(String),
    /// The job has finished and cannot change.
    #[error("{0}")]
    Conflict(String),
    #[error("the request body exceeds the limit of {0} bytes")]
    PayloadTooLarge(usize),
    /// The document parsed but fields are wrong: one entry per field path.
    #[error("invalid document: {0}")]
    Invalid(ValidationErrors),
    #[error("the queue is full ({0} queued); try again later")]
    QueueFull(i64),
    /// A bounded resource (the previews computed at once) is in use; retry shortly.
    #[error("{0}")]
    Busy(String),
    #[error("the service is shutting down")]
    Unavailable,
    /// Anything else: logged, never shown.
    #[error("internal error")]
    Internal(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        ApiError::Internal(e.to_string())
    }
}

impl ApiError {
    fn status_and_kind(&self) -> (StatusCode, &'static str, &'static str) {
        use ApiError::*;
        match self {
            MalformedJson(_) => (StatusCode::BAD_REQUEST, "malformed-json", "Malformed JSON"),
            BadRequest(_) => (StatusCode::BAD_REQUEST, "bad-request", "Bad request"),
            Unauthorized => (StatusCode::UNAUTHORIZED, "unauthorized", "Unauthorized"),
            Forbidden(_) => (StatusCode::FORBIDDEN, "forbidden", "Forbidden"),
            UnsupportedMediaType(_) => (
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
            ),
            UriTooLong(_) => (StatusCode::URI_TOO_LONG, "uri-too-long", "URI too long"),
            HourFull(_) => (
                StatusCode::TOO_MANY_REQUESTS,
                "rate-limited",
                "Too many new records",
            ),
            Other(status, _) => (
                *status,
                "http",
                status.canonical_reason().unwrap_or("Error"),
            ),
            NotFound(_) => (StatusCode::NOT_FOUND, "not-found", "Not found"),
            MethodNotAllowed(_) => (
                StatusCode::METHOD_NOT_ALLOWED,
                "method-not-allowed",
                "Method not allowed",
            ),
            Conflict(_) => (StatusCode::CONFLICT, "conflict", "Conflict"),
            PayloadTooLarge(_) => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload-too-large",
                "Payload too large",
            ),
            Invalid(_) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                "validation",
                "Invalid document",
            ),
            QueueFull(_) => (StatusCode::TOO_MANY_REQUESTS, "queue-full", "Queue full"),
            Busy(_) => (StatusCode::TOO_MANY_REQUESTS, "busy", "Busy"),
            Unavailable => (
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
                "Service unavailable",
            ),
            Internal(_) => (
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "Internal server error",
            ),
        }
    }
}

/// An RFC 9457 problem document, with the field errors of a 422.
#[derive(Debug, serde::Serialize)]
struct Problem<'a> {
    #[serde(rename = "type")]
    kind: String,
    title: &'static str,
    status: u16,
    detail: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    errors: Option<&'a Vec<crate::case::FieldError>>,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, kind, title) = self.status_and_kind();
        if let ApiError::Internal(detail) = &self {
            tracing::error!(%detail, "internal error");
        }
        let body = Problem {
            kind: format!("/problems/{kind}"),
            title,
            status: status.as_u16(),
            detail: self.to_string(),
            errors: match &self {
                ApiError::Invalid(errors) => Some(&errors.0),
                _ => None,
            },
        };
        let text = serde_json::to_string(&body).unwrap_or_default();
        let mut response = (status, text).into_response();
        let headers = response.headers_mut();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        match self {
            ApiError::Unauthorized => {
                headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            ApiError::QueueFull(_) | ApiError::Unavailable => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
            }
            ApiError::HourFull(_) => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from_static("60"));
            }
            ApiError::Busy(_) => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
            }
            _ => {}
        }
        response
    }
}
