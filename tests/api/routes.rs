//! Health, model, stateless act, request ids, unknown routes and methods.

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{model, spawn_app};

#[tokio::test]
async fn health_is_ok() {
    let app = spawn_app().await;
    let a = app.get("/health").await;
    assert_eq!(a.status, StatusCode::OK);
    assert_eq!(a.body, json!({ "status": "ok" }));
    app.stop().await;
}

#[tokio::test]
async fn model_describes_what_is_served() {
    let app = spawn_app().await;
    let a = app.get("/v1/model").await;
    assert_eq!(a.status, StatusCode::OK);
    let m = &a.body;
    assert_eq!(m["state_dim"], 2);
    assert_eq!(m["actions"], json!(["move_right", "move_bottom", "dont_move"]));
    let (policy, params) = (&model().policy, &model().info.params);
    assert_eq!(m["budget_grid"], json!(policy.grid()));
    assert_eq!(m["budget_max"], policy.budget_max());
    assert_eq!(m["algorithm"], "bftq");
    assert_eq!(m["gamma"], params.gamma);
    assert_eq!(m["gamma_c"], params.gamma_c);
    assert_eq!(m["lambda"], params.lambda);
    assert_eq!(m["mode"], "fitted");
    let fingerprint = model().fingerprint().unwrap();
    assert_eq!(m["fingerprint"], fingerprint);
    assert_eq!(m["model_version"], fingerprint);
    let t = &m["training"];
    assert_eq!(t["iterations"], model().info.report.iterations.len());
    assert!(t["converged"].is_boolean());
    assert!(t["total_seconds"].as_f64().unwrap() > 0.0);
    assert!(
        t["final_residual_r"].is_number() && t["final_residual_c"].is_number(),
        "{t}"
    );
    assert_eq!(t["data_fingerprint"], model().info.data_fingerprint);
    assert_eq!(t["data_summary"]["transitions"], 3000);
    assert_eq!(t["bftq_version"], env!("CARGO_PKG_VERSION"));
    app.stop().await;
}

#[tokio::test]
async fn stateless_act_decides_and_returns_its_seed() {
    let app = spawn_app().await;
    let a = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.5, "seed": 3 }))
        .await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.body);
    let d = &a.body;
    let p: Vec<f64> = serde_json::from_value(d["probabilities"].clone()).unwrap();
    assert_eq!(p.len(), 3);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert!(d["action"].as_u64().unwrap() < 3);
    assert_eq!(d["next_budgets"].as_array().unwrap().len(), 3);
    for key in [
        "action_name",
        "next_budget",
        "expected_reward",
        "expected_cost",
        "infeasible",
        "budget_clamped",
    ] {
        assert!(!d[key].is_null(), "{key} missing: {d}");
    }
    assert_eq!((d["seed"].as_u64(), d["budget"].as_f64()), (Some(3), Some(0.5)));
    let drawn = app
        .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.5 }))
        .await;
    assert_eq!(drawn.status, StatusCode::OK);
    assert!(drawn.body["seed"].is_u64(), "{}", drawn.body);
    app.stop().await;
}

#[tokio::test]
async fn request_ids_are_echoed_or_made() {
    let app = spawn_app().await;
    let given = app
        .send(app.client.get(app.url("/health")).header("x-request-id", "abc-123"))
        .await;
    assert_eq!(given.headers["x-request-id"], "abc-123");
    let made = app.get("/health").await;
    let id = made.headers["x-request-id"].to_str().unwrap().to_string();
    assert_eq!(id.len(), 36, "{id}");
    assert_ne!(app.get("/health").await.headers["x-request-id"], id.as_str());
    // Errors carry one too.
    let err = app
        .send(app.client.get(app.url("/nope")).header("x-request-id", "e-1"))
        .await;
    assert_eq!(err.headers["x-request-id"], "e-1");
    app.stop().await;
}

#[tokio::test]
async fn unknown_routes_are_json_404() {
    let app = spawn_app().await;
    for path in ["/", "/v2/model", "/v1/episodes/x/y/z"] {
        let a = app.get(path).await;
        let details = a.assert_error(StatusCode::NOT_FOUND, "not_found");
        assert_eq!(details["path"], path);
    }
    app.stop().await;
}

#[tokio::test]
async fn wrong_methods_are_json_405() {
    let app = spawn_app().await;
    let a = app.send(app.client.put(app.url("/v1/model"))).await;
    a.assert_error(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
    assert!(a.headers["allow"].to_str().unwrap().contains("GET"), "{:?}", a.headers);
    app.get("/v1/act")
        .await
        .assert_error(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
    app.post("/health", &json!({}))
        .await
        .assert_error(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
    app.stop().await;
}
