//! Same seed, same actions (also across restarts); budget clamping; modes.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, model, settings, spawn_app, spawn_app_with, states};

/// The decisions of one episode with `seed` over the walk's states.
async fn episode_decisions(app: &TestApp, seed: u64, budget: f64) -> Vec<Value> {
    let id = app.create_episode(budget, Some(seed)).await;
    let mut out = Vec::new();
    for s in states() {
        let mut a = app.act(&id, &s, None).await;
        assert_eq!(a.status, StatusCode::OK, "{}", a.body);
        a.body.as_object_mut().unwrap().remove("episode_id");
        out.push(a.body);
    }
    out
}

#[tokio::test]
async fn the_same_seed_gives_the_same_decisions() {
    let app = spawn_app().await;
    let a = episode_decisions(&app, 1234, 0.3).await;
    let b = episode_decisions(&app, 1234, 0.3).await;
    assert_eq!(a, b);
    app.stop().await;
}

#[tokio::test]
async fn the_same_seed_gives_the_same_decisions_after_a_restart() {
    let first = spawn_app().await;
    let before = episode_decisions(&first, 77, 0.2).await;
    first.stop().await;
    let second = spawn_app().await;
    let after = episode_decisions(&second, 77, 0.2).await;
    assert_eq!(before, after);
    second.stop().await;
}

#[tokio::test]
async fn seeds_change_the_draws() {
    // A state and budget where the policy mixes two actions: many seeds
    // must not all draw the same one.
    let app = spawn_app().await;
    let mut seen = std::collections::BTreeSet::new();
    let mut mixing = false;
    for seed in 0..40 {
        let a = app
            .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.15, "seed": seed }))
            .await;
        let p: Vec<f64> = serde_json::from_value(a.body["probabilities"].clone()).unwrap();
        mixing |= p.iter().filter(|x| **x > 0.05).count() > 1;
        seen.insert(a.body["action"].as_u64().unwrap());
    }
    assert!(!mixing || seen.len() > 1, "40 seeds, one action: {seen:?}");
    app.stop().await;
}

#[tokio::test]
async fn a_stateless_act_is_step_zero_of_an_episode_with_its_seed() {
    let app = spawn_app().await;
    let id = app.create_episode(0.25, Some(99)).await;
    let episode = app.act(&id, &[1.0, 0.5], None).await.body;
    let stateless = app
        .post("/v1/act", &json!({ "state": [1.0, 0.5], "budget": 0.25, "seed": 99 }))
        .await
        .body;
    for key in [
        "action",
        "probabilities",
        "next_budgets",
        "next_budget",
        "expected_reward",
        "expected_cost",
    ] {
        assert_eq!(episode[key], stateless[key], "{key}");
    }
    app.stop().await;
}

#[tokio::test]
async fn budgets_above_the_grid_are_clamped_and_say_so() {
    let app = spawn_app().await;
    let top = model().policy.budget_max();
    let over = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 100.0, "seed": 1 }))
        .await;
    assert_eq!(over.status, StatusCode::OK);
    assert_eq!(over.body["budget_clamped"], true);
    assert_eq!(over.body["budget_used"].as_f64(), Some(top));
    assert_eq!(over.body["budget"].as_f64(), Some(100.0));
    let within = app
        .post(
            "/v1/act",
            &json!({ "state": [0.0, 0.0], "budget": top / 2.0, "seed": 1 }),
        )
        .await;
    assert_eq!(within.body["budget_clamped"], false);
    // In an episode too, and the chain goes on from the clamped budget.
    let id = app.create_episode(100.0, Some(1)).await;
    let a = app.act(&id, &[0.0, 0.0], None).await.body;
    assert_eq!(
        (a["budget"].as_f64(), a["budget_clamped"].as_bool()),
        (Some(100.0), Some(true))
    );
    assert!(a["next_budget"].as_f64().unwrap() <= top);
    // A zero budget is always feasible here (dont_move costs nothing).
    let zero = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.0, "seed": 1 }))
        .await;
    assert_eq!(zero.status, StatusCode::OK);
    assert!(zero.body["infeasible"].is_boolean());
    app.stop().await;
}

#[tokio::test]
async fn the_mode_setting_chooses_how_decisions_are_made() {
    let app = spawn_app_with(bftq::server::Settings {
        mode: bftq::policy::Mode::Hull,
        ..settings()
    })
    .await;
    assert_eq!(app.get("/v1/model").await.body["mode"], "hull");
    let a = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.5 }))
        .await;
    assert_eq!(a.body["mode"], "hull");
    app.stop().await;
}
