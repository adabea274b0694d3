//! The episode routes: create, act, read, end, and the budget chain.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{spawn_app, states};

#[tokio::test]
async fn create_returns_the_episode() {
    let app = spawn_app().await;
    let a = app.post("/v1/episodes", &json!({ "budget": 0.3, "seed": 42 })).await;
    assert_eq!(a.status, StatusCode::CREATED, "{}", a.body);
    let e = &a.body;
    let id = e["episode_id"].as_str().unwrap();
    assert_eq!(id.len(), 32);
    assert!(id.bytes().all(|b| b.is_ascii_hexdigit()));
    assert_eq!(
        (e["budget"].as_f64(), e["seed"].as_u64(), e["step"].as_u64()),
        (Some(0.3), Some(42), Some(0))
    );
    assert_eq!(a.headers["location"], format!("/v1/episodes/{id}").as_str());
    // Without a seed, one is drawn and returned.
    let drawn = app.post("/v1/episodes", &json!({ "budget": 0.3 })).await;
    assert_eq!(drawn.status, StatusCode::CREATED);
    assert!(drawn.body["seed"].is_u64(), "{}", drawn.body);
    assert_ne!(drawn.body["episode_id"], e["episode_id"]);
    app.stop().await;
}

#[tokio::test]
async fn acts_chain_the_budget_and_count_steps() {
    let app = spawn_app().await;
    let id = app.create_episode(0.4, Some(1)).await;
    let mut budget = 0.4;
    for (k, s) in states().iter().enumerate() {
        let a = app.act(&id, s, None).await;
        assert_eq!(a.status, StatusCode::OK, "{}", a.body);
        let d = &a.body;
        assert_eq!(d["episode_id"], id.as_str());
        assert_eq!(d["step"], k);
        assert_eq!(d["budget"].as_f64(), Some(budget), "step {k}: {d}");
        let action = d["action"].as_u64().unwrap() as usize;
        assert_eq!(d["next_budget"], d["next_budgets"][action]);
        budget = d["next_budget"].as_f64().unwrap();
    }
    let e = app.get(&format!("/v1/episodes/{id}")).await;
    assert_eq!(e.status, StatusCode::OK);
    assert_eq!(e.body["step"], states().len());
    assert_eq!(e.body["budget"].as_f64(), Some(budget));
    app.stop().await;
}

#[tokio::test]
async fn get_shows_the_episode() {
    let app = spawn_app().await;
    let id = app.create_episode(0.2, Some(9)).await;
    let a = app.get(&format!("/v1/episodes/{id}")).await;
    assert_eq!(a.status, StatusCode::OK);
    let e = &a.body;
    assert_eq!(e["episode_id"], id.as_str());
    assert_eq!(
        (e["budget"].as_f64(), e["step"].as_u64(), e["seed"].as_u64()),
        (Some(0.2), Some(0), Some(9))
    );
    assert_eq!(e["ended"], false);
    assert_eq!(e["model_version"], crate::helpers::model().fingerprint().unwrap());
    for key in ["created_at", "last_used_at"] {
        let t = e[key].as_str().unwrap();
        // RFC 3339, UTC, milliseconds: 2026-12-12T05:11:00.000Z
        assert!(t.len() == 24 && t.ends_with('Z') && &t[10..11] == "T", "{key}: {t}");
    }
    app.stop().await;
}

#[tokio::test]
async fn an_ended_episode_refuses_acts_and_a_second_end() {
    let app = spawn_app().await;
    let id = app.create_episode(0.2, None).await;
    let path = format!("/v1/episodes/{id}");
    let a = app.delete(&path).await;
    assert_eq!(a.status, StatusCode::NO_CONTENT);
    assert_eq!(app.get(&path).await.body["ended"], true);
    app.act(&id, &[0.0, 0.0], None)
        .await
        .assert_error(StatusCode::CONFLICT, "episode_ended");
    app.delete(&path)
        .await
        .assert_error(StatusCode::CONFLICT, "episode_ended");
    app.stop().await;
}

#[tokio::test]
async fn unknown_and_malformed_ids_are_404() {
    let app = spawn_app().await;
    let unknown = "0123456789abcdef0123456789abcdef";
    for id in [unknown, "not-an-id", "0123456789ABCDEF0123456789ABCDEF"] {
        let path = format!("/v1/episodes/{id}");
        app.get(&path)
            .await
            .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
        app.delete(&path)
            .await
            .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
        app.act(id, &[0.0, 0.0], None)
            .await
            .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
    }
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn parallel_acts_get_distinct_steps_and_a_consistent_chain() {
    let app = spawn_app().await;
    let id = app.create_episode(0.8, Some(5)).await;
    let mut tasks = tokio::task::JoinSet::new();
    for k in 0..40 {
        let (client, url) = (app.client.clone(), app.url(&format!("/v1/episodes/{id}/act")));
        let state = [0.5 + 0.05 * f64::from(k), 0.1 * f64::from(k)];
        tasks.spawn(async move {
            let response = client.post(url).json(&json!({ "state": state })).send().await.unwrap();
            assert_eq!(response.status(), StatusCode::OK);
            response.json::<Value>().await.unwrap()
        });
    }
    let mut acts = tasks.join_all().await;
    acts.sort_by_key(|a| a["step"].as_u64());
    let steps: Vec<u64> = acts.iter().map(|a| a["step"].as_u64().unwrap()).collect();
    assert_eq!(steps, (0..40).collect::<Vec<_>>());
    assert_eq!(acts[0]["budget"].as_f64(), Some(0.8));
    for w in acts.windows(2) {
        assert_eq!(w[1]["budget"], w[0]["next_budget"], "step {}", w[1]["step"]);
    }
    assert_eq!(app.get(&format!("/v1/episodes/{id}")).await.body["step"], 40);
    app.stop().await;
}

#[tokio::test]
async fn a_retried_step_returns_the_same_decision_and_does_not_advance() {
    let app = spawn_app().await;
    let id = app.create_episode(0.6, Some(11)).await;
    let first = app.act(&id, &[1.0, 1.0], Some(0)).await;
    assert_eq!(first.status, StatusCode::OK);
    let retry = app.act(&id, &[1.0, 1.0], Some(0)).await;
    assert_eq!(retry.status, StatusCode::OK);
    assert_eq!(retry.body, first.body);
    let e = app.get(&format!("/v1/episodes/{id}")).await.body;
    assert_eq!(e["step"], 1);
    assert_eq!(e["budget"], first.body["next_budget"]);
    // The next step goes on from there.
    let next = app.act(&id, &[2.0, 1.0], Some(1)).await;
    assert_eq!(next.status, StatusCode::OK);
    assert_eq!(next.body["budget"], first.body["next_budget"]);
    app.stop().await;
}

#[tokio::test]
async fn gaps_and_stale_steps_are_409() {
    let app = spawn_app().await;
    let id = app.create_episode(0.6, None).await;
    for k in 0..3 {
        assert_eq!(app.act(&id, &[1.0, 1.0], Some(k)).await.status, StatusCode::OK);
    }
    let gap = app.act(&id, &[1.0, 1.0], Some(5)).await;
    let details = gap.assert_error(StatusCode::CONFLICT, "step_conflict");
    assert_eq!(
        (details["expected"].as_u64(), details["found"].as_u64()),
        (Some(3), Some(5))
    );
    app.act(&id, &[1.0, 1.0], Some(0))
        .await
        .assert_error(StatusCode::CONFLICT, "step_conflict");
    // A retry of the last step with another state is not a retry.
    app.act(&id, &[3.0, 1.0], Some(2))
        .await
        .assert_error(StatusCode::CONFLICT, "step_conflict");
    assert_eq!(app.get(&format!("/v1/episodes/{id}")).await.body["step"], 3);
    app.stop().await;
}
