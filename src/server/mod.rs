//! The HTTP service: the v1 API of docs/formats.md §4 over a [`BudgetedPolicy`].
//!
//! - [`serve`] is `bftq serve`: settings ([`ServeArgs`], by flag or
//!   environment variable) are checked into a loaded model and a bound
//!   listener, then [`run`] serves until SIGTERM or Ctrl-C.
//! - [`run`] serves an [`AppState`] on a given listener until a given future
//!   completes, then drains (tests bind port 0 and stop it with a channel).
//! - [`app`] is the router with its middleware: request id (`x-request-id`,
//!   made if absent, echoed), a tracing span per request, a body limit (413),
//!   a timeout (408), a concurrency limit (503) and JSON errors for all of
//!   them ([`ApiError`]).
//! - [`routes`] is the route table: what the router registers (a test
//!   holds the two equal) and what the OpenAPI spec, `openapi/openapi.yaml`,
//!   is tested against.
//! - `GET /metrics` serves Prometheus metrics: requests and latency by route
//!   template and status, live episodes, decisions by action and model,
//!   infeasible decisions, clamped budgets, the models (the `metrics` module
//!   lists them).
//! - Models: a server holds a catalog of models keyed by fingerprint
//!   (`models`), changed by the admin API and SIGHUP (`lifecycle`); an
//!   episode is decided to its end by the model it started on.
//!
//! Episodes live in an [`EpisodeStore`]; the draw of an episode's step `k` is
//! `Rng::stream(seed, k)`, so decisions depend only on the model, the seed
//! and the states.
//!
//! [`BudgetedPolicy`]: crate::policy::BudgetedPolicy

mod answer;
mod config;
mod deadline;
mod decision_log;
mod domain;
mod error;
mod extract;
mod lifecycle;
mod metrics;
mod models;
mod paths;
mod routes;
mod state;
mod store;

pub use config::{ServeArgs, ServerError, Settings, embedded_model};
pub use decision_log::LogSettings;
pub use domain::{AdminToken, Budget, EpisodeId, InvalidBudget, InvalidEpisodeId};
pub use error::ApiError;
pub use extract::Json;
pub use lifecycle::ReloadReport;
pub use models::{ModelSet, ModelSource};
pub use state::{AppState, Shared};
pub use store::{
    Acted, Clock, Decide, EpisodeStore, EpisodeView, Episodes, FedBack, Feedback, ManualClock, ModelKey, Outcome,
    RedisStore, StoreConfig, StoreError, StoreSpec, SystemClock,
};

use std::future::{Future, IntoFuture};
use std::io::Write;

use axum::Router;
use axum::error_handling::HandleErrorLayer;
use axum::extract::{DefaultBodyLimit, Request};
use axum::serve::ListenerExt;
use tower::ServiceBuilder;
use tower::limit::GlobalConcurrencyLimitLayer;
use tower::load_shed::LoadShedLayer;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use config::Config;

/// Every route the server answers, as `(method, path template)` (a test
/// holds it equal to what the router registers). `GET` routes also answer
/// `HEAD`; any other method on a listed path is a 405, any other path a 404.
pub fn routes() -> &'static [(&'static str, &'static str)] {
    paths::ROUTES
}

/// The admin API's routes, which a server registers only when it has an
/// admin token ([`Settings::admin_token`]).
pub fn admin_routes() -> &'static [(&'static str, &'static str)] {
    paths::ADMIN_ROUTES
}

/// `bftq serve`: checks the settings, loads the models, binds, prints
/// `listening on http://ADDR (model FINGERPRINT, mode MODE)` on stdout (the
/// active model) and serves until SIGTERM or Ctrl-C; SIGHUP re-reads
/// `--models DIR`.
pub fn serve(args: ServeArgs) -> Result<(), ServerError> {
    let config = Config::from_args(args)?;
    let mut runtime = tokio::runtime::Builder::new_multi_thread();
    if let Some(n) = config.workers {
        runtime.worker_threads(n);
    }
    let runtime = runtime.enable_all().build().map_err(ServerError::Runtime)?;
    runtime.block_on(async move {
        let addr = config.listener.local_addr().map_err(ServerError::Serve)?;
        let listener = tokio::net::TcpListener::from_std(config.listener).map_err(ServerError::Serve)?;
        let state = AppState::open(config.models, config.settings).await?;
        // Before the line below: a signal right after it must find its handler.
        let shutdown = shutdown_signal()?;
        let reloads = reload_on_hangup(state.clone())?;
        let mut out = std::io::stdout().lock();
        let _ = writeln!(
            out,
            "listening on http://{addr} (model {}, mode {})",
            state.fingerprint(),
            state.settings().mode
        );
        let _ = out.flush();
        drop(out);
        let result = run(listener, state, shutdown).await;
        reloads.abort();
        result
    })
}

/// Re-reads `--models DIR` at every SIGHUP, logging what changed.
fn reload_on_hangup(state: AppState) -> Result<tokio::task::JoinHandle<()>, ServerError> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut hangup =
            signal(SignalKind::hangup()).map_err(|e| ServerError::Config(format!("cannot handle signals: {e}")))?;
        Ok(tokio::spawn(async move {
            while hangup.recv().await.is_some() {
                match state.reload().await {
                    Ok(report) => tracing::info!(
                        loaded = ?report.loaded,
                        failed = report.failed.len(),
                        retiring = ?report.retiring,
                        "models re-read"
                    ),
                    Err(e) => tracing::warn!("cannot re-read the models: {e}"),
                }
            }
        }))
    }
    #[cfg(not(unix))]
    {
        Ok(tokio::spawn(async move {
            let _ = state;
        }))
    }
}

/// Serves `state` on `listener` until `shutdown` completes, then stops
/// accepting, lets requests in flight finish (for at most the request
/// timeout and a second), writes out the decision log and returns.
pub async fn run(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let sweeper = tokio::spawn(sweep_forever(state.clone()));
    let state_for_close = state.clone();
    let upkeep = tokio::spawn(metrics_upkeep_forever(state.clone()));
    let grace = state.settings().request_timeout + std::time::Duration::from_secs(1);
    let (started_tx, started_rx) = tokio::sync::oneshot::channel::<()>();
    let signal = async move {
        shutdown.await;
        tracing::info!("shutting down");
        let _ = started_tx.send(());
    };
    let drain_deadline = async move {
        match started_rx.await {
            Ok(()) => tokio::time::sleep(grace).await,
            Err(_) => std::future::pending().await,
        }
    };
    let listener = listener.tap_io(|tcp| {
        // Small JSON answers: do not wait to fill a segment.
        let _ = tcp.set_nodelay(true);
    });
    let server = axum::serve(listener, app(state)).with_graceful_shutdown(signal);
    let result = tokio::select! {
        r = server.into_future() => r.map_err(ServerError::Serve),
        () = drain_deadline => {
            tracing::warn!("requests still running after {grace:?}: stopping anyway");
            Ok(())
        }
    };
    sweeper.abort();
    upkeep.abort();
    // Every answered decision is queued by now: write them out.
    let closing = state_for_close.clone();
    let _ = tokio::task::spawn_blocking(move || closing.close_decision_log()).await;
    result
}

/// The router with its middleware, outermost first: metrics, request id, tracing
/// span, request id echo, panic to 500, middleware errors to JSON, load
/// shedding over the concurrency limit, the request's deadline (the admin
/// API has its own: an upload is large and slow), body limit.
pub fn app(state: AppState) -> Router {
    let settings = state.settings().clone();
    let mut router = routes::router();
    if settings.admin_token.is_some() {
        router = router.merge(routes::admin_router());
    }
    let deadlines = deadline::DeadlineLayer {
        request: settings.request_timeout,
        admin: settings.admin_timeout,
    };
    let middleware = ServiceBuilder::new()
        // Outermost: it sees every answer, the middleware's own included.
        .layer(axum::middleware::from_fn_with_state(
            state.metrics.clone(),
            metrics::track,
        ))
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(request_span)
                // 500s are logged where they happen (ApiError); a 503 under
                // load is expected and must not flood the log.
                .on_failure(()),
        )
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(CatchPanicLayer::custom(error::from_panic))
        .layer(HandleErrorLayer::new(|err| async move { error::from_middleware(err) }))
        // Refuse at once rather than queue: a queued request would wait
        // outside the timeout, for ever.
        .layer(LoadShedLayer::new())
        // Global: a plain ConcurrencyLimitLayer would limit each route apart.
        .layer(GlobalConcurrencyLimitLayer::new(settings.concurrency))
        .layer(deadlines)
        .layer(DefaultBodyLimit::max(settings.body_limit));
    routes::with_fallbacks(router).layer(middleware).with_state(state)
}

fn request_span(req: &Request) -> tracing::Span {
    let id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("-");
    tracing::info_span!("request", request_id = %id, method = %req.method(), path = %req.uri().path())
}

/// Removes expired episodes every `sweep_every`, until aborted.
async fn sweep_forever(state: AppState) {
    // The first sweep one period after the start, not at once.
    let every = state.settings().sweep_every;
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + every, every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let removed = state.store().sweep();
        if removed > 0 {
            tracing::debug!(removed, "expired episodes removed");
        }
    }
}

/// Every second, until aborted: folds latency samples into their
/// histograms, and drops the models whose file left `--models DIR` once no
/// episode runs on them.
async fn metrics_upkeep_forever(state: AppState) {
    let mut tick = tokio::time::interval(std::time::Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        state.metrics.upkeep();
        state.drop_unused().await;
    }
}

/// Completes on SIGTERM (what `docker stop` sends) or Ctrl-C. The handlers
/// are installed now, not at the first poll.
fn shutdown_signal() -> Result<impl Future<Output = ()> + Send + 'static, ServerError> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let install = |kind| signal(kind).map_err(|e| ServerError::Config(format!("cannot handle signals: {e}")));
        let mut term = install(SignalKind::terminate())?;
        let mut int = install(SignalKind::interrupt())?;
        Ok(async move {
            tokio::select! {
                _ = term.recv() => {}
                _ = int.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(async {
            if tokio::signal::ctrl_c().await.is_err() {
                std::future::pending::<()>().await;
            }
        })
    }
}
