//! `GET /metrics` after known traffic: the counts it caused, exactly.
//!
//! Every server has its own registry (no process-wide recorder), so a test
//! server's metrics hold its own traffic only, whatever else runs.

use std::collections::BTreeMap;
use std::time::Duration;

use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{TestApp, eventually, model, settings, spawn_app, spawn_app_with, states};

/// One scrape: each series (name and sorted labels, as `name{k="v",...}`)
/// and its value.
#[derive(Debug)]
struct Scrape(BTreeMap<String, f64>);

impl Scrape {
    /// The value of `name` with these labels; 0 when absent.
    fn get(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        self.0.get(&series(name, labels)).copied().unwrap_or(0.0)
    }

    /// `bftq_http_requests_total` of one route, method and status.
    fn requests(&self, route: &str, method: &str, status: u16) -> f64 {
        let status = status.to_string();
        let labels = [("route", route), ("method", method), ("status", status.as_str())];
        self.get("bftq_http_requests_total", &labels)
    }

    /// The series of `name`, whatever their labels.
    fn family(&self, name: &str) -> Vec<(&str, f64)> {
        self.0
            .iter()
            .filter(|(k, _)| k.split('{').next() == Some(name))
            .map(|(k, v)| (k.as_str(), *v))
            .collect()
    }
}

fn series(name: &str, labels: &[(&str, &str)]) -> String {
    let mut labels = labels.to_vec();
    labels.sort();
    let inner: Vec<String> = labels.iter().map(|(k, v)| format!("{k}=\"{v}\"")).collect();
    if inner.is_empty() {
        name.to_string()
    } else {
        format!("{name}{{{}}}", inner.join(","))
    }
}

/// Parses the text format: `name{k="v",...} value` lines; `#` lines and
/// blank ones are skipped. Label values here hold no quotes or escapes.
fn parse(text: &str) -> Scrape {
    let mut out = BTreeMap::new();
    for line in text.lines().filter(|l| !l.is_empty() && !l.starts_with('#')) {
        let (key, value) = line.rsplit_once(' ').unwrap_or_else(|| panic!("bad line {line:?}"));
        let value: f64 = value.parse().unwrap_or_else(|_| panic!("bad value in {line:?}"));
        let (name, labels) = match key.split_once('{') {
            None => (key, Vec::new()),
            Some((name, rest)) => {
                let rest = rest.strip_suffix('}').unwrap();
                let labels = rest
                    .split("\",")
                    .map(|kv| {
                        let (k, v) = kv.split_once("=\"").unwrap_or_else(|| panic!("bad label in {line:?}"));
                        (k, v.trim_end_matches('"'))
                    })
                    .collect();
                (name, labels)
            }
        };
        assert!(out.insert(series(name, &labels), value).is_none(), "{line:?} twice");
    }
    Scrape(out)
}

async fn scrape(app: &TestApp) -> Scrape {
    let response = app.client.get(app.url("/metrics")).send().await.unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(
        response.headers()["content-type"],
        "text/plain; version=0.0.4; charset=utf-8"
    );
    parse(&response.text().await.unwrap())
}

#[tokio::test]
async fn a_fresh_server_shows_its_model_and_zero_counts() {
    let app = spawn_app().await;
    let m = scrape(&app).await;
    let fingerprint = model().fingerprint().unwrap();
    let info = [
        ("fingerprint", fingerprint.as_str()),
        ("algorithm", "bftq"),
        ("mode", "fitted"),
    ];
    assert_eq!(m.get("bftq_model_info", &info), 1.0);
    assert_eq!(m.family("bftq_model_info").len(), 1);
    let by_model = [("model", fingerprint.as_str())];
    assert_eq!(m.get("bftq_model_share", &[("fingerprint", fingerprint.as_str())]), 1.0);
    for action in ["move_right", "move_bottom", "dont_move"] {
        let labels = [("action", action), ("model", fingerprint.as_str())];
        assert!(m.0.contains_key(&series("bftq_decisions_total", &labels)), "{m:?}");
        assert_eq!(m.get("bftq_decisions_total", &labels), 0.0);
    }
    assert_eq!(m.get("bftq_live_episodes", &[]), 0.0);
    assert_eq!(m.get("bftq_infeasible_decisions_total", &by_model), 0.0);
    assert_eq!(m.get("bftq_clamped_budgets_total", &by_model), 0.0);
    // A scrape is counted once it is answered: the first one saw nothing.
    assert!(m.family("bftq_http_requests_total").is_empty(), "{m:?}");
    assert_eq!(scrape(&app).await.requests("/metrics", "GET", 200), 1.0);
    app.stop().await;
}

#[tokio::test]
async fn known_traffic_gives_known_counts() {
    let app = spawn_app().await;
    for _ in 0..3 {
        assert_eq!(app.get("/health").await.status, StatusCode::OK);
    }
    let kept = app.create_episode(0.3, Some(1)).await;
    let ended = app.create_episode(0.5, None).await;
    assert_eq!(app.create_episode(0.1, Some(2)).await.len(), 32);
    // Decisions: four episode acts, one retry (a replay, not a decision),
    // two stateless acts (one with a budget above the grid), and two acts
    // refused before deciding.
    let mut decided: BTreeMap<String, f64> = BTreeMap::new();
    let (mut infeasible, mut clamped) = (0.0, 0.0);
    let mut count = |d: &serde_json::Value| {
        *decided
            .entry(d["action_name"].as_str().unwrap().to_string())
            .or_default() += 1.0;
        infeasible += f64::from(u8::from(d["infeasible"] == true));
        clamped += f64::from(u8::from(d["budget_clamped"] == true));
    };
    for (k, s) in states().iter().take(4).enumerate() {
        let a = app.act(&kept, s, Some(k as u64)).await;
        assert_eq!(a.status, StatusCode::OK, "{}", a.body);
        count(&a.body);
    }
    let retry = app.act(&kept, &states()[3], Some(3)).await;
    assert_eq!(retry.status, StatusCode::OK);
    for budget in [0.0, 50.0] {
        let a = app
            .post("/v1/act", &json!({ "state": [1.0, 1.0], "budget": budget, "seed": 3 }))
            .await;
        assert_eq!(a.status, StatusCode::OK);
        count(&a.body);
    }
    assert_eq!(
        app.act(&kept, &[1.0], None).await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(app.act(&kept, &states()[0], Some(9)).await.status, StatusCode::CONFLICT);
    // Errors under their route template, never the raw path.
    assert_eq!(
        app.delete(&format!("/v1/episodes/{ended}")).await.status,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        app.delete(&format!("/v1/episodes/{ended}")).await.status,
        StatusCode::CONFLICT
    );
    assert_eq!(app.get("/v1/episodes/nope").await.status, StatusCode::NOT_FOUND);
    assert_eq!(app.get(&format!("/v1/episodes/{kept}")).await.status, StatusCode::OK);
    assert_eq!(app.get("/no/such/path").await.status, StatusCode::NOT_FOUND);
    assert_eq!(app.get("/another/one").await.status, StatusCode::NOT_FOUND);
    let put = app.send(app.client.put(app.url("/health"))).await;
    assert_eq!(put.status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(app.post_raw("/v1/act", "{").await.status, StatusCode::BAD_REQUEST);

    let m = scrape(&app).await;
    let expected = [
        ("/health", "GET", 200, 3.0),
        ("/health", "PUT", 405, 1.0),
        ("/v1/episodes", "POST", 201, 3.0),
        ("/v1/episodes/{id}/act", "POST", 200, 5.0),
        ("/v1/episodes/{id}/act", "POST", 422, 1.0),
        ("/v1/episodes/{id}/act", "POST", 409, 1.0),
        ("/v1/episodes/{id}", "DELETE", 204, 1.0),
        ("/v1/episodes/{id}", "DELETE", 409, 1.0),
        ("/v1/episodes/{id}", "GET", 404, 1.0),
        ("/v1/episodes/{id}", "GET", 200, 1.0),
        ("/v1/act", "POST", 200, 2.0),
        ("/v1/act", "POST", 400, 1.0),
        ("unmatched", "GET", 404, 2.0),
    ];
    for (route, method, status, n) in expected {
        assert_eq!(m.requests(route, method, status), n, "{route} {method} {status}: {m:?}");
    }
    let total: f64 = m.family("bftq_http_requests_total").iter().map(|(_, v)| v).sum();
    assert_eq!(total, expected.iter().map(|e| e.3).sum::<f64>(), "{m:?}");
    // No series was made from a raw path.
    for (key, _) in m.family("bftq_http_requests_total") {
        assert!(
            !key.contains(&kept) && !key.contains("nope") && !key.contains("/no/"),
            "{key}"
        );
    }
    // The latency histogram counts the same requests.
    let health = [("route", "/health"), ("method", "GET"), ("status", "200")];
    assert_eq!(m.get("bftq_http_request_duration_seconds_count", &health), 3.0);
    let mut inf = health.to_vec();
    inf.push(("le", "+Inf"));
    assert_eq!(m.get("bftq_http_request_duration_seconds_bucket", &inf), 3.0);
    assert!(m.get("bftq_http_request_duration_seconds_sum", &health) > 0.0);

    let fingerprint = model().fingerprint().unwrap();
    let by_model = [("model", fingerprint.as_str())];
    for action in ["move_right", "move_bottom", "dont_move"] {
        let n = decided.get(action).copied().unwrap_or(0.0);
        let labels = [("action", action), ("model", fingerprint.as_str())];
        assert_eq!(m.get("bftq_decisions_total", &labels), n, "{action}");
    }
    assert_eq!(decided.values().sum::<f64>(), 6.0);
    assert_eq!(m.get("bftq_infeasible_decisions_total", &by_model), infeasible);
    assert_eq!(m.get("bftq_clamped_budgets_total", &by_model), clamped);
    assert!(clamped >= 1.0, "the budget of 50 was not clamped");
    assert_eq!(m.get("bftq_live_episodes", &[]), 2.0);
    app.stop().await;
}

#[tokio::test]
async fn answers_of_the_middleware_are_counted() {
    let app = spawn_app_with(bftq::server::Settings {
        concurrency: 1,
        request_timeout: Duration::from_secs(30),
        ..settings()
    })
    .await;
    // A request that holds the only slot: sent in part, never finished.
    let mut slow = std::net::TcpStream::connect(app.addr).unwrap();
    let head = "POST /v1/act HTTP/1.1\r\nhost: t\r\ncontent-length: 40\r\n\r\n{\"state\"";
    std::io::Write::write_all(&mut slow, head.as_bytes()).unwrap();
    // Every /health answer is tallied: until the load shedding refuses one,
    // then while the slot is held, then after it is freed.
    let (mut ok, mut refused) = (0.0, 0.0);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        match app.get("/health").await.status {
            StatusCode::OK => ok += 1.0,
            StatusCode::SERVICE_UNAVAILABLE => break refused += 1.0,
            other => panic!("{other}"),
        }
        assert!(tokio::time::Instant::now() < deadline, "never refused");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let again = app.get("/health").await;
    again.assert_error(StatusCode::SERVICE_UNAVAILABLE, "overloaded");
    refused += 1.0;
    drop(slow);
    let freed = eventually(Duration::from_secs(5), || async {
        app.get("/v1/model").await.status == StatusCode::OK
    })
    .await;
    assert!(freed, "the slot was not freed");
    for _ in 0..2 {
        assert_eq!(app.get("/health").await.status, StatusCode::OK);
        ok += 1.0;
    }
    let m = scrape(&app).await;
    assert_eq!(m.requests("/health", "GET", 503), refused, "{m:?}");
    assert_eq!(m.requests("/health", "GET", 200), ok, "{m:?}");
    assert!(m.requests("/v1/model", "GET", 200) >= 1.0, "{m:?}");
    app.stop().await;
}
