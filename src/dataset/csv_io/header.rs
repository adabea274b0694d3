//! The header: where each column of the batch sits.

use std::fmt::Write as _;

use super::error::{DatasetError, MAX_LISTED_COLUMNS};

/// Where each required column sits (0-based) in the header.
#[derive(Debug)]
pub(super) struct Layout {
    pub(super) states: Vec<usize>,
    pub(super) next_states: Vec<usize>,
    pub(super) action: usize,
    pub(super) reward: usize,
    pub(super) cost: usize,
    pub(super) done: usize,
}

impl Layout {
    pub(super) fn from_header(names: &[String], source: &str, line: u64) -> Result<Layout, DatasetError> {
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
pub(super) fn column_index(suffix: &str, prefix: &str) -> Result<Option<usize>, String> {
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
