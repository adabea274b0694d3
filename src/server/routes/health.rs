//! `GET /health`: the process is up and answering.

use axum::Json;
use serde_json::{Value, json};

use super::Route;

pub(super) fn routes() -> Vec<Route> {
    vec![Route::get("/health", health)]
}

async fn health() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}
