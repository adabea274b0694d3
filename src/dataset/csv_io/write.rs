//! Writing a batch CSV that reads back bit for bit.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, Write};
use std::path::Path;

use super::error::DatasetError;
use crate::dataset::batch::Batch;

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
