//! `cargo bench --bench router`: what the server's own code costs per
//! request, without the network: the router with all its middleware (the
//! one `bftq serve` runs, on the default model) called in process, body
//! collected, for `GET /health`, `POST /v1/act` and
//! `POST /v1/episodes/{id}/act` (on 1,024 episodes taken in turn).
//!
//! The load benchmark (`benches/serve/run.sh`) measures the whole server; the
//! difference is the kernel and hyper. Figures are ns per request, medians
//! of `BFTQ_BENCH_RUNS` runs (default 7): the machine is shared and noisy.
//! `BFTQ_BENCH_ONLY=episode` (or `health`, `act`) times one request alone,
//! for a profiler.
#![allow(clippy::unwrap_used, reason = "a benchmark aborts on any error")]

mod common;

use std::hint::black_box;
use std::time::Instant;

use axum::body::{Body, to_bytes};
use axum::http::{Method, Request, StatusCode};
use bftq::server::{AppState, Settings, app, embedded_model};
use tower::ServiceExt;

const PER_RUN: usize = 50_000;
const EPISODES: usize = 1024;

fn request(method: Method, path: &str, body: &'static str) -> Request<Body> {
    Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json")
        .body(Body::from(body))
        .unwrap()
}

async fn call(router: &axum::Router, req: Request<Body>) -> (StatusCode, axum::body::Bytes) {
    let response = router.clone().oneshot(req).await.unwrap();
    let status = response.status();
    (status, to_bytes(response.into_body(), usize::MAX).await.unwrap())
}

/// Median ns per request of `make(i)` for i = 0, 1, ...
async fn time(runs: usize, router: &axum::Router, make: impl Fn(usize) -> Request<Body>) -> f64 {
    let mut per_run = Vec::new();
    for _ in 0..runs {
        let t = Instant::now();
        for i in 0..PER_RUN {
            let (status, body) = call(router, make(i)).await;
            assert!(status.is_success(), "{status}: {body:?}");
            black_box(body);
        }
        per_run.push(t.elapsed().as_nanos() as f64 / PER_RUN as f64);
    }
    common::median(per_run)
}

fn main() {
    let runs = common::runs(7);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let state = AppState::new(embedded_model().unwrap(), Settings::default()).unwrap();
        let router = app(state);
        let mut paths = Vec::new();
        for _ in 0..EPISODES {
            let (status, body) = call(&router, request(Method::POST, "/v1/episodes", r#"{"budget": 0.2}"#)).await;
            assert_eq!(status, StatusCode::CREATED);
            let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
            paths.push(format!("/v1/episodes/{}/act", v["episode_id"].as_str().unwrap()));
        }
        let only = std::env::var("BFTQ_BENCH_ONLY").ok();
        let wanted = |name: &str| only.as_deref().is_none_or(|o| o == name);
        let nothing = f64::NAN;
        let health = if wanted("health") {
            time(runs, &router, |_| request(Method::GET, "/health", "")).await
        } else {
            nothing
        };
        let act = if wanted("act") {
            time(runs, &router, |_| {
                request(Method::POST, "/v1/act", r#"{"state": [0, 0], "budget": 0.2}"#)
            })
            .await
        } else {
            nothing
        };
        let episode = if wanted("episode") {
            time(runs, &router, |i| {
                request(Method::POST, &paths[i % EPISODES], r#"{"state": [0, 0]}"#)
            })
            .await
        } else {
            nothing
        };
        println!("the router in process (no network), ns per request, median of {runs} runs:");
        println!("  GET /health                 {health:8.0}");
        println!(
            "  POST /v1/act                {act:8.0}   ({:+.0} beyond /health)",
            act - health
        );
        println!(
            "  POST /v1/episodes/{{id}}/act  {episode:8.0}   ({:+.0} beyond /health)",
            episode - health
        );
    });
}
