//! `GET /health`: the process is up and answering.

use axum::routing::get;
use axum::{Json, Router};
use serde_json::{Value, json};

use crate::server::state::AppState;

pub(super) fn router() -> Router<AppState> {
    Router::new().route("/health", get(health))
}

async fn health() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}
