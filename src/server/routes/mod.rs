//! The v1 routes, one module each, merged here with the JSON 404 and 405.

mod act;
mod episodes;
mod health;
mod model;

use axum::Router;
use axum::http::{Method, Uri};

use super::error::ApiError;
use super::state::AppState;

/// Every route, with JSON answers for unknown paths and wrong methods.
pub(crate) fn router() -> Router<AppState> {
    Router::new()
        .merge(health::router())
        .merge(model::router())
        .merge(episodes::router())
        .merge(act::router())
        // After the merges: it applies to the routes registered so far.
        .method_not_allowed_fallback(method_not_allowed)
        .fallback(not_found)
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound {
        path: uri.path().to_string(),
    }
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}
