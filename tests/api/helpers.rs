//! A real server on 127.0.0.1:0 per test, and a client for it.

use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use bftq::env::{World, generate};
use bftq::model::Model;
use bftq::params::TrainParams;
use bftq::regressor::ForestParams;
use bftq::server::{AdminToken, AppState, ManualClock, ModelSet, ModelSource, ServerError, Settings, run};
use reqwest::StatusCode;
use reqwest::header::HeaderMap;
use serde_json::{Value, json};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// A small BFTQ model of the paper's 5x5 world from a batch of `seed`.
fn small_model(seed: u64) -> Model {
    let batch = generate(&World::paper_5x5(), 3000, seed);
    let params = TrainParams {
        regressor: ForestParams {
            trees: 5,
            ..Default::default()
        },
        iterations: 8,
        action_names: Some(vec!["move_right".into(), "move_bottom".into(), "dont_move".into()]),
        ..Default::default()
    };
    Model::train(&batch, params, &mut ()).unwrap()
}

/// A small BFTQ model of the paper's 5x5 world, trained once per test binary.
pub fn model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| small_model(1))
}

/// Another small model of the same world (another batch seed): a second
/// fingerprint.
pub fn other_model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| small_model(2))
}

/// Spawns `bftq serve` (`command`, its stdout piped) and reads its first
/// line, `listening on http://ADDR (model FP, mode M)`: the process, ADDR
/// and the line.
pub fn spawn_serve(command: &mut std::process::Command) -> (std::process::Child, String, String) {
    use std::io::BufRead;
    let mut child = command.stdout(std::process::Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .strip_prefix("listening on http://")
        .and_then(|rest| rest.split_whitespace().next())
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    (child, addr, line)
}

/// Settings for tests: the defaults of `bftq serve`.
pub fn settings() -> Settings {
    Settings::default()
}

/// The admin token of [`admin_settings`].
pub const TOKEN: &str = "test-admin-token-0123456789";

/// The defaults, with the admin API on ([`TOKEN`]).
pub fn admin_settings() -> Settings {
    Settings {
        admin_token: Some(AdminToken::new(TOKEN).unwrap()),
        ..settings()
    }
}

/// [`model`] (active) and [`other_model`], both loaded.
pub fn two_models() -> ModelSet {
    ModelSet::new(
        vec![
            (model().clone(), ModelSource::Upload),
            (other_model().clone(), ModelSource::Upload),
        ],
        None,
        None,
    )
}

/// A running server and a client.
#[derive(Debug)]
pub struct TestApp {
    pub addr: SocketAddr,
    pub client: reqwest::Client,
    shutdown: Option<oneshot::Sender<()>>,
    server: Option<JoinHandle<Result<(), ServerError>>>,
}

/// An answer: status, headers and the body as JSON (`Null` when empty).
#[derive(Debug)]
pub struct Answer {
    pub status: StatusCode,
    pub headers: HeaderMap,
    pub body: Value,
}

impl Answer {
    /// Asserts an error answer of docs/formats.md §4 with this status and code.
    pub fn assert_error(&self, status: StatusCode, code: &str) -> &Value {
        assert_eq!(self.status, status, "{}", self.body);
        let error = &self.body["error"];
        assert_eq!(error["code"], code, "{}", self.body);
        assert!(
            error["message"].as_str().is_some_and(|m| !m.is_empty()),
            "{}",
            self.body
        );
        assert!(error["details"].is_object(), "{}", self.body);
        &error["details"]
    }

    /// Asserts a 422 naming `field`.
    pub fn assert_invalid(&self, field: &str) {
        let details = self.assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_value");
        assert_eq!(details["field"], field, "{}", self.body);
    }
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(settings()).await
}

pub async fn spawn_app_with(settings: Settings) -> TestApp {
    spawn_app_with_model(model().clone(), settings).await
}

pub async fn spawn_app_with_model(models: impl Into<ModelSet>, settings: Settings) -> TestApp {
    spawn_state(AppState::new(models, settings).unwrap()).await
}

/// A server whose episodes expire by `clock` (the test advances it).
pub async fn spawn_app_with_clock(settings: Settings, clock: Arc<ManualClock>) -> TestApp {
    spawn_state(AppState::with_clock(model().clone(), settings, clock).unwrap()).await
}

async fn spawn_state(state: AppState) -> TestApp {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = oneshot::channel::<()>();
    let server = tokio::spawn(run(listener, state, async {
        let _ = rx.await;
    }));
    TestApp {
        addr,
        client: reqwest::Client::builder()
            .timeout(Duration::from_secs(20))
            .build()
            .unwrap(),
        shutdown: Some(tx),
        server: Some(server),
    }
}

impl TestApp {
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    pub async fn send(&self, request: reqwest::RequestBuilder) -> Answer {
        let response = request.send().await.unwrap();
        let status = response.status();
        let headers = response.headers().clone();
        let bytes = response.bytes().await.unwrap();
        let body = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("not JSON ({e}): {bytes:?}"))
        };
        Answer { status, headers, body }
    }

    /// `GET /metrics` as text.
    pub async fn metrics_text(&self) -> String {
        let answer = self.client.get(self.url("/metrics")).send().await.unwrap();
        answer.text().await.unwrap()
    }

    pub async fn get(&self, path: &str) -> Answer {
        self.send(self.client.get(self.url(path))).await
    }

    pub async fn delete(&self, path: &str) -> Answer {
        self.send(self.client.delete(self.url(path))).await
    }

    pub async fn post(&self, path: &str, body: &Value) -> Answer {
        self.send(self.client.post(self.url(path)).json(body)).await
    }

    /// Sends `request` with the admin token of [`admin_settings`].
    pub async fn admin(&self, request: reqwest::RequestBuilder) -> Answer {
        self.send(request.bearer_auth(TOKEN)).await
    }

    /// Uploads model file bytes with the admin token.
    pub async fn upload(&self, bytes: Vec<u8>) -> Answer {
        let request = self
            .client
            .post(self.url("/v1/admin/models"))
            .header("content-type", "application/octet-stream")
            .body(bytes);
        self.admin(request).await
    }

    /// `PUT /v1/admin/active` with the admin token.
    pub async fn activate(&self, body: &Value) -> Answer {
        self.admin(self.client.put(self.url("/v1/admin/active")).json(body))
            .await
    }

    /// POSTs `body` as it is, not necessarily JSON.
    pub async fn post_raw(&self, path: &str, body: &str) -> Answer {
        let request = self
            .client
            .post(self.url(path))
            .header("content-type", "application/json")
            .body(body.to_string());
        self.send(request).await
    }

    /// Starts an episode; returns its id.
    pub async fn create_episode(&self, budget: f64, seed: Option<u64>) -> String {
        let a = self
            .post("/v1/episodes", &json!({ "budget": budget, "seed": seed }))
            .await;
        assert_eq!(a.status, StatusCode::CREATED, "{}", a.body);
        a.body["episode_id"].as_str().unwrap().to_string()
    }

    pub async fn act(&self, id: &str, state: &[f64], step: Option<u64>) -> Answer {
        let mut body = json!({ "state": state });
        if let Some(step) = step {
            body["step"] = json!(step);
        }
        self.post(&format!("/v1/episodes/{id}/act"), &body).await
    }

    /// Stops the server and waits for it to finish draining.
    pub async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(server) = self.server.take() {
            let done = tokio::time::timeout(Duration::from_secs(10), server).await;
            assert!(matches!(done, Ok(Ok(Ok(())))), "server did not stop cleanly: {done:?}");
        }
    }
}

/// Polls `check` every 20 ms until it holds, for at most `limit`.
pub async fn eventually<F, Fut>(limit: Duration, mut check: F) -> bool
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let deadline = tokio::time::Instant::now() + limit;
    while tokio::time::Instant::now() < deadline {
        if check().await {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

/// The states of a short walk through the 5x5 world.
pub fn states() -> Vec<[f64; 2]> {
    vec![[0.0, 0.0], [1.0, 0.2], [1.1, 1.3], [2.0, 2.5], [3.2, 2.9], [3.9, 3.1]]
}
