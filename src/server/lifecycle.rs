//! Changing the models of a running server: adding one (an upload, a file
//! of `--models DIR`), switching the active model and its canary, dropping
//! one, re-reading the directory (SIGHUP). Each change holds
//! [`Models::change`](super::models::Models) and publishes a new catalog;
//! acts never wait for it.
//!
//! A model is dropped only when no new episode can go to it (neither active
//! nor canary) and no live episode runs on it, counted by the store (with
//! Redis, every replica's): an episode ends on the model it started on.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{Ordering, fence};

use super::config::ServerError;
use super::error::ApiError;
use super::models::{Canary, Catalog, ModelSource, Served, model_files};
use super::state::Shared;
use super::store::StoreError;
use crate::model::Model;

/// What a reload of `--models DIR` did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReloadReport {
    /// Fingerprints of the models loaded from new or changed files.
    pub loaded: Vec<String>,
    /// Files that failed to load, with why (nothing else changed for them).
    pub failed: Vec<(PathBuf, String)>,
    /// Fingerprints whose file is gone: dropped once no episode runs on them.
    pub retiring: Vec<String>,
}

/// Reads, checks and fingerprints a model file, off the async threads.
pub(crate) async fn load_file(path: &Path) -> Result<(Model, String), String> {
    let path = path.to_path_buf();
    let loaded = tokio::task::spawn_blocking(move || {
        let model = Model::load(&path).map_err(|e| e.to_string())?;
        let fingerprint = model.fingerprint().map_err(|e| e.to_string())?;
        Ok((model, fingerprint))
    });
    loaded.await.map_err(|e| format!("the loader stopped: {e}"))?
}

impl Shared {
    /// Adds `model` (checked, with its `fingerprint`) unless a model with
    /// that fingerprint is loaded: the model served, and whether it is new.
    pub(crate) async fn add_model(
        &self,
        model: Model,
        fingerprint: &str,
        source: ModelSource,
    ) -> Result<(Arc<Served>, bool), ServerError> {
        let _change = self.models.change.lock().await;
        let catalog = self.catalog();
        if let Some(known) = catalog.get(fingerprint) {
            // Sent again on purpose: it stays, even if its file left the directory.
            if catalog.retiring().iter().any(|r| **r == *fingerprint) {
                self.models.publish(catalog.keeping(fingerprint, self.models.mode())?);
            }
            return Ok((known.clone(), false));
        }
        let served = Arc::new(Served::new(model, fingerprint, source, &self.metrics));
        self.models.publish(catalog.adding(served.clone(), self.models.mode())?);
        tracing::info!(%fingerprint, "model loaded");
        Ok((served, true))
    }

    /// Makes `active` the model of new episodes (and of stateless acts
    /// without `model`), with `canary` (a fingerprint and a share of new
    /// episodes) or none.
    pub(crate) async fn activate(&self, active: &str, canary: Option<(&str, f64)>) -> Result<(), ApiError> {
        let _change = self.models.change.lock().await;
        let catalog = self.catalog();
        let unknown = |field: &str, path: &str, fp: &str| {
            ApiError::invalid(
                field,
                Some(path),
                format!("model {fp} is not loaded (loaded: {})", catalog.fingerprints()),
            )
        };
        let model = catalog
            .get(active)
            .ok_or_else(|| unknown("fingerprint", "fingerprint", active))?
            .clone();
        let canary = match canary {
            None => None,
            Some((fp, share)) => {
                let canary = catalog
                    .get(fp)
                    .ok_or_else(|| unknown("canary", "canary.fingerprint", fp))?
                    .clone();
                if Arc::ptr_eq(&canary, &model) {
                    return Err(ApiError::invalid(
                        "canary",
                        Some("canary.fingerprint"),
                        "the canary must be another model than the active one",
                    ));
                }
                if !(0.0..=1.0).contains(&share) {
                    return Err(ApiError::invalid(
                        "canary",
                        Some("canary.share"),
                        format!("the share must be within [0, 1], not {share}"),
                    ));
                }
                Some(Canary { model: canary, share })
            }
        };
        let next = catalog
            .with(
                catalog.models().to_vec(),
                model,
                canary.clone(),
                catalog.retiring().to_vec(),
                self.models.mode(),
            )
            .map_err(|e| ApiError::Internal(e.to_string()))?;
        self.models.publish(next);
        let (canary_fp, share) = canary.map_or((None, 0.0), |c| (Some(c.model.fingerprint().to_string()), c.share));
        tracing::info!(active, canary = ?canary_fp, share, "active model set");
        Ok(())
    }

    /// Drops the model `fingerprint`: refused while new episodes go to it
    /// or a live episode runs on it.
    pub(crate) async fn remove_model(&self, fingerprint: &str) -> Result<(), ApiError> {
        let mut seen = self.models.change.lock().await;
        let catalog = self.catalog();
        let model = catalog
            .get(fingerprint)
            .ok_or_else(|| ApiError::UnknownModel(fingerprint.to_string()))?
            .clone();
        let in_use = |live: usize, why: String| ApiError::ModelInUse {
            fingerprint: fingerprint.to_string(),
            live_episodes: live,
            message: why,
        };
        if catalog.is_routed(fingerprint) {
            let live = self.stored("live", self.store.live_on(model.key())).await?;
            let role = if Arc::ptr_eq(catalog.active(), &model) {
                "active"
            } else {
                "the canary"
            };
            return Err(in_use(
                live,
                format!("model {fingerprint} is {role}: activate another first"),
            ));
        }
        let live = self.drop_if_unused(&catalog, &model).await?;
        if live > 0 {
            return Err(in_use(
                live,
                format!("model {fingerprint} has {live} live episodes: they end on it"),
            ));
        }
        // While its file is in --models DIR, a reload loads it again.
        seen.retain(|_, (_, fp)| **fp != *fingerprint);
        tracing::info!(%fingerprint, "model dropped");
        Ok(())
    }

    /// Drops `model` (neither active nor canary in `catalog`, the catalog
    /// now) if no live episode runs on it, else changes nothing; returns the
    /// live episodes counted (0: dropped). Call with the change lock held.
    ///
    /// A new episode may have picked the model from an earlier catalog, when
    /// it was active: so the model is first marked draining, then its
    /// episodes are counted. An episode's start counts it, then checks the
    /// mark ([`Catalog::keeps`]) and starts again elsewhere if it sees it;
    /// with a fence on both sides, either the start sees the mark or the
    /// count sees the episode.
    async fn drop_if_unused(&self, catalog: &Arc<Catalog>, model: &Arc<Served>) -> Result<usize, StoreError> {
        self.models.publish(catalog.draining(model.fingerprint()));
        fence(Ordering::SeqCst);
        let live = match self.stored("live", self.store.live_on(model.key())).await {
            Ok(live) => live,
            Err(e) => {
                self.models.restore(catalog.clone());
                return Err(e);
            }
        };
        if live > 0 {
            self.models.restore(catalog.clone());
            return Ok(live);
        }
        match catalog.removing(model.fingerprint(), self.models.mode()) {
            Ok(next) => self.models.publish(next),
            Err(e) => {
                self.models.restore(catalog.clone());
                return Err(StoreError::Corrupt(e.to_string()));
            }
        }
        Ok(0)
    }

    /// Re-reads `--models DIR` (what SIGHUP does): models of new or changed
    /// files are loaded; a file that fails to load changes nothing and is
    /// logged with why; the models whose file is gone are dropped once no
    /// episode runs on them. Without `--models`, does nothing.
    pub async fn reload(&self) -> Result<ReloadReport, ServerError> {
        let mut report = ReloadReport::default();
        let Some(dir) = self.models.dir().map(Path::to_path_buf) else {
            return Ok(report);
        };
        let mut seen = self.models.change.lock().await;
        let listed = dir.clone();
        let files = tokio::task::spawn_blocking(move || model_files(&listed))
            .await
            .map_err(|e| ServerError::Config(format!("cannot read --models: {e}")))??;
        let mut present: Vec<Arc<str>> = Vec::new();
        let mut catalog = self.catalog();
        for (path, stamp) in &files {
            let known = seen.get(path).cloned();
            if let Some((was, fp)) = &known
                && was == stamp
            {
                present.push(fp.clone());
                continue;
            }
            match load_file(path).await {
                Ok((model, fingerprint)) => {
                    let fp: Arc<str> = fingerprint.as_str().into();
                    seen.insert(path.clone(), (*stamp, fp.clone()));
                    present.push(fp);
                    if catalog.get(&fingerprint).is_none() {
                        let served = Served::new(model, &fingerprint, ModelSource::Dir(path.clone()), &self.metrics);
                        self.models
                            .publish(catalog.adding(Arc::new(served), self.models.mode())?);
                        catalog = self.catalog();
                        tracing::info!(%fingerprint, file = %path.display(), "model loaded");
                        report.loaded.push(fingerprint);
                    }
                }
                Err(why) => {
                    tracing::warn!(file = %path.display(), cause = %why, "model file not loaded: nothing changed for it");
                    report.failed.push((path.clone(), why));
                    // The model the file held before, if any, stays.
                    if let Some((_, fp)) = known {
                        present.push(fp);
                    }
                }
            }
        }
        seen.retain(|path, _| files.iter().any(|(p, _)| p == path));
        let retiring: Vec<Arc<str>> = catalog
            .models()
            .iter()
            .filter(|m| matches!(m.source(), ModelSource::Dir(_)) && !present.contains(m.fingerprint()))
            .map(|m| m.fingerprint().clone())
            .collect();
        for fp in &retiring {
            if !catalog.retiring().contains(fp) {
                tracing::info!(fingerprint = %fp, "model file gone: the model is dropped once no episode runs on it");
            }
            if catalog.is_routed(fp) {
                tracing::warn!(fingerprint = %fp, "the file of a model new episodes go to is gone: it stays until another is active");
            }
        }
        report.retiring = retiring.iter().map(ToString::to_string).collect();
        let next = catalog.with(
            catalog.models().to_vec(),
            catalog.active().clone(),
            catalog.canary().cloned(),
            retiring,
            self.models.mode(),
        )?;
        self.models.publish(next);
        Ok(report)
    }

    /// Drops the retiring models no new episode goes to and no live
    /// episode runs on (the server's upkeep calls it every second).
    pub(crate) async fn drop_unused(&self) {
        let retiring: Vec<Arc<str>> = self.catalog().retiring().to_vec();
        for fp in retiring {
            let _change = self.models.change.lock().await;
            let catalog = self.catalog();
            let Some(model) = catalog.get(&fp).cloned() else {
                continue;
            };
            if catalog.is_routed(&fp) || !catalog.retiring().contains(&fp) {
                continue;
            }
            match self.drop_if_unused(&catalog, &model).await {
                Ok(0) => tracing::info!(fingerprint = %fp, "model dropped: its file is gone and its episodes ended"),
                Ok(_) => {}
                Err(e) => tracing::debug!(fingerprint = %fp, "cannot drop the model yet: {e}"),
            }
        }
    }
}
