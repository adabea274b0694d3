//! A controller in another process's shoes: the test plays the 5x5 world
//! itself and asks the server for every action, as a user's controller would.

use std::process::Command;

use bftq::env::{Env, World};
use bftq::rng::Rng;
use bftq::server::{Settings, embedded_model};
use serde_json::Value;

use crate::helpers::spawn_app_with_model;

/// At least the 300 episodes per budget.
const EPISODES: usize = 500;

/// Mean and 95% half-width of the mean.
fn mean_ci(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, 1.96 * (var / n).sqrt())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_controller_meets_the_budget_and_agrees_with_eval() {
    let model = embedded_model().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let model_path = dir.path().join("default.bftq");
    model.save(&model_path).unwrap();
    let app = spawn_app_with_model(model, Settings::default()).await;
    let world = World::paper_5x5();

    for (j, budget) in [0.1, 0.3].into_iter().enumerate() {
        let (mut rewards, mut costs) = (Vec::new(), Vec::new());
        for e in 0..EPISODES {
            let id = app.create_episode(budget, Some(e as u64)).await;
            // The simulator's noise is the controller's own.
            let mut noise = Rng::stream(1000 + j as u64, e as u64);
            let mut state = world.start();
            let (mut reward, mut cost) = (0.0, 0.0);
            let mut expected_budget = budget;
            for step in 0..world.horizon() {
                let a = app.act(&id, &state, None).await;
                assert_eq!(a.status, reqwest::StatusCode::OK, "{}", a.body);
                let d: &Value = &a.body;
                assert_eq!(d["step"], step as u64, "{d}");
                let reported = d["budget"].as_f64().unwrap();
                assert!(
                    (reported - expected_budget).abs() < 1e-12,
                    "budget {reported} != {expected_budget}"
                );
                expected_budget = d["next_budget"].as_f64().unwrap();
                let action = d["action"].as_u64().unwrap() as usize;
                let out = world.step(&state, action, &mut noise);
                reward += out.reward;
                cost += out.cost;
                state = out.next_state;
                if out.done {
                    break;
                }
            }
            assert_eq!(app.delete(&format!("/v1/episodes/{id}")).await.status, 204);
            rewards.push(reward);
            costs.push(cost);
        }
        let (r, r_ci) = mean_ci(&rewards);
        let (c, c_ci) = mean_ci(&costs);
        assert!(c <= budget + 0.05, "β = {budget}: mean cost {c}");

        let out = Command::new(env!("CARGO_BIN_EXE_bftq"))
            .args([
                "eval",
                "--model",
                model_path.to_str().unwrap(),
                "--budgets",
                &budget.to_string(),
            ])
            .args(["--episodes", "2000", "--seed", "5", "--json"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let eval: Value = serde_json::from_slice(&out.stdout).unwrap();
        let row = &eval[0];
        let n = row["episodes"].as_f64().unwrap();
        let er_ci = 1.96 * row["reward_std"].as_f64().unwrap() / n.sqrt();
        let ec_ci = 1.96 * row["cost_std"].as_f64().unwrap() / n.sqrt();
        let (er, ec) = (row["reward_mean"].as_f64().unwrap(), row["cost_mean"].as_f64().unwrap());
        // Two independent estimates of one mean: their difference lies within
        // the combined interval, widened from 95% to 99% (z = 2.576) since
        // four such comparisons are made.
        let widen = 2.576 / 1.96;
        let r_tol = widen * (r_ci * r_ci + er_ci * er_ci).sqrt();
        let c_tol = widen * (c_ci * c_ci + ec_ci * ec_ci).sqrt();
        assert!(
            (r - er).abs() <= r_tol,
            "β = {budget}: reward {r} (server) vs {er} (eval), tolerance {r_tol}"
        );
        assert!(
            (c - ec).abs() <= c_tol,
            "β = {budget}: cost {c} (server) vs {ec} (eval), tolerance {c_tol}"
        );
        eprintln!(
            "β = {budget}: server reward {r:.3}±{r_ci:.3} cost {c:.3}±{c_ci:.3}; eval reward {er:.3} cost {ec:.3}"
        );
    }
    app.stop().await;
}
