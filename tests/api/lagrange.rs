//! A Lagrangian model over HTTP: the episode's first step draws the price
//! every later step follows, the budget passes on unchanged, a zero budget
//! plays free actions only, and the answers match the spec.

use std::sync::OnceLock;

use bftq::env::{Env, World, generate};
use bftq::model::Model;
use bftq::params::{Algorithm, TrainParams};
use bftq::policy::{Mode, Stepper};
use bftq::server::Settings;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::spawn_app_with_model;
use crate::openapi::spec;

/// A Lagrangian model at five prices on a small batch of the paper's world.
fn lagrange_model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        let world = World::paper_5x5();
        let batch = generate(&world, 5000, 8);
        let params = TrainParams {
            algo: Algorithm::Lagrange,
            lambdas: vec![0.0, 1.0, 3.0, 10.0, 100.0],
            cross_fit: true,
            iterations: 8,
            action_names: Some(world.action_names()),
            ..TrainParams::default()
        };
        Model::train(&batch, params, &mut ()).unwrap()
    })
}

#[tokio::test]
async fn an_episode_follows_the_price_its_first_step_drew() {
    let model = lagrange_model();
    let app = spawn_app_with_model(model.clone(), Settings::default()).await;
    let info = app.get("/v1/model").await;
    assert_eq!(info.body["algorithm"], "lagrange", "{}", info.body);
    assert_eq!(
        info.body["lambdas"],
        json!([0.0, 1.0, 3.0, 10.0, 100.0]),
        "{}",
        info.body
    );
    assert!(info.body.get("price_floors").is_none(), "{}", info.body);
    let policy = &model.policy;
    let mut drawn = std::collections::BTreeSet::new();
    for seed in 0..12u64 {
        let budget = 0.1;
        let id = app.create_episode(budget, Some(seed)).await;
        let mut stepper = Stepper::new(budget, seed);
        let mut price = None;
        for (step, state) in [[0.0, 0.0], [0.3, 0.1], [0.5, 0.6]].into_iter().enumerate() {
            let answer = app.act(&id, &state, None).await;
            assert_eq!(answer.status, StatusCode::OK, "{}", answer.body);
            let want = stepper.decide(policy, &state, Mode::Fitted).unwrap();
            for (key, value) in serde_json::to_value(&want).unwrap().as_object().unwrap() {
                assert_eq!(
                    &answer.body[key], value,
                    "seed {seed}, step {step}, {key}: {}",
                    answer.body
                );
            }
            assert_eq!(answer.body["mode"], "lagrange");
            assert_eq!(answer.body["next_budget"].as_f64(), Some(budget), "{}", answer.body);
            let floor = answer.body["floor"].as_f64().expect("a price");
            assert_eq!(*price.get_or_insert(floor), floor, "the episode changed price");
            if step > 0 {
                // Past the first step: the price's greedy action alone.
                let p: Vec<f64> = serde_json::from_value(answer.body["probabilities"].clone()).unwrap();
                assert_eq!(p.iter().filter(|&&x| x == 1.0).count(), 1, "{p:?}");
            }
            stepper.advance(&want);
        }
        drawn.extend(price.map(f64::to_bits));
        let episode = app.get(&format!("/v1/episodes/{id}")).await;
        assert_eq!(episode.body["floor"].as_f64(), price, "{}", episode.body);
    }
    // The first step mixes two prices: twelve episodes draw both.
    assert_eq!(drawn.len(), 2, "{drawn:?}");
    app.stop().await;
}

#[tokio::test]
async fn a_zero_budget_plays_only_actions_that_never_cost() {
    let model = lagrange_model();
    let free = model.policy.free_actions().to_vec();
    assert!(free.iter().any(|&f| f) && free.iter().any(|&f| !f), "{free:?}");
    let app = spawn_app_with_model(model.clone(), Settings::default()).await;
    for state in [[0.0, 0.0], [0.5, 0.5], [0.9, 0.2]] {
        let answer = app
            .post("/v1/act", &json!({ "state": state, "budget": 0.0, "seed": 1 }))
            .await;
        let p: Vec<f64> = serde_json::from_value(answer.body["probabilities"].clone()).unwrap();
        for (a, &x) in p.iter().enumerate() {
            assert!(x == 0.0 || free[a], "action {a} costs somewhere: {}", answer.body);
        }
        assert_eq!(answer.body["next_budget"], 0.0);
    }
    app.stop().await;
}

#[tokio::test]
async fn a_lagrangian_models_answers_match_the_spec() {
    let app = spawn_app_with_model(lagrange_model().clone(), Settings::default()).await;
    let s = spec();
    s.check("GET", "/v1/model", &app.get("/v1/model").await);
    let id = app.create_episode(0.2, Some(4)).await;
    let first = app.act(&id, &[0.0, 0.0], Some(0)).await;
    s.check("POST", "/v1/episodes/{id}/act", &first);
    let second = app.act(&id, &[0.2, 0.1], Some(1)).await;
    s.check("POST", "/v1/episodes/{id}/act", &second);
    s.check(
        "GET",
        "/v1/episodes/{id}",
        &app.get(&format!("/v1/episodes/{id}")).await,
    );
    let floor: Value = first.body["floor"].clone();
    for body in [
        json!({ "state": [0.0, 0.0], "budget": 0.3, "seed": 1 }),
        json!({ "state": [0.0, 0.0], "budget": 0.3, "floor": floor }),
        json!({ "state": [0.0, 0.0], "budget": 0.0 }),
    ] {
        let answer = app.post("/v1/act", &body).await;
        assert_eq!(answer.status, StatusCode::OK, "{}", answer.body);
        s.check("POST", "/v1/act", &answer);
    }
    app.post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.3, "floor": 2 }))
        .await
        .assert_invalid("floor");
    app.stop().await;
}
