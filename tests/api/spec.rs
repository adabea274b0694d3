//! `openapi/openapi.yaml` against the server: the same routes both ways,
//! and real answers (successes and every error kind) valid against the
//! documented schemas.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use bftq::server::{admin_routes, routes};
use reqwest::StatusCode;
use reqwest::header::{HeaderMap, HeaderName, HeaderValue};
use serde_json::{Value, json};

use crate::helpers::{
    Answer, TOKEN, TestApp, admin_settings, eventually, model, other_model, settings, spawn_app, spawn_app_with,
    spawn_app_with_model, two_models,
};
use crate::openapi::{METHODS, spec};

/// `GET path` with the body kept as a JSON string (for text answers).
async fn get_text(app: &TestApp, path: &str) -> Answer {
    let response = app.client.get(app.url(path)).send().await.unwrap();
    let (status, headers) = (response.status(), response.headers().clone());
    let body = Value::String(response.text().await.unwrap());
    Answer { status, headers, body }
}

/// `path` with `{id}` replaced.
fn with_id(path: &str, id: &str) -> String {
    path.replace("{id}", id)
}

#[test]
fn the_spec_lists_exactly_the_server_routes() {
    let server: BTreeSet<(String, String)> = routes()
        .iter()
        .chain(admin_routes())
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let documented = spec().operations();
    let missing: Vec<_> = server.difference(&documented).collect();
    let extra: Vec<_> = documented.difference(&server).collect();
    assert!(missing.is_empty(), "served but not in the spec: {missing:?}");
    assert!(extra.is_empty(), "in the spec but not served: {extra:?}");
    assert_eq!(server.len(), 14, "{server:?}");
    // Every admin operation, and only those, needs the token.
    for (method, path) in &documented {
        let secured = spec().operation(method, path).get("security").is_some();
        assert_eq!(secured, path.starts_with("/v1/admin/"), "{method} {path}");
    }
}

/// Each documented operation answers (with the spec's own request example,
/// which must succeed; the admin API with the token, a real model file and
/// loaded fingerprints), and every other method on its path is a 405 whose
/// `Allow` lists exactly the documented ones.
#[tokio::test]
async fn every_documented_route_answers_and_other_methods_are_405() {
    let app = spawn_app_with_model(two_models(), admin_settings()).await;
    let s = spec();
    let (active, other) = (model().fingerprint().unwrap(), other_model().fingerprint().unwrap());
    for (method, template) in s.operations() {
        let id = app.create_episode(0.3, Some(1)).await;
        if template.ends_with("/feedback") {
            // Feedback is for a step already acted.
            assert_eq!(app.act(&id, &[0.0, 0.0], Some(0)).await.status, StatusCode::OK);
        }
        let path = with_id(&template, &id).replace("{fingerprint}", &other);
        let op = s.operation(&method, &template);
        let mut request = app
            .client
            .request(method.parse().unwrap(), app.url(&path))
            .bearer_auth(TOKEN);
        if template == "/v1/admin/active" {
            request = request.json(&json!({ "fingerprint": active }));
        } else if template == "/v1/admin/models" && method == "POST" {
            request = request.body(other_model().to_bytes().unwrap());
        } else if let Some(example) = op["requestBody"]["content"]["application/json"].get("example") {
            request = request.json(example);
        }
        let a = if template == "/metrics" {
            get_text(&app, &path).await
        } else {
            app.send(request).await
        };
        assert!(a.status.is_success(), "{method} {path}: {} {}", a.status, a.body);
        s.check(&method, &template, &a);
    }
    let paths: BTreeMap<String, BTreeSet<String>> =
        s.operations()
            .into_iter()
            .fold(BTreeMap::new(), |mut by_path, (method, path)| {
                by_path.entry(path).or_default().insert(method);
                by_path
            });
    let not_allowed = &s.doc["components"]["responses"]["MethodNotAllowed"];
    for (template, documented) in &paths {
        let mut allowed = documented.clone();
        if allowed.contains("GET") {
            allowed.insert("HEAD".into());
        }
        let path = with_id(template, &app.create_episode(0.3, None).await).replace("{fingerprint}", &other);
        for method in METHODS.map(str::to_uppercase) {
            if allowed.contains(&method) {
                continue;
            }
            let a = app
                .send(app.client.request(method.parse().unwrap(), app.url(&path)))
                .await;
            let what = format!("{method} {template}");
            if method == "HEAD" {
                // No body to check.
                assert_eq!(a.status, StatusCode::METHOD_NOT_ALLOWED, "{what}");
            } else {
                a.assert_error(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
                s.check_response(not_allowed, &a, &what);
            }
            let allow: BTreeSet<String> = a.headers["allow"]
                .to_str()
                .unwrap()
                .split(',')
                .map(|m| m.trim().to_string())
                .collect();
            assert_eq!(allow, allowed, "{what}: Allow");
        }
    }
    app.stop().await;
}

#[tokio::test]
async fn service_answers_match_the_spec() {
    let app = spawn_app().await;
    let s = spec();
    s.check("GET", "/health", &app.get("/health").await);
    s.check("GET", "/v1/model", &app.get("/v1/model").await);
    s.check("GET", "/metrics", &get_text(&app, "/metrics").await);
    let not_found = &s.doc["components"]["responses"]["NotFound"];
    for path in ["/", "/v2/model", "/v1/episodes/x/y/z", "/metrics/x"] {
        let a = app.get(path).await;
        a.assert_error(StatusCode::NOT_FOUND, "not_found");
        s.check_response(not_found, &a, path);
    }
    app.stop().await;
}

#[tokio::test]
async fn episode_answers_match_the_spec() {
    let app = spawn_app().await;
    let s = spec();
    let (create, act, one) = ("/v1/episodes", "/v1/episodes/{id}/act", "/v1/episodes/{id}");
    for body in [
        json!({ "budget": 0.3, "seed": 42 }),
        json!({ "budget": 0.3 }),
        json!({ "budget": 0.0, "seed": null }),
        json!({ "budget": 30.0, "seed": 18_446_744_073_709_551_615_u64 }),
        json!({ "budget": 0.3, "seed": 7.0 }),
    ] {
        let a = app.post(create, &body).await;
        assert_eq!(a.status, StatusCode::CREATED, "{body}: {}", a.body);
        s.check("POST", create, &a);
    }
    for body in ["", "{", "nul", "{\"budget\": 1} x"] {
        s.check("POST", create, &app.post_raw(create, body).await);
    }
    for body in [
        json!({}),
        json!({ "budget": -1 }),
        json!({ "budget": "1" }),
        json!({ "budget": 1, "sed": 1 }),
        json!({ "budget": 1, "seed": 1.5 }),
        json!([1]),
    ] {
        let a = app.post(create, &body).await;
        assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        s.check("POST", create, &a);
    }
    s.check("POST", create, &app.post_raw(create, "{\"budget\": 1e999}").await);

    let id = app.create_episode(0.3, Some(5)).await;
    let path = with_id(act, &id);
    for (k, state) in [[0.0, 0.0], [1.0, 0.2], [1.1, 1.3]].iter().enumerate() {
        let a = app.act(&id, state, Some(k as u64)).await;
        assert_eq!(a.status, StatusCode::OK, "{}", a.body);
        s.check("POST", act, &a);
    }
    // A retry, a step conflict, bad bodies, unknown episodes.
    s.check("POST", act, &app.act(&id, &[1.1, 1.3], Some(2)).await);
    let conflict = app.act(&id, &[1.1, 1.3], Some(7)).await;
    conflict.assert_error(StatusCode::CONFLICT, "step_conflict");
    s.check("POST", act, &conflict);
    s.check("POST", act, &app.act(&id, &[1.0], None).await);
    s.check(
        "POST",
        act,
        &app.post(&path, &json!({ "state": [0, 0], "step": -1 })).await,
    );
    s.check("POST", act, &app.post_raw(&path, "{\"state\": [0, 0]").await);
    for missing in ["0123456789abcdef0123456789abcdef", "not-an-id", "ABC"] {
        let a = app.act(missing, &[0.0, 0.0], None).await;
        a.assert_error(StatusCode::NOT_FOUND, "unknown_episode");
        s.check("POST", act, &a);
        s.check("GET", one, &app.get(&with_id(one, missing)).await);
        s.check("DELETE", one, &app.delete(&with_id(one, missing)).await);
    }
    let empty_id = app.post("/v1/episodes//act", &json!({ "state": [0, 0] })).await;
    assert_eq!(empty_id.status, StatusCode::NOT_FOUND);
    s.check("POST", act, &empty_id);

    // Read, end, and what an ended episode answers.
    let episode = with_id(one, &id);
    s.check("GET", one, &app.get(&episode).await);
    let end = app.delete(&episode).await;
    assert_eq!(end.status, StatusCode::NO_CONTENT);
    s.check("DELETE", one, &end);
    let ended = app.get(&episode).await;
    assert_eq!(ended.body["ended"], true);
    s.check("GET", one, &ended);
    s.check("DELETE", one, &app.delete(&episode).await);
    let after = app.act(&id, &[0.0, 0.0], None).await;
    after.assert_error(StatusCode::CONFLICT, "episode_ended");
    s.check("POST", act, &after);
    app.stop().await;
}

#[tokio::test]
async fn stateless_answers_match_the_spec() {
    let app = spawn_app().await;
    let s = spec();
    for body in [
        json!({ "state": [0.0, 0.0], "budget": 0.3, "seed": 1 }),
        json!({ "state": [0.0, 0.0], "budget": 0.3 }),
        json!({ "state": [3.9, 3.1], "budget": 0.0, "seed": null }),
        json!({ "state": [-1e300, 1e300], "budget": 1e300, "seed": 0 }),
        json!({ "state": [2, 2], "budget": 30 }),
    ] {
        let a = app.post("/v1/act", &body).await;
        assert_eq!(a.status, StatusCode::OK, "{body}: {}", a.body);
        s.check("POST", "/v1/act", &a);
    }
    for body in [
        "",
        "{\"state\": [0, 0], \"budget\": 1} x",
        "{\"state\": [1e999, 0], \"budget\": 1}",
    ] {
        s.check("POST", "/v1/act", &app.post_raw("/v1/act", body).await);
    }
    for body in [
        json!({ "state": [0, 0] }),
        json!({ "state": [0, 0, 0], "budget": 1 }),
        json!({ "state": "0,0", "budget": 1 }),
        json!({ "state": [0, 0], "budget": 1, "seed": -1 }),
        json!({ "state": [0, 0], "budget": 1, "mode": "hull" }),
        json!("x"),
    ] {
        let a = app.post("/v1/act", &body).await;
        assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        s.check("POST", "/v1/act", &a);
    }
    app.stop().await;
}

#[tokio::test]
async fn limit_answers_match_the_spec() {
    let s = spec();
    let small = spawn_app_with(bftq::server::Settings {
        body_limit: 256,
        max_episodes: 1,
        ..settings()
    })
    .await;
    let big = json!({ "state": vec![0.5; 100], "budget": 0.5 });
    for path in ["/v1/act", "/v1/episodes"] {
        let a = small.post(path, &big).await;
        a.assert_error(StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
        s.check("POST", path, &a);
    }
    let id = small.create_episode(0.3, None).await;
    let a = small.post(&format!("/v1/episodes/{id}/act"), &big).await;
    a.assert_error(StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
    s.check("POST", "/v1/episodes/{id}/act", &a);
    let full = small.post("/v1/episodes", &json!({ "budget": 0.3 })).await;
    full.assert_error(StatusCode::SERVICE_UNAVAILABLE, "too_many_episodes");
    s.check("POST", "/v1/episodes", &full);
    small.stop().await;
}

/// Sends the headers of a POST and half of its body, and stops there.
fn half_sent_request(addr: std::net::SocketAddr, path: &str) -> TcpStream {
    let mut tcp = TcpStream::connect(addr).unwrap();
    let head =
        format!("POST {path} HTTP/1.1\r\nhost: test\r\ncontent-type: application/json\r\ncontent-length: 40\r\n\r\n");
    tcp.write_all(head.as_bytes()).unwrap();
    tcp.write_all(b"{\"state\": [0,").unwrap();
    tcp
}

/// An HTTP/1.1 answer read off a socket.
fn parse_raw(raw: &[u8]) -> Answer {
    let text = String::from_utf8_lossy(raw);
    let (head, body) = text.split_once("\r\n\r\n").unwrap();
    let mut lines = head.lines();
    let status = lines.next().unwrap().split(' ').nth(1).unwrap();
    let mut headers = HeaderMap::new();
    for line in lines {
        let (name, value) = line.split_once(':').unwrap();
        headers.append(
            HeaderName::from_bytes(name.trim().as_bytes()).unwrap(),
            HeaderValue::from_str(value.trim()).unwrap(),
        );
    }
    Answer {
        status: status.parse().unwrap(),
        headers,
        body: serde_json::from_str(body).unwrap(),
    }
}

#[tokio::test]
async fn a_timeout_matches_the_spec() {
    let app = spawn_app_with(bftq::server::Settings {
        request_timeout: Duration::from_secs(1),
        ..settings()
    })
    .await;
    for path in ["/v1/act", "/v1/episodes"] {
        let mut tcp = half_sent_request(app.addr, path);
        tcp.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let raw = tokio::task::spawn_blocking(move || {
            let mut raw = Vec::new();
            let _ = tcp.read_to_end(&mut raw);
            raw
        })
        .await
        .unwrap();
        let a = parse_raw(&raw);
        a.assert_error(StatusCode::REQUEST_TIMEOUT, "timeout");
        spec().check("POST", path, &a);
    }
    app.stop().await;
}

#[tokio::test]
async fn overload_matches_the_spec() {
    let app = spawn_app_with(bftq::server::Settings {
        concurrency: 1,
        request_timeout: Duration::from_secs(30),
        ..settings()
    })
    .await;
    let slow = half_sent_request(app.addr, "/v1/act");
    let refused = eventually(Duration::from_secs(5), || async {
        app.get("/health").await.status == StatusCode::SERVICE_UNAVAILABLE
    })
    .await;
    assert!(refused, "a second request was not refused");
    let s = spec();
    for (method, template) in s.operations() {
        let path = with_id(&template, "0123456789abcdef0123456789abcdef");
        let request = app.client.request(method.parse().unwrap(), app.url(&path));
        let a = app.send(request.json(&json!({}))).await;
        a.assert_error(StatusCode::SERVICE_UNAVAILABLE, "overloaded");
        s.check(&method, &template, &a);
    }
    drop(slow);
    app.stop().await;
}
