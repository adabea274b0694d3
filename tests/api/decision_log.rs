//! `--decision-log DIR` (docs/formats.md §8): every decision answered is a
//! line of the log once the server has stopped, in rotated files.

use std::collections::HashMap;
use std::path::Path;

use bftq::server::{LogSettings, Settings};
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, settings, spawn_app_with, states};

fn logging(dir: &Path, max_file_bytes: u64, queue: usize) -> Settings {
    Settings {
        decision_log: Some(LogSettings {
            dir: dir.to_path_buf(),
            max_file_bytes,
            queue,
        }),
        ..settings()
    }
}

/// Every line of every log file, by file, in name order.
fn read_log(dir: &Path) -> Vec<(String, Vec<Value>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(
                text.is_empty() || text.ends_with('\n'),
                "{} ends mid-line",
                path.display()
            );
            let lines = text
                .lines()
                .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", path.display())))
                .collect();
            (path.file_name().unwrap().to_string_lossy().into_owned(), lines)
        })
        .collect()
}

/// The sum of a counter's series in `/metrics` (every label set).
async fn counter_total(app: &TestApp, name: &str) -> f64 {
    let text = app.metrics_text().await;
    text.lines()
        .filter(|l| l.starts_with(name) && l[name.len()..].starts_with(['{', ' ']))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

#[tokio::test]
async fn every_answered_decision_is_logged_by_the_time_the_server_stops() {
    let dir = tempfile::tempdir().unwrap();
    // Small files: the log rotates many times.
    let max = 4096;
    let app = std::sync::Arc::new(spawn_app_with(logging(dir.path(), max, 65_536)).await);
    let mut tasks = Vec::new();
    for worker in 0..16u64 {
        let app = app.clone();
        tasks.push(tokio::spawn(async move {
            let mut answers = Vec::new();
            for round in 0..4u64 {
                let budget = [0.0, 0.05, 0.2, 0.5][round as usize];
                let id = app.create_episode(budget, Some(worker * 10 + round)).await;
                for (k, s) in states().iter().enumerate() {
                    let a = app.act(&id, s, Some(k as u64)).await;
                    assert_eq!(a.status, StatusCode::OK, "{}", a.body);
                    answers.push(a.body);
                    let fed = app
                        .post(
                            &format!("/v1/episodes/{id}/feedback"),
                            &json!({"step": k, "reward": 0.1, "cost": 0.0}),
                        )
                        .await;
                    assert_eq!(fed.status, StatusCode::NO_CONTENT, "{}", fed.body);
                }
                // A retry of the last step is no new decision.
                let last = states().len() - 1;
                let again = app.act(&id, &states()[last], Some(last as u64)).await;
                assert_eq!(again.status, StatusCode::OK);
                let stateless = app
                    .post("/v1/act", &json!({"state": [1.0, 1.0], "budget": 0.1, "seed": worker}))
                    .await;
                assert_eq!(stateless.status, StatusCode::OK);
                answers.push(stateless.body);
            }
            answers
        }));
    }
    let mut answers = Vec::new();
    for t in tasks {
        answers.extend(t.await.unwrap());
    }
    let decided = counter_total(&app, "bftq_decisions_total").await;
    assert_eq!(decided as usize, answers.len());
    let app = std::sync::Arc::into_inner(app).unwrap();
    app.stop().await;

    let files = read_log(dir.path());
    assert!(files.len() > 5, "{} files", files.len());
    for (name, lines) in &files {
        assert!(name.starts_with("decisions-") && name.ends_with(".jsonl"), "{name}");
        // A file is closed once it reaches the limit: at most one line past it.
        let bytes: usize = lines.iter().map(|l| l.to_string().len() + 1).sum();
        let longest = lines.iter().map(|l| l.to_string().len() + 1).max().unwrap_or(0);
        assert!(bytes < max as usize + longest, "{name}: {bytes} bytes");
    }
    let lines: Vec<&Value> = files.iter().flat_map(|(_, l)| l).collect();
    let decisions: Vec<&&Value> = lines.iter().filter(|l| l["kind"] == "decision").collect();
    let feedback = lines.iter().filter(|l| l["kind"] == "feedback").count();
    assert_eq!(decisions.len(), answers.len());
    assert_eq!(feedback, 16 * 4 * states().len());
    // Each answer is a line with the same decision: episode acts by
    // episode and step, stateless ones by seed.
    let key = |v: &Value| match v.get("episode_id") {
        Some(id) => format!("{}/{}", id.as_str().unwrap(), v["step"]),
        None => format!("seed {}", v["seed"]),
    };
    let by_key: HashMap<String, &Value> = decisions.iter().map(|d| (key(d), **d)).collect();
    for a in &answers {
        let line = by_key.get(&key(a)).unwrap_or_else(|| panic!("no line for {a}"));
        for field in [
            "action",
            "action_name",
            "probabilities",
            "next_budgets",
            "next_budget",
            "model_version",
            "mode",
            "budget",
        ] {
            assert_eq!(line[field], a[field], "{field}: {line} vs {a}");
        }
        let p = line["probabilities"][line["action"].as_u64().unwrap() as usize].clone();
        assert_eq!(line["propensity"], p);
    }
    let stateless = decisions.iter().filter(|d| d.get("episode_id").is_none()).count();
    assert_eq!(stateless, 16 * 4);
}

#[tokio::test]
async fn a_full_queue_drops_entries_and_counts_them_without_failing_an_act() {
    let dir = tempfile::tempdir().unwrap();
    let app = std::sync::Arc::new(spawn_app_with(logging(dir.path(), 1 << 20, 1)).await);
    let mut tasks = Vec::new();
    for worker in 0..32u64 {
        let app = app.clone();
        tasks.push(tokio::spawn(async move {
            for i in 0..40u64 {
                let a = app
                    .post(
                        "/v1/act",
                        &json!({"state": [2.0, 1.0], "budget": 0.2, "seed": worker * 1000 + i}),
                    )
                    .await;
                assert_eq!(a.status, StatusCode::OK, "{}", a.body);
            }
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let decided = counter_total(&app, "bftq_decisions_total").await;
    let dropped = counter_total(&app, "bftq_decision_log_dropped_total").await;
    let app = std::sync::Arc::into_inner(app).unwrap();
    app.stop().await;
    let written: usize = read_log(dir.path()).iter().map(|(_, l)| l.len()).sum();
    assert_eq!(decided, 32.0 * 40.0);
    assert_eq!(
        written as f64 + dropped,
        decided,
        "written {written}, dropped {dropped}"
    );
}

#[tokio::test]
async fn a_log_directory_that_cannot_be_written_stops_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let settings = logging(&file.join("log"), 1 << 20, 16);
    let err = bftq::server::AppState::new(crate::helpers::model().clone(), settings).unwrap_err();
    assert!(err.to_string().contains("--decision-log"), "{err}");
}
