//! JSON errors: every 4xx/5xx body is `{"error": "<what is wrong and what to do>", "field": <the
//! offending request field or null>}`.

use crate::serve::manager::RunError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

/// An error response.
#[derive(Debug)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// The message.
    pub error: String,
    /// The request field it concerns.
    pub field: Option<String>,
}

impl ApiError {
    /// An error with `status` and `msg`.
    pub fn new(status: StatusCode, msg: impl Into<String>) -> Self {
        Self {
            status,
            error: msg.into(),
            field: None,
        }
    }

    /// 400: the request could not be parsed.
    pub fn bad_request(msg: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, msg)
    }

    /// 422: a parsed request with a bad value in `field`.
    pub fn invalid(field: impl Into<String>, msg: impl Into<String>) -> Self {
        Self {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            error: msg.into(),
            field: Some(field.into()),
        }
    }

    /// 404.
    pub fn not_found(msg: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, msg)
    }

    /// 409.
    pub fn conflict(msg: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, msg)
    }

    /// 500; the cause is logged.
    pub fn internal(e: impl std::fmt::Display) -> Self {
        let msg = e.to_string();
        tracing::error!(error = %msg, "internal error");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, msg)
    }

    /// Sets the field.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = serde_json::json!({ "error": self.error, "field": self.field });
        (self.status, Json(body)).into_response()
    }
}

impl From<RunError> for ApiError {
    fn from(e: RunError) -> Self {
        match e {
            RunError::NotFound(m) => Self::not_found(m),
            RunError::Conflict(m) => Self::conflict(m),
            RunError::Unavailable(m) => Self::new(StatusCode::SERVICE_UNAVAILABLE, m),
            RunError::Invalid { field, message } => Self {
                status: StatusCode::UNPROCESSABLE_ENTITY,
                error: message,
                field,
            },
            RunError::Internal(e) => Self::internal(format!("{e:#}")),
        }
    }
}

impl From<schema::Error> for ApiError {
    fn from(e: schema::Error) -> Self {
        match e {
            schema::Error::NotFound(m) => Self::not_found(m),
            schema::Error::Missing { .. } => Self::not_found(e.to_string()),
            other => Self::internal(other),
        }
    }
}

/// Runs blocking file work off the async runtime's threads.
pub async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("worker task failed: {e}")))?
}
