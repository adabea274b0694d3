//! Saving, loading and validating model files.

use std::io::Write;
use std::path::Path;

use postcard::ser_flavors;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::record::{LagrangeTail, Record, RecordRef, TailRef, Trends, trends_of};
use crate::dataset::Summary;
use crate::fitted_q::TrainReport;
use crate::hash::{Fnv64, fnv1a64};
use crate::params::{Algorithm, TrainParams, budget_grid};
use crate::policy::{BudgetedPolicy, StartTable};

const MAGIC: &[u8; 8] = b"BFTQMODL";
/// The newest format this build reads and writes. A model without price
/// floors is written as format 1, byte for byte what builds before floors
/// wrote; one with floors as format 2, whose payload carries the variants
/// after the plain policy, so that a build that does not know floors refuses
/// it instead of serving its plain policy alone. One whose Q_c is read as
/// an upper bound (`cost_kappa` > 0 in its settings) as format 3: format
/// 2's layout (the variants may be none), which a build that does not know
/// the bound refuses instead of serving the mean. A Lagrangian model as
/// format 4: the record of its first price, then its other prices and its
/// free actions. A Lagrangian model whose leaves hold linear trends
/// (`leaf_trends`) as format 5: format 4's payload, then the trends, which a
/// build that does not know them refuses instead of serving the means. A
/// Lagrangian model whose first step reads the batch rows nearest to its
/// state (`start_neighbours`) as format 6: format 4's payload, then the
/// trends if its settings have `leaf_trends`, then the rows
/// ([`crate::policy::StartTable`]).
pub const FORMAT_VERSION: u32 = 6;
const HEADER: usize = 8 + 4 + 8;

/// A model file that cannot be written or read.
#[derive(Debug, Error)]
pub enum ModelError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a bftq model file (bad magic bytes)")]
    NotAModel { path: String },
    #[error("{path}: model format {found} is newer than this bftq reads (up to {FORMAT_VERSION}); upgrade bftq")]
    NewerFormat { path: String, found: u32 },
    #[error("{path}: truncated model file ({found} bytes, expected {expected})")]
    Truncated { path: String, found: u64, expected: u64 },
    #[error("{path}: corrupt model file ({reason})")]
    Corrupt { path: String, reason: String },
    #[error("{path}: invalid model: {reason}")]
    Invalid { path: String, reason: String },
}

/// How a model was trained: everything needed to tell models apart and to
/// train one again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// The bftq version that trained it.
    pub bftq_version: String,
    /// The settings (γ, γ_c, λ, grid, regressor, seed, ...).
    pub params: TrainParams,
    /// FNV-1a fingerprint of the training batch (hex).
    pub data_fingerprint: String,
    /// What the batch held.
    pub data_summary: Summary,
    /// Residuals and timings per iteration.
    pub report: TrainReport,
}

/// A trained model: its training record and its policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub info: TrainingInfo,
    pub policy: BudgetedPolicy,
}

impl Model {
    /// The file bytes of this model.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelError> {
        let mut out = Vec::new();
        self.write_to(&mut out, "<memory>")?;
        Ok(out)
    }

    /// Writes the file bytes of this model to `w` as they are encoded, with
    /// no copy of the file in memory (a model of a large batch is hundreds
    /// of megabytes); `name` labels errors.
    pub fn write_to<W: Write>(&self, w: W, name: &str) -> Result<(), ModelError> {
        let encode = |reason: String| ModelError::Corrupt {
            path: name.into(),
            reason: format!("cannot encode: {reason}"),
        };
        let io = |source| ModelError::Io {
            path: name.into(),
            source,
        };
        let info = serde_json::to_vec(&self.info).map_err(|e| encode(e.to_string()))?;
        let (record, tail) = RecordRef::of(&self.policy, self.info.params.lambda);
        let trends = trends_of(&self.policy);
        let start = self.policy.start_table();
        let version = if start.is_some() {
            6
        } else if trends.is_some() {
            5
        } else if matches!(tail, TailRef::Lagrange(_)) {
            4
        } else if self.info.params.cost_kappa > 0.0 {
            3
        } else if tail.is_empty() {
            1
        } else {
            2
        };
        let size = |r: Result<usize, postcard::Error>| r.map_err(|e| encode(e.to_string()));
        let record_len = size(postcard::serialize_with_flavor(&record, ser_flavors::Size::default()))?;
        let floored_len = if version == 1 {
            0
        } else {
            size(postcard::serialize_with_flavor(&tail, ser_flavors::Size::default()))?
        };
        let trends_len = match &trends {
            Some(t) => size(postcard::serialize_with_flavor(t, ser_flavors::Size::default()))?,
            None => 0,
        };
        let start_len = match start {
            Some(t) => size(postcard::serialize_with_flavor(t, ser_flavors::Size::default()))?,
            None => 0,
        };
        let payload_len = 8 + info.len() + record_len + floored_len + trends_len + start_len;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, w);
        w.write_all(MAGIC).map_err(io)?;
        w.write_all(&u32::to_le_bytes(version)).map_err(io)?;
        w.write_all(&(payload_len as u64).to_le_bytes()).map_err(io)?;
        let mut payload = Hashing {
            inner: w,
            hash: Fnv64::default(),
            error: None,
        };
        payload.write_all(&(info.len() as u64).to_le_bytes()).map_err(io)?;
        payload.write_all(&info).map_err(io)?;
        // A failed write surfaces from postcard as its own error: the
        // writer keeps the I/O error to report.
        let mut serialized = postcard::to_io(&record, &mut payload).map(|_| ());
        if serialized.is_ok() && version > 1 {
            serialized = postcard::to_io(&tail, &mut payload).map(|_| ());
        }
        if let (true, Some(t)) = (serialized.is_ok(), &trends) {
            serialized = postcard::to_io(t, &mut payload).map(|_| ());
        }
        if let (true, Some(t)) = (serialized.is_ok(), start) {
            serialized = postcard::to_io(t, &mut payload).map(|_| ());
        }
        if let Err(e) = serialized {
            return Err(match payload.error.take() {
                Some(source) => io(source),
                None => encode(e.to_string()),
            });
        }
        let Hashing { inner: mut w, hash, .. } = payload;
        w.write_all(&hash.finish().to_le_bytes()).map_err(io)?;
        w.flush().map_err(io)
    }

    /// Writes the model to `path` atomically (a temporary file renamed over
    /// it), so a crash never leaves a half-written model behind.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let tmp = path.with_extension(format!("tmp{}", std::process::id()));
        let written = std::fs::File::create(&tmp).map_err(io).and_then(|f| {
            self.write_to(&f, &path.display().to_string())?;
            f.sync_all().map_err(io)
        });
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }

    /// Reads and validates a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: name.clone(),
            source,
        })?;
        Model::from_bytes(&bytes, &name)
    }

    /// Parses and validates model bytes; `name` labels errors.
    pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Model, ModelError> {
        let path = name.to_string();
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(ModelError::NotAModel { path });
        }
        if bytes.len() < HEADER {
            return Err(ModelError::Truncated {
                path,
                found: bytes.len() as u64,
                expected: HEADER as u64 + 8,
            });
        }
        let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if version > FORMAT_VERSION {
            return Err(ModelError::NewerFormat { path, found: version });
        }
        if version == 0 {
            return Err(ModelError::Corrupt {
                path,
                reason: "format version 0".into(),
            });
        }
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(&bytes[12..20]);
        let len = u64::from_le_bytes(len8);
        let expected = (HEADER as u64).saturating_add(len).saturating_add(8);
        if (bytes.len() as u64) < expected {
            return Err(ModelError::Truncated {
                path,
                found: bytes.len() as u64,
                expected,
            });
        }
        if (bytes.len() as u64) > expected {
            return Err(ModelError::Corrupt {
                path,
                reason: format!("{} bytes after the end of the model", bytes.len() as u64 - expected),
            });
        }
        let payload = &bytes[HEADER..HEADER + len as usize];
        let mut sum8 = [0u8; 8];
        sum8.copy_from_slice(&bytes[HEADER + len as usize..]);
        if u64::from_le_bytes(sum8) != fnv1a64(payload) {
            return Err(ModelError::Corrupt {
                path,
                reason: "checksum mismatch".into(),
            });
        }
        let corrupt = |reason: String| ModelError::Corrupt {
            path: path.clone(),
            reason,
        };
        if payload.len() < 8 {
            return Err(corrupt("no training record".into()));
        }
        let mut info8 = [0u8; 8];
        info8.copy_from_slice(&payload[..8]);
        let info_len = u64::from_le_bytes(info8);
        if info_len > (payload.len() - 8) as u64 {
            return Err(corrupt("the training record runs past the payload".into()));
        }
        let (info, policy) = payload[8..].split_at(info_len as usize);
        let info = decode_record(info).map_err(|e| corrupt(format!("cannot decode the training record: {e}")))?;
        let kappa = info.params.cost_kappa;
        if (version == 3) != (kappa > 0.0) && kappa.is_finite() {
            return Err(corrupt(format!("format {version} with cost_kappa {kappa}")));
        }
        let cannot = |e: postcard::Error| corrupt(format!("cannot decode the policy: {e}"));
        let (mut record, mut rest): (Record, &[u8]) = postcard::take_from_bytes(policy).map_err(cannot)?;
        let (mut floored, mut lagrange, mut start) = (Vec::new(), None, None);
        let invalid = |reason| ModelError::Invalid {
            path: path.clone(),
            reason,
        };
        if version >= 4 {
            let mut tail: LagrangeTail;
            (tail, rest) = postcard::take_from_bytes(rest).map_err(cannot)?;
            if version == 5 || (version == 6 && info.params.regressor.leaf_trends) {
                let trends: Trends;
                (trends, rest) = postcard::take_from_bytes(rest).map_err(cannot)?;
                record.attach_trends(Some(&mut tail), trends).map_err(invalid)?;
            }
            if version == 6 {
                let table: StartTable;
                (table, rest) = postcard::take_from_bytes(rest).map_err(cannot)?;
                start = Some(table);
            }
            lagrange = Some(tail);
        } else if version >= 2 {
            (floored, rest) = postcard::take_from_bytes(rest).map_err(cannot)?;
            if floored.is_empty() && version == 2 {
                return Err(corrupt("format 2 without price floors".into()));
            }
        }
        if !rest.is_empty() {
            return Err(corrupt(format!("{} bytes after the policy", rest.len())));
        }
        let mut policy = record
            .into_policy(floored, lagrange)
            .map_err(invalid)?
            .with_cost_kappa(kappa);
        if let Some(table) = start {
            policy = policy.with_start(table).map_err(invalid)?;
        }
        let model = Model { info, policy };
        model.validate().map_err(invalid)?;
        Ok(model)
    }

    /// A fingerprint of what the model does (hex): FNV-1a of the encoded
    /// policy, settings and training-data fingerprint. The measured timings
    /// are left out, so training the same data with the same settings twice
    /// gives the same fingerprint.
    pub fn fingerprint(&self) -> Result<String, ModelError> {
        let encode = |e: postcard::Error| ModelError::Corrupt {
            path: "<memory>".into(),
            reason: format!("cannot encode: {e}"),
        };
        // The policy's bytes are hashed as they are encoded, never held.
        let mut h = Hashing {
            inner: std::io::sink(),
            hash: Fnv64::default(),
            error: None,
        };
        let (record, tail) = RecordRef::of(&self.policy, self.info.params.lambda);
        postcard::to_io(&record, &mut h).map_err(encode)?;
        if !tail.is_empty() {
            postcard::to_io(&tail, &mut h).map_err(encode)?;
        }
        if let Some(t) = trends_of(&self.policy) {
            postcard::to_io(&t, &mut h).map_err(encode)?;
        }
        if let Some(t) = self.policy.start_table() {
            postcard::to_io(t, &mut h).map_err(encode)?;
        }
        let mut h = h.hash;
        h.write(&postcard::to_stdvec(&self.info.params).map_err(encode)?);
        h.write(self.info.data_fingerprint.as_bytes());
        Ok(format!("{:016x}", h.finish()))
    }

    /// Checks that the policy agrees with its training settings (the
    /// policy's own parts were checked when it was assembled).
    pub fn validate(&self) -> Result<(), String> {
        let p = &self.policy;
        let params = &self.info.params;
        if p.algorithm() != params.algo {
            return Err("the policy's algorithm differs from the training settings".into());
        }
        let grid_ok = match p.algorithm() {
            Algorithm::Ftq | Algorithm::Lagrange => true,
            Algorithm::Bftq => {
                params.budget_steps >= 2
                    && params.budget_max.is_finite()
                    && params.budget_max > 0.0
                    && p.grid() == budget_grid(params.budget_max, params.budget_steps)
            }
        };
        if !grid_ok {
            return Err("the budget grid disagrees with the training settings".into());
        }
        params.check_floors().map_err(|e| e.to_string())?;
        let kappa = params.cost_kappa;
        if !(kappa.is_finite() && (0.0..=100.0).contains(&kappa)) || (kappa > 0.0 && params.algo != Algorithm::Bftq) {
            return Err(format!("cost_kappa {kappa} is not a BFTQ setting in [0, 100]"));
        }
        params.check_lambdas().map_err(|e| e.to_string())?;
        if params.algo == Algorithm::Lagrange && params.lambda != 0.0 {
            return Err(format!("a Lagrangian model with λ {} in its settings", params.lambda));
        }
        let lambdas = p.prices().iter().map(|p| p.lambda).collect::<Vec<_>>();
        if lambdas != params.lambdas {
            return Err(format!(
                "the policy's prices {lambdas:?} differ from the training settings' {:?}",
                params.lambdas
            ));
        }
        if trends_of(p).is_some() != params.regressor.leaf_trends {
            return Err(format!(
                "leaf trends {} in the policy, leaf_trends {} in the training settings",
                if trends_of(p).is_some() { "present" } else { "absent" },
                params.regressor.leaf_trends
            ));
        }
        let d = p.state_dim();
        let agrees = match p.start_table() {
            None => params.start_neighbours.is_off(),
            Some(t) => t.actions.iter().all(|r| match params.start_neighbours {
                // `auto` counted the batch's rows, which the file does not keep.
                crate::params::StartNeighbours::Auto => r.neighbours <= r.states.len() / d,
                k => r.neighbours == k.rows(r.states.len() / d),
            }),
        };
        if !agrees {
            return Err(format!(
                "the first step's neighbours {} disagree with start_neighbours {} in the training settings",
                p.start_table().map_or("absent".into(), |t| format!(
                    "{:?}",
                    t.actions.iter().map(|r| r.neighbours).collect::<Vec<_>>()
                )),
                params.start_neighbours
            ));
        }
        let floors = p.variants().iter().skip(1).map(|v| v.floor).collect::<Vec<_>>();
        if floors != params.floors {
            return Err(format!(
                "the policy's price floors {floors:?} differ from the training settings' {:?}",
                params.floors
            ));
        }
        Ok(())
    }
}

/// The training record from its JSON. A record's settings that do not
/// name a leaf cap are from a model without one (the cap's 0, which is left
/// out when written), and those that do not name π and b's cap are from a
/// model whose π and b had the Q-functions' cap (`None`, left out when
/// written), whatever the defaults of a new training.
fn decode_record(json: &[u8]) -> serde_json::Result<TrainingInfo> {
    let mut value: serde_json::Value = serde_json::from_slice(json)?;
    if let Some(regressor) = value.pointer_mut("/params/regressor").and_then(|r| r.as_object_mut()) {
        regressor.entry("max_leaves").or_insert(0.into());
        regressor.entry("policy_max_leaves").or_insert(serde_json::Value::Null);
        regressor.entry("split_budgets").or_insert(0.into());
    }
    serde_json::from_value(value)
}

/// A writer that hashes what passes through it (the payload's checksum)
/// and keeps the first I/O error it meets.
struct Hashing<W> {
    inner: W,
    hash: Fnv64,
    error: Option<std::io::Error>,
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.inner.write(buf) {
            Ok(n) => {
                self.hash.write(&buf[..n]);
                Ok(n)
            }
            Err(e) => {
                let kind = e.kind();
                self.error.get_or_insert(e);
                Err(kind.into())
            }
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        // postcard flushes at the end of its encoding: a buffered write that
        // fails surfaces here.
        self.inner.flush().map_err(|e| {
            let kind = e.kind();
            self.error.get_or_insert(e);
            kind.into()
        })
    }
}
