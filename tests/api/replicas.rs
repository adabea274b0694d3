//! Replicas sharing one Redis: real `bftq serve` processes on loopback,
//! pointed at a real `redis-server`. An episode may go to any replica,
//! retries included; a replica killed or restarted loses nothing; Redis
//! going away is a 503 until it is back; a replica with another model
//! refuses the episode.

use std::process::{Child, Command, Stdio};

use bftq::policy::{Mode, Stepper};
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::redis_server::Redis;

/// A `bftq serve` process.
struct Replica {
    child: Child,
    base: String,
    client: reqwest::Client,
}

/// The test model in a file (the directory goes when dropped), and a
/// second model (another seed) in the same directory.
fn models() -> (tempfile::TempDir, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.bftq");
    crate::helpers::model().save(&a).unwrap();
    let b = dir.path().join("b.bftq");
    crate::helpers::other_model().save(&b).unwrap();
    (dir, a.to_str().unwrap().into(), b.to_str().unwrap().into())
}

impl Replica {
    fn start(model: &str, store: &str) -> Replica {
        Replica::start_with(&["--model", model], store)
    }

    /// A replica with `models` (its `--model` flags: the first is active).
    fn start_with(models: &[&str], store: &str) -> Replica {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_bftq"));
        for var in [
            "BFTQ_MODEL",
            "BFTQ_MODELS",
            "BFTQ_ACTIVE",
            "BFTQ_ADMIN_TOKEN",
            "BFTQ_ADDR",
            "BFTQ_STORE",
            "BFTQ_STORE_PREFIX",
            "BFTQ_LOG",
        ] {
            cmd.env_remove(var);
        }
        let serve = ["serve", "--addr", "127.0.0.1:0", "--workers", "1", "--store", store];
        let (child, addr, _) = crate::helpers::spawn_serve(cmd.args(serve).args(models).stderr(Stdio::null()));
        Replica {
            child,
            base: format!("http://{addr}"),
            client: reqwest::Client::new(),
        }
    }

    async fn post(&self, path: &str, body: Value) -> (StatusCode, Value, reqwest::header::HeaderMap) {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .json(&body)
            .send()
            .await
            .unwrap();
        let (status, headers) = (r.status(), r.headers().clone());
        let text = r.text().await.unwrap();
        (status, serde_json::from_str(&text).unwrap_or(Value::Null), headers)
    }

    async fn get(&self, path: &str) -> (StatusCode, Value) {
        let r = self.client.get(format!("{}{path}", self.base)).send().await.unwrap();
        let status = r.status();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    async fn create(&self, budget: f64, seed: u64) -> String {
        let (status, body, _) = self
            .post("/v1/episodes", json!({ "budget": budget, "seed": seed }))
            .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        body["episode_id"].as_str().unwrap().to_string()
    }

    async fn act(&self, id: &str, state: &[f64], step: u64) -> Value {
        let (status, body, _) = self
            .post(
                &format!("/v1/episodes/{id}/act"),
                json!({ "state": state, "step": step }),
            )
            .await;
        assert_eq!(status, StatusCode::OK, "{body}");
        body
    }

    fn kill(&mut self) {
        let _ = self.child.kill(); // SIGKILL
        let _ = self.child.wait();
    }
}

impl Drop for Replica {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The states of the walk, the library's episode over them, step by step.
fn library_chain(budget: f64, seed: u64, steps: usize) -> Vec<(f64, usize)> {
    chain_of(&crate::helpers::model().policy, budget, seed, steps)
}

/// [`library_chain`] with another policy.
fn chain_of(policy: &bftq::policy::BudgetedPolicy, budget: f64, seed: u64, steps: usize) -> Vec<(f64, usize)> {
    let mut stepper = Stepper::new(budget, seed);
    (0..steps)
        .map(|k| {
            let state = crate::helpers::states()[k % 6];
            let d = stepper.decide(policy, &state, Mode::Fitted).unwrap();
            let out = (stepper.budget(), d.action);
            stepper.advance(&d);
            out
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_moves_between_replicas_with_one_budget_chain() {
    let Some(redis) = Redis::start() else { return };
    let (_dir, model, _) = models();
    let (a, b) = (
        Replica::start(&model, &redis.url()),
        Replica::start(&model, &redis.url()),
    );
    let id = a.create(0.3, 11).await;
    let want = library_chain(0.3, 11, 12);
    for (k, &(budget, action)) in want.iter().enumerate() {
        let replica = if k % 2 == 0 { &a } else { &b };
        let state = crate::helpers::states()[k % 6];
        let d = replica.act(&id, &state, k as u64).await;
        assert_eq!(
            (d["step"].as_u64(), d["budget"].as_f64()),
            (Some(k as u64), Some(budget)),
            "{d}"
        );
        assert_eq!(d["action"].as_u64(), Some(action as u64), "{d}");
        // A retry sent to the other replica: the same answer, nothing spent.
        let other = if k % 2 == 0 { &b } else { &a };
        assert_eq!(other.act(&id, &state, k as u64).await, d);
    }
    let (_, view) = b.get(&format!("/v1/episodes/{id}")).await;
    assert_eq!(view["step"], 12);

    // 40 acts at once, spread over both: steps 0..39, one chain.
    let id = a.create(0.5, 12).await;
    let acts: Vec<_> = (0..40)
        .map(|i| {
            let (base, client) = if i % 2 == 0 {
                (a.base.clone(), a.client.clone())
            } else {
                (b.base.clone(), b.client.clone())
            };
            let url = format!("{base}/v1/episodes/{id}/act");
            tokio::spawn(async move {
                let r = client
                    .post(url)
                    .json(&json!({ "state": [0.0, 0.0] }))
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status(), StatusCode::OK);
                r.json::<Value>().await.unwrap()
            })
        })
        .collect();
    let mut answers = Vec::new();
    for t in acts {
        answers.push(t.await.unwrap());
    }
    answers.sort_by_key(|d| d["step"].as_u64());
    let steps: Vec<u64> = answers.iter().filter_map(|d| d["step"].as_u64()).collect();
    assert_eq!(steps, (0..40).collect::<Vec<_>>());
    for w in answers.windows(2) {
        assert_eq!(w[1]["budget"], w[0]["next_budget"], "{} then {}", w[0], w[1]);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_killed_or_restarted_loses_no_episode() {
    let Some(redis) = Redis::start() else { return };
    let (_dir, model, _) = models();
    let mut a = Replica::start(&model, &redis.url());
    let b = Replica::start(&model, &redis.url());
    let mut live = Vec::new();
    for seed in 0..200u64 {
        let id = a.create(0.2, seed).await;
        let d = a.act(&id, &[0.0, 0.0], 0).await;
        live.push((id, seed, d["next_budget"].as_f64().unwrap()));
    }
    a.kill();
    for (id, seed, budget) in &live {
        let d = b.act(id, &[1.0, 0.2], 1).await;
        assert_eq!(
            (d["step"].as_u64(), d["budget"].as_f64()),
            (Some(1), Some(*budget)),
            "{d}"
        );
        let want = library_chain(0.2, *seed, 2)[1];
        assert_eq!(d["budget"].as_f64(), Some(want.0));
    }
    // A single server restarted: its episodes go on.
    let id = b.create(0.1, 99).await;
    b.act(&id, &[0.0, 0.0], 0).await;
    drop(b);
    let c = Replica::start(&model, &redis.url());
    let d = c.act(&id, &[1.0, 0.2], 1).await;
    assert_eq!(d["step"], 1);
    assert_eq!(d["budget"].as_f64(), Some(library_chain(0.1, 99, 2)[1].0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn redis_away_is_a_503_and_its_return_needs_no_restart() {
    let Some(mut redis) = Redis::start() else { return };
    let (_dir, model, _) = models();
    let a = Replica::start(&model, &redis.url());
    let id = a.create(0.2, 1).await;
    assert_eq!(a.get("/ready").await.0, StatusCode::OK);
    redis.stop();
    let (status, body, headers) = a
        .post(&format!("/v1/episodes/{id}/act"), json!({ "state": [0.0, 0.0] }))
        .await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    assert_eq!(body["error"]["code"], "store_unavailable");
    assert_eq!(headers.get("retry-after").and_then(|v| v.to_str().ok()), Some("1"));
    let (status, body, _) = a.post("/v1/episodes", json!({ "budget": 0.1 })).await;
    assert_eq!(
        (status, &body["error"]["code"]),
        (StatusCode::SERVICE_UNAVAILABLE, &json!("store_unavailable"))
    );
    assert_eq!(a.get("/ready").await.0, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(a.get("/health").await.0, StatusCode::OK);
    // Stateless acts need no store.
    let (status, _, _) = a
        .post("/v1/act", json!({ "state": [0.0, 0.0], "budget": 0.1, "seed": 1 }))
        .await;
    assert_eq!(status, StatusCode::OK);
    redis.restart();
    let mut ready = false;
    for _ in 0..100 {
        if a.get("/ready").await.0 == StatusCode::OK {
            ready = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert!(ready, "/ready never came back");
    let id = a.create(0.2, 2).await;
    a.act(&id, &[0.0, 0.0], 0).await;
    let (_, metrics) = (
        StatusCode::OK,
        a.client
            .get(format!("{}/metrics", a.base))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap(),
    );
    let errors = metrics
        .lines()
        .find(|l| l.starts_with("bftq_store_errors_total{kind=\"unavailable\"}"))
        .and_then(|l| l.rsplit(' ').next())
        .and_then(|v| v.parse::<f64>().ok());
    assert!(errors.is_some_and(|n| n >= 3.0), "{metrics}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_with_another_model_refuses_the_episode() {
    let Some(redis) = Redis::start() else { return };
    let (_dir, model, other) = models();
    let a = Replica::start(&model, &redis.url());
    let b = Replica::start(&other, &redis.url());
    let id = a.create(0.2, 1).await;
    let (status, body, _) = b
        .post(&format!("/v1/episodes/{id}/act"), json!({ "state": [0.0, 0.0] }))
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(body["error"]["code"], "model_mismatch");
    let details = &body["error"]["details"];
    let fp = |m: &bftq::model::Model| json!(m.fingerprint().unwrap());
    assert_eq!(details["episode_model"], fp(crate::helpers::model()));
    assert_eq!(details["served_model"], fp(crate::helpers::other_model()));
    // Its own replica goes on.
    a.act(&id, &[0.0, 0.0], 0).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_keeps_its_model_on_a_replica_where_another_is_active() {
    let Some(redis) = Redis::start() else { return };
    let (_dir, model, other) = models();
    let fp = |m: &bftq::model::Model| m.fingerprint().unwrap();
    let (a, b) = (fp(crate::helpers::model()), fp(crate::helpers::other_model()));
    let only_a = Replica::start(&model, &redis.url());
    // B active, A loaded beside it.
    let both = Replica::start_with(&["--model", &other, "--model", &model], &redis.url());
    let id = only_a.create(0.3, 17).await;
    let want = library_chain(0.3, 17, 6);
    for (k, &(budget, action)) in want.iter().enumerate() {
        let replica = if k == 0 { &only_a } else { &both };
        let d = replica.act(&id, &crate::helpers::states()[k], k as u64).await;
        assert_eq!(d["model_version"], a.as_str(), "step {k}: {d}");
        assert_eq!(
            (d["budget"].as_f64(), d["action"].as_u64()),
            (Some(budget), Some(action as u64)),
            "{d}"
        );
    }
    let (_, view) = both.get(&format!("/v1/episodes/{id}")).await;
    assert_eq!(
        (view["model_version"].as_str(), view["step"].as_u64()),
        (Some(a.as_str()), Some(6))
    );
    // A new episode there is B's; the replica that has only A refuses it,
    // naming what it has loaded.
    let new = both.create(0.3, 18).await;
    let first = both.act(&new, &crate::helpers::states()[0], 0).await;
    assert_eq!(first["model_version"], b.as_str());
    let want = chain_of(&crate::helpers::other_model().policy, 0.3, 18, 1);
    assert_eq!(first["action"].as_u64(), Some(want[0].1 as u64));
    let (status, body, _) = only_a
        .post(
            &format!("/v1/episodes/{new}/act"),
            json!({ "state": [0.0, 0.0], "step": 1 }),
        )
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    assert_eq!(body["error"]["details"]["loaded_models"], json!([a]));
}
