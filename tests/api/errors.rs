//! Bodies that are not JSON (400), too large (413) or invalid (422).

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{settings, spawn_app, spawn_app_with};

#[tokio::test]
async fn malformed_json_is_400() {
    let app = spawn_app().await;
    let id = app.create_episode(0.5, None).await;
    let act = format!("/v1/episodes/{id}/act");
    for path in ["/v1/episodes", "/v1/act", act.as_str()] {
        for body in ["", "{", "{\"budget\": }", "not json", "{\"budget\": 1} trailing"] {
            let a = app.post_raw(path, body).await;
            a.assert_error(StatusCode::BAD_REQUEST, "malformed_json");
        }
    }
    // Without a JSON content type the body is still read as JSON.
    let plain = app
        .send(app.client.post(app.url("/v1/episodes")).body("{\"budget\": 0.1}"))
        .await;
    assert_eq!(plain.status, StatusCode::CREATED, "{}", plain.body);
    app.stop().await;
}

#[tokio::test]
async fn a_body_over_the_limit_is_413() {
    let app = spawn_app_with(bftq::server::Settings {
        body_limit: 1024,
        ..settings()
    })
    .await;
    let state: Vec<f64> = (0..400).map(f64::from).collect();
    let body = json!({ "state": state, "budget": 0.5 });
    assert!(body.to_string().len() > 1024);
    app.post("/v1/act", &body)
        .await
        .assert_error(StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
    // Under the limit the same route answers.
    let small = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.5 }))
        .await;
    assert_eq!(small.status, StatusCode::OK);
    app.stop().await;
}

#[tokio::test]
async fn invalid_budgets_are_422_naming_the_budget() {
    let app = spawn_app().await;
    for budget in ["-0.1", "1e999", "-1e999", "\"inf\"", "\"NaN\"", "null", "[1]"] {
        let create = app.post_raw("/v1/episodes", &format!("{{\"budget\": {budget}}}")).await;
        create.assert_invalid("budget");
        let act = app
            .post_raw("/v1/act", &format!("{{\"state\": [0, 0], \"budget\": {budget}}}"))
            .await;
        act.assert_invalid("budget");
    }
    app.post("/v1/episodes", &json!({})).await.assert_invalid("budget");
    app.stop().await;
}

#[tokio::test]
async fn invalid_states_are_422_naming_the_state() {
    let app = spawn_app().await;
    let id = app.create_episode(0.5, None).await;
    let act = format!("/v1/episodes/{id}/act");
    for state in ["[]", "[1]", "[1, 2, 3]", "[1e999, 0]", "\"1,2\"", "[1, \"2\"]", "{}"] {
        app.post_raw(&act, &format!("{{\"state\": {state}}}"))
            .await
            .assert_invalid("state");
        let stateless = app
            .post_raw("/v1/act", &format!("{{\"state\": {state}, \"budget\": 0.5}}"))
            .await;
        stateless.assert_invalid("state");
    }
    app.post(&act, &json!({})).await.assert_invalid("state");
    // None of this touched the episode.
    assert_eq!(app.get(&format!("/v1/episodes/{id}")).await.body["step"], 0);
    app.stop().await;
}

#[tokio::test]
async fn other_invalid_fields_are_named() {
    let app = spawn_app().await;
    let create = |body: serde_json::Value| {
        let app = &app;
        async move { app.post("/v1/episodes", &body).await }
    };
    create(json!({ "budget": 0.5, "seed": -1 }))
        .await
        .assert_invalid("seed");
    create(json!({ "budget": 0.5, "seed": 1.5 }))
        .await
        .assert_invalid("seed");
    create(json!({ "budget": 0.5, "sed": 1 })).await.assert_invalid("sed");
    let id = app.create_episode(0.5, None).await;
    let act = format!("/v1/episodes/{id}/act");
    app.post(&act, &json!({ "state": [0, 0], "step": "one" }))
        .await
        .assert_invalid("step");
    // JSON that is not an object: 422 without a field.
    let array = app.post("/v1/episodes", &json!([0.5])).await;
    let details = array.assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_value");
    assert!(details["field"].is_null(), "{details}");
    app.stop().await;
}
