//! What every handler shares: one `Arc` (axum clones the state for every
//! request).

use std::ops::Deref;
use std::sync::Arc;

use axum::body::Bytes;

use super::answer::ModelView;
use super::config::{ServerError, Settings};
use super::metrics::{Metrics, ModelLabels};
use super::store::{Clock, EpisodeStore, Episodes, StoreConfig, StoreError, StoreSpec, SystemClock};
use crate::model::Model;
use crate::policy::BudgetedPolicy;

/// The server's shared state: cloning it is one reference count.
#[derive(Debug, Clone)]
pub struct AppState(Arc<Shared>);

/// What [`AppState`] points to.
#[derive(Debug)]
pub struct Shared {
    pub(crate) policy: BudgetedPolicy,
    pub(crate) store: Episodes,
    pub(crate) settings: Settings,
    pub(crate) metrics: Arc<Metrics>,
    /// The `GET /v1/model` body, rendered once.
    pub(crate) model_json: Bytes,
    fingerprint: String,
}

impl Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

impl AppState {
    /// Checks `settings` and prepares to serve `model`, its episodes in
    /// memory (a Redis store is opened by [`AppState::open`]).
    pub fn new(model: Model, settings: Settings) -> Result<AppState, ServerError> {
        Self::with_clock(model, settings, Arc::new(SystemClock))
    }

    /// The same, with episodes expiring by `clock` (tests advance a
    /// [`super::ManualClock`] instead of sleeping).
    pub fn with_clock(model: Model, settings: Settings, clock: Arc<dyn Clock>) -> Result<AppState, ServerError> {
        if settings.store != StoreSpec::Memory {
            return Err(ServerError::Config(
                "a Redis episode store is opened with AppState::open".into(),
            ));
        }
        let fingerprint = model.fingerprint()?;
        let store = Episodes::Memory(EpisodeStore::with_clock(store_config(&settings), &fingerprint, clock));
        Self::assemble(model, settings, fingerprint, store)
    }

    /// Checks `settings` and prepares to serve `model`, with the episode
    /// store the settings name; a Redis store must answer now.
    pub async fn open(model: Model, settings: Settings) -> Result<AppState, ServerError> {
        settings.check()?;
        let fingerprint = model.fingerprint()?;
        let store = Episodes::open(
            &settings.store,
            store_config(&settings),
            &fingerprint,
            Arc::new(SystemClock),
        )
        .await
        .map_err(|e: StoreError| ServerError::Store(e.to_string()))?;
        Self::assemble(model, settings, fingerprint, store)
    }

    fn assemble(
        model: Model,
        settings: Settings,
        fingerprint: String,
        store: Episodes,
    ) -> Result<AppState, ServerError> {
        settings.check()?;
        let view = ModelView::new(&model, &fingerprint, settings.mode);
        let model_json = serde_json::to_vec(&view)
            .map_err(|e| ServerError::Config(format!("cannot render the model description: {e}")))?;
        let paths: Vec<&'static str> = super::paths::ROUTES.iter().map(|(_, path)| *path).collect();
        let labels = ModelLabels {
            fingerprint: &fingerprint,
            algorithm: &model.policy.algorithm().to_string(),
            mode: &settings.mode.to_string(),
            store: store.kind(),
        };
        let metrics = Metrics::new(&paths, model.policy.action_names(), labels)?;
        Ok(AppState(Arc::new(Shared {
            policy: model.policy,
            store,
            settings,
            metrics: Arc::new(metrics),
            model_json: Bytes::from(model_json),
            fingerprint,
        })))
    }
}

fn store_config(settings: &Settings) -> StoreConfig {
    StoreConfig {
        ttl: settings.episode_ttl,
        max_episodes: settings.max_episodes,
        sweep_every: settings.sweep_every,
    }
}

impl Shared {
    /// The served model's fingerprint (its `model_version`).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// The server's settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The episode store.
    pub fn store(&self) -> &Episodes {
        &self.store
    }

    /// Runs one call of the episode store, timed and counted in `/metrics`.
    pub(crate) async fn stored<T>(
        &self,
        op: &'static str,
        call: impl std::future::Future<Output = Result<T, StoreError>>,
    ) -> Result<T, StoreError> {
        let started = std::time::Instant::now();
        let result = call.await;
        self.metrics.store_call(op, started.elapsed(), result.as_ref().err());
        result
    }
}
