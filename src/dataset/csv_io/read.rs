//! Reading a batch CSV, with errors that name the line and column.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

use csv::ByteRecord;

use super::error::{DatasetError, EXPECTED_ACTION, EXPECTED_DONE, EXPECTED_NUMBER};
use super::header::Layout;
use crate::dataset::batch::{Batch, Transition};

/// When the number of actions is not given, the largest action index
/// accepted (exclusive). Beyond it a typo (`1000000` for `1`) would silently
/// create a million actions; users with that many pass `n_actions`.
pub(super) const MAX_INFERRED_ACTIONS: usize = 1 << 16;

/// How many characters of a bad field an error message quotes.
pub(super) const MAX_SHOWN_CHARS: usize = 48;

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
