//! `openapi/openapi.yaml`, read for the tests: its operations, and JSON
//! Schema validators (draft 2020-12, the dialect of OpenAPI 3.1) for its
//! schemas, with `$ref`s into `components` resolved.

use std::collections::BTreeSet;
use std::sync::OnceLock;

use jsonschema::Validator;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::Answer;

/// The HTTP methods an OpenAPI path item can hold.
pub const METHODS: [&str; 8] = ["get", "put", "post", "delete", "options", "head", "patch", "trace"];

/// The spec, parsed once per test binary.
pub fn spec() -> &'static Spec {
    static SPEC: OnceLock<Spec> = OnceLock::new();
    SPEC.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.yaml");
        let text = std::fs::read_to_string(path).unwrap();
        Spec {
            doc: serde_norway::from_str(&text).unwrap(),
        }
    })
}

/// The spec as JSON.
#[derive(Debug)]
pub struct Spec {
    pub doc: Value,
}

impl Spec {
    /// Every operation as `(METHOD, path template)`.
    pub fn operations(&self) -> BTreeSet<(String, String)> {
        let mut ops = BTreeSet::new();
        for (path, item) in self.doc["paths"].as_object().unwrap() {
            for method in METHODS {
                if item.get(method).is_some() {
                    ops.insert((method.to_uppercase(), path.clone()));
                }
            }
        }
        ops
    }

    /// The operation object.
    pub fn operation(&self, method: &str, path: &str) -> &Value {
        let op = &self.doc["paths"][path][method.to_lowercase()];
        assert!(op.is_object(), "{method} {path} is not in the spec");
        op
    }

    /// Follows `$ref`s (local ones, `#/...`) until an object that is not one.
    pub fn resolve<'a>(&'a self, mut value: &'a Value) -> &'a Value {
        while let Some(target) = value.get("$ref").and_then(Value::as_str) {
            let pointer = target
                .strip_prefix('#')
                .unwrap_or_else(|| panic!("non-local $ref {target}"));
            value = self
                .doc
                .pointer(pointer)
                .unwrap_or_else(|| panic!("dangling $ref {target}"));
        }
        value
    }

    /// The response object of an operation for a status (which must be
    /// documented).
    pub fn response(&self, method: &str, path: &str, status: StatusCode) -> &Value {
        let responses = &self.operation(method, path)["responses"];
        let response = responses
            .get(status.as_str())
            .unwrap_or_else(|| panic!("{method} {path} does not document {status}"));
        self.resolve(response)
    }

    /// A validator for `schema`, a schema of this spec (its `$ref`s point
    /// into the spec's `components`).
    pub fn validator(&self, schema: &Value) -> Validator {
        // The spec's components ride along under the root, where the refs
        // `#/components/...` find them.
        let root = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "components": self.doc["components"],
            "allOf": [schema],
        });
        jsonschema::draft202012::options()
            .should_validate_formats(true)
            .build(&root)
            .unwrap_or_else(|e| panic!("bad schema {schema}: {e}"))
    }

    /// The validator of `#/components/schemas/{name}`.
    pub fn component(&self, name: &str) -> Validator {
        assert!(
            self.doc["components"]["schemas"].get(name).is_some(),
            "no schema {name}"
        );
        self.validator(&json!({ "$ref": format!("#/components/schemas/{name}") }))
    }

    /// Checks a real answer of `METHOD path` against the spec: its status is
    /// documented, its body (JSON or none) validates against the documented
    /// schema, and the documented required headers are there.
    pub fn check(&self, method: &str, path: &str, answer: &Answer) {
        let response = self.response(method, path, answer.status);
        self.check_response(response, answer, &format!("{method} {path}"));
    }

    /// Checks an answer against a response object.
    pub fn check_response(&self, response: &Value, answer: &Answer, what: &str) {
        for (name, header) in response["headers"].as_object().into_iter().flatten() {
            let header = self.resolve(header);
            let value = answer.headers.get(name.as_str());
            if header["required"] == true {
                assert!(value.is_some(), "{what} {}: no {name} header", answer.status);
            }
            if let Some(v) = value {
                let v = json!(v.to_str().unwrap());
                assert_valid(&self.validator(&header["schema"]), &v, &format!("{what} header {name}"));
            }
        }
        match response.get("content") {
            None => assert!(
                answer.body.is_null(),
                "{what} {}: a body where none is documented",
                answer.status
            ),
            Some(content) => {
                let media = answer.headers["content-type"].to_str().unwrap();
                let documented = content
                    .get(media)
                    .unwrap_or_else(|| panic!("{what} {}: content type {media} not documented", answer.status));
                assert_valid(
                    &self.validator(&documented["schema"]),
                    &answer.body,
                    &format!("{what} {}", answer.status),
                );
            }
        }
    }
}

/// Asserts that `instance` is valid, listing every error if not.
pub fn assert_valid(validator: &Validator, instance: &Value, what: &str) {
    let errors: Vec<String> = validator
        .iter_errors(instance)
        .map(|e| format!("  at {:?}: {e}", e.instance_path().as_str()))
        .collect();
    assert!(
        errors.is_empty(),
        "{what}: does not match the spec:\n{}\n{instance:#}",
        errors.join("\n")
    );
}
