//! The model file: one versioned, self-describing, checksummed artifact.
//!
//! Layout (all integers little-endian):
//!
//! | bytes | what |
//! |---|---|
//! | 8 | magic `BFTQMODL` |
//! | 4 | format version (u32) |
//! | 8 | payload length (u64) |
//! | n | payload: the training record's length (u64), the record in JSON, the policy in postcard (format 2: then its price-floor variants, in postcard) |
//! | 8 | FNV-1a 64 of the payload |
//!
//! The training record is JSON so that settings added in later versions
//! (with defaults) still read; the policy, large and positional, is postcard,
//! and a change of its layout bumps the format version. A model without
//! price floors is written as format 1, as builds before floors wrote it;
//! one with floors as format 2, which those builds refuse.
//!
//! Loading checks each in turn and then every part of the model (shapes,
//! tree structure, grid, names), so a truncated, corrupt, foreign or
//! newer-format file is refused with a message saying which, and a model is
//! never half-loaded.

mod build;
mod file;
mod record;

pub use file::{FORMAT_VERSION, Model, ModelError, TrainingInfo};

#[cfg(test)]
mod tests;
