//! `bftq serve` as a real process: start, answer, stop on SIGTERM; bad
//! settings exit at once with one line.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn bftq() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_bftq"));
    for var in [
        "BFTQ_MODEL",
        "BFTQ_ADDR",
        "BFTQ_MODE",
        "BFTQ_WORKERS",
        "BFTQ_LOG",
        "BFTQ_STORE",
        "BFTQ_STORE_PREFIX",
        "BFTQ_MODELS",
        "BFTQ_ACTIVE",
        "BFTQ_ADMIN_TOKEN",
    ] {
        c.env_remove(var);
    }
    c
}

/// Waits for `child` to exit, for at most `limit`.
pub fn wait(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    None
}

/// The test model in a file (the directory goes when dropped).
fn saved_model() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.bftq");
    crate::helpers::model().save(&path).unwrap();
    let path = path.to_str().unwrap().to_string();
    (dir, path)
}

#[tokio::test]
async fn serve_answers_and_stops_cleanly_on_sigterm() {
    let (_dir, path) = saved_model();
    let (mut child, addr, line) = crate::helpers::spawn_serve(
        bftq()
            .args(["serve", "--addr", "127.0.0.1:0", "--workers", "1"])
            .env("BFTQ_MODEL", &path)
            .env("BFTQ_EPISODE_TTL", "60")
            .stderr(Stdio::null()),
    );
    let fingerprint = crate::helpers::model().fingerprint().unwrap();
    assert!(line.contains(&format!("model {fingerprint}")), "{line}");

    let client = reqwest::Client::new();
    let health = client.get(format!("http://{addr}/health")).send().await.unwrap();
    assert_eq!(health.status(), reqwest::StatusCode::OK);
    let model: serde_json::Value = client
        .get(format!("http://{addr}/v1/model"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(model["state_dim"], 2);
    assert_eq!(
        model["actions"],
        serde_json::json!(["move_right", "move_bottom", "dont_move"])
    );

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = wait(&mut child, Duration::from_secs(10)).expect("no exit 10 s after SIGTERM");
    assert!(status.success(), "{status:?}");
}

fn fails_with_one_line(args: &[&str], expected: &str) {
    let out = bftq().args(args).stdout(Stdio::null()).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(expected), "{stderr}");
}

#[test]
fn a_bad_model_or_address_exits_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.bftq");
    std::fs::write(&junk, b"not a model").unwrap();
    let junk = junk.to_str().unwrap();
    fails_with_one_line(&["serve", "--model", junk, "--addr", "127.0.0.1:0"], "not a bftq model");
    fails_with_one_line(&["serve", "--model", "/nonexistent/m.bftq"], "/nonexistent/m.bftq");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let empty = empty.to_str().unwrap();
    fails_with_one_line(
        &["serve", "--models", empty, "--addr", "127.0.0.1:0"],
        "no *.bftq file in it",
    );
    fails_with_one_line(&["serve", "--models", dir.path().to_str().unwrap()], "not a bftq model");
    let unknown = ["serve", "--addr", "127.0.0.1:0", "--active", "0123456789abcdef"];
    fails_with_one_line(&unknown, "--active 0123456789abcdef: no such model loaded");
    let bad_token = ["serve", "--addr", "127.0.0.1:0", "--admin-token", "two words"];
    fails_with_one_line(&bad_token, "admin token");
    let (_dir, good) = saved_model();
    let no_address = ["serve", "--model", &good, "--addr", "no-such-address"];
    fails_with_one_line(&no_address, "cannot listen on no-such-address");
    let no_room = [
        "serve",
        "--model",
        &good,
        "--addr",
        "127.0.0.1:0",
        "--max-episodes",
        "0",
    ];
    fails_with_one_line(&no_room, "max episodes");
    // A store that is not one, and a Redis that does not answer.
    let no_store = [
        "serve",
        "--model",
        &good,
        "--addr",
        "127.0.0.1:0",
        "--store",
        "postgres://x",
    ];
    fails_with_one_line(&no_store, "expected memory or redis://");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("redis://127.0.0.1:{port}");
    let no_redis = ["serve", "--model", &good, "--addr", "127.0.0.1:0", "--store", &url];
    fails_with_one_line(
        &no_redis,
        &format!("cannot open the episode store: the episode store is unavailable: {url}"),
    );
    let bad_prefix = [
        "serve",
        "--model",
        &good,
        "--addr",
        "127.0.0.1:0",
        "--store",
        &url,
        "--store-prefix",
        "a:b",
    ];
    fails_with_one_line(&bad_prefix, "--store-prefix");
}
