//! `POST /v1/act`: one decision, no episode.

use axum::extract::State;
use serde::ser::{SerializeStruct, Serializer};
use serde::{Deserialize, Serialize};

use super::Route;
use crate::policy::Decision;
use crate::rng::Rng;
use crate::server::domain::{Budget, Whole};
use crate::server::error::ApiError;
use crate::server::extract;
use crate::server::state::AppState;

pub(super) fn routes() -> Vec<Route> {
    vec![Route::post("/v1/act", act_stateless)]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActBody {
    state: Vec<f64>,
    budget: Budget,
    /// Without one, a fresh seed is drawn (and returned).
    seed: Option<Whole>,
    /// The price floor to follow, one of the model's (`floor` of an earlier
    /// answer); without one, the decision is an episode's first step.
    floor: Option<f64>,
}

/// The decision, with the budget and seed it was made with, so that it can
/// be replayed.
#[derive(Debug)]
struct ActResponse {
    budget: f64,
    seed: u64,
    decision: Decision,
}

impl Serialize for ActResponse {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut s = serializer.serialize_struct("ActResponse", 2 + Decision::FIELDS)?;
        s.serialize_field("budget", &self.budget)?;
        s.serialize_field("seed", &self.seed)?;
        self.decision.serialize_fields(&mut s)?;
        s.end()
    }
}

/// A stateless act draws from stream 0 of its seed: the first step of an
/// episode with that seed decides the same.
async fn act_stateless(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<extract::Json<ActResponse>, ApiError> {
    let seed = body.seed.map_or_else(|| app.store.fresh_seed(), |s| s.0);
    let budget = body.budget.get();
    let floor = body.floor.map(|f| app.policy.floor_index(f)).transpose()?;
    let mut rng = Rng::stream(seed, 0);
    let decision = app
        .policy
        .decide(&body.state, budget, floor, app.settings.mode, &mut rng)?;
    app.metrics.decided(&decision);
    Ok(extract::Json(ActResponse { budget, seed, decision }))
}
