//! What every handler shares: one `Arc` (axum clones the state for every
//! request).

use std::ops::Deref;
use std::sync::Arc;

use super::config::{ServerError, Settings};
use super::decision_log::{DecisionLog, Entry};
use super::metrics::Metrics;
use super::models::{Catalog, ModelSet, Models};
use super::store::{Clock, EpisodeStore, Episodes, StoreConfig, StoreError, StoreSpec, SystemClock};

/// The server's shared state: cloning it is one reference count.
#[derive(Debug, Clone)]
pub struct AppState(Arc<Shared>);

/// What [`AppState`] points to.
#[derive(Debug)]
pub struct Shared {
    pub(crate) models: Models,
    pub(crate) store: Episodes,
    pub(crate) settings: Settings,
    pub(crate) metrics: Arc<Metrics>,
    /// `--decision-log`.
    pub(crate) log: Option<DecisionLog>,
}

impl Deref for AppState {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

impl AppState {
    /// Checks `settings` and prepares to serve `models` (one [`Model`] or a
    /// [`ModelSet`]), episodes in memory (a Redis store is opened by
    /// [`AppState::open`]).
    ///
    /// [`Model`]: crate::model::Model
    pub fn new(models: impl Into<ModelSet>, settings: Settings) -> Result<AppState, ServerError> {
        Self::with_clock(models, settings, Arc::new(SystemClock))
    }

    /// The same, with episodes expiring by `clock` (tests advance a
    /// [`super::ManualClock`] instead of sleeping).
    pub fn with_clock(
        models: impl Into<ModelSet>,
        settings: Settings,
        clock: Arc<dyn Clock>,
    ) -> Result<AppState, ServerError> {
        if settings.store != StoreSpec::Memory {
            return Err(ServerError::Config(
                "a Redis episode store is opened with AppState::open".into(),
            ));
        }
        let store = Episodes::Memory(EpisodeStore::with_clock(store_config(&settings), clock));
        Self::assemble(models.into(), settings, store)
    }

    /// Checks `settings` and prepares to serve `models`, with the episode
    /// store the settings name; a Redis store must answer now.
    pub async fn open(models: impl Into<ModelSet>, settings: Settings) -> Result<AppState, ServerError> {
        settings.check()?;
        let store = Episodes::open(&settings.store, store_config(&settings), Arc::new(SystemClock))
            .await
            .map_err(|e: StoreError| ServerError::Store(e.to_string()))?;
        Self::assemble(models.into(), settings, store)
    }

    fn assemble(models: ModelSet, settings: Settings, store: Episodes) -> Result<AppState, ServerError> {
        settings.check()?;
        let mut paths: Vec<&'static str> = super::paths::ROUTES.iter().map(|(_, path)| *path).collect();
        if settings.admin_token.is_some() {
            paths.extend(super::paths::ADMIN_ROUTES.iter().map(|(_, path)| *path));
        }
        let metrics = Metrics::new(&paths, &settings.mode.to_string(), store.kind())?;
        let models = Models::new(models, settings.mode, &metrics)?;
        let log = settings
            .decision_log
            .as_ref()
            .map(|s| DecisionLog::open(s, metrics.log_series()))
            .transpose()?;
        Ok(AppState(Arc::new(Shared {
            models,
            store,
            settings,
            metrics: Arc::new(metrics),
            log,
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
    /// The active model's fingerprint (the `model_version` of new episodes
    /// without a canary).
    pub fn fingerprint(&self) -> String {
        self.models.catalog().active().fingerprint().to_string()
    }

    /// The fingerprints of the models loaded, the active one first.
    pub fn fingerprints(&self) -> Vec<String> {
        let catalog = self.models.catalog();
        let active = catalog.active().fingerprint().clone();
        let mut all = vec![active.to_string()];
        all.extend(
            catalog
                .models()
                .iter()
                .filter(|m| *m.fingerprint() != active)
                .map(|m| m.fingerprint().to_string()),
        );
        all
    }

    /// The server's settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Writes out the decision log and stops its writer (later decisions
    /// are not logged); blocks until done. [`super::run`] calls it after the
    /// last answer; a program serving [`super::app`] itself calls it when
    /// it stops.
    pub fn close_decision_log(&self) {
        if let Some(log) = &self.log {
            log.close();
        }
    }

    /// Hands an entry to the decision log, if there is one.
    pub(crate) fn log(&self, entry: impl FnOnce() -> Entry) {
        if let Some(log) = &self.log {
            log.record(entry());
        }
    }

    /// The episode store.
    pub fn store(&self) -> &Episodes {
        &self.store
    }

    /// The catalog of models now.
    pub(crate) fn catalog(&self) -> Arc<Catalog> {
        self.models.catalog()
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
