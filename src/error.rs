//! The crate-level error: one variant per area, each area keeping its own
//! typed error with messages a user can act on.

use thiserror::Error;

/// Any error of the bftq library.
#[derive(Debug, Error)]
pub enum Error {
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error(transparent)]
    Params(#[from] crate::params::ParamsError),
    #[error(transparent)]
    Train(#[from] crate::fitted_q::TrainError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    #[error(transparent)]
    Env(#[from] crate::env::EnvError),
    #[error(transparent)]
    Optimum(#[from] crate::optimum::OptimumError),
    #[error(transparent)]
    Policy(#[from] crate::policy::PolicyError),
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
