//! What can go wrong reading or writing a batch CSV, and the words its
//! messages share.

use std::io;
use std::path::PathBuf;

use thiserror::Error;

/// How many header names an error message lists before cutting short.
pub(super) const MAX_LISTED_COLUMNS: usize = 16;

pub(super) const EXPECTED_NUMBER: &str = "a finite number";
pub(super) const EXPECTED_ACTION: &str = "a non-negative integer action index";
pub(super) const EXPECTED_DONE: &str = "0, 1, true or false";

/// What can go wrong reading or writing a batch CSV. Every message names the
/// source; errors about the content also give the 1-based line and, for a
/// field, the 1-based column with its header name, what was expected and
/// what was found.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// A file could not be opened or created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },

    /// Reading failed midway (an I/O error of the underlying reader).
    #[error("{source_name}, line {line}: read error: {source}")]
    Read {
        /// The file or stream name.
        source_name: String,
        /// The line the reader had reached.
        line: u64,
        /// The cause.
        source: csv::Error,
    },

    /// Writing failed midway.
    #[error("{destination}: write error: {source}")]
    Write {
        /// The file (or `<writer>` for [`write_csv_to`]).
        destination: String,
        /// The cause.
        source: io::Error,
    },

    /// The input holds no transition: it is empty or has only a header.
    #[error(
        "{source_name}: no transitions: {}",
        if *header_found { "the header is not followed by any row" } else { "the input is empty" }
    )]
    Empty {
        /// The file or stream name.
        source_name: String,
        /// True when a header was read (and no row followed).
        header_found: bool,
    },

    /// A required column is absent from the header.
    #[error("{source_name}, line {line} (header): missing column \"{column}\"; the header has: {found}")]
    MissingColumn {
        /// The file or stream name.
        source_name: String,
        /// The header line.
        line: u64,
        /// The missing column's name, e.g. `reward` or `next_state_1`.
        column: String,
        /// The header's column names, comma-separated (cut short if long).
        found: String,
    },

    /// The `state_k` columns do not run from `state_0` without gaps.
    #[error(
        "{source_name}, line {line} (header): missing column \"{column}\": state columns must run from state_0 without gaps, found {found}"
    )]
    StateColumnGap {
        /// The file or stream name.
        source_name: String,
        /// The header line.
        line: u64,
        /// The first missing state column, e.g. `state_1`.
        column: String,
        /// The state columns present, comma-separated (cut short if long).
        found: String,
    },

    /// A `next_state_k` column has no `state_k` counterpart.
    #[error(
        "{source_name}, line {line}, column {column} ({name}): expected next_state columns matching {} one for one, found {name} without state_{index}",
        state_range(*state_dim)
    )]
    UnmatchedNextState {
        /// The file or stream name.
        source_name: String,
        /// The header line.
        line: u64,
        /// 1-based column of the unmatched `next_state_k`.
        column: usize,
        /// Its header name.
        name: String,
        /// Its index `k`.
        index: usize,
        /// The state dimension given by the `state_k` columns.
        state_dim: usize,
    },

    /// A required column appears twice.
    #[error("{source_name}, line {line}, column {column} ({name}): duplicate column, already at column {first}")]
    DuplicateColumn {
        /// The file or stream name.
        source_name: String,
        /// The header line.
        line: u64,
        /// 1-based column of the second occurrence.
        column: usize,
        /// The duplicated name.
        name: String,
        /// 1-based column of the first occurrence.
        first: usize,
    },

    /// A `state_k`/`next_state_k` name whose index is not written plainly
    /// (`state_01`) or is absurdly large.
    #[error(
        "{source_name}, line {line}, column {column} ({name}): expected a column name like {expected}, found \"{name}\""
    )]
    BadColumnName {
        /// The file or stream name.
        source_name: String,
        /// The header line.
        line: u64,
        /// 1-based column.
        column: usize,
        /// The header name.
        name: String,
        /// What such a name should look like.
        expected: String,
    },

    /// A field that does not hold what its column requires.
    #[error("{source_name}, line {line}, column {column} ({name}): expected {expected}, found {found:?}")]
    Field {
        /// The file or stream name.
        source_name: String,
        /// 1-based line of the row.
        line: u64,
        /// 1-based column.
        column: usize,
        /// The column's header name.
        name: String,
        /// What the column requires, e.g. `a finite number`.
        expected: &'static str,
        /// The field's text (trimmed, cut short if long).
        found: String,
    },

    /// A row with more or fewer fields than the header.
    #[error("{source_name}, line {line}: expected {expected} fields (as many as the header), found {found}")]
    Ragged {
        /// The file or stream name.
        source_name: String,
        /// 1-based line of the row.
        line: u64,
        /// The header's field count.
        expected: usize,
        /// The row's field count.
        found: usize,
    },

    /// An action index at or beyond the number of actions.
    #[error(
        "{source_name}, line {line}, column {column} ({name}): {}",
        action_range_message(*action, *limit, *given)
    )]
    ActionOutOfRange {
        /// The file or stream name.
        source_name: String,
        /// 1-based line of the row.
        line: u64,
        /// 1-based column of `action`.
        column: usize,
        /// The column's header name (`action`).
        name: String,
        /// The action index found.
        action: usize,
        /// Actions must be below this: the given `n_actions`, or the cap on
        /// an inferred number of actions.
        limit: usize,
        /// True when `limit` is the `n_actions` given by the caller.
        given: bool,
    },

    /// A batch that cannot be written as CSV (inconsistent lengths,
    /// non-finite values, an action beyond `n_actions`).
    #[error("cannot write the batch: {reason}")]
    InvalidBatch {
        /// What is wrong.
        reason: String,
    },
}

pub(super) fn state_range(d: usize) -> String {
    match d {
        0 => "no state column".to_string(),
        1 => "state_0".to_string(),
        _ => format!("state_0..state_{}", d - 1),
    }
}

pub(super) fn action_range_message(action: usize, limit: usize, given: bool) -> String {
    if given {
        format!("expected an action index in 0..{limit} (n_actions = {limit}), found {action}")
    } else {
        format!(
            "expected an action index below {limit} (give the number of actions explicitly to allow more), found {action}"
        )
    }
}
