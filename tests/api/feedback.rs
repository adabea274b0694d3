//! `POST /v1/episodes/{id}/feedback` (docs/formats.md §4.1, §8): what a
//! controller reports of the steps it played, over a real server.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, spawn_app};

async fn feedback(app: &TestApp, id: &str, body: &Value) -> crate::helpers::Answer {
    app.post(&format!("/v1/episodes/{id}/feedback"), body).await
}

/// A metric's value in `/metrics` (a line `NAME VALUE`, labels included in
/// `name`), or 0 when absent.
async fn metric(app: &TestApp, name: &str) -> f64 {
    let text = app.metrics_text().await;
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or(0.0)
}

#[tokio::test]
async fn feedback_is_taken_once_per_acted_step_and_repeats_change_nothing() {
    let app = spawn_app().await;
    let id = app.create_episode(0.2, Some(5)).await;
    // Nothing acted yet: step 0 cannot have feedback.
    let early = feedback(&app, &id, &json!({"step": 0, "reward": 0.0, "cost": 0.0})).await;
    let details = early.assert_error(StatusCode::CONFLICT, "step_not_acted");
    assert_eq!(details["step"], 0);
    assert_eq!(details["next_step"], 0);

    assert_eq!(app.act(&id, &[0.0, 0.0], Some(0)).await.status, StatusCode::OK);
    let step0 = json!({"step": 0, "reward": 0.5, "cost": 0.0, "next_state": [0.4, 0.1]});
    let first = feedback(&app, &id, &step0).await;
    assert_eq!(first.status, StatusCode::NO_CONTENT, "{}", first.body);
    assert_eq!(first.body, Value::Null);
    // The same again: 204, nothing changes.
    assert_eq!(feedback(&app, &id, &step0).await.status, StatusCode::NO_CONTENT);
    // Other values for the same step: a conflict, whichever value differs.
    for other in [
        json!({"step": 0, "reward": 0.6, "cost": 0.0, "next_state": [0.4, 0.1]}),
        json!({"step": 0, "reward": 0.5, "cost": 0.1, "next_state": [0.4, 0.1]}),
        json!({"step": 0, "reward": 0.5, "cost": 0.0}),
        json!({"step": 0, "reward": 0.5, "cost": 0.0, "next_state": [0.4, 0.1], "done": true}),
    ] {
        let conflict = feedback(&app, &id, &other).await;
        assert_eq!(
            conflict.assert_error(StatusCode::CONFLICT, "feedback_conflict")["step"],
            0
        );
    }
    // Step 1 is not acted yet.
    let ahead = feedback(&app, &id, &json!({"step": 1, "reward": 0.0, "cost": 0.0})).await;
    assert_eq!(
        ahead.assert_error(StatusCode::CONFLICT, "step_not_acted")["next_step"],
        1
    );
    // The episode goes on as before.
    let episode = app.get(&format!("/v1/episodes/{id}")).await;
    assert_eq!(episode.body["step"], 1);
    assert_eq!(episode.body["ended"], false);
    app.stop().await;
}

#[tokio::test]
async fn done_ends_the_episode_and_counts_its_cost_against_its_budget() {
    let app = spawn_app().await;
    let model = app.get("/v1/model").await.body["fingerprint"]
        .as_str()
        .unwrap()
        .to_string();
    let completed = format!("bftq_episodes_completed_total{{model=\"{model}\"}}");
    let over = format!("bftq_episodes_over_budget_total{{model=\"{model}\"}}");
    let count = format!("bftq_episode_overspend_count{{model=\"{model}\"}}");
    let sum = format!("bftq_episode_overspend_sum{{model=\"{model}\"}}");
    let at_most_zero = format!("bftq_episode_overspend_bucket{{model=\"{model}\",le=\"0\"}}");

    // Within its budget: 0.25 + 0.0 of 0.3.
    let within = app.create_episode(0.3, Some(1)).await;
    app.act(&within, &[0.0, 0.0], Some(0)).await;
    app.act(&within, &[0.5, 0.0], Some(1)).await;
    let steps = [
        json!({"step": 0, "reward": 0.0, "cost": 0.25, "next_state": [0.5, 0.0]}),
        json!({"step": 1, "reward": 1.0, "cost": 0.0, "done": true}),
    ];
    for s in &steps {
        assert_eq!(feedback(&app, &within, s).await.status, StatusCode::NO_CONTENT);
    }
    let ended = app.get(&format!("/v1/episodes/{within}")).await;
    assert_eq!(ended.body["ended"], true, "{}", ended.body);
    app.act(&within, &[1.0, 0.0], Some(2))
        .await
        .assert_error(StatusCode::CONFLICT, "episode_ended");
    // The same done again is still a 204; a new one is refused.
    assert_eq!(feedback(&app, &within, &steps[1]).await.status, StatusCode::NO_CONTENT);
    feedback(
        &app,
        &within,
        &json!({"step": 1, "reward": 2.0, "cost": 0.0, "done": true}),
    )
    .await
    .assert_error(StatusCode::CONFLICT, "feedback_conflict");

    // Over its budget: 1.0 of 0.1.
    let over_budget = app.create_episode(0.1, Some(2)).await;
    app.act(&over_budget, &[0.0, 0.0], Some(0)).await;
    let done = json!({"step": 0, "reward": 0.0, "cost": 1.0, "done": true});
    assert_eq!(feedback(&app, &over_budget, &done).await.status, StatusCode::NO_CONTENT);

    assert_eq!(metric(&app, &completed).await, 2.0);
    assert_eq!(metric(&app, &over).await, 1.0);
    assert_eq!(metric(&app, &count).await, 2.0);
    assert_eq!(metric(&app, &at_most_zero).await, 1.0);
    // (0.25 - 0.3) + (1.0 - 0.1)
    assert!((metric(&app, &sum).await - 0.85).abs() < 1e-9);
    assert_eq!(metric(&app, "bftq_live_episodes").await, 0.0);
    app.stop().await;
}

#[tokio::test]
async fn bad_feedback_is_a_422_naming_its_field_and_changes_nothing() {
    let app = spawn_app().await;
    let id = app.create_episode(0.2, Some(3)).await;
    app.act(&id, &[0.0, 0.0], Some(0)).await;
    for (body, field) in [
        (json!({"step": 0, "reward": 0.0, "cost": -0.1}), "cost"),
        (
            json!({"step": 0, "reward": 0.0, "cost": 0.0, "next_state": [1.0]}),
            "next_state",
        ),
        (
            json!({"step": 0, "reward": 0.0, "cost": 0.0, "next_state": [1.0, "x"]}),
            "next_state",
        ),
        (json!({"step": -1, "reward": 0.0, "cost": 0.0}), "step"),
        (json!({"step": 0, "cost": 0.0}), "reward"),
        (json!({"step": 0, "reward": 0.0}), "cost"),
        (json!({"reward": 0.0, "cost": 0.0}), "step"),
        (json!({"step": 0, "reward": 0.0, "cost": 0.0, "dnoe": true}), "dnoe"),
        (json!({"step": 0, "reward": "1", "cost": 0.0}), "reward"),
    ] {
        feedback(&app, &id, &body).await.assert_invalid(field);
    }
    app.post_raw(
        &format!("/v1/episodes/{id}/feedback"),
        r#"{"step": 0, "reward": 1e999, "cost": 0}"#,
    )
    .await
    .assert_invalid("reward");
    app.post_raw(&format!("/v1/episodes/{id}/feedback"), "{")
        .await
        .assert_error(StatusCode::BAD_REQUEST, "malformed_json");
    // None of it was taken: good feedback for step 0 still is.
    let good = json!({"step": 0, "reward": 0.0, "cost": 0.0});
    assert_eq!(feedback(&app, &id, &good).await.status, StatusCode::NO_CONTENT);
    feedback(&app, "0123456789abcdef0123456789abcdef", &good)
        .await
        .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
    app.stop().await;
}
