//! `bftq serve` settings: flags and environment variables, checked into a
//! loaded model, a bound listener and [`Settings`] before anything runs.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use super::decision_log::LogSettings;
use super::domain::AdminToken;
use super::models::{ModelSet, ModelSource};
use super::store::StoreSpec;
use crate::model::{Model, ModelError};
use crate::policy::Mode;

/// The model `bftq serve` serves without `--model`: BFTQ on the paper's 5x5 world.
const EMBEDDED_MODEL: &[u8] = include_bytes!("../../models/paper-5x5.bftq");
const EMBEDDED_NAME: &str = "<embedded paper-5x5 model>";

/// `bftq serve`: every flag can also be set by its environment variable.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Model file; repeat to serve several (the first is active) [default:
    /// the embedded paper-5x5 model, unless --models is given].
    #[arg(long, env = "BFTQ_MODEL")]
    pub model: Vec<PathBuf>,
    /// Serve every *.bftq file of this directory too (by file name, after
    /// any --model); SIGHUP re-reads it.
    #[arg(long, env = "BFTQ_MODELS", value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Fingerprint of the model new episodes use [default: the first loaded].
    #[arg(long, env = "BFTQ_ACTIVE", value_name = "FINGERPRINT")]
    pub active: Option<String>,
    /// Enables the admin API (/v1/admin/...), which requires
    /// `Authorization: Bearer TOKEN`; without it there is no admin API.
    #[arg(long, env = "BFTQ_ADMIN_TOKEN", value_name = "TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Size limit of a model upload in bytes (larger answers 413).
    #[arg(long, env = "BFTQ_ADMIN_BODY_LIMIT", default_value_t = 1 << 30)]
    pub admin_body_limit: u64,
    /// Seconds an admin request may take, an upload's transfer and checks included.
    #[arg(long, env = "BFTQ_ADMIN_TIMEOUT", default_value_t = 600)]
    pub admin_timeout: u64,
    /// Address to listen on (HOST:PORT; port 0 picks a free one).
    #[arg(long, env = "BFTQ_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Execution mode of every decision: fitted (π and b) or hull (exact SOLVE).
    #[arg(long, env = "BFTQ_MODE", default_value = "fitted")]
    pub mode: Mode,
    /// Seconds an unused episode is kept.
    #[arg(long, env = "BFTQ_EPISODE_TTL", default_value_t = 3600)]
    pub episode_ttl: u64,
    /// Live episodes at most (creating one more answers 503).
    #[arg(long, env = "BFTQ_MAX_EPISODES", default_value_t = 100_000)]
    pub max_episodes: usize,
    /// Request body size limit in bytes (larger answers 413).
    #[arg(long, env = "BFTQ_BODY_LIMIT", default_value_t = 65_536)]
    pub body_limit: usize,
    /// Seconds a request may take, reading its body included (longer answers 408).
    #[arg(long, env = "BFTQ_REQUEST_TIMEOUT", default_value_t = 10)]
    pub request_timeout: u64,
    /// Requests handled at once (more answer 503).
    #[arg(long, env = "BFTQ_CONCURRENCY", default_value_t = 1024)]
    pub concurrency: usize,
    /// Where episodes live: memory (this process: a restart loses them) or
    /// redis://HOST:PORT[/DB] (shared by every replica, kept across restarts).
    #[arg(long, env = "BFTQ_STORE", default_value = "memory")]
    pub store: String,
    /// Prefix of the store's Redis keys, so that services can share one Redis.
    #[arg(long, env = "BFTQ_STORE_PREFIX", default_value = "bftq")]
    pub store_prefix: String,
    /// Append every decision and feedback to JSON-lines files in this
    /// directory (created if missing), for `bftq logs to-batch`.
    #[arg(long, env = "BFTQ_DECISION_LOG", value_name = "DIR")]
    pub decision_log: Option<PathBuf>,
    /// Size in bytes at which a decision-log file is closed and the next one opened.
    #[arg(long, env = "BFTQ_DECISION_LOG_MAX_BYTES", default_value_t = 64 << 20)]
    pub decision_log_max_bytes: u64,
    /// Decision-log entries waiting to be written at most; more are dropped
    /// (counted in bftq_decision_log_dropped_total), never waited for.
    #[arg(long, env = "BFTQ_DECISION_LOG_QUEUE", default_value_t = 65_536)]
    pub decision_log_queue: usize,
    /// Explore: mix this share of the uniform distribution over the actions
    /// into every decision (logged propensities included), so that
    /// `bftq ope` can evaluate other policies from the logs. Exploring
    /// spends beyond the budget: keep it small, on a share of traffic.
    #[arg(long, env = "BFTQ_EXPLORE", default_value_t = 0.0, value_name = "EPS")]
    pub explore: f64,
    /// Tokio worker threads [default: the number of CPUs].
    #[arg(long, env = "BFTQ_WORKERS")]
    pub workers: Option<usize>,
}

/// How a server behaves, apart from its model and address.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The execution mode of every decision.
    pub mode: Mode,
    /// Idle time after which an episode is forgotten.
    pub episode_ttl: Duration,
    /// How often expired episodes are swept.
    pub sweep_every: Duration,
    /// Live episodes at most.
    pub max_episodes: usize,
    /// Request body size limit in bytes.
    pub body_limit: usize,
    /// Time a request may take.
    pub request_timeout: Duration,
    /// Requests handled at once.
    pub concurrency: usize,
    /// Where episodes live.
    pub store: StoreSpec,
    /// The admin API's bearer token; none: no admin API.
    pub admin_token: Option<AdminToken>,
    /// Size limit of a model upload in bytes.
    pub admin_body_limit: u64,
    /// Time an admin request may take.
    pub admin_timeout: Duration,
    /// The decision log; none: decisions are not logged.
    pub decision_log: Option<LogSettings>,
    /// The share of the uniform distribution mixed into every decision.
    pub explore: f64,
}

impl Default for Settings {
    /// The defaults of `bftq serve`.
    fn default() -> Self {
        let ttl = Duration::from_secs(3600);
        Settings {
            mode: Mode::Fitted,
            episode_ttl: ttl,
            sweep_every: sweep_every(ttl),
            max_episodes: 100_000,
            body_limit: 65_536,
            request_timeout: Duration::from_secs(10),
            concurrency: 1024,
            store: StoreSpec::Memory,
            admin_token: None,
            admin_body_limit: 1 << 30,
            admin_timeout: Duration::from_secs(600),
            decision_log: None,
            explore: 0.0,
        }
    }
}

/// The longest episode TTL (10 years): well within what Redis's PEXPIRE takes.
const MAX_EPISODE_TTL: Duration = Duration::from_secs(10 * 365 * 86_400);

/// A tenth of the TTL, within [1 s, 30 s]: expired episodes linger at most
/// that long past their TTL (and a full store sweeps on its own).
fn sweep_every(ttl: Duration) -> Duration {
    (ttl / 10).clamp(Duration::from_secs(1), Duration::from_secs(30))
}

impl Settings {
    /// Checks that every limit is usable.
    pub fn check(&self) -> Result<(), ServerError> {
        let positive = [
            ("episode TTL", self.episode_ttl.is_zero()),
            ("sweep interval", self.sweep_every.is_zero()),
            ("request timeout", self.request_timeout.is_zero()),
            ("max episodes", self.max_episodes == 0),
            ("body limit", self.body_limit == 0),
            ("concurrency", self.concurrency == 0),
            ("admin body limit", self.admin_body_limit == 0),
            ("admin timeout", self.admin_timeout.is_zero()),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, zero)| *zero) {
            return Err(ServerError::Config(format!("the {name} must be greater than 0")));
        }
        if !(0.0..=1.0).contains(&self.explore) {
            return Err(ServerError::Config(format!(
                "--explore {}: a share in [0, 1]",
                self.explore
            )));
        }
        if self.episode_ttl > MAX_EPISODE_TTL {
            return Err(ServerError::Config(format!(
                "the episode TTL must be at most {} s (10 years)",
                MAX_EPISODE_TTL.as_secs()
            )));
        }
        Ok(())
    }
}

/// Why the server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid server settings: {0}")]
    Config(String),
    #[error("cannot open the episode store: {0}")]
    Store(String),
    #[error("cannot start the runtime: {0}")]
    Runtime(#[source] std::io::Error),
    #[error("server failed: {0}")]
    Serve(#[source] std::io::Error),
}

/// Everything `serve` needs, checked.
#[derive(Debug)]
pub(crate) struct Config {
    pub models: ModelSet,
    pub listener: std::net::TcpListener,
    pub settings: Settings,
    pub workers: Option<usize>,
}

impl Config {
    /// Loads the models, checks the limits, binds the address (in this
    /// order, so a bad model never holds a port).
    pub fn from_args(args: ServeArgs) -> Result<Config, ServerError> {
        let models = if args.model.is_empty() && args.models.is_none() {
            ModelSet::new(
                vec![(embedded_model()?, ModelSource::Embedded)],
                args.active.clone(),
                None,
            )
        } else {
            ModelSet::load(&args.model, args.models.as_deref(), args.active.clone())?
        };
        let admin_token = args
            .admin_token
            .as_deref()
            .map(AdminToken::new)
            .transpose()
            .map_err(ServerError::Config)?;
        if args.workers == Some(0) {
            return Err(ServerError::Config(
                "the number of workers must be greater than 0".into(),
            ));
        }
        let ttl = Duration::from_secs(args.episode_ttl);
        let settings = Settings {
            mode: args.mode,
            episode_ttl: ttl,
            sweep_every: sweep_every(ttl),
            max_episodes: args.max_episodes,
            body_limit: args.body_limit,
            request_timeout: Duration::from_secs(args.request_timeout),
            concurrency: args.concurrency,
            store: StoreSpec::parse(&args.store, &args.store_prefix).map_err(ServerError::Config)?,
            admin_token,
            admin_body_limit: args.admin_body_limit,
            admin_timeout: Duration::from_secs(args.admin_timeout),
            decision_log: args.decision_log.map(|dir| LogSettings {
                dir,
                max_file_bytes: args.decision_log_max_bytes,
                queue: args.decision_log_queue,
            }),
            explore: args.explore,
        };
        settings.check()?;
        let bind_error = |source| ServerError::Bind {
            addr: args.addr.clone(),
            source,
        };
        let listener = std::net::TcpListener::bind(&args.addr).map_err(bind_error)?;
        // tokio takes over a std listener only in non-blocking mode.
        listener.set_nonblocking(true).map_err(bind_error)?;
        Ok(Config {
            models,
            listener,
            settings,
            workers: args.workers,
        })
    }
}

/// The model built into the binary.
pub fn embedded_model() -> Result<Model, ModelError> {
    Model::from_bytes(EMBEDDED_MODEL, EMBEDDED_NAME)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_model_loads() {
        let m = embedded_model();
        assert!(m.is_ok(), "{m:?}");
    }

    #[test]
    fn defaults_are_valid_and_zero_limits_are_not() {
        assert!(Settings::default().check().is_ok());
        let bad = Settings {
            concurrency: 0,
            ..Settings::default()
        };
        match bad.check() {
            Err(e) => assert!(e.to_string().contains("concurrency"), "{e}"),
            Ok(()) => panic!("a concurrency of 0 passed"),
        }
        assert_eq!(sweep_every(Duration::from_secs(3600)), Duration::from_secs(30));
        assert_eq!(sweep_every(Duration::from_secs(1)), Duration::from_secs(1));
    }
}
