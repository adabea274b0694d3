//! Errors of the simulators: reading, parsing and checking world files.

use std::path::PathBuf;

use thiserror::Error;

/// Why a world could not be loaded or is not usable.
#[derive(Debug, Error)]
pub enum EnvError {
    /// The world file could not be read.
    #[error("cannot read world file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text is not JSON of the world's shape (docs/formats.md §2); `message`
    /// carries serde_json's line and column.
    #[error("{source_name}: not a valid world file: {message}")]
    Json { source_name: String, message: String },
    /// The JSON is well formed but a value is out of its domain; `field` is
    /// the JSON path of the value (e.g. `holes[2].radius`).
    #[error("invalid world: `{field}` {message}")]
    Invalid { field: String, message: String },
}
