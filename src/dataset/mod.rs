//! Transitions and batches: the CSV format of docs/formats.md §1, read and written.

mod batch;
mod csv_io;
mod logs;

pub use batch::{Batch, Summary, Transition};
pub use csv_io::{DatasetError, read_csv, read_csv_from, write_csv, write_csv_to};
pub use logs::{JoinReport, LoggedRow, LogsError, join_logs, read_logged_episodes, write_logged_batch};
