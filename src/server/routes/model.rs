//! `GET /v1/model`: what is served.

use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;

use crate::server::state::AppState;

pub(super) fn router() -> Router<AppState> {
    Router::new().route("/v1/model", get(model_get))
}

/// The description is rendered once at start: it never changes.
async fn model_get(State(app): State<AppState>) -> impl IntoResponse {
    let body: Bytes = app.model_json.clone();
    ([(header::CONTENT_TYPE, "application/json")], body)
}
