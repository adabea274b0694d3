//! SIGHUP on a real `bftq serve --models DIR`: new files are loaded, a bad
//! file changes nothing (and is logged with its cause), a removed file's
//! model is dropped once its episodes end.

use std::process::{Command, Stdio};
use std::time::Duration;

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TOKEN, eventually, model, other_model, spawn_serve};
use crate::process::{bftq, wait};

fn hangup(pid: u32) {
    let sent = Command::new("kill").args(["-HUP", &pid.to_string()]).status().unwrap();
    assert!(sent.success());
}

/// `GET /v1/admin/models`: every model's (fingerprint, live episodes, retiring).
async fn models(client: &reqwest::Client, base: &str) -> Vec<(String, u64, bool)> {
    let body: Value = client
        .get(format!("{base}/v1/admin/models"))
        .bearer_auth(TOKEN)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    body["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["fingerprint"].as_str().unwrap().to_string(),
                m["live_episodes"].as_u64().unwrap(),
                m["retiring"].as_bool().unwrap(),
            )
        })
        .collect()
}

#[tokio::test]
async fn sighup_rereads_the_models_directory() {
    let dir = tempfile::tempdir().unwrap();
    let models_dir = dir.path().join("models");
    std::fs::create_dir(&models_dir).unwrap();
    model().save(&models_dir.join("a.bftq")).unwrap();
    let log = dir.path().join("stderr.log");
    let (mut child, addr, line) = spawn_serve(
        bftq()
            .args(["serve", "--addr", "127.0.0.1:0", "--workers", "1"])
            .arg("--models")
            .arg(&models_dir)
            .env("BFTQ_ADMIN_TOKEN", TOKEN)
            .stderr(Stdio::from(std::fs::File::create(&log).unwrap())),
    );
    let (a, b) = (model().fingerprint().unwrap(), other_model().fingerprint().unwrap());
    assert!(line.contains(&format!("model {a}")), "{line}");
    let (client, base) = (reqwest::Client::new(), format!("http://{addr}"));
    let created: Value = client
        .post(format!("{base}/v1/episodes"))
        .json(&json!({ "budget": 0.2, "seed": 3 }))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = created["episode_id"].as_str().unwrap().to_string();
    let act = |step: u64| {
        let (client, base, id) = (client.clone(), base.clone(), id.clone());
        async move {
            let r = client
                .post(format!("{base}/v1/episodes/{id}/act"))
                .json(&json!({ "state": [0.0, 0.0], "step": step }))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::OK);
            r.json::<Value>().await.unwrap()
        }
    };
    assert_eq!(act(0).await["model_version"], a.as_str());

    // B arrives the way an operator copies it (under another name, then
    // renamed), and a bad file beside it.
    other_model().save(&models_dir.join("b.bftq.part")).unwrap();
    std::fs::rename(models_dir.join("b.bftq.part"), models_dir.join("b.bftq")).unwrap();
    std::fs::write(models_dir.join("bad.bftq"), b"not a model at all").unwrap();
    hangup(child.id());
    let two = eventually(Duration::from_secs(10), || async {
        models(&client, &base).await.len() == 2
    })
    .await;
    assert!(two, "B was not loaded: {:?}", models(&client, &base).await);
    assert_eq!(
        models(&client, &base).await,
        vec![(a.clone(), 1, false), (b.clone(), 0, false)]
    );
    let logged = std::fs::read_to_string(&log).unwrap();
    assert!(
        logged
            .lines()
            .any(|l| l.contains("bad.bftq") && l.contains("not a bftq model file")),
        "the bad file's cause is not in the log:\n{logged}"
    );

    // A's file goes while its episode lives: A is retiring, the episode
    // goes on with A, and A is dropped once it ends.
    let switched = client
        .put(format!("{base}/v1/admin/active"))
        .bearer_auth(TOKEN)
        .json(&json!({ "fingerprint": b }))
        .send()
        .await
        .unwrap();
    assert_eq!(switched.status(), StatusCode::OK);
    std::fs::remove_file(models_dir.join("a.bftq")).unwrap();
    hangup(child.id());
    let retiring = eventually(Duration::from_secs(10), || async {
        models(&client, &base).await.first().is_some_and(|m| m.2)
    })
    .await;
    assert!(retiring, "{:?}", models(&client, &base).await);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(
        models(&client, &base).await.len(),
        2,
        "A was dropped with a live episode"
    );
    assert_eq!(act(1).await["model_version"], a.as_str());
    let ended = client.delete(format!("{base}/v1/episodes/{id}")).send().await.unwrap();
    assert_eq!(ended.status(), StatusCode::NO_CONTENT);
    let dropped = eventually(Duration::from_secs(10), || async {
        models(&client, &base).await == vec![(b.clone(), 0, false)]
    })
    .await;
    assert!(dropped, "{:?}", models(&client, &base).await);

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = wait(&mut child, Duration::from_secs(10)).expect("no exit after SIGTERM");
    assert!(status.success(), "{status:?}");
}
