//! `POST /v1/act`: one decision, no episode.

use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::Route;
use crate::policy::Stepper;
use std::time::SystemTime;

use crate::server::answer::DecisionAnswer;
use crate::server::decision_log::{DecisionEntry, Entry};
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
    /// The fingerprint of a loaded model; without one, the active model.
    model: Option<String>,
}

/// A stateless act decides as the first step of an episode with its seed
/// (its draw from stream 0 of the seed), following `floor` if given.
async fn act_stateless(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<Response, ApiError> {
    let catalog = app.catalog();
    let served = match &body.model {
        None => catalog.active(),
        Some(fp) => catalog.get(fp).ok_or_else(|| {
            ApiError::invalid(
                "model",
                None,
                format!("model {fp} is not loaded (loaded: {})", catalog.fingerprints()),
            )
        })?,
    };
    let policy = served.policy();
    let seed = body.seed.map_or_else(|| app.store.fresh_seed(), |s| s.0);
    let budget = body.budget.get();
    let variant = body.floor.map(|f| policy.floor_index(f)).transpose()?;
    let decision = Stepper::new(budget, seed).following(variant).decide_exploring(
        policy,
        &body.state,
        app.settings.mode,
        app.settings.explore,
    )?;
    served.decided(&decision);
    let answer = DecisionAnswer::stateless(budget, seed, &decision, served.fingerprint());
    let answer = extract::Json(answer).into_response();
    app.log(|| {
        Entry::Decision(DecisionEntry {
            time: SystemTime::now(),
            episode_id: None,
            step: 0,
            model_version: served.fingerprint().clone(),
            state: body.state,
            budget,
            seed,
            decision,
        })
    });
    Ok(answer)
}
