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
    /// Feedback for a step the episode has not played yet.
    #[error("step {step} has not been acted yet: the next step to act is {next}")]
    NotActed { step: u64, next: u64 },
    /// Feedback for a step that has other feedback already.
    #[error("step {step} already has feedback with other values")]
    FeedbackConflict { step: u64 },
    #[error("too many live episodes (at most {0})")]
    TooManyEpisodes(usize),
    /// The episode runs on a model this server has not loaded.
    #[error("episode runs on model {episode}, which this server has not loaded (it has {})", loaded.join(", "))]
    ModelMismatch {
        episode: String,
        /// The server's active model.
        served: String,
        /// Every model the server has loaded.
        loaded: Vec<String>,
    },
    /// The store cannot be reached (Redis down, a timeout). A write sent
    /// before a timeout may still have been applied: a client that resends
    /// an act with its `step` gets the same decision either way.
    #[error("the episode store is unavailable: {0}")]
    Unavailable(String),
    /// The store holds something this build cannot read.
    #[error("the episode store holds a record this build cannot read: {0}")]
    Corrupt(String),
    /// The decision failed: nothing changed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

impl StoreError {
    /// A short name of the kind, for metrics.
    pub fn kind(&self) -> &'static str {
        match self {
            StoreError::UnknownEpisode(_) => "unknown_episode",
            StoreError::EpisodeEnded(_) => "episode_ended",
            StoreError::StepConflict { .. } => "step_conflict",
            StoreError::NotActed { .. } => "step_not_acted",
            StoreError::FeedbackConflict { .. } => "feedback_conflict",
            StoreError::TooManyEpisodes(_) => "too_many_episodes",
            StoreError::ModelMismatch { .. } => "model_mismatch",
            StoreError::Unavailable(_) => "unavailable",
            StoreError::Corrupt(_) => "corrupt",
            StoreError::Policy(_) => "policy",
        }
    }
}
