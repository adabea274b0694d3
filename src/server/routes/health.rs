//! `GET /health`: the process is up and answering (liveness); `GET
//! /ready`: it can serve, its episode store included (readiness).

use axum::Json;
use axum::extract::State;
use serde_json::{Value, json};

use super::Route;
use crate::server::error::ApiError;
use crate::server::state::AppState;

pub(super) fn routes() -> Vec<Route> {
    vec![Route::get("/health", health), Route::get("/ready", ready)]
}

async fn health() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}

/// 200 when the store answers, else 503 `store_unavailable`.
async fn ready(State(app): State<AppState>) -> Result<Json<Value>, ApiError> {
    app.stored("ready", app.store.ready()).await?;
    Ok(Json(json!({ "status": "ready", "store": app.store.kind() })))
}
