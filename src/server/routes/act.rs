//! `POST /v1/act`: one decision, no episode.

use axum::extract::State;
use serde::Deserialize;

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

impl extract::WriteJson for ActResponse {
    fn write_json(&self, out: &mut Vec<u8>) {
        let mut o = crate::json::Object::new(out);
        o.f64("budget", self.budget);
        o.u64("seed", self.seed);
        self.decision.write_fields(&mut o);
        o.end();
    }
}

/// A stateless act draws from stream 0 of its seed: the first step of an
/// episode with that seed decides the same.
async fn act_stateless(
    State(app): State<AppState>,
    extract::Json(body): extract::Json<ActBody>,
) -> Result<extract::Written<ActResponse>, ApiError> {
    let seed = body.seed.map_or_else(|| app.store.fresh_seed(), |s| s.0);
    let budget = body.budget.get();
    let floor = body.floor.map(|f| app.policy.floor_index(f)).transpose()?;
    let mut rng = Rng::stream(seed, 0);
    let decision = app
        .policy
        .decide(&body.state, budget, floor, app.settings.mode, &mut rng)?;
    app.metrics.decided(&decision);
    Ok(extract::Written(ActResponse { budget, seed, decision }))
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
            let mut s = serializer.serialize_struct("ActResponse", 2 + Decision::FIELDS)?;
            s.serialize_field("budget", &self.budget)?;
            s.serialize_field("seed", &self.seed)?;
            self.decision.serialize_fields(&mut s)?;
            s.end()
        }
    }

    #[test]
    fn the_act_answer_is_written_as_serde_json_writes_it() {
        let model = crate::server::embedded_model().expect("the default model");
        for (state, budget, seed) in [([0.0, 0.0], 0.2, 0), ([3.5, 1.25], 0.0, 7), ([4.0, 4.0], 5.0, u64::MAX)] {
            let decision = model
                .policy
                .act(&state, budget, crate::policy::Mode::Hull, &mut Rng::stream(seed, 0))
                .expect("acts");
            let answer = ActResponse { budget, seed, decision };
            let mut out = Vec::new();
            answer.write_json(&mut out);
            assert_eq!(out, serde_json::to_vec(&answer).expect("serializes"));
        }
    }
}
