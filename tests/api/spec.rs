//! `openapi/openapi.yaml` against the server: the same routes both ways,
//! and real answers (successes and every error kind) valid against the
//! documented schemas.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use axum::response::IntoResponse;
use bftq::server::{ApiError, routes};
use reqwest::StatusCode;
use reqwest::header::{HeaderMap, HeaderName, HeaderValue};
use serde_json::{Value, json};

use crate::helpers::{Answer, TestApp, eventually, settings, spawn_app, spawn_app_with};
use crate::openapi::{METHODS, assert_valid, spec};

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
    let server: BTreeSet<(String, String)> = routes().iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
    let documented = spec().operations();
    let missing: Vec<_> = server.difference(&documented).collect();
    let extra: Vec<_> = documented.difference(&server).collect();
    assert!(missing.is_empty(), "served but not in the spec: {missing:?}");
    assert!(extra.is_empty(), "in the spec but not served: {extra:?}");
    assert_eq!(server.len(), 8, "{server:?}");
}

/// Each documented operation answers (with the spec's own request example,
/// which must succeed), and every other method on its path is a 405 whose
/// `Allow` lists exactly the documented ones.
#[tokio::test]
async fn every_documented_route_answers_and_other_methods_are_405() {
    let app = spawn_app().await;
    let s = spec();
    for (method, template) in s.operations() {
        let id = app.create_episode(0.3, Some(1)).await;
        let path = with_id(&template, &id);
        let op = s.operation(&method, &template);
        let mut request = app.client.request(method.parse().unwrap(), app.url(&path));
        if let Some(example) = op["requestBody"]["content"]["application/json"].get("example") {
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
        let path = with_id(template, &app.create_episode(0.3, None).await);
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

/// One value of every error, with the schema of its code.
fn every_error() -> Vec<(ApiError, &'static str)> {
    let id = "0123456789abcdef0123456789abcdef".parse().unwrap();
    vec![
        (ApiError::MalformedJson("EOF".into()), "MalformedJsonError"),
        (ApiError::NotFound { path: "/x".into() }, "NotFoundError"),
        (ApiError::UnknownEpisode("abc".into()), "UnknownEpisodeError"),
        (ApiError::MethodNotAllowed("PUT".into()), "MethodNotAllowedError"),
        (ApiError::Timeout(10.0), "TimeoutError"),
        (ApiError::EpisodeEnded(id), "EpisodeEndedError"),
        (
            ApiError::StepConflict {
                expected: 1,
                found: 3,
                message: "step 3 skips ahead".into(),
            },
            "StepConflictError",
        ),
        (ApiError::PayloadTooLarge, "PayloadTooLargeError"),
        (ApiError::invalid("state", Some("state[1]"), "bad"), "InvalidValueError"),
        (
            ApiError::InvalidValue {
                field: None,
                path: None,
                message: "not an object".into(),
            },
            "InvalidValueError",
        ),
        (ApiError::TooManyEpisodes(5), "TooManyEpisodesError"),
        (ApiError::Overloaded, "OverloadedError"),
        (ApiError::Internal("secret".into()), "InternalError"),
    ]
}

/// The `#/components/schemas/X` names a schema refers to, itself or
/// through `oneOf`.
fn schema_names(schema: &Value) -> Vec<String> {
    let name = |s: &Value| {
        s["$ref"]
            .as_str()
            .and_then(|r| r.strip_prefix("#/components/schemas/"))
            .map(str::to_string)
    };
    match schema.get("oneOf").and_then(Value::as_array) {
        Some(branches) => branches.iter().filter_map(name).collect(),
        None => name(schema).into_iter().collect(),
    }
}

/// Every error the server can make validates against its code's schema,
/// the spec's code enum is exactly the server's codes, and each error
/// schema is documented only under its code's status.
#[tokio::test]
async fn every_error_kind_matches_its_schema_and_status() {
    let s = spec();
    let mut codes = BTreeSet::new();
    let mut status_of: BTreeMap<&str, u16> = BTreeMap::new();
    for (error, schema) in every_error() {
        let (code, status) = (error.code(), error.status());
        let response = error.into_response();
        assert_eq!(response.status(), status);
        let bytes = axum::body::to_bytes(response.into_body(), usize::MAX).await.unwrap();
        let body: Value = serde_json::from_slice(&bytes).unwrap();
        assert_valid(&s.component(schema), &body, &format!("{code} as {schema}"));
        assert_valid(&s.component("Error"), &body, code);
        codes.insert(code.to_string());
        status_of.insert(schema, status.as_u16());
    }
    let documented: BTreeSet<String> = s.doc["components"]["schemas"]["ErrorCode"]["enum"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_string())
        .collect();
    assert_eq!(codes, documented);
    let mut seen = 0;
    for (path, item) in s.doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            for (status, response) in op["responses"].as_object().unwrap() {
                let content = &s.resolve(response)["content"]["application/json"];
                for name in schema_names(&content["schema"]) {
                    if let Some(&expected) = status_of.get(name.as_str()) {
                        assert_eq!(status, &expected.to_string(), "{method} {path}: {name}");
                        seen += 1;
                    }
                }
            }
        }
    }
    assert!(seen > 30, "only {seen} error responses documented");
}

/// Every example in the spec (bodies, parameters, headers, schemas) is
/// valid against its schema.
#[test]
fn the_spec_examples_match_their_schemas() {
    let s = spec();
    let mut checked = 0;
    let mut stack: Vec<(String, &Value)> = vec![("#".into(), &s.doc)];
    while let Some((at, node)) = stack.pop() {
        match node {
            Value::Object(map) => {
                if let (Some(example), Some(schema)) = (map.get("example"), map.get("schema")) {
                    assert_valid(&s.validator(schema), example, &at);
                    checked += 1;
                }
                if at.starts_with("#/components/schemas/") && !at.contains("/properties/") {
                    for example in map.get("examples").and_then(Value::as_array).into_iter().flatten() {
                        assert_valid(&s.validator(node), example, &at);
                        checked += 1;
                    }
                }
                for (k, v) in map {
                    stack.push((format!("{at}/{k}"), v));
                }
            }
            Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    stack.push((format!("{at}/{i}"), v));
                }
            }
            _ => {}
        }
    }
    assert!(checked >= 37, "only {checked} examples");
}

/// Every body of a documented operation has an example; request bodies
/// refuse unknown fields, as the server does.
#[test]
fn every_body_has_an_example_and_requests_are_closed() {
    let s = spec();
    for (method, path) in s.operations() {
        let op = s.operation(&method, &path);
        if let Some(body) = op.get("requestBody") {
            let media = &body["content"]["application/json"];
            assert!(media.get("example").is_some(), "{method} {path}: request example");
            let schema = s.resolve(&media["schema"]);
            assert_eq!(schema["additionalProperties"], false, "{method} {path}");
        }
        for (status, response) in op["responses"].as_object().unwrap() {
            for (media, content) in s.resolve(response)["content"].as_object().into_iter().flatten() {
                assert!(
                    content.get("example").is_some(),
                    "{method} {path} {status} {media}: no example"
                );
            }
        }
    }
}

/// The validator catches what it should: a real answer with one thing
/// wrong no longer validates.
#[tokio::test]
async fn the_schemas_refuse_wrong_answers() {
    let app = spawn_app().await;
    let s = spec();
    let decision = app
        .post("/v1/act", &json!({ "state": [0, 0], "budget": 0.3, "seed": 1 }))
        .await
        .body;
    let validator = s.component("StatelessDecision");
    assert_valid(&validator, &decision, "the real decision");
    let mut wrong = Vec::new();
    for key in ["action", "seed", "budget", "mode"] {
        let mut d = decision.clone();
        d.as_object_mut().unwrap().remove(key);
        wrong.push((format!("without {key}"), d));
    }
    for (key, value) in [
        ("extra", json!(1)),
        ("mode", json!("lucky")),
        ("probabilities", json!([1.5, -0.5, 0.0])),
        ("seed", json!(-1)),
        ("infeasible", json!("no")),
        ("episode_id", json!("0123456789abcdef0123456789abcdef")),
    ] {
        let mut d = decision.clone();
        d[key] = value;
        wrong.push((format!("{key} changed"), d));
    }
    for (what, d) in &wrong {
        assert!(!validator.is_valid(d), "{what} passed: {d}");
    }
    let error = app.get("/v1/episodes/nope").await.body;
    assert_valid(&s.component("UnknownEpisodeError"), &error, "a real 404");
    assert!(!s.component("EpisodeEndedError").is_valid(&error));
    let bad_time = json!({ "created_at": "yesterday" });
    let time = s.validator(&json!({ "$ref": "#/components/schemas/Timestamp" }));
    assert!(!time.is_valid(&bad_time["created_at"]));
    app.stop().await;
}
