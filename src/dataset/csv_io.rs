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

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use csv::ByteRecord;
use thiserror::Error;

use super::batch::{Batch, Transition};

/// When the number of actions is not given, the largest action index
/// accepted (exclusive). Beyond it a typo (`1000000` for `1`) would silently
/// create a million actions; users with that many pass `n_actions`.
const MAX_INFERRED_ACTIONS: usize = 1 << 16;

/// How many header names an error message lists before cutting short.
const MAX_LISTED_COLUMNS: usize = 16;

/// How many characters of a bad field an error message quotes.
const MAX_SHOWN_CHARS: usize = 48;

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

fn state_range(d: usize) -> String {
    match d {
        0 => "no state column".to_string(),
        1 => "state_0".to_string(),
        _ => format!("state_0..state_{}", d - 1),
    }
}

fn action_range_message(action: usize, limit: usize, given: bool) -> String {
    if given {
        format!("expected an action index in 0..{limit} (n_actions = {limit}), found {action}")
    } else {
        format!(
            "expected an action index below {limit} (give the number of actions explicitly to allow more), found {action}"
        )
    }
}

/// Reads a batch CSV file. `n_actions`, when given, is the number of actions
/// A (every action must be below it, and the batch has exactly A actions);
/// otherwise A is the largest action index seen + 1.
///
/// Errors name the file, and for bad content the line and column.
pub fn read_csv(path: &Path, n_actions: Option<usize>) -> Result<Batch, DatasetError> {
    let file = File::open(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_csv_from(file, &path.display().to_string(), n_actions)
}

/// Reads a batch CSV from any reader; `source` names it in error messages
/// (a file name, `<stdin>`, ...). See [`read_csv`] for `n_actions`.
pub fn read_csv_from<R: Read>(r: R, source: &str, n_actions: Option<usize>) -> Result<Batch, DatasetError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(Tracker::new(r));
    let mut rec = ByteRecord::new();

    // Header.
    let read = |rdr: &mut csv::Reader<Tracker<R>>, rec: &mut ByteRecord| {
        rdr.read_byte_record(rec).map_err(|e| DatasetError::Read {
            source_name: source.to_string(),
            line: rdr.position().line(),
            source: e,
        })
    };
    if !read(&mut rdr, &mut rec)? {
        return Err(DatasetError::Empty {
            source_name: source.to_string(),
            header_found: false,
        });
    }
    let header_line = record_line(&rdr, &rec);
    let names: Vec<String> = rec
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let f = if i == 0 {
                f.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(f)
            } else {
                f
            };
            String::from_utf8_lossy(f).trim().to_string()
        })
        .collect();
    if names.iter().all(String::is_empty) {
        // A line of blanks: there is no header (and nothing else) to read.
        if !read(&mut rdr, &mut rec)? {
            return Err(DatasetError::Empty {
                source_name: source.to_string(),
                header_found: false,
            });
        }
    }
    let layout = Layout::from_header(&names, source, header_line)?;
    let d = layout.states.len();

    // Rows.
    let mut batch = Batch::new(d, n_actions.unwrap_or(0));
    let (limit, given) = match n_actions {
        Some(n) => (n, true),
        None => (MAX_INFERRED_ACTIONS, false),
    };
    let mut state = vec![0.0; d];
    let mut next_state = vec![0.0; d];
    let row_ctx = RowCtx { source, names: &names };
    while read(&mut rdr, &mut rec)? {
        if rec.len() != names.len() {
            return Err(DatasetError::Ragged {
                source_name: source.to_string(),
                line: record_line(&rdr, &rec),
                expected: names.len(),
                found: rec.len(),
            });
        }
        let field = |col: usize| rec.get(col).unwrap_or_default();
        let fail = |col: usize, expected: &'static str| {
            row_ctx.field_error(record_line(&rdr, &rec), col, expected, field(col))
        };
        for (x, &col) in state.iter_mut().zip(&layout.states) {
            *x = parse_f64(field(col)).ok_or_else(|| fail(col, EXPECTED_NUMBER))?;
        }
        let action = parse_action(field(layout.action)).ok_or_else(|| fail(layout.action, EXPECTED_ACTION))?;
        if action >= limit {
            return Err(DatasetError::ActionOutOfRange {
                source_name: source.to_string(),
                line: record_line(&rdr, &rec),
                column: layout.action + 1,
                name: names[layout.action].clone(),
                action,
                limit,
                given,
            });
        }
        let reward = parse_f64(field(layout.reward)).ok_or_else(|| fail(layout.reward, EXPECTED_NUMBER))?;
        let cost = parse_f64(field(layout.cost)).ok_or_else(|| fail(layout.cost, EXPECTED_NUMBER))?;
        for (x, &col) in next_state.iter_mut().zip(&layout.next_states) {
            *x = parse_f64(field(col)).ok_or_else(|| fail(col, EXPECTED_NUMBER))?;
        }
        let done = parse_done(field(layout.done)).ok_or_else(|| fail(layout.done, EXPECTED_DONE))?;
        batch.push(Transition {
            state: &state,
            action,
            reward,
            cost,
            next_state: &next_state,
            done,
        });
    }
    if batch.is_empty() {
        return Err(DatasetError::Empty {
            source_name: source.to_string(),
            header_found: true,
        });
    }
    Ok(batch)
}

const EXPECTED_NUMBER: &str = "a finite number";
const EXPECTED_ACTION: &str = "a non-negative integer action index";
const EXPECTED_DONE: &str = "0, 1, true or false";

/// Where each required column sits (0-based) in the header.
#[derive(Debug)]
struct Layout {
    states: Vec<usize>,
    next_states: Vec<usize>,
    action: usize,
    reward: usize,
    cost: usize,
    done: usize,
}

impl Layout {
    fn from_header(names: &[String], source: &str, line: u64) -> Result<Layout, DatasetError> {
        let mut action = None;
        let mut reward = None;
        let mut cost = None;
        let mut done = None;
        // (index k, column)
        let mut states: Vec<(usize, usize)> = Vec::new();
        let mut nexts: Vec<(usize, usize)> = Vec::new();
        let duplicate = |col: usize, first: usize| DatasetError::DuplicateColumn {
            source_name: source.to_string(),
            line,
            column: col + 1,
            name: names[col].clone(),
            first: first + 1,
        };
        for (col, name) in names.iter().enumerate() {
            let slot = match name.as_str() {
                "action" => Some(&mut action),
                "reward" => Some(&mut reward),
                "cost" => Some(&mut cost),
                "done" => Some(&mut done),
                _ => None,
            };
            if let Some(slot) = slot {
                if let Some(first) = *slot {
                    return Err(duplicate(col, first));
                }
                *slot = Some(col);
                continue;
            }
            for (prefix, list) in [("next_state_", &mut nexts), ("state_", &mut states)] {
                if let Some(suffix) = name.strip_prefix(prefix) {
                    if let Some(k) = column_index(suffix, prefix).map_err(|expected| DatasetError::BadColumnName {
                        source_name: source.to_string(),
                        line,
                        column: col + 1,
                        name: name.clone(),
                        expected,
                    })? {
                        list.push((k, col));
                    }
                    break;
                }
            }
        }

        let listing = |cols: &mut dyn Iterator<Item = usize>| -> String {
            let all: Vec<usize> = cols.collect();
            let mut s = String::new();
            for (i, &c) in all.iter().take(MAX_LISTED_COLUMNS).enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                s.push_str(if names[c].is_empty() { "\"\"" } else { &names[c] });
            }
            if all.len() > MAX_LISTED_COLUMNS {
                let _ = write!(s, ", ... ({} columns)", all.len());
            }
            if all.is_empty() {
                s.push_str("no column");
            }
            s
        };
        let missing = |column: String| DatasetError::MissingColumn {
            source_name: source.to_string(),
            line,
            column,
            found: listing(&mut (0..names.len())),
        };

        // state_0..state_{d-1}, contiguous.
        states.sort_unstable();
        if states.is_empty() {
            return Err(missing("state_0".to_string()));
        }
        for (pos, w) in states.iter().enumerate() {
            if pos > 0 && states[pos - 1].0 == w.0 {
                let (first, second) = (states[pos - 1].1.min(w.1), states[pos - 1].1.max(w.1));
                return Err(duplicate(second, first));
            }
            if w.0 != pos {
                return Err(DatasetError::StateColumnGap {
                    source_name: source.to_string(),
                    line,
                    column: format!("state_{pos}"),
                    found: listing(&mut states.iter().map(|s| s.1)),
                });
            }
        }
        let d = states.len();

        let action = action.ok_or_else(|| missing("action".to_string()))?;
        let reward = reward.ok_or_else(|| missing("reward".to_string()))?;
        let cost = cost.ok_or_else(|| missing("cost".to_string()))?;

        // next_state_k for k in 0..d, nothing else.
        nexts.sort_unstable();
        for (pos, w) in nexts.iter().enumerate() {
            if pos > 0 && nexts[pos - 1].0 == w.0 {
                let (first, second) = (nexts[pos - 1].1.min(w.1), nexts[pos - 1].1.max(w.1));
                return Err(duplicate(second, first));
            }
        }
        if let Some(&(index, col)) = nexts.iter().find(|(k, _)| *k >= d) {
            return Err(DatasetError::UnmatchedNextState {
                source_name: source.to_string(),
                line,
                column: col + 1,
                name: names[col].clone(),
                index,
                state_dim: d,
            });
        }
        // Now every k < d and the k are distinct: a gap means fewer than d.
        let mut next_states = Vec::with_capacity(d);
        for k in 0..d {
            match nexts.get(k) {
                Some(&(j, col)) if j == k => next_states.push(col),
                _ => return Err(missing(format!("next_state_{k}"))),
            }
        }

        let done = done.ok_or_else(|| missing("done".to_string()))?;
        Ok(Layout {
            states: states.iter().map(|s| s.1).collect(),
            next_states,
            action,
            reward,
            cost,
            done,
        })
    }
}

/// The index `k` of a `state_k`/`next_state_k` name: `Ok(None)` when the
/// suffix is not a number (an extra column such as `state_label`), an error
/// (what the name should look like) when it is a number written oddly.
fn column_index(suffix: &str, prefix: &str) -> Result<Option<usize>, String> {
    if suffix.is_empty() || !suffix.bytes().all(|b| b.is_ascii_digit()) {
        return Ok(None);
    }
    let k: usize = suffix
        .parse()
        .map_err(|_| format!("{prefix}<k> with a reasonable index k"))?;
    if k.to_string() != suffix {
        return Err(format!("{prefix}{k} (no leading zeros)"));
    }
    Ok(Some(k))
}

/// Context for field errors in rows.
struct RowCtx<'a> {
    source: &'a str,
    names: &'a [String],
}

impl RowCtx<'_> {
    #[cold]
    fn field_error(&self, line: u64, col: usize, expected: &'static str, raw: &[u8]) -> DatasetError {
        DatasetError::Field {
            source_name: self.source.to_string(),
            line,
            column: col + 1,
            name: self.names.get(col).cloned().unwrap_or_default(),
            expected,
            found: shown(raw),
        }
    }
}

/// A field's text for an error message: trimmed, lossily decoded, cut short.
fn shown(raw: &[u8]) -> String {
    let text = String::from_utf8_lossy(raw.trim_ascii());
    if text.chars().count() > MAX_SHOWN_CHARS {
        let mut s: String = text.chars().take(MAX_SHOWN_CHARS).collect();
        s.push_str("...");
        s
    } else {
        text.into_owned()
    }
}

#[inline]
fn parse_f64(raw: &[u8]) -> Option<f64> {
    let text = std::str::from_utf8(raw.trim_ascii()).ok()?;
    let x: f64 = text.parse().ok()?;
    x.is_finite().then_some(x)
}

#[inline]
fn parse_action(raw: &[u8]) -> Option<usize> {
    let t = raw.trim_ascii();
    if t.is_empty() || !t.iter().all(u8::is_ascii_digit) {
        return None;
    }
    std::str::from_utf8(t).ok()?.parse().ok()
}

#[inline]
fn parse_done(raw: &[u8]) -> Option<bool> {
    match raw.trim_ascii() {
        b"0" => Some(false),
        b"1" => Some(true),
        t if t.eq_ignore_ascii_case(b"false") => Some(false),
        t if t.eq_ignore_ascii_case(b"true") => Some(true),
        _ => None,
    }
}

/// A reader that remembers the last chunk it handed out, so that the byte
/// ending a record can be looked at.
///
/// Why: the csv crate's `Position::line()` of a record is the line where the
/// reader stood *before* it skipped empty lines, so it is wrong for a row
/// that follows an empty line. The reader's position *after* the record is
/// exact; the record's first line is that minus the newlines inside the
/// record minus one if the record ended with `\n` (with `\r\n` the `\n` is
/// only consumed with the next record). The csv crate's buffer only refills
/// when empty, so that last byte always lies in the last chunk read.
struct Tracker<R> {
    inner: R,
    served: u64,
    last: Vec<u8>,
    last_start: u64,
}

impl<R> Tracker<R> {
    fn new(inner: R) -> Self {
        Tracker {
            inner,
            served: 0,
            last: Vec::new(),
            last_start: 0,
        }
    }

    fn byte_at(&self, offset: u64) -> Option<u8> {
        let i = usize::try_from(offset.checked_sub(self.last_start)?).ok()?;
        self.last.get(i).copied()
    }
}

impl<R: Read> Read for Tracker<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        if n > 0 {
            self.last.clear();
            self.last.extend_from_slice(&buf[..n]);
            self.last_start = self.served;
            self.served += n as u64;
        }
        Ok(n)
    }
}

/// The 1-based line where `rec`, just read by `rdr`, starts.
#[cold]
fn record_line<R: Read>(rdr: &csv::Reader<Tracker<R>>, rec: &ByteRecord) -> u64 {
    let end = rdr.position();
    let embedded = rec.as_slice().iter().filter(|&&b| b == b'\n').count() as u64;
    let last = end.byte().checked_sub(1).and_then(|p| rdr.get_ref().byte_at(p));
    match last {
        Some(b) => {
            let terminator = u64::from(b == b'\n');
            end.line().saturating_sub(embedded + terminator).max(1)
        }
        // Not expected; fall back on the csv crate's own count.
        None => rec.position().map_or(1, |p| p.line()),
    }
}

/// Writes `batch` to a CSV file (created or truncated), in the column order
/// `state_0,...,action,reward,cost,next_state_0,...,done`. Numbers are
/// written in Rust's shortest round-trip form, so reading the file back
/// gives the same values bit for bit; `done` is `0`/`1`.
///
/// The number of actions is not stored: reading back infers it from the
/// largest action (pass `Some(batch.n_actions)` to keep it). An empty batch
/// gives a header-only file, which [`read_csv`] rejects as holding no
/// transitions. The batch is checked before the file is touched.
pub fn write_csv(path: &Path, batch: &Batch) -> Result<(), DatasetError> {
    check_batch(batch)?;
    let file = File::create(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    write_rows(file, batch).map_err(|source| DatasetError::Write {
        destination: path.display().to_string(),
        source,
    })
}

/// Writes `batch` as CSV to any writer; see [`write_csv`].
pub fn write_csv_to<W: Write>(w: W, batch: &Batch) -> Result<(), DatasetError> {
    check_batch(batch)?;
    write_rows(w, batch).map_err(|source| DatasetError::Write {
        destination: "<writer>".to_string(),
        source,
    })
}

/// Checks what the CSV format needs: consistent lengths, `state_dim >= 1`,
/// finite numbers, actions below `n_actions`.
fn check_batch(batch: &Batch) -> Result<(), DatasetError> {
    let invalid = |reason: String| Err(DatasetError::InvalidBatch { reason });
    let n = batch.actions.len();
    let d = batch.state_dim;
    if d == 0 {
        return invalid("state_dim is 0; the CSV format needs at least one state column".into());
    }
    let rows = n.checked_mul(d);
    for (what, len, want) in [
        ("states", Some(batch.states.len()), rows),
        ("next_states", Some(batch.next_states.len()), rows),
        ("rewards", Some(batch.rewards.len()), Some(n)),
        ("costs", Some(batch.costs.len()), Some(n)),
        ("dones", Some(batch.dones.len()), Some(n)),
    ] {
        if len != want {
            return invalid(format!(
                "{what} holds {} values, expected {} ({n} transitions, state_dim {d})",
                len.unwrap_or(0),
                want.map_or_else(|| "more than fit in memory".to_string(), |w| w.to_string()),
            ));
        }
    }
    for i in 0..n {
        let a = batch.actions[i];
        if a >= batch.n_actions {
            return invalid(format!(
                "transition {i}: action {a} is not below n_actions = {}",
                batch.n_actions
            ));
        }
        let values = [("reward", batch.rewards[i]), ("cost", batch.costs[i])];
        let states = batch.states[i * d..(i + 1) * d].iter().map(|&x| ("state", x));
        let nexts = batch.next_states[i * d..(i + 1) * d].iter().map(|&x| ("next_state", x));
        if let Some((what, x)) = values
            .into_iter()
            .chain(states)
            .chain(nexts)
            .find(|(_, x)| !x.is_finite())
        {
            return invalid(format!(
                "transition {i}: a {what} value is {x}; the CSV format holds only finite numbers"
            ));
        }
    }
    Ok(())
}

fn csv_to_io(e: csv::Error) -> io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => io::Error::other(format!("{other:?}")),
    }
}

/// Writes a checked batch.
fn write_rows<W: Write>(w: W, batch: &Batch) -> io::Result<()> {
    let d = batch.state_dim;
    let mut wtr = csv::WriterBuilder::new().from_writer(w);
    let mut header: Vec<String> = (0..d).map(|k| format!("state_{k}")).collect();
    header.extend(["action", "reward", "cost"].map(String::from));
    header.extend((0..d).map(|k| format!("next_state_{k}")));
    header.push("done".to_string());
    wtr.write_record(&header).map_err(csv_to_io)?;

    let mut buf = String::with_capacity(32);
    let mut field = |wtr: &mut csv::Writer<W>, x: &dyn std::fmt::Display| -> io::Result<()> {
        buf.clear();
        write!(buf, "{x}").map_err(io::Error::other)?;
        wtr.write_field(buf.as_bytes()).map_err(csv_to_io)
    };
    let rows = batch
        .states
        .chunks_exact(d)
        .zip(batch.next_states.chunks_exact(d))
        .zip(&batch.actions)
        .zip(batch.rewards.iter().zip(&batch.costs))
        .zip(&batch.dones);
    for ((((s, ns), a), (r, c)), done) in rows {
        for x in s {
            field(&mut wtr, x)?;
        }
        field(&mut wtr, a)?;
        field(&mut wtr, r)?;
        field(&mut wtr, c)?;
        for x in ns {
            field(&mut wtr, x)?;
        }
        wtr.write_field(if *done { "1" } else { "0" }).map_err(csv_to_io)?;
        wtr.write_record(None::<&[u8]>).map_err(csv_to_io)?;
    }
    wtr.flush()
}

#[cfg(test)]
mod tests;
