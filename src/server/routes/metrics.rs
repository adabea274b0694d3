//! `GET /metrics`: the server's metrics in the Prometheus text format.

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;

use super::Route;
use crate::server::metrics::CONTENT_TYPE;
use crate::server::state::AppState;

pub(super) fn routes() -> Vec<Route> {
    vec![Route::get("/metrics", metrics_get)]
}

async fn metrics_get(State(app): State<AppState>) -> impl IntoResponse {
    let text = app.metrics.render(app.store.live());
    ([(header::CONTENT_TYPE, CONTENT_TYPE)], text)
}
