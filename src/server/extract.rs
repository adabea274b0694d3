//! Extractors that fail with an [`ApiError`] instead of axum's plain-text
//! rejections: a JSON body and an episode id in the path.
//!
//! How a body error becomes 400 or 422 is documented in [`super::error`].

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Path, Request};
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::error::Category;
use serde_path_to_error::Segment;

use super::domain::EpisodeId;
use super::error::ApiError;

/// A JSON request body of type `T`, or a JSON answer.
///
/// Any content type is read as JSON: a `curl -d` without `-H` still works.
#[derive(Debug, Clone)]
pub struct Json<T>(pub T);

/// Room for a decision (about 550 bytes) with margin: an act's answer is
/// written without regrowing the buffer (axum's `Json` starts at 128 bytes).
const ANSWER_CAPACITY: usize = 1024;

impl<T: Serialize> IntoResponse for Json<T> {
    fn into_response(self) -> Response {
        let mut body = Vec::with_capacity(ANSWER_CAPACITY);
        match serde_json::to_writer(&mut body, &self.0) {
            Ok(()) => json_answer(body),
            Err(e) => ApiError::Internal(format!("cannot write the answer: {e}")).into_response(),
        }
    }
}

/// A 200 with a JSON body.
fn json_answer(body: Vec<u8>) -> Response {
    (
        [(header::CONTENT_TYPE, HeaderValue::from_static("application/json"))],
        body,
    )
        .into_response()
}

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for Json<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        let bytes = Bytes::from_request(req, state).await.map_err(body_error)?;
        parse(&bytes).map(Json)
    }
}

fn body_error(rejection: BytesRejection) -> ApiError {
    if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::PayloadTooLarge
    } else {
        ApiError::MalformedJson(format!("cannot read the body: {}", rejection.body_text()))
    }
}

/// Parses a whole body as one JSON value of type `T`.
///
/// Syntax first, over the whole body, then the values: so a body that is not
/// JSON is 400 even if its start already misses a field.
pub(crate) fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    // A good body is read once; only a bad one pays for finding out how it
    // is bad (the checks below would accept it with the same value).
    if let Ok(value) = serde_json::from_slice(bytes) {
        return Ok(value);
    }
    if let Err(e) = syntax_check(bytes) {
        // Out of range is a value error, reported with its path below.
        if !is_out_of_range(&e) {
            return Err(ApiError::MalformedJson(e.to_string()));
        }
    }
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(classify)?;
    de.end().map_err(|e| ApiError::MalformedJson(e.to_string()))?;
    Ok(value)
}

fn syntax_check(bytes: &[u8]) -> Result<(), serde_json::Error> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    serde::de::IgnoredAny::deserialize(&mut de)?;
    de.end()
}

fn is_out_of_range(e: &serde_json::Error) -> bool {
    e.is_syntax() && e.to_string().starts_with("number out of range")
}

fn classify(err: serde_path_to_error::Error<serde_json::Error>) -> ApiError {
    let path = err.path().to_string();
    let top = err.path().iter().find_map(|s| match s {
        Segment::Map { key } => Some(key.clone()),
        _ => None,
    });
    let inner = err.into_inner();
    let message = inner.to_string();
    match inner.classify() {
        Category::Data => {
            // Missing and unknown fields are reported at the object, not in
            // the field: serde names them in the message.
            let field = top.or_else(|| named_field(&message));
            let path = if path == "." { field.clone() } else { Some(path) };
            ApiError::InvalidValue { field, path, message }
        }
        // JSON cannot write infinity: `1e999` is the way to try, and it is a
        // value problem in a well-formed body, not a syntax error.
        Category::Syntax if is_out_of_range(&inner) => match top {
            Some(field) => ApiError::invalid(&field, Some(&path), message),
            None => ApiError::InvalidValue {
                field: None,
                path: None,
                message,
            },
        },
        _ => ApiError::MalformedJson(message),
    }
}

/// The field named in serde's "missing field `x`" and "unknown field `x`".
fn named_field(message: &str) -> Option<String> {
    let rest = message
        .strip_prefix("missing field `")
        .or_else(|| message.strip_prefix("unknown field `"))?;
    rest.split('`').next().map(str::to_string)
}

/// An episode id from the `{id}` path segment: anything that is not an id
/// names no episode, so it is a 404 like an unknown one.
impl<S: Send + Sync> FromRequestParts<S> for EpisodeId {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let Path(raw) = Path::<String>::from_request_parts(parts, state)
            .await
            .map_err(|_| ApiError::UnknownEpisode("<not UTF-8>".into()))?;
        raw.parse().map_err(|_| ApiError::UnknownEpisode(shorten(&raw)))
    }
}

/// At most 64 characters of a client's string, for an error message.
fn shorten(s: &str) -> String {
    match s.char_indices().nth(64) {
        Some((cut, _)) => format!("{}...", &s[..cut]),
        None => s.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    use super::*;
    use crate::server::domain::Budget;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code, reason = "only parsed")]
    struct Body {
        state: Vec<f64>,
        budget: Budget,
        seed: Option<u64>,
    }

    fn fails(json: &str) -> ApiError {
        match parse::<Body>(json.as_bytes()) {
            Ok(b) => panic!("{json} parsed: {b:?}"),
            Err(e) => e,
        }
    }

    fn field_of(e: &ApiError) -> Option<&str> {
        match e {
            ApiError::InvalidValue { field, .. } => field.as_deref(),
            _ => None,
        }
    }

    #[test]
    fn syntax_errors_are_malformed() {
        for json in ["", "{", "{\"state\": [1, 2}", "{} x", "{\"budget\": 1} x", "nul"] {
            assert_eq!(fails(json).code(), "malformed_json", "{json:?}");
        }
    }

    #[test]
    fn value_errors_name_the_field() {
        let cases = [
            (r#"{"budget": 1}"#, "state"),
            (r#"{"state": [1, 2]}"#, "budget"),
            (r#"{"state": "x", "budget": 1}"#, "state"),
            (r#"{"state": [1, "a"], "budget": 1}"#, "state"),
            (r#"{"state": [1, 2], "budget": -1}"#, "budget"),
            (r#"{"state": [1, 2], "budget": "inf"}"#, "budget"),
            (r#"{"state": [1, 2], "budget": 1e999}"#, "budget"),
            (r#"{"state": [1e999, 2], "budget": 1}"#, "state"),
            (r#"{"state": [1, 2], "budget": 1, "seed": -3}"#, "seed"),
            (r#"{"state": [1, 2], "budget": 1, "sed": 3}"#, "sed"),
        ];
        for (json, field) in cases {
            let e = fails(json);
            assert_eq!(e.code(), "invalid_value", "{json}: {e}");
            assert_eq!(field_of(&e), Some(field), "{json}: {e:?}");
        }
    }

    #[test]
    fn json_that_is_not_an_object_is_invalid_without_a_field() {
        let e = fails("[1, 2]");
        assert_eq!(e.code(), "invalid_value");
        assert_eq!(field_of(&e), None);
    }

    #[test]
    fn long_ids_are_shortened_in_messages() {
        assert_eq!(shorten("abc"), "abc");
        assert_eq!(shorten(&"x".repeat(100)).len(), 67);
    }
}
