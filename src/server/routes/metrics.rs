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

/// With Redis, the live count is every replica's; when Redis cannot be
/// reached the gauge keeps its last value and the failure is counted.
async fn metrics_get(State(app): State<AppState>) -> impl IntoResponse {
    let live = app.stored("live", app.store.live()).await.ok();
    let text = app.metrics.render(live);
    ([(header::CONTENT_TYPE, CONTENT_TYPE)], text)
}
