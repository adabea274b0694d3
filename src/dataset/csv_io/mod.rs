//! The batch CSV format of docs/formats.md §1: reading (with errors that name the
//! source, line and column) and writing.
//!
//! ```text
//! state_0,...,state_{d-1},action,reward,cost,next_state_0,...,next_state_{d-1},done
//! ```
//!
//! - `d >= 1` is inferred from the header: `state_k` columns for
//!   `k = 0..d-1`, without gaps; `next_state_k` must match them one for one.
//! - Columns may come in any order; extra columns (`episode`, `step`, ...) are
//!   ignored. Whitespace around header names and fields is trimmed.
//! - `state_*`, `next_state_*`, `reward` and `cost` are finite numbers;
//!   `action` is a non-negative integer (`2`, not `2.0`); `done` is `0`, `1`,
//!   `true` or `false` (case-insensitive).
//! - Every row has exactly as many fields as the header. Empty lines are
//!   skipped (they hold no field), anything else is a row and is checked.
//! - Lines are counted from 1 (the header is line 1 unless empty lines
//!   precede it); `\n` and `\r\n` line ends are both understood.
//!
//! Layout: [`error`] (the error type and its wording), [`header`] (where
//! the columns sit), [`read`] and [`write`].

mod error;
mod header;
mod read;
mod write;

pub use error::DatasetError;
pub use read::{read_csv, read_csv_from};
pub use write::{write_csv, write_csv_to};

#[cfg(test)]
mod tests;
