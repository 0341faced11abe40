//! RFC 9457 `application/problem+json` errors with a stable `type` URI per kind.
//!
//! Every error the API can answer is a [`Problem`]; the same object (serialized) is stored
//! in a failed job's `error`. Mesh and parameter errors are always 4xx with the reason.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

/// Base of every problem `type` URI. Stable: clients may match on the full URI or on `code`.
pub const TYPE_BASE: &str = "https://meshmend.dev/problems/";

/// The kinds of problem the service reports. `code()` is the last segment of the `type` URI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// 400: the request is malformed (bad multipart, missing `mesh` part, bad query).
    BadRequest,
    /// 422: `params` is not valid JSON, has unknown fields or out-of-range values.
    InvalidParams,
    /// 415: the upload is not a mesh in a format meshmend reads.
    UnsupportedFormat,
    /// 422: the upload is a mesh file but cannot be read or fails validation.
    InvalidMesh,
    /// 422: the mesh has more vertices (or faces) than the configured limit.
    MeshTooLarge,
    /// 413: the upload is larger than the configured limit.
    UploadTooLarge,
    /// 503: too many queued jobs; retry later (`Retry-After`).
    QueueFull,
    /// 503: the server is shutting down.
    ShuttingDown,
    /// 503: a dependency (job store, blob storage) does not answer.
    NotReady,
    /// 404: no such job (or no such route), or a job of another API key.
    NotFound,
    /// 401: no API key, or not a configured one (`WWW-Authenticate: Bearer`).
    Unauthorized,
    /// 429: the API key already has its limit of queued or running jobs (`Retry-After`).
    TooManyJobs,
    /// 422: an `Idempotency-Key` reused with a different request (params or mesh).
    IdempotencyKeyReused,
    /// 405: the route exists but not with this method.
    MethodNotAllowed,
    /// 409: the job has no result (yet): it is queued, running, failed or canceled.
    NoResult,
    /// 410: the result expired or was deleted.
    ResultGone,
    /// 422 (job error only): the fill itself failed for this mesh.
    FillFailed,
    /// Job error only: the job was retried `max_attempts` times without finishing.
    AttemptsExhausted,
    /// 500: an unexpected server-side failure (storage, database). Should never happen.
    Internal,
}

impl Kind {
    pub fn code(self) -> &'static str {
        match self {
            Kind::BadRequest => "bad-request",
            Kind::InvalidParams => "invalid-params",
            Kind::UnsupportedFormat => "unsupported-format",
            Kind::InvalidMesh => "invalid-mesh",
            Kind::MeshTooLarge => "mesh-too-large",
            Kind::UploadTooLarge => "upload-too-large",
            Kind::QueueFull => "queue-full",
            Kind::ShuttingDown => "shutting-down",
            Kind::NotReady => "not-ready",
            Kind::NotFound => "not-found",
            Kind::Unauthorized => "unauthorized",
            Kind::TooManyJobs => "too-many-jobs",
            Kind::IdempotencyKeyReused => "idempotency-key-reused",
            Kind::MethodNotAllowed => "method-not-allowed",
            Kind::NoResult => "no-result",
            Kind::ResultGone => "result-gone",
            Kind::FillFailed => "fill-failed",
            Kind::AttemptsExhausted => "attempts-exhausted",
            Kind::Internal => "internal",
        }
    }

    pub fn status(self) -> StatusCode {
        match self {
            Kind::BadRequest => StatusCode::BAD_REQUEST,
            Kind::Unauthorized => StatusCode::UNAUTHORIZED,
            Kind::TooManyJobs => StatusCode::TOO_MANY_REQUESTS,
            Kind::InvalidParams | Kind::InvalidMesh | Kind::MeshTooLarge | Kind::FillFailed | Kind::IdempotencyKeyReused => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            Kind::UnsupportedFormat => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Kind::UploadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            Kind::QueueFull | Kind::ShuttingDown | Kind::NotReady => StatusCode::SERVICE_UNAVAILABLE,
            Kind::NotFound => StatusCode::NOT_FOUND,
            Kind::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            Kind::NoResult => StatusCode::CONFLICT,
            Kind::ResultGone => StatusCode::GONE,
            Kind::AttemptsExhausted | Kind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Kind::BadRequest => "Malformed request",
            Kind::InvalidParams => "Invalid fill parameters",
            Kind::UnsupportedFormat => "Not a supported mesh file",
            Kind::InvalidMesh => "Invalid mesh",
            Kind::MeshTooLarge => "Mesh too large",
            Kind::UploadTooLarge => "Upload too large",
            Kind::QueueFull => "Queue full",
            Kind::ShuttingDown => "Shutting down",
            Kind::NotReady => "Not ready",
            Kind::NotFound => "Not found",
            Kind::Unauthorized => "Unauthorized",
            Kind::TooManyJobs => "Too many jobs",
            Kind::IdempotencyKeyReused => "Idempotency key reused",
            Kind::MethodNotAllowed => "Method not allowed",
            Kind::NoResult => "No result available",
            Kind::ResultGone => "Result gone",
            Kind::FillFailed => "Fill failed",
            Kind::AttemptsExhausted => "Attempts exhausted",
            Kind::Internal => "Internal error",
        }
    }
}

/// An RFC 9457 problem object. `code` repeats the last segment of `type` for convenience.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Problem {
    #[serde(rename = "type")]
    pub type_uri: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    pub code: String,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub instance: Option<String>,
    /// Parameter that was rejected (`invalid-params` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub field: Option<String>,
    /// Seconds to wait before retrying (`queue-full`, `shutting-down`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub retry_after: Option<u64>,
}

impl Problem {
    pub fn new(kind: Kind, detail: impl Into<String>) -> Problem {
        Problem {
            type_uri: format!("{TYPE_BASE}{}", kind.code()),
            title: kind.title().to_string(),
            status: kind.status().as_u16(),
            detail: detail.into(),
            code: kind.code().to_string(),
            instance: None,
            field: None,
            retry_after: None,
        }
    }

    pub fn with_field(mut self, field: impl Into<String>) -> Problem {
        self.field = Some(field.into());
        self
    }

    pub fn with_retry_after(mut self, seconds: u64) -> Problem {
        self.retry_after = Some(seconds);
        self
    }

    pub fn with_instance(mut self, instance: impl Into<String>) -> Problem {
        self.instance = Some(instance.into());
        self
    }

    pub fn internal(detail: impl std::fmt::Display) -> Problem {
        Problem::new(Kind::Internal, detail.to_string())
    }

    pub fn not_found(what: impl std::fmt::Display) -> Problem {
        Problem::new(Kind::NotFound, what.to_string())
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|_| "{}".into())
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        if status.is_server_error() && status != StatusCode::SERVICE_UNAVAILABLE {
            tracing::error!(detail = %self.detail, code = %self.code, "request failed");
        }
        let retry = self.retry_after;
        let unauthorized = self.code == Kind::Unauthorized.code();
        let mut resp = (status, self.to_json()).into_response();
        let h = resp.headers_mut();
        if unauthorized {
            h.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"meshmend\""));
        }
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/problem+json"));
        if let Some(v) = retry.and_then(|s| HeaderValue::from_str(&s.to_string()).ok()) {
            h.insert(header::RETRY_AFTER, v);
        }
        resp
    }
}

impl From<super::store::StoreError> for Problem {
    fn from(e: super::store::StoreError) -> Self {
        Problem::internal(format!("job store: {e}"))
    }
}

impl From<super::blobs::BlobError> for Problem {
    fn from(e: super::blobs::BlobError) -> Self {
        Problem::internal(format!("blob storage: {e}"))
    }
}
