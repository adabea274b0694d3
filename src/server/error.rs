//! API errors: one enum, one JSON body.
//!
//! Every error answer is `{"error": {"code": "...", "message": "...",
//! "details": {...}}}` (docs/formats.md §4). `message` is for people; `code` is for
//! programs; `details` is always an object (`{}` when there is nothing more).
//!
//! | code | status | when | details |
//! |---|---|---|---|
//! | `malformed_json` | 400 | the body is not JSON: empty, truncated, a syntax error, trailing characters, unreadable | `{}` |
//! | `not_found` | 404 | no such route | `{"path"}` |
//! | `unknown_episode` | 404 | no episode with this id: never created, expired, forgotten, or not an id at all | `{"episode_id"}` |
//! | `method_not_allowed` | 405 | the route exists but not with this method (the `Allow` header lists its methods) | `{"method"}` |
//! | `timeout` | 408 | the request, reading its body included, took longer than `--request-timeout` | `{"timeout_seconds"}` |
//! | `episode_ended` | 409 | acting on or deleting an episode that was ended (`DELETE`) | `{"episode_id"}` |
//! | `step_conflict` | 409 | the act's `step` is neither the next step nor a retry of the last one (same state) | `{"expected", "found"}` |
//! | `step_not_acted` | 409 | feedback for a step the episode has not acted yet | `{"step", "next_step"}` |
//! | `feedback_conflict` | 409 | feedback for a step that has feedback with other values | `{"step"}` |
//! | `payload_too_large` | 413 | the body is over `--body-limit` bytes | `{}` |
//! | `invalid_value` | 422 | valid JSON, invalid values | `{"field", "path"}` |
//! | `model_mismatch` | 409 | the episode was started on a model this server has not loaded | `{"episode_model", "served_model", "loaded_models"}` (the active model, every model loaded) |
//! | `unauthorized` | 401 | an admin route without `Authorization: Bearer TOKEN`; with `WWW-Authenticate: Bearer` | `{}` |
//! | `forbidden` | 403 | an admin route with another token | `{}` |
//! | `unknown_model` | 404 | an admin route naming a model that is not loaded | `{"fingerprint"}` |
//! | `model_in_use` | 409 | deleting the active model, the canary, or a model with live episodes | `{"fingerprint", "live_episodes"}` |
//! | `invalid_model` | 422 | an uploaded model file that does not load (the loader's message) | `{}` |
//! | `too_many_episodes` | 503 | `--max-episodes` live episodes already | `{"max_episodes"}` |
//! | `store_unavailable` | 503 | the episode store (Redis) cannot be reached; with `Retry-After` | `{"retry_after_seconds"}` |
//! | `overloaded` | 503 | `--concurrency` requests already in flight | `{}` |
//! | `internal` | 500 | a bug; what happened goes to the log, not to the client | `{}` |
//!
//! # 400 or 422
//!
//! A body that does not parse as JSON is 400. A body that parses but does not
//! fit is 422 with `details.field`, the top-level field at fault (`"state"`,
//! `"budget"`, `"seed"`, `"step"`), and `details.path`, where in it (`"state[1]"`):
//! a missing required field, an unknown field (a typo such as `"setp"` would
//! otherwise silently disable what it meant to ask for), a wrong type (`"state":
//! "x"`), a number out of range (a negative budget or seed, or a literal such as
//! `1e999`, which overflows f64: JSON has no other way to write a non-finite
//! number), a state of the wrong length. A body that is JSON but not an object
//! is 422 with `field: null`.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

use super::domain::EpisodeId;
use super::store::StoreError;
use crate::policy::PolicyError;

/// Every way a request can fail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ApiError {
    #[error("malformed JSON body: {0}")]
    MalformedJson(String),
    #[error("no route for {path}")]
    NotFound { path: String },
    #[error("unknown episode {0:?} (never created, expired, or not an episode id)")]
    UnknownEpisode(String),
    #[error("method {0} is not allowed on this route")]
    MethodNotAllowed(String),
    #[error("the request took longer than {0} s")]
    Timeout(f64),
    #[error("episode {0} has already ended")]
    EpisodeEnded(EpisodeId),
    #[error("{message}")]
    StepConflict { expected: u64, found: u64, message: String },
    #[error("step {step} has not been acted yet: the next step to act is {next}")]
    NotActed { step: u64, next: u64 },
    #[error("step {0} already has feedback with other values")]
    FeedbackConflict(u64),
    #[error("the request body is too large")]
    PayloadTooLarge,
    #[error("invalid {}: {message}", path.as_deref().unwrap_or("request body"))]
    InvalidValue {
        field: Option<String>,
        path: Option<String>,
        message: String,
    },
    #[error("too many live episodes (at most {0}): end some (DELETE) or retry later")]
    TooManyEpisodes(usize),
    #[error("the server is at its limit of concurrent requests: retry later")]
    Overloaded,
    #[error("episode runs on model {episode}, which this server has not loaded (it has {})", loaded.join(", "))]
    ModelMismatch {
        episode: String,
        served: String,
        loaded: Vec<String>,
    },
    #[error("the admin API needs the header Authorization: Bearer TOKEN")]
    Unauthorized,
    #[error("wrong admin token")]
    Forbidden,
    #[error("no model {0} is loaded")]
    UnknownModel(String),
    #[error("{message}")]
    ModelInUse {
        fingerprint: String,
        live_episodes: usize,
        message: String,
    },
    #[error("the model file was refused: {0}")]
    InvalidModel(String),
    /// The episode store cannot be reached; why is logged.
    #[error("the episode store is unavailable: retry later")]
    StoreUnavailable(String),
    /// What went wrong is logged, never sent.
    #[error("internal server error")]
    Internal(String),
}

impl ApiError {
    /// A 422 naming a top-level field (and where in it, if deeper).
    pub fn invalid(field: &str, path: Option<&str>, message: impl Into<String>) -> Self {
        ApiError::InvalidValue {
            field: Some(field.to_string()),
            path: Some(path.unwrap_or(field).to_string()),
            message: message.into(),
        }
    }

    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) => StatusCode::BAD_REQUEST,
            ApiError::NotFound { .. } | ApiError::UnknownEpisode(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::EpisodeEnded(_)
            | ApiError::StepConflict { .. }
            | ApiError::NotActed { .. }
            | ApiError::FeedbackConflict(_)
            | ApiError::ModelMismatch { .. }
            | ApiError::ModelInUse { .. } => StatusCode::CONFLICT,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden => StatusCode::FORBIDDEN,
            ApiError::UnknownModel(_) => StatusCode::NOT_FOUND,
            ApiError::InvalidModel(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::InvalidValue { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::TooManyEpisodes(_) | ApiError::Overloaded | ApiError::StoreUnavailable(_) => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The stable `code` string.
    pub fn code(&self) -> &'static str {
        match self {
            ApiError::MalformedJson(_) => "malformed_json",
            ApiError::NotFound { .. } => "not_found",
            ApiError::UnknownEpisode(_) => "unknown_episode",
            ApiError::MethodNotAllowed(_) => "method_not_allowed",
            ApiError::Timeout(_) => "timeout",
            ApiError::EpisodeEnded(_) => "episode_ended",
            ApiError::StepConflict { .. } => "step_conflict",
            ApiError::NotActed { .. } => "step_not_acted",
            ApiError::FeedbackConflict(_) => "feedback_conflict",
            ApiError::PayloadTooLarge => "payload_too_large",
            ApiError::InvalidValue { .. } => "invalid_value",
            ApiError::TooManyEpisodes(_) => "too_many_episodes",
            ApiError::Overloaded => "overloaded",
            ApiError::ModelMismatch { .. } => "model_mismatch",
            ApiError::Unauthorized => "unauthorized",
            ApiError::Forbidden => "forbidden",
            ApiError::UnknownModel(_) => "unknown_model",
            ApiError::ModelInUse { .. } => "model_in_use",
            ApiError::InvalidModel(_) => "invalid_model",
            ApiError::StoreUnavailable(_) => "store_unavailable",
            ApiError::Internal(_) => "internal",
        }
    }

    fn details(&self) -> Value {
        match self {
            ApiError::NotFound { path } => json!({ "path": path }),
            ApiError::UnknownEpisode(id) => json!({ "episode_id": id }),
            ApiError::MethodNotAllowed(method) => json!({ "method": method }),
            ApiError::Timeout(seconds) => json!({ "timeout_seconds": seconds }),
            ApiError::EpisodeEnded(id) => json!({ "episode_id": id }),
            ApiError::StepConflict { expected, found, .. } => json!({ "expected": expected, "found": found }),
            ApiError::NotActed { step, next } => json!({ "step": step, "next_step": next }),
            ApiError::FeedbackConflict(step) => json!({ "step": step }),
            ApiError::InvalidValue { field, path, .. } => json!({ "field": field, "path": path }),
            ApiError::TooManyEpisodes(max) => json!({ "max_episodes": max }),
            ApiError::ModelMismatch {
                episode,
                served,
                loaded,
            } => {
                json!({ "episode_model": episode, "served_model": served, "loaded_models": loaded })
            }
            ApiError::StoreUnavailable(_) => json!({ "retry_after_seconds": RETRY_AFTER_SECONDS }),
            ApiError::UnknownModel(fingerprint) => json!({ "fingerprint": fingerprint }),
            ApiError::ModelInUse {
                fingerprint,
                live_episodes,
                ..
            } => json!({ "fingerprint": fingerprint, "live_episodes": live_episodes }),
            _ => json!({}),
        }
    }
}

/// What a 503 `store_unavailable` asks a client to wait (`Retry-After`).
pub(crate) const RETRY_AFTER_SECONDS: u64 = 1;

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        match &self {
            ApiError::Internal(detail) => tracing::error!(%detail, "internal error"),
            ApiError::StoreUnavailable(detail) => tracing::warn!(%detail, "episode store unavailable"),
            _ => {}
        }
        let body = json!({
            "error": { "code": self.code(), "message": self.to_string(), "details": self.details() }
        });
        let mut response = (self.status(), Json(body)).into_response();
        if matches!(self, ApiError::StoreUnavailable(_)) {
            response
                .headers_mut()
                .insert(axum::http::header::RETRY_AFTER, RETRY_AFTER_SECONDS.into());
        }
        if matches!(self, ApiError::Unauthorized) {
            response.headers_mut().insert(
                axum::http::header::WWW_AUTHENTICATE,
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}

impl From<PolicyError> for ApiError {
    fn from(e: PolicyError) -> Self {
        match &e {
            PolicyError::StateLength { .. } => ApiError::invalid("state", None, e.to_string()),
            PolicyError::StateNotFinite { index, .. } => {
                ApiError::invalid("state", Some(&format!("state[{index}]")), e.to_string())
            }
            PolicyError::Budget(_) => ApiError::invalid("budget", None, e.to_string()),
            PolicyError::UnknownFloor { .. } | PolicyError::NotAFloor { .. } => {
                ApiError::invalid("floor", None, e.to_string())
            }
        }
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::UnknownEpisode(id) => ApiError::UnknownEpisode(id.to_string()),
            StoreError::EpisodeEnded(id) => ApiError::EpisodeEnded(id),
            StoreError::StepConflict {
                expected,
                found,
                message,
            } => ApiError::StepConflict {
                expected,
                found,
                message,
            },
            StoreError::NotActed { step, next } => ApiError::NotActed { step, next },
            StoreError::FeedbackConflict { step } => ApiError::FeedbackConflict(step),
            StoreError::TooManyEpisodes(max) => ApiError::TooManyEpisodes(max),
            StoreError::ModelMismatch {
                episode,
                served,
                loaded,
            } => ApiError::ModelMismatch {
                episode,
                served,
                loaded,
            },
            StoreError::Unavailable(why) => ApiError::StoreUnavailable(why),
            StoreError::Corrupt(why) => ApiError::Internal(why),
            StoreError::Policy(e) => e.into(),
        }
    }
}

/// What the tower middleware (load shedding) fails with, as an
/// [`ApiError`].
pub(crate) fn from_middleware(err: tower::BoxError) -> ApiError {
    if err.is::<tower::load_shed::error::Overloaded>() {
        ApiError::Overloaded
    } else {
        ApiError::Internal(format!("middleware: {err}"))
    }
}

/// A panic in a handler, as a 500 (the payload goes to the log).
pub(crate) fn from_panic(payload: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let what = payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())
        .unwrap_or("a non-string payload");
    ApiError::Internal(format!("handler panicked: {what}")).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn middleware_errors_map_to_their_codes() {
        let shed: tower::BoxError = Box::new(tower::load_shed::error::Overloaded::new());
        assert_eq!(from_middleware(shed), ApiError::Overloaded);
        let other: tower::BoxError = "boom".into();
        assert_eq!(from_middleware(other).code(), "internal");
    }

    #[test]
    fn internal_details_stay_out_of_the_message() {
        let e = ApiError::Internal("secret path /x".into());
        assert_eq!(e.to_string(), "internal server error");
        assert_eq!(e.details(), json!({}));
    }
}
