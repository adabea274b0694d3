//! A model with price floors over HTTP: the episode's first step picks the
//! floor and every later step follows it; a stateless caller passes it back.

use std::sync::OnceLock;

use bftq::env::{Env, World, generate};
use bftq::model::Model;
use bftq::params::TrainParams;
use bftq::policy::{Mode, Stepper, VariantId};
use bftq::rng::Rng;
use bftq::server::Settings;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{spawn_app, spawn_app_with_model};
use crate::openapi::spec;

/// BFTQ with floors 1 and 3 on a small batch of the paper's world.
fn floored_model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        let world = World::paper_5x5();
        let batch = generate(&world, 5000, 8);
        let params = TrainParams {
            iterations: 8,
            floors: vec![1.0, 3.0],
            action_names: Some(world.action_names()),
            ..TrainParams::default()
        };
        Model::train(&batch, params, &mut ()).unwrap()
    })
}

/// A decision's fields as the server writes them, from the library's.
fn fields(d: &bftq::policy::Decision) -> Value {
    serde_json::to_value(d).unwrap()
}

#[tokio::test]
async fn an_episode_keeps_the_floor_its_first_step_picked() {
    let model = floored_model();
    let app = spawn_app_with_model(model.clone(), Settings::default()).await;
    let info = app.get("/v1/model").await;
    assert_eq!(info.body["price_floors"], json!([0.0, 1.0, 3.0]), "{}", info.body);

    let policy = &model.policy;
    let mut picked = std::collections::BTreeSet::new();
    for (seed, budget) in [(1u64, 0.05), (2, 0.1), (3, 0.2), (4, 0.6)] {
        let id = app.create_episode(budget, Some(seed)).await;
        let mut state = vec![0.0, 0.0];
        // The library's episode: the first step picks the variant, the
        // later ones follow it.
        let mut stepper = Stepper::new(budget, seed);
        let first = stepper.decide(policy, &state, Mode::Fitted).unwrap();
        let first_floor = first.floor.unwrap();
        picked.insert(first_floor.variant);
        for (step, next_state) in [[0.0, 0.0], [0.3, 0.1], [0.5, 0.6]].into_iter().enumerate() {
            let answer = app.act(&id, &state, None).await;
            assert_eq!(answer.status, StatusCode::OK, "{}", answer.body);
            let want = stepper.decide(policy, &state, Mode::Fitted).unwrap();
            assert_eq!(want.floor, Some(first_floor));
            // The stepper's rule, spelled out: step k draws from stream k of
            // the seed, the first step picks the variant, later ones follow it.
            let variant = (step > 0).then_some(first_floor.variant);
            let by_hand = policy
                .decide(
                    &state,
                    stepper.budget(),
                    variant,
                    Mode::Fitted,
                    &mut Rng::stream(seed, step as u64),
                )
                .unwrap();
            assert_eq!(by_hand, want);
            for (key, value) in fields(&want).as_object().unwrap() {
                assert_eq!(
                    &answer.body[key], value,
                    "β {budget}, step {step}, {key}: {}",
                    answer.body
                );
            }
            assert_eq!(answer.body["floor"].as_f64(), Some(first_floor.price));
            // The first step solves every variant's hull.
            let mode = if step == 0 { "hull" } else { "fitted" };
            assert_eq!(answer.body["mode"], mode, "{}", answer.body);
            stepper.advance(&want);
            state = next_state.to_vec();
        }
    }
    // The budgets above do not all pick the same floor.
    assert!(picked.len() > 1, "one floor for every budget: {picked:?}");
    app.stop().await;
}

#[tokio::test]
async fn a_stateless_act_follows_the_floor_it_is_given() {
    let model = floored_model();
    let app = spawn_app_with_model(model.clone(), Settings::default()).await;
    let policy = &model.policy;
    let state = [0.4, 0.2];
    for (i, floor) in policy.floors().into_iter().enumerate() {
        let answer = app
            .post(
                "/v1/act",
                &json!({ "state": state, "budget": 0.1, "seed": 9, "floor": floor }),
            )
            .await;
        assert_eq!(answer.status, StatusCode::OK, "{}", answer.body);
        let want = policy
            .decide(
                &state,
                0.1,
                Some(VariantId::new(i)),
                Mode::Fitted,
                &mut Rng::stream(9, 0),
            )
            .unwrap();
        assert_eq!(answer.body["probabilities"], fields(&want)["probabilities"]);
        assert_eq!(answer.body["floor"].as_f64(), Some(floor));
    }
    // Without a floor (or with null): an episode's first step.
    for body in [
        json!({ "state": state, "budget": 0.1, "seed": 9 }),
        json!({ "state": state, "budget": 0.1, "seed": 9, "floor": null }),
    ] {
        let answer = app.post("/v1/act", &body).await;
        let want = policy
            .decide(&state, 0.1, None, Mode::Fitted, &mut Rng::stream(9, 0))
            .unwrap();
        assert_eq!(
            answer.body["floor"].as_f64(),
            want.floor.map(|f| f.price),
            "{}",
            answer.body
        );
        assert_eq!(answer.body["mode"], "hull");
    }
    for bad in [json!(2.0), json!(-1.0), json!("1")] {
        let answer = app
            .post("/v1/act", &json!({ "state": state, "budget": 0.1, "floor": bad }))
            .await;
        answer.assert_invalid("floor");
    }
    app.stop().await;
}

#[tokio::test]
async fn a_model_without_floors_answers_without_one() {
    let app = spawn_app().await;
    let info = app.get("/v1/model").await;
    assert!(info.body.get("price_floors").is_none(), "{}", info.body);
    let plain = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.2, "seed": 3 }))
        .await;
    assert!(plain.body.get("floor").is_none(), "{}", plain.body);
    // Floor 0 is its plain policy: the same decision.
    let zero = app
        .post(
            "/v1/act",
            &json!({ "state": [0.0, 0.0], "budget": 0.2, "seed": 3, "floor": 0 }),
        )
        .await;
    assert_eq!(zero.body, plain.body);
    app.post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.2, "floor": 1 }))
        .await
        .assert_invalid("floor");
    app.stop().await;
}

#[tokio::test]
async fn a_floored_models_answers_match_the_spec() {
    let app = spawn_app_with_model(floored_model().clone(), Settings::default()).await;
    let s = spec();
    s.check("GET", "/v1/model", &app.get("/v1/model").await);
    let id = app.create_episode(0.1, Some(4)).await;
    let path = format!("/v1/episodes/{id}");
    s.check("GET", "/v1/episodes/{id}", &app.get(&path).await);
    let first = app.act(&id, &[0.0, 0.0], Some(0)).await;
    s.check("POST", "/v1/episodes/{id}/act", &first);
    // A retry answers the same decision, floor included.
    assert_eq!(app.act(&id, &[0.0, 0.0], Some(0)).await.body, first.body);
    let second = app.act(&id, &[0.2, 0.1], Some(1)).await;
    s.check("POST", "/v1/episodes/{id}/act", &second);
    assert_eq!(second.body["floor"], first.body["floor"]);
    // A retry after the first step follows the floor the first one picked.
    assert_eq!(app.act(&id, &[0.2, 0.1], Some(1)).await.body, second.body);
    let episode = app.get(&path).await;
    s.check("GET", "/v1/episodes/{id}", &episode);
    assert_eq!(episode.body["floor"], first.body["floor"], "{}", episode.body);
    for body in [
        json!({ "state": [0.0, 0.0], "budget": 0.3, "seed": 1 }),
        json!({ "state": [0.0, 0.0], "budget": 0.3, "floor": 3 }),
        json!({ "state": [0.0, 0.0], "budget": 0.3, "floor": 7 }),
    ] {
        s.check("POST", "/v1/act", &app.post("/v1/act", &body).await);
    }
    app.stop().await;
}
