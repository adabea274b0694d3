//! What every handler shares: one `Arc` (axum clones the state for every
//! request).

use std::ops::Deref;
use std::sync::Arc;

use axum::body::Bytes;

use super::answer::ModelView;
use super::config::{ServerError, Settings};
use super::metrics::{Metrics, ModelLabels};
use super::store::{Clock, EpisodeStore, StoreConfig, SystemClock};
use crate::model::Model;
use crate::policy::BudgetedPolicy;

/// The server's shared state: cloning it is one reference count.
#[derive(Debug, Clone)]
pub struct AppState(Arc<Shared>);

/// What [`AppState`] points to.
#[derive(Debug)]
pub struct Shared {
    pub(crate) policy: BudgetedPolicy,
    pub(crate) store: EpisodeStore,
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
    /// Checks `settings` and prepares to serve `model`.
    pub fn new(model: Model, settings: Settings) -> Result<AppState, ServerError> {
        Self::with_clock(model, settings, Arc::new(SystemClock))
    }

    /// The same, with episodes expiring by `clock` (tests advance a
    /// [`super::ManualClock`] instead of sleeping).
    pub fn with_clock(model: Model, settings: Settings, clock: Arc<dyn Clock>) -> Result<AppState, ServerError> {
        settings.check()?;
        let fingerprint = model.fingerprint()?;
        let view = ModelView::new(&model, &fingerprint, settings.mode);
        let model_json = serde_json::to_vec(&view)
            .map_err(|e| ServerError::Config(format!("cannot render the model description: {e}")))?;
        let store = EpisodeStore::with_clock(
            StoreConfig {
                ttl: settings.episode_ttl,
                max_episodes: settings.max_episodes,
                sweep_every: settings.sweep_every,
            },
            &fingerprint,
            clock,
        );
        let paths: Vec<&'static str> = super::paths::ROUTES.iter().map(|(_, path)| *path).collect();
        let labels = ModelLabels {
            fingerprint: &fingerprint,
            algorithm: &model.policy.algorithm().to_string(),
            mode: &settings.mode.to_string(),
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
    pub fn store(&self) -> &EpisodeStore {
        &self.store
    }
}
