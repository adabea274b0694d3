//! `POST /v1/act`: one decision, no episode.

use axum::extract::State;
use axum::routing::post;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

use crate::policy::Decision;
use crate::rng::Rng;
use crate::server::domain::Budget;
use crate::server::error::ApiError;
use crate::server::extract;
use crate::server::state::AppState;

pub(super) fn router() -> Router<AppState> {
    Router::new().route("/v1/act", post(act_stateless))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActBody {
    state: Vec<f64>,
    budget: Budget,
    /// Without one, a fresh seed is drawn (and returned).
    seed: Option<u64>,
}

/// The decision, with the budget and seed it was made with, so that it can
/// be replayed.
#[derive(Debug, Serialize)]
struct ActResponse {
    budget: f64,
    seed: u64,
    #[serde(flatten)]
    decision: Decision,
}

/// A stateless act draws from stream 0 of its seed: the first step of an
/// episode with that seed decides the same.
async fn act_stateless(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<Json<ActResponse>, ApiError> {
    let seed = body.seed.unwrap_or_else(|| app.store.fresh_seed());
    let budget = body.budget.get();
    let mut rng = Rng::stream(seed, 0);
    let decision = app.policy.act(&body.state, budget, app.settings.mode, &mut rng)?;
    Ok(Json(ActResponse { budget, seed, decision }))
}
