//! `openapi/openapi.yaml` on its own terms: every error the server can make
//! fits its code's schema and status, every example fits its schema, every
//! body has one, and the schemas refuse wrong answers (so that the checks
//! of `spec` are not vacuous).

use std::collections::{BTreeMap, BTreeSet};

use axum::response::IntoResponse;
use bftq::server::ApiError;
use serde_json::{Value, json};

use crate::helpers::spawn_app;
use crate::openapi::{assert_valid, spec};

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
        (ApiError::NotActed { step: 2, next: 1 }, "StepNotActedError"),
        (ApiError::FeedbackConflict(0), "FeedbackConflictError"),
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
        (
            ApiError::ModelMismatch {
                episode: "a".into(),
                served: "b".into(),
                loaded: vec!["b".into(), "c".into()],
            },
            "ModelMismatchError",
        ),
        (ApiError::Unauthorized, "UnauthorizedError"),
        (ApiError::Forbidden, "ForbiddenError"),
        (ApiError::UnknownModel("0123456789abcdef".into()), "UnknownModelError"),
        (
            ApiError::ModelInUse {
                fingerprint: "0123456789abcdef".into(),
                live_episodes: 3,
                message: "in use".into(),
            },
            "ModelInUseError",
        ),
        (
            ApiError::InvalidModel("not a bftq model file".into()),
            "InvalidModelError",
        ),
        (ApiError::StoreUnavailable("refused".into()), "StoreUnavailableError"),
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
            // An upload is a model file's bytes, not JSON.
            if let Some(bytes) = body["content"].get("application/octet-stream") {
                assert_eq!(bytes["schema"]["format"], "binary", "{method} {path}");
            } else {
                let media = &body["content"]["application/json"];
                assert!(media.get("example").is_some(), "{method} {path}: request example");
                let schema = s.resolve(&media["schema"]);
                assert_eq!(schema["additionalProperties"], false, "{method} {path}");
            }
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
