//! `/v1/episodes`: start, act on, read and end episodes.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::Route;
use crate::policy::Stepper;
use crate::server::answer::{DecisionAnswer, EpisodeAnswer};
use crate::server::decision_log::{DecisionEntry, Entry, FeedbackEntry};
use crate::server::domain::{Budget, EpisodeId, Whole};
use crate::server::error::ApiError;
use crate::server::extract;
use crate::server::state::AppState;
use crate::server::store::{Feedback, StoreError};
use std::time::SystemTime;

pub(super) fn routes() -> Vec<Route> {
    vec![
        Route::post("/v1/episodes", episodes_create),
        Route::post("/v1/episodes/{id}/act", episodes_act),
        Route::get("/v1/episodes/{id}", episodes_get),
        Route::delete("/v1/episodes/{id}", episodes_delete),
        Route::post("/v1/episodes/{id}/feedback", episodes_feedback),
    ]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CreateBody {
    budget: Budget,
    /// Without one, a fresh seed is drawn (and returned).
    seed: Option<Whole>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActBody {
    state: Vec<f64>,
    /// The step this act is for: makes retries safe.
    step: Option<Whole>,
}

/// 201 with the episode (as `GET` shows it) and its `Location`. The
/// episode runs on the active model, or on the canary for its share of
/// new episodes, to its end.
async fn episodes_create(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<CreateBody>,
) -> Result<impl IntoResponse, ApiError> {
    let seed = body.seed.map(|s| s.0);
    let episode = loop {
        let catalog = app.catalog();
        let draw = (app.store.fresh_seed() >> 11) as f64 / (1u64 << 53) as f64;
        let served = catalog.for_new_episode(draw);
        let episode = app
            .stored("start", app.store.start(body.budget, seed, served.key()))
            .await?;
        // A switch and a drop of the model between the choice and the start
        // would leave the episode on a model gone: it starts again on the
        // catalog now (the fence pairs with `Shared::drop_if_unused`'s).
        std::sync::atomic::fence(std::sync::atomic::Ordering::SeqCst);
        if app.catalog().keeps(served) {
            break episode;
        }
        app.stored("end", app.store.end(episode.episode_id)).await?;
    };
    let location = format!("/v1/episodes/{}", episode.episode_id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        extract::Json(EpisodeAnswer::new(&episode)).into_response(),
    ))
}

/// The episode's [`Stepper`](crate::policy::Stepper) decides: the draw of
/// step `k` comes from stream `k` of the episode's seed, so the same seed
/// and states give the same actions, in any process.
async fn episodes_act(
    State(app): State<AppState>,
    id: EpisodeId,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<Response, ApiError> {
    let catalog = app.catalog();
    // A bad state is refused before it can touch the episode, when every
    // model takes the same states.
    if catalog.state_dim().is_some() {
        catalog.active().policy().check(&body.state, 0.0)?;
    }
    let (mode, explore) = (app.settings.mode, app.settings.explore);
    // The episode's own model decides, whichever is active now.
    let decide = |model: &str, stepper: &Stepper| {
        let served = catalog.get(model).ok_or_else(|| StoreError::ModelMismatch {
            episode: model.to_string(),
            served: catalog.active().fingerprint().to_string(),
            loaded: catalog.models().iter().map(|m| m.fingerprint().to_string()).collect(),
        })?;
        Ok(stepper.decide_exploring(served.policy(), &body.state, mode, explore)?)
    };
    let acted = app
        .stored("act", app.store.act(id, &body.state, body.step.map(|s| s.0), decide))
        .await?;
    let answer = extract::Json(DecisionAnswer::episode(id, &acted)).into_response();
    // A retried step is the same decision again, not a new one.
    if !acted.retry {
        if let Some(served) = catalog.get(&acted.model_version) {
            served.decided(&acted.decision);
        }
        app.log(|| {
            Entry::Decision(DecisionEntry {
                time: SystemTime::now(),
                episode_id: Some(id),
                step: acted.step,
                model_version: acted.model_version,
                state: body.state,
                budget: acted.budget,
                seed: acted.seed,
                decision: acted.decision,
            })
        });
    }
    Ok(answer)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FeedbackBody {
    /// The step played, one already acted.
    step: Whole,
    reward: f64,
    cost: f64,
    /// The state the step led to.
    next_state: Option<Vec<f64>>,
    /// The episode ended with this step.
    #[serde(default)]
    done: bool,
}

/// 204: what the controller observed after playing a step. The same
/// feedback again is a 204 that changes nothing; `done` ends the episode.
async fn episodes_feedback(
    State(app): State<AppState>,
    id: EpisodeId,
    extract::Json(body): extract::Json<FeedbackBody>,
) -> Result<StatusCode, ApiError> {
    if body.cost < 0.0 {
        return Err(ApiError::invalid(
            "cost",
            None,
            format!("a cost is at least 0, not {}", body.cost),
        ));
    }
    let catalog = app.catalog();
    if let (Some(next), Some(dim)) = (&body.next_state, catalog.state_dim())
        && next.len() != dim
    {
        return Err(ApiError::invalid(
            "next_state",
            None,
            format!("expected {dim} numbers (the model's state), got {}", next.len()),
        ));
    }
    let feedback = Feedback {
        step: body.step.0,
        reward: body.reward,
        cost: body.cost,
        next_state: body.next_state,
        done: body.done,
    };
    let fed = app.stored("feedback", app.store.feedback(id, &feedback)).await?;
    if fed.repeat {
        return Ok(StatusCode::NO_CONTENT);
    }
    if let (Some(outcome), Some(served)) = (&fed.ended, catalog.get(&fed.model_version)) {
        served.completed(outcome);
    }
    app.log(|| {
        Entry::Feedback(FeedbackEntry {
            time: SystemTime::now(),
            episode_id: id,
            step: feedback.step,
            model_version: fed.model_version,
            reward: feedback.reward,
            cost: feedback.cost,
            next_state: feedback.next_state,
            done: feedback.done,
        })
    });
    Ok(StatusCode::NO_CONTENT)
}

async fn episodes_get(State(app): State<AppState>, id: EpisodeId) -> Result<Response, ApiError> {
    let episode = app.stored("get", app.store.get(id)).await?;
    Ok(extract::Json(EpisodeAnswer::new(&episode)).into_response())
}

async fn episodes_delete(State(app): State<AppState>, id: EpisodeId) -> Result<StatusCode, ApiError> {
    app.stored("end", app.store.end(id)).await?;
    Ok(StatusCode::NO_CONTENT)
}
