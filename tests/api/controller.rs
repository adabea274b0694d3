//! A controller in another process's shoes: the test plays the 5x5 world
//! itself and asks the server for every action, as a user's controller
//! would, and the same episodes played by `bftq eval` come out identical.

use std::process::Command;

use bftq::env::{Env, World};
use bftq::eval::{WORLD_STREAM, episode_seed, rollout};
use bftq::policy::Mode;
use bftq::rng::Rng;
use bftq::server::{Settings, embedded_model};
use serde_json::Value;

use crate::helpers::{TestApp, spawn_app_with_model};

const EPISODES: usize = 300;
const EVAL_SEED: u64 = 5;

/// One episode over HTTP with `seed`, the world's noise from the stream
/// `bftq eval` gives it: every step's (action, budget), and the returns.
async fn play(app: &TestApp, world: &World, budget: f64, seed: u64) -> (Vec<(usize, f64)>, f64, f64) {
    let id = app.create_episode(budget, Some(seed)).await;
    let mut noise = Rng::stream(seed, WORLD_STREAM);
    let mut state = world.start();
    let (mut steps, mut reward, mut cost) = (Vec::new(), 0.0, 0.0);
    let mut expected_budget = budget;
    for step in 0..world.horizon() {
        let a = app.act(&id, &state, None).await;
        assert_eq!(a.status, reqwest::StatusCode::OK, "{}", a.body);
        let d: &Value = &a.body;
        assert_eq!(d["step"], step as u64, "{d}");
        let reported = d["budget"].as_f64().unwrap();
        assert_eq!(reported, expected_budget, "the episode keeps the budget passed on");
        expected_budget = d["next_budget"].as_f64().unwrap();
        let action = d["action"].as_u64().unwrap() as usize;
        steps.push((action, reported));
        let out = world.step(&state, action, &mut noise);
        reward += out.reward;
        cost += out.cost;
        state = out.next_state;
        if out.done {
            break;
        }
    }
    assert_eq!(app.delete(&format!("/v1/episodes/{id}")).await.status, 204);
    (steps, reward, cost)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_controller_plays_the_episodes_eval_plays() {
    let model = embedded_model().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let model_path = dir.path().join("default.bftq");
    model.save(&model_path).unwrap();
    let app = spawn_app_with_model(model.clone(), Settings::default()).await;
    let world = World::paper_5x5();
    let budgets = [0.1, 0.3];

    let mut means = Vec::new();
    for (j, &budget) in budgets.iter().enumerate() {
        let (mut rewards, mut costs) = (0.0, 0.0);
        for e in 0..EPISODES {
            let seed = episode_seed(EVAL_SEED, j, e as u64);
            let (steps, reward, cost) = play(&app, &world, budget, seed).await;
            // The same episode by the library's rollout (what `bftq eval`
            // plays): the same action and budget at every step.
            let eval = rollout(&model.policy, &world, budget, Mode::Fitted, seed, true).unwrap();
            let eval_steps: Vec<(usize, f64)> = eval.steps.iter().map(|s| (s.action, s.budget)).collect();
            assert_eq!(steps, eval_steps, "β {budget}, episode {e}");
            assert_eq!((reward, cost), (eval.reward, eval.cost));
            rewards += reward;
            costs += cost;
        }
        let (r, c) = (rewards / EPISODES as f64, costs / EPISODES as f64);
        assert!(c <= budget + 0.05, "β = {budget}: mean cost {c}");
        means.push((r, c));
    }

    // `bftq eval` in its own process, same seed: the same means.
    let list = budgets.map(|b| b.to_string()).join(",");
    let out = Command::new(env!("CARGO_BIN_EXE_bftq"))
        .args(["eval", "--model", model_path.to_str().unwrap(), "--budgets", &list])
        .args([
            "--episodes",
            &EPISODES.to_string(),
            "--seed",
            &EVAL_SEED.to_string(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let eval: Value = serde_json::from_slice(&out.stdout).unwrap();
    for (row, (r, c)) in eval.as_array().unwrap().iter().zip(&means) {
        let (er, ec) = (row["reward_mean"].as_f64().unwrap(), row["cost_mean"].as_f64().unwrap());
        assert!(
            (r - er).abs() < 1e-12 && (c - ec).abs() < 1e-12,
            "{row}: server {r} {c}"
        );
    }
    app.stop().await;
}
