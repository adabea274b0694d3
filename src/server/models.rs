//! The models a server serves, keyed by fingerprint: one active (new
//! episodes and stateless acts without `model` use it), maybe a canary
//! (a share of new episodes), and every model a live episode still runs on.
//!
//! The set is a [`Catalog`], never changed in place: a change (an upload,
//! a switch, a delete, a reload of `--models DIR`) builds the next catalog
//! and publishes it with one atomic pointer swap (`arc-swap`), so an act
//! reads the catalog without a lock and never waits for a load or a switch.
//! Changes are serialized by one async lock, [`Models::change`], which
//! only they take.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use arc_swap::ArcSwap;
use axum::body::Bytes;
use serde::Serialize;

use super::answer::ModelView;
use super::config::ServerError;
use super::domain::rfc3339;
use super::metrics::{Metrics, ModelSeries};
use super::store::ModelKey;
use crate::model::Model;
use crate::policy::{BudgetedPolicy, Decision, Mode};

/// Where a served model came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelSource {
    /// The model built into the binary.
    Embedded,
    /// A file given by `--model`.
    File(PathBuf),
    /// A file of `--models DIR` (a reload of the directory drops it once
    /// the file is gone and no episode runs on it).
    Dir(PathBuf),
    /// `POST /v1/admin/models`.
    Upload,
}

impl ModelSource {
    fn kind(&self) -> &'static str {
        match self {
            ModelSource::Embedded => "embedded",
            ModelSource::File(_) => "file",
            ModelSource::Dir(_) => "dir",
            ModelSource::Upload => "upload",
        }
    }

    fn path(&self) -> Option<&Path> {
        match self {
            ModelSource::File(p) | ModelSource::Dir(p) => Some(p),
            ModelSource::Embedded | ModelSource::Upload => None,
        }
    }
}

/// The models a server starts with: `--model` files, the `*.bftq` files
/// of `--models DIR`, and which is active.
#[derive(Debug)]
pub struct ModelSet {
    models: Vec<(Model, ModelSource)>,
    active: Option<String>,
    dir: Option<PathBuf>,
}

impl From<Model> for ModelSet {
    /// One model, active.
    fn from(model: Model) -> Self {
        ModelSet::new(vec![(model, ModelSource::Embedded)], None, None)
    }
}

impl ModelSet {
    /// `models` in order; the active one is `active` (a fingerprint) or the
    /// first; `dir` is what a reload re-reads.
    pub fn new(models: Vec<(Model, ModelSource)>, active: Option<String>, dir: Option<PathBuf>) -> Self {
        ModelSet { models, active, dir }
    }

    /// Loads `files`, then every `*.bftq` of `dir` (by file name); a file
    /// that fails to load is an error naming it.
    pub fn load(files: &[PathBuf], dir: Option<&Path>, active: Option<String>) -> Result<Self, ServerError> {
        let mut models = Vec::new();
        for path in files {
            models.push((Model::load(path)?, ModelSource::File(path.clone())));
        }
        if let Some(dir) = dir {
            let found = model_files(dir)?;
            if found.is_empty() && files.is_empty() {
                return Err(ServerError::Config(format!(
                    "--models {}: no *.bftq file in it",
                    dir.display()
                )));
            }
            for (path, _) in found {
                models.push((Model::load(&path)?, ModelSource::Dir(path)));
            }
        }
        Ok(ModelSet::new(models, active, dir.map(Path::to_path_buf)))
    }
}

/// The `*.bftq` regular files of `dir`, sorted by name, with what a
/// reload compares to see whether they changed.
pub(crate) fn model_files(dir: &Path) -> Result<Vec<(PathBuf, FileStamp)>, ServerError> {
    let unreadable = |e: std::io::Error| ServerError::Config(format!("--models {}: {e}", dir.display()));
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(unreadable)? {
        let entry = entry.map_err(unreadable)?;
        let path = entry.path();
        if path.extension().is_none_or(|e| e != "bftq") {
            continue;
        }
        let meta = match std::fs::metadata(&path) {
            Ok(meta) if meta.is_file() => meta,
            _ => continue,
        };
        found.push((
            path,
            FileStamp {
                len: meta.len(),
                modified: meta.modified().ok(),
            },
        ));
    }
    found.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(found)
}

/// A file's size and modification time: a reload loads again only the
/// files whose stamp changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct FileStamp {
    len: u64,
    modified: Option<SystemTime>,
}

/// One model being served.
#[derive(Debug)]
pub(crate) struct Served {
    model: Model,
    key: ModelKey,
    source: ModelSource,
    loaded_at: SystemTime,
    series: ModelSeries,
}

impl Served {
    pub(crate) fn new(model: Model, fingerprint: &str, source: ModelSource, metrics: &Metrics) -> Self {
        let series = metrics.model_series(
            fingerprint,
            &model.policy.algorithm().to_string(),
            model.policy.action_names(),
        );
        Served {
            model,
            key: ModelKey::new(fingerprint),
            source,
            loaded_at: SystemTime::now(),
            series,
        }
    }

    pub(crate) fn policy(&self) -> &BudgetedPolicy {
        &self.model.policy
    }

    pub(crate) fn fingerprint(&self) -> &Arc<str> {
        self.key.fingerprint()
    }

    /// The store's key of the model (it counts live episodes in memory).
    pub(crate) fn key(&self) -> &ModelKey {
        &self.key
    }

    pub(crate) fn source(&self) -> &ModelSource {
        &self.source
    }

    /// Counts one decision of this model in `/metrics`.
    pub(crate) fn decided(&self, decision: &Decision) {
        self.series.decided(decision);
    }

    /// Counts an episode of this model ended by feedback.
    pub(crate) fn completed(&self, outcome: &crate::server::store::Outcome) {
        self.series.completed(outcome);
    }

    /// What the admin API and `GET /v1/model` say of it.
    pub(crate) fn entry(&self, catalog: &Catalog) -> ModelEntry<'_> {
        let policy = self.policy();
        ModelEntry {
            fingerprint: self.fingerprint(),
            active: Arc::ptr_eq(self.fingerprint(), catalog.active.fingerprint()),
            share: catalog.share(self.fingerprint()),
            algorithm: policy.algorithm().to_string(),
            state_dim: policy.state_dim(),
            actions: policy.action_names(),
            loaded_at: rfc3339(self.loaded_at),
            source: self.source.kind(),
            path: self.source.path().map(|p| p.display().to_string()),
            retiring: catalog.retiring.iter().any(|r| r == self.fingerprint()),
        }
    }
}

/// A model as the model lists show it.
#[derive(Debug, Serialize)]
pub(crate) struct ModelEntry<'a> {
    pub fingerprint: &'a str,
    pub active: bool,
    /// The share of new episodes it gets.
    pub share: f64,
    pub algorithm: String,
    pub state_dim: usize,
    pub actions: &'a [String],
    pub loaded_at: String,
    /// `embedded`, `file`, `dir` or `upload`.
    pub source: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Its file left `--models DIR`: dropped once no episode runs on it.
    pub retiring: bool,
}

/// A share of new episodes sent to another model than the active one.
#[derive(Debug, Clone)]
pub(crate) struct Canary {
    pub model: Arc<Served>,
    pub share: f64,
}

/// The models of a server at one moment.
#[derive(Debug)]
pub(crate) struct Catalog {
    models: Vec<Arc<Served>>,
    active: Arc<Served>,
    canary: Option<Canary>,
    /// Fingerprints whose `--models DIR` file is gone: dropped once unused.
    retiring: Vec<Arc<str>>,
    /// A model about to be dropped, while its live episodes are counted: a
    /// new episode started on it meanwhile starts again elsewhere.
    draining: Option<Arc<str>>,
    /// The state length of every model, when they agree.
    state_dim: Option<usize>,
    /// The `GET /v1/model` body.
    model_json: Bytes,
}

/// `GET /v1/model`: the active model, and the models loaded.
#[derive(Serialize)]
struct CatalogView<'a> {
    #[serde(flatten)]
    active: ModelView<'a>,
    models: Vec<ModelEntry<'a>>,
}

impl Catalog {
    /// A catalog of `models` (in order); `active` and the canary's model
    /// must be among them.
    pub(crate) fn new(
        models: Vec<Arc<Served>>,
        active: Arc<Served>,
        canary: Option<Canary>,
        retiring: Vec<Arc<str>>,
        mode: Mode,
    ) -> Result<Catalog, ServerError> {
        let dims = models.iter().map(|m| m.policy().state_dim());
        let state_dim = dims.clone().min().filter(|d| dims.clone().all(|x| x == *d));
        let mut catalog = Catalog {
            models,
            active,
            canary,
            retiring,
            draining: None,
            state_dim,
            model_json: Bytes::new(),
        };
        let view = CatalogView {
            active: ModelView::new(&catalog.active.model, catalog.active.fingerprint(), mode),
            models: catalog.models.iter().map(|m| m.entry(&catalog)).collect(),
        };
        let json = serde_json::to_vec(&view)
            .map_err(|e| ServerError::Config(format!("cannot render the model description: {e}")))?;
        catalog.model_json = Bytes::from(json);
        for m in &catalog.models {
            m.series.set_share(catalog.share(m.fingerprint()));
        }
        Ok(catalog)
    }

    /// Whether an episode just started on `served` may stay on it: the
    /// model is loaded (the same one, not a reload of its file) and not
    /// being dropped.
    pub(crate) fn keeps(&self, served: &Arc<Served>) -> bool {
        let fp = served.fingerprint();
        self.get(fp).is_some_and(|m| Arc::ptr_eq(m, served)) && self.draining.as_ref().is_none_or(|d| d != fp)
    }

    /// The same catalog with `fingerprint` about to be dropped (see
    /// [`Catalog::keeps`]).
    pub(crate) fn draining(&self, fingerprint: &Arc<str>) -> Catalog {
        Catalog {
            models: self.models.clone(),
            active: self.active.clone(),
            canary: self.canary.clone(),
            retiring: self.retiring.clone(),
            draining: Some(fingerprint.clone()),
            state_dim: self.state_dim,
            model_json: self.model_json.clone(),
        }
    }

    /// The same catalog with `fingerprint` no longer retiring.
    pub(crate) fn keeping(&self, fingerprint: &str, mode: Mode) -> Result<Catalog, ServerError> {
        let retiring = self.retiring.iter().filter(|r| ***r != *fingerprint).cloned().collect();
        self.with(
            self.models.clone(),
            self.active.clone(),
            self.canary.clone(),
            retiring,
            mode,
        )
    }

    /// The model with this fingerprint, if loaded.
    pub(crate) fn get(&self, fingerprint: &str) -> Option<&Arc<Served>> {
        // One to a few models: a scan beats hashing.
        self.models.iter().find(|m| **m.fingerprint() == *fingerprint)
    }

    pub(crate) fn models(&self) -> &[Arc<Served>] {
        &self.models
    }

    pub(crate) fn active(&self) -> &Arc<Served> {
        &self.active
    }

    pub(crate) fn canary(&self) -> Option<&Canary> {
        self.canary.as_ref()
    }

    pub(crate) fn retiring(&self) -> &[Arc<str>] {
        &self.retiring
    }

    /// The state length every model takes, when they agree (a bad state is
    /// then refused before the episode is read).
    pub(crate) fn state_dim(&self) -> Option<usize> {
        self.state_dim
    }

    pub(crate) fn model_json(&self) -> &Bytes {
        &self.model_json
    }

    /// The share of new episodes `fingerprint` gets.
    pub(crate) fn share(&self, fingerprint: &str) -> f64 {
        let canary = self.canary.as_ref().map_or(0.0, |c| c.share);
        if **self.active.fingerprint() == *fingerprint {
            1.0 - canary
        } else if self
            .canary
            .as_ref()
            .is_some_and(|c| **c.model.fingerprint() == *fingerprint)
        {
            canary
        } else {
            0.0
        }
    }

    /// The model of a new episode, given a uniform draw `u` in [0, 1): the
    /// canary's when `u` is below its share, else the active one.
    pub(crate) fn for_new_episode(&self, u: f64) -> &Arc<Served> {
        match &self.canary {
            Some(c) if u < c.share => &c.model,
            _ => &self.active,
        }
    }

    /// Whether new episodes may go to `fingerprint` (active or canary).
    pub(crate) fn is_routed(&self, fingerprint: &str) -> bool {
        **self.active.fingerprint() == *fingerprint
            || self
                .canary
                .as_ref()
                .is_some_and(|c| **c.model.fingerprint() == *fingerprint)
    }

    /// The fingerprints loaded, for error messages.
    pub(crate) fn fingerprints(&self) -> String {
        let all: Vec<&str> = self.models.iter().map(|m| &**m.fingerprint()).collect();
        all.join(", ")
    }

    /// The next catalog with these parts changed.
    pub(crate) fn with(
        &self,
        models: Vec<Arc<Served>>,
        active: Arc<Served>,
        canary: Option<Canary>,
        retiring: Vec<Arc<str>>,
        mode: Mode,
    ) -> Result<Catalog, ServerError> {
        Catalog::new(models, active, canary, retiring, mode)
    }

    /// The same catalog with `served` added (last).
    pub(crate) fn adding(&self, served: Arc<Served>, mode: Mode) -> Result<Catalog, ServerError> {
        let mut models = self.models.clone();
        models.push(served);
        self.with(
            models,
            self.active.clone(),
            self.canary.clone(),
            self.retiring.clone(),
            mode,
        )
    }

    /// The same catalog without `fingerprint` (neither active nor canary);
    /// its `/metrics` info and share go to 0.
    pub(crate) fn removing(&self, fingerprint: &str, mode: Mode) -> Result<Catalog, ServerError> {
        let models = self
            .models
            .iter()
            .filter(|m| **m.fingerprint() != *fingerprint)
            .cloned()
            .collect();
        let retiring = self.retiring.iter().filter(|r| ***r != *fingerprint).cloned().collect();
        let next = self.with(models, self.active.clone(), self.canary.clone(), retiring, mode)?;
        if let Some(gone) = self.get(fingerprint) {
            gone.series.dropped();
        }
        Ok(next)
    }
}

/// The catalog being served, and what changes it.
#[derive(Debug)]
pub(crate) struct Models {
    current: ArcSwap<Catalog>,
    /// Held by every change, so that changes apply one after another; it
    /// keeps the stamps of the `--models DIR` files last read.
    pub(crate) change: tokio::sync::Mutex<HashMap<PathBuf, (FileStamp, Arc<str>)>>,
    /// Held by an upload, from its first byte to its check.
    pub(crate) uploads: tokio::sync::Mutex<()>,
    dir: Option<PathBuf>,
    mode: Mode,
}

impl Models {
    /// The catalog of `set`: fingerprints computed, duplicates dropped
    /// (the first kept), the active model found.
    pub(crate) fn new(set: ModelSet, mode: Mode, metrics: &Metrics) -> Result<Models, ServerError> {
        let mut served: Vec<Arc<Served>> = Vec::new();
        let mut stamps = HashMap::new();
        let dir_files = match &set.dir {
            Some(dir) => model_files(dir)?.into_iter().collect::<HashMap<_, _>>(),
            None => HashMap::new(),
        };
        for (model, source) in set.models {
            let fingerprint = model.fingerprint()?;
            if let ModelSource::Dir(path) = &source
                && let Some(stamp) = dir_files.get(path)
            {
                stamps.insert(path.clone(), (*stamp, Arc::<str>::from(fingerprint.as_str())));
            }
            if served.iter().any(|m| **m.fingerprint() == *fingerprint) {
                tracing::info!(%fingerprint, source = ?source, "model already loaded from another file");
                continue;
            }
            served.push(Arc::new(Served::new(model, &fingerprint, source, metrics)));
        }
        let active = match &set.active {
            Some(fp) => served
                .iter()
                .find(|m| **m.fingerprint() == **fp)
                .cloned()
                .ok_or_else(|| {
                    let all: Vec<&str> = served.iter().map(|m| &**m.fingerprint()).collect();
                    ServerError::Config(format!(
                        "--active {fp}: no such model loaded (loaded: {})",
                        all.join(", ")
                    ))
                })?,
            None => served
                .first()
                .cloned()
                .ok_or_else(|| ServerError::Config("no model to serve".into()))?,
        };
        let catalog = Catalog::new(served, active, None, Vec::new(), mode)?;
        Ok(Models {
            current: ArcSwap::from_pointee(catalog),
            change: tokio::sync::Mutex::new(stamps),
            uploads: tokio::sync::Mutex::new(()),
            dir: set.dir,
            mode,
        })
    }

    /// The catalog now (one atomic load and a reference count).
    pub(crate) fn catalog(&self) -> Arc<Catalog> {
        self.current.load_full()
    }

    /// Publishes `next`; call with [`Models::change`] held.
    pub(crate) fn publish(&self, next: Catalog) {
        self.current.store(Arc::new(next));
    }

    /// Publishes an earlier catalog again (a drop that was called off).
    pub(crate) fn restore(&self, earlier: Arc<Catalog>) {
        self.current.store(earlier);
    }

    pub(crate) fn mode(&self) -> Mode {
        self.mode
    }

    /// The directory a reload re-reads.
    pub(crate) fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }
}
