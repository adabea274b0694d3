//! The act answers' bytes, pinned: every answer of a fixed script of calls
//! (episode acts, a retry, stateless acts; fitted, hull and FTQ's greedy
//! decisions; a model with price floors; a clamped budget) is compared byte
//! for byte with `tests/api/golden/act-answers.txt`. A refactor of the
//! policy or of the answer writers must leave this file unchanged.
//!
//! `BFTQ_BLESS=1 cargo test --test api golden` rewrites the file (only when
//! a change of the answers is meant).

use std::fmt::Write as _;
use std::path::Path;

use bftq::env::{Env, World, generate};
use bftq::model::Model;
use bftq::params::{Algorithm, TrainParams};
use bftq::policy::Mode;
use bftq::server::{Settings, embedded_model};
use serde_json::json;

use crate::helpers::{TestApp, spawn_app_with_model, states};

const GOLDEN: &str = "tests/api/golden/act-answers.txt";

/// BFTQ with floors 1 and 3, and FTQ(0.5), on small batches of the paper's world.
fn small_model(algo: Algorithm, floors: Vec<f64>) -> Model {
    let world = World::paper_5x5();
    let params = TrainParams {
        algo,
        lambda: 0.5,
        iterations: 6,
        floors,
        action_names: Some(world.action_names()),
        ..TrainParams::default()
    };
    Model::train(&generate(&world, 3000, 4), params, &mut ()).unwrap()
}

async fn raw(app: &TestApp, path: &str, body: serde_json::Value) -> String {
    let response = app.client.post(app.url(path)).json(&body).send().await.unwrap();
    let status = response.status().as_u16();
    format!("{status} {}", response.text().await.unwrap())
}

/// The script, played on one server: every line `label status body`.
async fn script(out: &mut String, label: &str, model: Model, mode: Mode) {
    let settings = Settings {
        mode,
        ..Settings::default()
    };
    let app = spawn_app_with_model(model, settings).await;
    let info = app.get("/v1/model").await;
    writeln!(out, "{label} fingerprint {}", info.body["fingerprint"]).unwrap();
    for (seed, budget) in [(1u64, 0.0), (2, 0.05), (3, 0.2), (4, 7.0)] {
        let created = raw(&app, "/v1/episodes", json!({ "budget": budget, "seed": seed })).await;
        let body = created.split_once(' ').unwrap().1;
        let id = serde_json::from_str::<serde_json::Value>(body).unwrap()["episode_id"]
            .as_str()
            .unwrap()
            .to_string();
        let path = format!("/v1/episodes/{id}/act");
        let walk = states();
        for (step, state) in walk.iter().enumerate() {
            let a = raw(&app, &path, json!({ "state": state, "step": step })).await;
            // Ids are drawn by the server: the line keeps what follows the id.
            writeln!(
                out,
                "{label} episode seed={seed} budget={budget} step={step} {}",
                a.replace(&id, "ID")
            )
            .unwrap();
        }
        let last = walk.len() - 1;
        let retry = raw(&app, &path, json!({ "state": walk[last], "step": last })).await;
        writeln!(out, "{label} retry seed={seed} {}", retry.replace(&id, "ID")).unwrap();
    }
    for (seed, budget) in [(0u64, 0.0), (5, 0.1), (6, 0.3), (u64::MAX, 3.0)] {
        for state in [[0.0, 0.0], [2.5, 1.75], [4.0, 3.6]] {
            let a = raw(
                &app,
                "/v1/act",
                json!({ "state": state, "budget": budget, "seed": seed }),
            )
            .await;
            writeln!(out, "{label} act seed={seed} budget={budget} state={state:?} {a}").unwrap();
        }
    }
    app.stop().await;
}

#[tokio::test]
async fn act_answers_are_the_pinned_bytes() {
    let mut out = String::new();
    let default = embedded_model().unwrap();
    script(&mut out, "default-fitted", default.clone(), Mode::Fitted).await;
    script(&mut out, "default-hull", default, Mode::Hull).await;
    let floored = small_model(Algorithm::Bftq, vec![1.0, 3.0]);
    script(&mut out, "floors-fitted", floored.clone(), Mode::Fitted).await;
    script(&mut out, "floors-hull", floored, Mode::Hull).await;
    script(&mut out, "ftq", small_model(Algorithm::Ftq, vec![]), Mode::Fitted).await;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(GOLDEN);
    if std::env::var_os("BFTQ_BLESS").is_some() {
        std::fs::write(&path, &out).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{GOLDEN}: {e}"));
    for (i, (got, want)) in out.lines().zip(want.lines()).enumerate() {
        assert_eq!(got, want, "{GOLDEN} line {}", i + 1);
    }
    assert_eq!(out.lines().count(), want.lines().count(), "{GOLDEN}: line count");
}
