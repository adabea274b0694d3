//! `/v1/episodes`: start, act on, read and end episodes.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde::Deserialize;

use super::Route;
use crate::rng::Rng;
use crate::server::domain::{Budget, EpisodeId, Whole};
use crate::server::error::ApiError;
use crate::server::extract;
use crate::server::state::AppState;
use crate::server::store::{Acted, EpisodeView};

pub(super) fn routes() -> Vec<Route> {
    vec![
        Route::post("/v1/episodes", episodes_create),
        Route::post("/v1/episodes/{id}/act", episodes_act),
        Route::get("/v1/episodes/{id}", episodes_get),
        Route::delete("/v1/episodes/{id}", episodes_delete),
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

#[derive(Debug)]
struct ActResponse {
    episode_id: EpisodeId,
    acted: Acted,
}

impl extract::WriteJson for ActResponse {
    fn write_json(&self, out: &mut Vec<u8>) {
        let mut o = crate::json::Object::new(out);
        o.hex128("episode_id", self.episode_id.bits());
        self.acted.write_fields(&mut o);
        o.end();
    }
}

/// 201 with the episode (as `GET` shows it) and its `Location`.
async fn episodes_create(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<CreateBody>,
) -> Result<impl IntoResponse, ApiError> {
    let episode = app.store.start(body.budget, body.seed.map(|s| s.0))?;
    let location = format!("/v1/episodes/{}", episode.episode_id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        extract::Json(episode),
    ))
}

/// The draw of step `k` comes from stream `k` of the episode's seed, so the
/// same seed and states give the same actions, in any process.
async fn episodes_act(
    State(app): State<AppState>,
    id: EpisodeId,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<extract::Written<ActResponse>, ApiError> {
    let policy = &app.policy;
    // A bad state is refused before it can touch the episode.
    policy.check(&body.state, 0.0)?;
    let acted = app.store.act(id, &body.state, body.step.map(|s| s.0), |input| {
        let mut rng = Rng::stream(input.seed, input.step);
        let decision = policy.decide(&body.state, input.budget, input.floor, app.settings.mode, &mut rng)?;
        // A retried step is the same decision again, not a new one.
        if !input.retry {
            app.metrics.decided(&decision);
        }
        Ok(decision)
    })?;
    Ok(extract::Written(ActResponse { episode_id: id, acted }))
}

async fn episodes_get(State(app): State<AppState>, id: EpisodeId) -> Result<extract::Json<EpisodeView>, ApiError> {
    Ok(extract::Json(app.store.get(id)?))
}

async fn episodes_delete(State(app): State<AppState>, id: EpisodeId) -> Result<StatusCode, ApiError> {
    app.store.end(id)?;
    Ok(StatusCode::NO_CONTENT)
}

#[cfg(test)]
mod tests {
    use serde::ser::{Serialize, SerializeStruct, Serializer};

    use super::*;
    use crate::server::extract::WriteJson;

    /// The reference the written answer is checked against: what serde
    /// writes from the answer's fields, in the order the spec lists them.
    impl Serialize for ActResponse {
        fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
            let mut s = serializer.serialize_struct("ActResponse", 1 + Acted::FIELDS)?;
            s.serialize_field("episode_id", &self.episode_id)?;
            self.acted.serialize_fields(&mut s)?;
            s.end()
        }
    }

    #[test]
    fn the_act_answer_is_written_as_serde_json_writes_it() {
        let model = crate::server::embedded_model().expect("the default model");
        let mut rng = Rng::new(2);
        for (state, budget, step) in [([0.0, 0.0], 0.2, 0), ([3.5, 1.25], 0.0, 7), ([4.0, 4.0], 5.0, u64::MAX)] {
            let decision = model
                .policy
                .act(&state, budget, crate::policy::Mode::Fitted, &mut rng)
                .expect("acts");
            let answer = ActResponse {
                episode_id: EpisodeId::from_bits(u128::MAX / 3 * (step as u128 % 3)),
                acted: Acted { budget, step, decision },
            };
            let mut out = Vec::new();
            answer.write_json(&mut out);
            assert_eq!(out, serde_json::to_vec(&answer).expect("serializes"));
        }
    }
}
