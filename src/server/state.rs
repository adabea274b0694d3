//! What every handler shares: one `Arc` (axum clones the state for every
//! request).

use std::ops::Deref;
use std::sync::Arc;

use axum::body::Bytes;
use serde::Serialize;

use super::config::{ServerError, Settings};
use super::metrics::{Metrics, ModelLabels};
use super::store::{EpisodeStore, StoreConfig};
use crate::dataset::Summary;
use crate::model::Model;
use crate::params::{Algorithm, BudgetMode};
use crate::policy::{BudgetedPolicy, Mode};
use crate::regressor::ForestParams;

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
        settings.check()?;
        let fingerprint = model.fingerprint()?;
        let view = ModelView::new(&model, &fingerprint, settings.mode);
        let model_json = serde_json::to_vec(&view)
            .map_err(|e| ServerError::Config(format!("cannot render the model description: {e}")))?;
        let store = EpisodeStore::new(
            StoreConfig {
                ttl: settings.episode_ttl,
                max_episodes: settings.max_episodes,
                sweep_every: settings.sweep_every,
            },
            &fingerprint,
        );
        let paths: Vec<&'static str> = super::routes::table().iter().map(|(_, path)| *path).collect();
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

/// `GET /v1/model`.
#[derive(Debug, Serialize)]
struct ModelView<'a> {
    model_version: &'a str,
    fingerprint: &'a str,
    state_dim: usize,
    actions: &'a [String],
    budget_grid: &'a [f64],
    budget_max: f64,
    /// Models with price floors only: the floors a decision can follow.
    #[serde(skip_serializing_if = "Option::is_none")]
    price_floors: Option<Vec<f64>>,
    algorithm: Algorithm,
    gamma: f64,
    gamma_c: f64,
    lambda: f64,
    /// The execution mode of every decision of this server.
    mode: Mode,
    training: TrainingView<'a>,
}

#[derive(Debug, Serialize)]
struct TrainingView<'a> {
    bftq_version: &'a str,
    iterations: usize,
    converged: bool,
    total_seconds: f64,
    /// Bellman residuals of Q_r and Q_c at the last iteration.
    final_residual_r: Option<f64>,
    final_residual_c: Option<f64>,
    data_fingerprint: &'a str,
    data_summary: &'a Summary,
    budget_mode: BudgetMode,
    regressor: &'a ForestParams,
    seed: u64,
}

impl<'a> ModelView<'a> {
    fn new(model: &'a Model, fingerprint: &'a str, mode: Mode) -> Self {
        let (info, policy) = (&model.info, &model.policy);
        let last = info.report.iterations.last();
        ModelView {
            model_version: fingerprint,
            fingerprint,
            state_dim: policy.state_dim(),
            actions: policy.action_names(),
            budget_grid: policy.grid(),
            budget_max: policy.budget_max(),
            price_floors: (!policy.floored().is_empty()).then(|| policy.floors()),
            algorithm: policy.algorithm(),
            gamma: info.params.gamma,
            gamma_c: info.params.gamma_c,
            lambda: info.params.lambda,
            mode,
            training: TrainingView {
                bftq_version: &info.bftq_version,
                iterations: info.report.iterations.len(),
                converged: info.report.converged,
                total_seconds: info.report.total_s,
                final_residual_r: last.map(|r| r.residual_r),
                final_residual_c: last.map(|r| r.residual_c),
                data_fingerprint: &info.data_fingerprint,
                data_summary: &info.data_summary,
                budget_mode: info.params.budget_mode,
                regressor: &info.params.regressor,
                seed: info.params.seed,
            },
        }
    }
}
