//! Episode expiry and the live-episode cap.

use std::sync::Arc;
use std::time::Duration;

use bftq::server::ManualClock;
use reqwest::StatusCode;

use crate::helpers::{TestApp, eventually, settings, spawn_app_with, spawn_app_with_clock};

fn short_lived(sweep_every: Duration) -> bftq::server::Settings {
    bftq::server::Settings {
        episode_ttl: Duration::from_secs(1),
        sweep_every,
        ..settings()
    }
}

/// `bftq_live_episodes` as `/metrics` shows it.
async fn live(app: &TestApp) -> f64 {
    let text = app.metrics_text().await;
    let line = text.lines().find(|l| l.starts_with("bftq_live_episodes ")).unwrap();
    line.split(' ').nth(1).unwrap().parse().unwrap()
}

#[tokio::test]
async fn idle_episodes_are_swept_after_the_ttl() {
    let clock = Arc::new(ManualClock::default());
    let app = spawn_app_with_clock(short_lived(Duration::from_millis(20)), clock.clone()).await;
    let id = app.create_episode(0.5, None).await;
    let path = format!("/v1/episodes/{id}");
    clock.advance(Duration::from_millis(900));
    assert_eq!(app.get(&path).await.status, StatusCode::OK);
    // Reading does not keep it alive: past the TTL of its creation, the
    // sweeper removes it, and the live count drops without any access to it.
    clock.advance(Duration::from_millis(200));
    let swept = eventually(Duration::from_secs(8), || async { live(&app).await == 0.0 }).await;
    assert!(swept, "episode still counted after the TTL");
    app.get(&path)
        .await
        .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
    app.act(&id, &[0.0, 0.0], None)
        .await
        .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
    app.stop().await;
}

#[tokio::test]
async fn expiry_is_also_checked_on_access() {
    // A sweeper that never runs in the test's time: only the lazy check can expire.
    let clock = Arc::new(ManualClock::default());
    let app = spawn_app_with_clock(short_lived(Duration::from_secs(3600)), clock.clone()).await;
    let id = app.create_episode(0.5, None).await;
    clock.advance(Duration::from_millis(1500));
    assert_eq!(live(&app).await, 1.0);
    app.act(&id, &[0.0, 0.0], None)
        .await
        .assert_error(StatusCode::NOT_FOUND, "unknown_episode");
    app.stop().await;
}

#[tokio::test]
async fn the_live_episode_cap_answers_503_and_ending_frees_a_slot() {
    let app = spawn_app_with(bftq::server::Settings {
        max_episodes: 3,
        ..settings()
    })
    .await;
    let mut ids = Vec::new();
    for _ in 0..3 {
        ids.push(app.create_episode(0.5, None).await);
    }
    let full = app.post("/v1/episodes", &serde_json::json!({ "budget": 0.5 })).await;
    let details = full.assert_error(StatusCode::SERVICE_UNAVAILABLE, "too_many_episodes");
    assert_eq!(details["max_episodes"], 3);
    // Ended episodes stop counting at once (and are still known as ended).
    assert_eq!(
        app.delete(&format!("/v1/episodes/{}", ids[0])).await.status,
        StatusCode::NO_CONTENT
    );
    app.create_episode(0.5, None).await;
    assert_eq!(app.get(&format!("/v1/episodes/{}", ids[0])).await.body["ended"], true);
    app.stop().await;
}
