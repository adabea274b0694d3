//! Several models in one server (docs/formats.md §4.3): uploads under load,
//! switches, rollbacks, canaries, deletes and the admin token, against a
//! real server; every decision checked against the library's own.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use bftq::model::{FORMAT_VERSION, Model};
use bftq::policy::{BudgetedPolicy, Mode, Stepper};
use bftq::server::Settings;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{
    TOKEN, TestApp, admin_settings, model, other_model, settings, spawn_app_with, spawn_app_with_model, states,
    two_models,
};

fn fp(m: &Model) -> String {
    m.fingerprint().unwrap()
}

/// The decisions of an episode of `policy` with `budget` and `seed` over
/// `states`, as the library makes them (each as its JSON).
fn replay(policy: &BudgetedPolicy, budget: f64, seed: u64, states: &[[f64; 2]]) -> Vec<Value> {
    let mut stepper = Stepper::new(budget, seed);
    states
        .iter()
        .map(|s| {
            let d = stepper.decide(policy, s, Mode::Fitted).unwrap();
            stepper.advance(&d);
            serde_json::to_value(&d).unwrap()
        })
        .collect()
}

/// Every field of the library's decision is the answer's.
fn assert_decided_as(answer: &Value, expected: &Value, what: &str) {
    for (key, value) in expected.as_object().unwrap() {
        assert_eq!(&answer[key], value, "{what}: {key} in {answer}");
    }
}

/// The models `GET /v1/admin/models` lists: (fingerprint, live episodes).
async fn listed(app: &TestApp) -> Vec<(String, u64)> {
    let a = app.admin(app.client.get(app.url("/v1/admin/models"))).await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.body);
    let models = a.body["models"].as_array().unwrap();
    models
        .iter()
        .map(|m| {
            (
                m["fingerprint"].as_str().unwrap().to_string(),
                m["live_episodes"].as_u64().unwrap(),
            )
        })
        .collect()
}

/// Episodes (create, three acts, end) and stateless acts in a loop until
/// `stop`: the requests sent and those that failed.
fn load(app: &TestApp, stop: Arc<AtomicBool>) -> tokio::task::JoinHandle<(usize, Vec<String>)> {
    let (client, base) = (app.client.clone(), app.url(""));
    tokio::spawn(async move {
        let (mut sent, mut failed) = (0, Vec::new());
        let mut check = |what: &str, status: StatusCode, body: &str| {
            sent += 1;
            if !status.is_success() {
                failed.push(format!("{what}: {status} {body}"));
            }
        };
        while !stop.load(Ordering::Acquire) {
            let r = client
                .post(format!("{base}/v1/episodes"))
                .json(&json!({ "budget": 0.3 }))
                .send()
                .await
                .unwrap();
            let (status, body) = (r.status(), r.text().await.unwrap());
            check("create", status, &body);
            let id = serde_json::from_str::<Value>(&body).unwrap()["episode_id"]
                .as_str()
                .unwrap_or_default()
                .to_string();
            for (k, s) in states().iter().take(3).enumerate() {
                let r = client
                    .post(format!("{base}/v1/episodes/{id}/act"))
                    .json(&json!({ "state": s, "step": k }))
                    .send()
                    .await
                    .unwrap();
                let status = r.status();
                check("act", status, &r.text().await.unwrap());
            }
            let r = client.delete(format!("{base}/v1/episodes/{id}")).send().await.unwrap();
            let status = r.status();
            check("end", status, &r.text().await.unwrap());
            let r = client
                .post(format!("{base}/v1/act"))
                .json(&json!({ "state": [1.0, 1.0], "budget": 0.2 }))
                .send()
                .await
                .unwrap();
            let status = r.status();
            check("stateless", status, &r.text().await.unwrap());
        }
        (sent, failed)
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_switch_under_load_keeps_every_episode_on_the_model_it_started_on() {
    let app = spawn_app_with_model(model().clone(), admin_settings()).await;
    let (a, b) = (fp(model()), fp(other_model()));
    let walk = states();
    // 50 live episodes of A, one step played.
    let mut old = Vec::new();
    for seed in 0..50 {
        let id = app.create_episode(0.2, Some(seed)).await;
        let first = app.act(&id, &walk[0], Some(0)).await;
        assert_eq!(first.body["model_version"], a.as_str(), "{}", first.body);
        old.push((id, seed));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let running = load(&app, stop.clone());

    // B arrives while the load runs; a second upload of it changes nothing.
    let up = app.upload(other_model().to_bytes().unwrap()).await;
    assert_eq!(up.status, StatusCode::CREATED, "{}", up.body);
    assert_eq!(
        (up.body["fingerprint"].as_str(), up.body["created"].as_bool()),
        (Some(b.as_str()), Some(true))
    );
    assert_eq!(up.body["active"], false);
    let again = app.upload(other_model().to_bytes().unwrap()).await;
    assert_eq!(again.status, StatusCode::OK, "{}", again.body);
    assert_eq!(again.body["created"], false);
    let described = app.get("/v1/model").await.body;
    assert_eq!(described["fingerprint"], a.as_str(), "A stays active until switched");
    assert_eq!(described["models"].as_array().unwrap().len(), 2);

    let switched = app.activate(&json!({ "fingerprint": b })).await;
    assert_eq!(switched.status, StatusCode::OK, "{}", switched.body);
    assert_eq!(switched.body, json!({ "active": b, "canary": null }));
    assert_eq!(app.get("/v1/model").await.body["fingerprint"], b.as_str());

    // A's episodes go on with A: its fingerprint and its decisions.
    for (id, seed) in &old {
        let expected = replay(&model().policy, 0.2, *seed, &walk[..3]);
        for k in 1..3 {
            let r = app.act(id, &walk[k], Some(k as u64)).await;
            assert_eq!(r.status, StatusCode::OK, "{}", r.body);
            assert_eq!(r.body["model_version"], a.as_str());
            assert_decided_as(&r.body, &expected[k], &format!("A episode seed {seed} step {k}"));
        }
        assert_eq!(
            app.get(&format!("/v1/episodes/{id}")).await.body["model_version"],
            a.as_str()
        );
    }
    // New episodes are B's.
    let mut new = Vec::new();
    for seed in 100..110 {
        let id = app.create_episode(0.2, Some(seed)).await;
        assert_eq!(
            app.get(&format!("/v1/episodes/{id}")).await.body["model_version"],
            b.as_str()
        );
        let expected = replay(&other_model().policy, 0.2, seed, &walk[..2]);
        for (k, e) in expected.iter().enumerate() {
            let r = app.act(&id, &walk[k], Some(k as u64)).await;
            assert_eq!(r.body["model_version"], b.as_str());
            assert_decided_as(&r.body, e, &format!("B episode seed {seed} step {k}"));
        }
        new.push(id);
    }

    // A cannot go while its episodes live; B while it is active.
    let refused = app
        .admin(app.client.delete(app.url(&format!("/v1/admin/models/{a}"))))
        .await;
    let details = refused.assert_error(StatusCode::CONFLICT, "model_in_use");
    assert!(details["live_episodes"].as_u64().unwrap() >= 50, "{details}");
    let refused = app
        .admin(app.client.delete(app.url(&format!("/v1/admin/models/{b}"))))
        .await;
    refused.assert_error(StatusCode::CONFLICT, "model_in_use");

    // Rollback: new episodes are A's again; B's finish on B.
    assert_eq!(app.activate(&json!({ "fingerprint": a })).await.status, StatusCode::OK);
    let back = app.create_episode(0.2, Some(7)).await;
    let r = app.act(&back, &walk[0], Some(0)).await;
    assert_eq!(r.body["model_version"], a.as_str());
    assert_decided_as(
        &r.body,
        &replay(&model().policy, 0.2, 7, &walk[..1])[0],
        "after the rollback",
    );
    let r = app.act(&new[0], &walk[2], Some(2)).await;
    assert_eq!(r.body["model_version"], b.as_str());

    stop.store(true, Ordering::Release);
    let (sent, failed) = running.await.unwrap();
    assert!(sent >= 6, "the load sent {sent} requests");
    assert!(failed.is_empty(), "{} of {sent} failed: {failed:?}", failed.len());

    // Once B's episodes end, B can go.
    let live: Vec<(String, u64)> = listed(&app).await;
    assert_eq!(live, vec![(a.clone(), 51), (b.clone(), 10)]);
    for id in &new {
        assert_eq!(
            app.delete(&format!("/v1/episodes/{id}")).await.status,
            StatusCode::NO_CONTENT
        );
    }
    let gone = app
        .admin(app.client.delete(app.url(&format!("/v1/admin/models/{b}"))))
        .await;
    assert_eq!(gone.status, StatusCode::NO_CONTENT, "{}", gone.body);
    assert_eq!(listed(&app).await, vec![(a.clone(), 51)]);
    let missing = app
        .admin(app.client.delete(app.url(&format!("/v1/admin/models/{b}"))))
        .await;
    assert_eq!(
        missing.assert_error(StatusCode::NOT_FOUND, "unknown_model")["fingerprint"],
        b.as_str()
    );
    app.stop().await;
}

#[tokio::test]
async fn bad_uploads_are_refused_and_change_nothing() {
    let app = spawn_app_with_model(model().clone(), admin_settings()).await;
    let before = app.get("/v1/model").await.body;
    let good = other_model().to_bytes().unwrap();
    let mut newer = good.clone();
    newer[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let mut flipped = good.clone();
    let middle = good.len() / 2;
    flipped[middle] ^= 0x40;
    for (what, bytes, says) in [
        ("not a model", b"hello, world".to_vec(), "not a bftq model file"),
        ("empty", Vec::new(), "not a bftq model file"),
        ("truncated", good[..middle].to_vec(), "truncated"),
        ("newer format", newer, "newer than this bftq reads"),
        ("corrupt", flipped, "corrupt"),
    ] {
        let a = app.upload(bytes).await;
        a.assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_model");
        let message = a.body["error"]["message"].as_str().unwrap();
        assert!(message.contains(says), "{what}: {message}");
        assert!(
            !message.contains("bftq-upload"),
            "{what}: the temporary file shows: {message}"
        );
        assert_eq!(app.get("/v1/model").await.body, before, "{what}");
        assert_eq!(listed(&app).await, vec![(fp(model()), 0)], "{what}");
    }
    // Over the upload limit: 413, nothing loaded.
    let small = spawn_app_with_model(
        model().clone(),
        Settings {
            admin_body_limit: 1000,
            ..admin_settings()
        },
    )
    .await;
    let a = small.upload(good.clone()).await;
    a.assert_error(StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
    assert_eq!(listed(&small).await, vec![(fp(model()), 0)]);
    // The act routes keep their own, smaller limit; the upload is not bound by it.
    assert!(good.len() > settings().body_limit, "{} bytes", good.len());
    assert_eq!(app.upload(good).await.status, StatusCode::CREATED);
    small.stop().await;
    app.stop().await;
}

#[tokio::test]
async fn the_admin_api_needs_its_token_and_is_absent_without_one() {
    let app = spawn_app_with_model(model().clone(), admin_settings()).await;
    for (method, path) in bftq::server::admin_routes() {
        let path = path.replace("{fingerprint}", &fp(other_model()));
        let request = || app.client.request(method.parse().unwrap(), app.url(&path));
        let none = app.send(request()).await;
        none.assert_error(StatusCode::UNAUTHORIZED, "unauthorized");
        assert_eq!(none.headers["www-authenticate"], "Bearer", "{method} {path}");
        let basic = app
            .send(request().header("authorization", format!("Basic {TOKEN}")))
            .await;
        basic.assert_error(StatusCode::UNAUTHORIZED, "unauthorized");
        let empty = app.send(request().header("authorization", "Bearer")).await;
        empty.assert_error(StatusCode::UNAUTHORIZED, "unauthorized");
        for wrong in [
            "wrong",
            &TOKEN[..TOKEN.len() - 1],
            &format!("{TOKEN}x"),
            &TOKEN.to_uppercase(),
        ] {
            let a = app
                .send(request().header("authorization", format!("Bearer {wrong}")))
                .await;
            a.assert_error(StatusCode::FORBIDDEN, "forbidden");
        }
    }
    assert_eq!(listed(&app).await.len(), 1, "the token itself works");
    let lower = app
        .client
        .get(app.url("/v1/admin/models"))
        .header("authorization", format!("bearer {TOKEN}"));
    assert_eq!(
        app.send(lower).await.status,
        StatusCode::OK,
        "the scheme is case-insensitive"
    );
    app.stop().await;

    let plain = spawn_app_with(settings()).await;
    for (method, path) in bftq::server::admin_routes() {
        let request = plain
            .client
            .request(method.parse().unwrap(), plain.url(path))
            .bearer_auth(TOKEN);
        plain
            .send(request)
            .await
            .assert_error(StatusCode::NOT_FOUND, "not_found");
    }
    plain.stop().await;
}

#[tokio::test]
async fn a_canary_gets_its_share_of_new_episodes() {
    let app = spawn_app_with_model(two_models(), admin_settings()).await;
    let (a, b) = (fp(model()), fp(other_model()));
    let set = app
        .activate(&json!({ "fingerprint": a, "canary": { "fingerprint": b, "share": 0.1 } }))
        .await;
    assert_eq!(set.status, StatusCode::OK, "{}", set.body);
    assert_eq!(set.body["canary"], json!({ "fingerprint": b, "share": 0.1 }));
    let n = 2000;
    let mut on_b = Vec::new();
    for _ in 0..n {
        let created = app.post("/v1/episodes", &json!({ "budget": 0.2 })).await;
        assert_eq!(created.status, StatusCode::CREATED);
        if created.body["model_version"] == b.as_str() {
            on_b.push(created.body["episode_id"].as_str().unwrap().to_string());
        } else {
            assert_eq!(created.body["model_version"], a.as_str());
        }
    }
    // Binomial(2000, 0.1): mean 200, standard deviation 13.4; 4.5 of them.
    assert!((140..=260).contains(&on_b.len()), "{} of {n} on the canary", on_b.len());
    // Stateless acts without `model` are the active model's.
    for seed in 0..20 {
        let d = app
            .post("/v1/act", &json!({ "state": [0.0, 0.0], "budget": 0.2, "seed": seed }))
            .await;
        assert_eq!(d.body["model_version"], a.as_str());
    }
    // The canary's decisions are counted under its label.
    for id in on_b.iter().take(5) {
        assert_eq!(app.act(id, &[0.0, 0.0], Some(0)).await.status, StatusCode::OK);
    }
    let metrics = app.metrics_text().await;
    let value = |series: &str| {
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(series).and_then(|v| v.trim().parse::<f64>().ok()))
            .unwrap_or_else(|| panic!("{series} not in\n{metrics}"))
    };
    assert_eq!(value(&format!("bftq_model_share{{fingerprint=\"{a}\"}}")), 0.9);
    assert_eq!(value(&format!("bftq_model_share{{fingerprint=\"{b}\"}}")), 0.1);
    let decided_b: f64 = metrics
        .lines()
        .filter(|l| l.starts_with("bftq_decisions_total{") && l.contains(&format!("model=\"{b}\"")))
        .map(|l| l.rsplit(' ').next().unwrap().parse::<f64>().unwrap())
        .sum();
    assert_eq!(decided_b, 5.0, "{metrics}");
    // Bad switches are refused, naming the field; the canary stays.
    for (body, path) in [
        (
            json!({ "fingerprint": a, "canary": { "fingerprint": b, "share": 1.5 } }),
            "canary.share",
        ),
        (
            json!({ "fingerprint": a, "canary": { "fingerprint": a, "share": 0.1 } }),
            "canary.fingerprint",
        ),
        (
            json!({ "fingerprint": a, "canary": { "fingerprint": "0123456789abcdef", "share": 0.1 } }),
            "canary.fingerprint",
        ),
        (json!({ "fingerprint": "0123456789abcdef" }), "fingerprint"),
    ] {
        let r = app.activate(&body).await;
        let details = r.assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_value");
        assert_eq!(details["path"], path, "{body}");
    }
    let listed_now = app.admin(app.client.get(app.url("/v1/admin/models"))).await.body;
    assert_eq!(listed_now["canary"]["fingerprint"], b.as_str());
    // The canary cannot be deleted; a switch without one removes it.
    let refused = app
        .admin(app.client.delete(app.url(&format!("/v1/admin/models/{b}"))))
        .await;
    let details = refused.assert_error(StatusCode::CONFLICT, "model_in_use");
    assert_eq!(details["live_episodes"].as_u64(), Some(on_b.len() as u64));
    assert_eq!(app.activate(&json!({ "fingerprint": a })).await.status, StatusCode::OK);
    for _ in 0..50 {
        let created = app.post("/v1/episodes", &json!({ "budget": 0.2 })).await;
        assert_eq!(created.body["model_version"], a.as_str());
    }
    app.stop().await;
}

#[tokio::test]
async fn a_stateless_act_may_name_a_loaded_model() {
    let app = spawn_app_with_model(two_models(), settings()).await;
    let (a, b) = (fp(model()), fp(other_model()));
    let state = [1.0, 0.2];
    for (named, policy, expected_fp) in [
        (Some(&b), &other_model().policy, &b),
        (Some(&a), &model().policy, &a),
        (None, &model().policy, &a),
    ] {
        let mut body = json!({ "state": state, "budget": 0.3, "seed": 11 });
        if let Some(fp) = named {
            body["model"] = json!(fp);
        }
        let d = app.post("/v1/act", &body).await;
        assert_eq!(d.status, StatusCode::OK, "{}", d.body);
        assert_eq!(&d.body["model_version"], &json!(expected_fp));
        let expected = replay(policy, 0.3, 11, &[state]);
        assert_decided_as(&d.body, &expected[0], &format!("{named:?}"));
    }
    let unknown = app
        .post(
            "/v1/act",
            &json!({ "state": state, "budget": 0.3, "model": "0123456789abcdef" }),
        )
        .await;
    unknown.assert_invalid("model");
    // GET /v1/model: the active model, and both listed.
    let described = app.get("/v1/model").await.body;
    assert_eq!(described["fingerprint"], a.as_str());
    let models = described["models"].as_array().unwrap();
    let summary: Vec<(&str, bool, f64)> = models
        .iter()
        .map(|m| {
            (
                m["fingerprint"].as_str().unwrap(),
                m["active"].as_bool().unwrap(),
                m["share"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(summary, vec![(a.as_str(), true, 1.0), (b.as_str(), false, 0.0)]);
    app.stop().await;
}
