//! Why the store refuses an operation (mapped to HTTP in `server::error`).

use crate::policy::PolicyError;
use crate::server::domain::EpisodeId;

/// An operation on episodes that cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StoreError {
    #[error("unknown episode {0} (never created, expired, or forgotten)")]
    UnknownEpisode(EpisodeId),
    #[error("episode {0} has already ended")]
    EpisodeEnded(EpisodeId),
    #[error("{message}")]
    StepConflict { expected: u64, found: u64, message: String },
    #[error("too many live episodes (at most {0})")]
    TooManyEpisodes(usize),
    /// The decision failed: nothing changed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}
