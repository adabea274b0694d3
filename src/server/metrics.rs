//! The server's Prometheus metrics, rendered by `GET /metrics`.
//!
//! | name | type | labels | counts |
//! |---|---|---|---|
//! | `bftq_http_requests_total` | counter | `route`, `method`, `status` | answers sent |
//! | `bftq_http_request_duration_seconds` | histogram | `route`, `method`, `status` | seconds from the request to the answer's head |
//! | `bftq_live_episodes` | gauge | | live episodes, when scraped |
//! | `bftq_decisions_total` | counter | `action` (its name), `model` | decisions made, stateless and in episodes (a retried step replays one: not counted) |
//! | `bftq_infeasible_decisions_total` | counter | `model` | decisions where no action met the budget |
//! | `bftq_clamped_budgets_total` | counter | `model` | decisions whose budget was above the model's grid |
//! | `bftq_model_info` | gauge | `fingerprint`, `algorithm`, `mode` | 1 while the model is loaded, 0 once dropped |
//! | `bftq_model_share` | gauge | `fingerprint` | the share of new episodes the model gets (1 − the canary's share for the active model) |
//! | `bftq_episodes_completed_total` | counter | `model` | episodes ended by a feedback with `done` |
//! | `bftq_episodes_over_budget_total` | counter | `model` | of those, the episodes whose reported cost exceeded their starting budget |
//! | `bftq_episode_overspend` | histogram | `model` | reported cost − starting budget of each episode ended by feedback |
//! | `bftq_decision_log_lines_total` | counter | `kind` (`decision`, `feedback`) | lines written to the decision log |
//! | `bftq_decision_log_dropped_total` | counter | | decision-log entries dropped (its queue full) |
//! | `bftq_decision_log_errors_total` | counter | | decision-log writes that failed (the line is lost) |
//! | `bftq_store_call_duration_seconds` | histogram | `op`, `store` | seconds per episode-store call (`start`, `act`, `get`, `end`, `feedback`, `live`, `ready`) |
//! | `bftq_store_errors_total` | counter | `kind` | store failures: `unavailable`, `corrupt` |
//!
//! `route` is the matched path template (`/v1/episodes/{id}/act`), never the
//! raw path, or `unmatched` for an unknown path; `method` is one of the
//! standard methods or `other`. Both keep the number of series bounded;
//! `model` is a fingerprint, one per model loaded in the process's life.
//!
//! Each server has its own registry: a `PrometheusRecorder` that is *not*
//! installed as the process-wide `metrics` recorder, so that servers in one
//! process (the API tests start many) count apart. Series are registered once
//! and their handles cached: a request costs a read lock, a map look-up, an
//! atomic add and a histogram sample.

use std::collections::HashMap;
use std::fmt;
use std::sync::{PoisonError, RwLock};
use std::time::{Duration, Instant};

use axum::extract::{MatchedPath, Request, State};
use axum::http::{Method, StatusCode};
use axum::middleware::Next;
use axum::response::Response;
use metrics::{Counter, Gauge, Histogram, Key, KeyName, Label, Level, Metadata, Recorder, Unit};
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle, PrometheusRecorder};

use super::config::ServerError;

/// The media type of the Prometheus text exposition format.
pub(crate) const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

const REQUESTS: &str = "bftq_http_requests_total";
const DURATION: &str = "bftq_http_request_duration_seconds";
const LIVE: &str = "bftq_live_episodes";
const DECISIONS: &str = "bftq_decisions_total";
const INFEASIBLE: &str = "bftq_infeasible_decisions_total";
const CLAMPED: &str = "bftq_clamped_budgets_total";
const MODEL_INFO: &str = "bftq_model_info";
const MODEL_SHARE: &str = "bftq_model_share";
const COMPLETED: &str = "bftq_episodes_completed_total";
const OVER_BUDGET: &str = "bftq_episodes_over_budget_total";
const OVERSPEND: &str = "bftq_episode_overspend";
const LOG_LINES: &str = "bftq_decision_log_lines_total";
const LOG_DROPPED: &str = "bftq_decision_log_dropped_total";
const LOG_ERRORS: &str = "bftq_decision_log_errors_total";
const STORE_DURATION: &str = "bftq_store_call_duration_seconds";
const STORE_ERRORS: &str = "bftq_store_errors_total";

/// The episode store's calls, as `bftq_store_call_duration_seconds` labels them.
pub(crate) const STORE_OPS: [&str; 7] = ["start", "act", "get", "end", "feedback", "live", "ready"];
/// The store failures `bftq_store_errors_total` counts (the others are
/// answers: an unknown episode, a step conflict...).
const STORE_ERROR_KINDS: [&str; 2] = ["unavailable", "corrupt"];

/// Upper bounds of the latency buckets, in seconds: an act takes tens of
/// µs, a request held by a slow client up to the timeout.
const BUCKETS: &[f64] = &[
    0.000_05, 0.000_1, 0.000_25, 0.000_5, 0.001, 0.002_5, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];

/// Upper bounds of the overspend buckets (cost − budget): symmetric around
/// 0, finer near it, where a budget is met or just missed.
const OVERSPEND_BUCKETS: &[f64] = &[
    -1.0, -0.5, -0.2, -0.1, -0.05, -0.02, -0.01, 0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0,
];

const METHODS: [&str; 10] = [
    "GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "CONNECT", "TRACE", "other",
];

const UNMATCHED: &str = "unmatched";

static METADATA: Metadata<'static> = Metadata::new(module_path!(), Level::INFO, Some(module_path!()));

/// The series of one (route, method, status).
#[derive(Clone)]
struct HttpSeries {
    requests: Counter,
    duration: Histogram,
}

/// The series of one model: its decisions, and what it is.
#[derive(Debug)]
pub(crate) struct ModelSeries {
    /// One per action index.
    decisions: Vec<Counter>,
    infeasible: Counter,
    clamped: Counter,
    completed: Counter,
    over_budget: Counter,
    overspend: Histogram,
    info: Gauge,
    share: Gauge,
}

impl ModelSeries {
    /// Counts one decision.
    pub(crate) fn decided(&self, decision: &crate::policy::Decision) {
        if let Some(c) = self.decisions.get(decision.action) {
            c.increment(1);
        }
        if decision.infeasible {
            self.infeasible.increment(1);
        }
        if decision.budget_clamped {
            self.clamped.increment(1);
        }
    }

    /// Counts an episode its controller ended by feedback.
    pub(crate) fn completed(&self, outcome: &super::store::Outcome) {
        self.completed.increment(1);
        if let Some(budget) = outcome.budget {
            let over = outcome.cost - budget;
            self.overspend.record(over);
            if over > 1e-12 {
                self.over_budget.increment(1);
            }
        }
    }

    /// The share of new episodes the model gets.
    pub(crate) fn set_share(&self, share: f64) {
        self.share.set(share);
    }

    /// The model was dropped.
    pub(crate) fn dropped(&self) {
        self.info.set(0.0);
        self.share.set(0.0);
    }
}

/// One server's metrics.
pub(crate) struct Metrics {
    recorder: PrometheusRecorder,
    handle: PrometheusHandle,
    /// The route templates; an index past the end is `unmatched`.
    routes: Vec<&'static str>,
    /// Keyed by [`series_key`].
    http: RwLock<HashMap<u32, HttpSeries>>,
    live: Gauge,
    /// The `mode` label of `bftq_model_info`.
    mode: String,
    /// One per [`STORE_OPS`].
    store_duration: Vec<Histogram>,
    /// One per [`STORE_ERROR_KINDS`].
    store_errors: Vec<Counter>,
}

impl fmt::Debug for Metrics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Metrics")
            .field("routes", &self.routes)
            .finish_non_exhaustive()
    }
}

impl Metrics {
    /// A registry for a server answering `routes` (path templates), its
    /// decisions made in `mode`, its episodes in `store` (`memory` or
    /// `redis`).
    pub(crate) fn new(routes: &[&'static str], mode: &str, store: &'static str) -> Result<Self, ServerError> {
        let recorder = PrometheusBuilder::new()
            .set_buckets_for_metric(Matcher::Full(DURATION.to_string()), BUCKETS)
            .and_then(|b| b.set_buckets_for_metric(Matcher::Full(STORE_DURATION.to_string()), BUCKETS))
            .and_then(|b| b.set_buckets_for_metric(Matcher::Full(OVERSPEND.to_string()), OVERSPEND_BUCKETS))
            .map_err(|e| ServerError::Config(format!("cannot set up the metrics: {e}")))?
            .build_recorder();
        describe(&recorder);
        let counter = |name: &'static str, labels: Vec<Label>| {
            recorder.register_counter(&Key::from_parts(name, labels), &METADATA)
        };
        let live = recorder.register_gauge(&Key::from_name(LIVE), &METADATA);
        let mut unique: Vec<&'static str> = Vec::new();
        for r in routes {
            if !unique.contains(r) {
                unique.push(r);
            }
        }
        let store_duration = STORE_OPS
            .iter()
            .map(|op| {
                let labels = vec![Label::new("op", *op), Label::new("store", store)];
                recorder.register_histogram(&Key::from_parts(STORE_DURATION, labels), &METADATA)
            })
            .collect();
        let store_errors = STORE_ERROR_KINDS
            .iter()
            .map(|kind| counter(STORE_ERRORS, vec![Label::new("kind", *kind)]))
            .collect();
        Ok(Metrics {
            store_duration,
            store_errors,
            handle: recorder.handle(),
            recorder,
            routes: unique,
            http: RwLock::new(HashMap::new()),
            live,
            mode: mode.to_string(),
        })
    }

    /// The series of the model `fingerprint` (registered once: the same
    /// model loaded again counts on).
    pub(crate) fn model_series(&self, fingerprint: &str, algorithm: &str, actions: &[String]) -> ModelSeries {
        let model = || Label::new("model", fingerprint.to_string());
        let counter = |name: &'static str, mut labels: Vec<Label>| {
            labels.push(model());
            self.recorder
                .register_counter(&Key::from_parts(name, labels), &METADATA)
        };
        let info = [
            ("fingerprint", fingerprint),
            ("algorithm", algorithm),
            ("mode", &self.mode),
        ]
        .map(|(k, v)| Label::new(k, v.to_string()));
        let info = self
            .recorder
            .register_gauge(&Key::from_parts(MODEL_INFO, info.to_vec()), &METADATA);
        info.set(1.0);
        let share = vec![Label::new("fingerprint", fingerprint.to_string())];
        ModelSeries {
            decisions: actions
                .iter()
                .map(|a| counter(DECISIONS, vec![Label::new("action", a.clone())]))
                .collect(),
            infeasible: counter(INFEASIBLE, vec![]),
            clamped: counter(CLAMPED, vec![]),
            completed: counter(COMPLETED, vec![]),
            over_budget: counter(OVER_BUDGET, vec![]),
            overspend: self
                .recorder
                .register_histogram(&Key::from_parts(OVERSPEND, vec![model()]), &METADATA),
            info,
            share: self
                .recorder
                .register_gauge(&Key::from_parts(MODEL_SHARE, share), &METADATA),
        }
    }

    /// The decision log's series.
    pub(crate) fn log_series(&self) -> super::decision_log::LogSeries {
        let counter = |name: &'static str, labels: Vec<Label>| {
            self.recorder
                .register_counter(&Key::from_parts(name, labels), &METADATA)
        };
        super::decision_log::LogSeries {
            written: ["decision", "feedback"].map(|k| counter(LOG_LINES, vec![Label::new("kind", k)])),
            dropped: counter(LOG_DROPPED, vec![]),
            errors: counter(LOG_ERRORS, vec![]),
        }
    }

    /// The index of a route template (`routes.len()` for none or unknown).
    fn route_index(&self, route: Option<&str>) -> usize {
        route
            .and_then(|r| self.routes.iter().position(|known| *known == r))
            .unwrap_or(self.routes.len())
    }

    /// Counts one answer.
    fn answered(&self, route: usize, method: usize, status: StatusCode, elapsed: Duration) {
        let key = series_key(route, method, status);
        let seconds = elapsed.as_secs_f64();
        // The handles are used under the read lock: no clone, no refcount
        // traffic on the hot path.
        if let Some(s) = self.http.read().unwrap_or_else(PoisonError::into_inner).get(&key) {
            s.requests.increment(1);
            s.duration.record(seconds);
            return;
        }
        let fresh = self.register_http(route, method, status);
        let mut map = self.http.write().unwrap_or_else(PoisonError::into_inner);
        let s = map.entry(key).or_insert(fresh);
        s.requests.increment(1);
        s.duration.record(seconds);
    }

    fn register_http(&self, route: usize, method: usize, status: StatusCode) -> HttpSeries {
        let labels = vec![
            Label::from_static_parts("route", self.routes.get(route).copied().unwrap_or(UNMATCHED)),
            Label::from_static_parts("method", METHODS[method]),
            Label::new("status", status.as_u16().to_string()),
        ];
        HttpSeries {
            requests: self
                .recorder
                .register_counter(&Key::from_parts(REQUESTS, labels.clone()), &METADATA),
            duration: self
                .recorder
                .register_histogram(&Key::from_parts(DURATION, labels), &METADATA),
        }
    }

    /// Times one call of the episode store and counts its failure, if any.
    pub(crate) fn store_call(&self, op: &'static str, elapsed: Duration, error: Option<&super::StoreError>) {
        if let Some(h) = STORE_OPS
            .iter()
            .position(|o| *o == op)
            .and_then(|i| self.store_duration.get(i))
        {
            h.record(elapsed.as_secs_f64());
        }
        let kind = error.map(super::StoreError::kind);
        if let Some(c) = kind
            .and_then(|k| STORE_ERROR_KINDS.iter().position(|e| *e == k))
            .and_then(|i| self.store_errors.get(i))
        {
            c.increment(1);
        }
    }

    /// Every metric in the Prometheus text format, with `live` episodes
    /// (none: the gauge keeps its last value).
    pub(crate) fn render(&self, live: Option<usize>) -> String {
        if let Some(live) = live {
            self.live.set(live as f64);
        }
        self.handle.render()
    }

    /// Folds the latency samples recorded since the last call into their
    /// histograms (else they pile up between scrapes).
    pub(crate) fn upkeep(&self) {
        self.handle.run_upkeep();
    }
}

fn describe(recorder: &PrometheusRecorder) {
    let help: [(&'static str, Option<Unit>, &'static str); 16] = [
        (
            COMPLETED,
            Some(Unit::Count),
            "Episodes ended by a feedback with done, by model.",
        ),
        (
            OVER_BUDGET,
            Some(Unit::Count),
            "Episodes ended by feedback whose reported cost exceeded their starting budget, by model.",
        ),
        (
            OVERSPEND,
            None,
            "Reported cost minus starting budget of the episodes ended by feedback, by model.",
        ),
        (
            LOG_LINES,
            Some(Unit::Count),
            "Lines written to the decision log, by kind.",
        ),
        (
            LOG_DROPPED,
            Some(Unit::Count),
            "Decision-log entries dropped because its queue was full.",
        ),
        (
            LOG_ERRORS,
            Some(Unit::Count),
            "Decision-log writes that failed (the line is lost; see the server's log).",
        ),
        (
            REQUESTS,
            Some(Unit::Count),
            "HTTP answers by route template, method and status.",
        ),
        (
            DURATION,
            Some(Unit::Seconds),
            "HTTP request latency by route template, method and status.",
        ),
        (
            LIVE,
            Some(Unit::Count),
            "Episodes started and neither ended nor expired.",
        ),
        (
            DECISIONS,
            Some(Unit::Count),
            "Decisions made (stateless and episode acts) by sampled action and model.",
        ),
        (
            INFEASIBLE,
            Some(Unit::Count),
            "Decisions for which no action was expected to meet the budget, by model.",
        ),
        (
            CLAMPED,
            Some(Unit::Count),
            "Decisions whose budget was above the model's grid and lowered to its top, by model.",
        ),
        (
            MODEL_INFO,
            None,
            "A model of this server: 1 while loaded, 0 once dropped.",
        ),
        (
            MODEL_SHARE,
            None,
            "The share of new episodes a model gets (active and canary).",
        ),
        (
            STORE_DURATION,
            Some(Unit::Seconds),
            "Episode store call latency by operation and store (memory or redis).",
        ),
        (
            STORE_ERRORS,
            Some(Unit::Count),
            "Episode store failures by kind: unavailable (Redis unreachable or slow), corrupt (an unreadable record).",
        ),
    ];
    for (name, unit, text) in help {
        let name = KeyName::from_const_str(name);
        if [DURATION, STORE_DURATION, OVERSPEND].contains(&name.as_str()) {
            recorder.describe_histogram(name, unit, text.into());
        } else if [LIVE, MODEL_INFO, MODEL_SHARE].contains(&name.as_str()) {
            recorder.describe_gauge(name, unit, text.into());
        } else {
            recorder.describe_counter(name, unit, text.into());
        }
    }
}

/// (route, method, status) in one integer.
fn series_key(route: usize, method: usize, status: StatusCode) -> u32 {
    ((route as u32 & 0xff) << 24) | ((method as u32 & 0xff) << 16) | u32::from(status.as_u16())
}

fn method_index(method: &Method) -> usize {
    METHODS
        .iter()
        .position(|m| *m == method.as_str())
        .unwrap_or(METHODS.len() - 1)
}

/// The middleware: times every request and counts its answer under its
/// route template.
pub(crate) async fn track(State(metrics): State<std::sync::Arc<Metrics>>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let route = metrics.route_index(req.extensions().get::<MatchedPath>().map(MatchedPath::as_str));
    let method = method_index(req.method());
    let response = next.run(req).await;
    metrics.answered(route, method, response.status(), start.elapsed());
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics() -> Metrics {
        let m = Metrics::new(&["/a", "/b/{id}", "/b/{id}"], "fitted", "memory");
        m.unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn answers_are_counted_by_template_method_and_status() {
        let m = metrics();
        let ms = Duration::from_millis(1);
        let answer = |route: Option<&str>, method: &Method, status| {
            m.answered(m.route_index(route), method_index(method), status, ms);
        };
        answer(Some("/b/{id}"), &Method::POST, StatusCode::OK);
        answer(Some("/b/{id}"), &Method::POST, StatusCode::OK);
        answer(None, &Method::GET, StatusCode::NOT_FOUND);
        answer(Some("/nope"), &Method::GET, StatusCode::NOT_FOUND);
        let brew = Method::from_bytes(b"BREW").unwrap_or(Method::GET);
        answer(Some("/a"), &brew, StatusCode::METHOD_NOT_ALLOWED);
        let series = m.model_series("f00", "bftq", &["left".into(), "right".into()]);
        series.set_share(0.9);
        let text = m.render(Some(3));
        for line in [
            r#"bftq_http_requests_total{route="/b/{id}",method="POST",status="200"} 2"#,
            r#"bftq_http_requests_total{route="unmatched",method="GET",status="404"} 2"#,
            r#"bftq_http_requests_total{route="/a",method="other",status="405"} 1"#,
            r#"bftq_http_request_duration_seconds_bucket{route="/b/{id}",method="POST",status="200",le="0.001"} 2"#,
            r#"bftq_http_request_duration_seconds_count{route="/b/{id}",method="POST",status="200"} 2"#,
            "bftq_live_episodes 3",
            r#"bftq_decisions_total{action="left",model="f00"} 0"#,
            r#"bftq_infeasible_decisions_total{model="f00"} 0"#,
            r#"bftq_model_info{fingerprint="f00",algorithm="bftq",mode="fitted"} 1"#,
            r#"bftq_model_share{fingerprint="f00"} 0.9"#,
            "# TYPE bftq_http_request_duration_seconds histogram",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} not in\n{text}");
        }
    }

    #[test]
    fn series_keys_are_distinct() {
        let a = series_key(1, 2, StatusCode::OK);
        assert_ne!(a, series_key(2, 1, StatusCode::OK));
        assert_ne!(a, series_key(1, 2, StatusCode::CREATED));
        assert_eq!(method_index(&Method::DELETE), 4);
    }
}
