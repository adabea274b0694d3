//! `GET /v1/model`: what is served.

use axum::body::Bytes;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;

use super::Route;
use crate::server::state::AppState;

pub(super) fn routes() -> Vec<Route> {
    vec![Route::get("/v1/model", model_get)]
}

/// The active model, and every model loaded: rendered once per change of
/// the models.
async fn model_get(State(app): State<AppState>) -> impl IntoResponse {
    let body: Bytes = app.catalog().model_json().clone();
    ([(header::CONTENT_TYPE, "application/json")], body)
}
