//! The decision log (`--decision-log DIR`): every decision the server
//! makes and every feedback it takes, one JSON line each (docs/formats.md
//! §8), for `bftq logs to-batch` and `bftq ope`.
//!
//! Off the request path: a handler hands its entry to a bounded queue
//! (`try_send`, never waiting) and a thread of its own serializes and
//! appends; under load it writes what gathered every 10 ms (one write for
//! many lines, and no wake-up per entry), so a line reaches the file within
//! about 10 ms of being queued. When the queue is full the entry
//! is dropped, counted in `bftq_decision_log_dropped_total`, and logged (at
//! most once a second). Files are `decisions-{start}-{instance}-{seq}.jsonl`
//! (start time UTC, a random instance id, so that replicas can share a
//! directory, and a sequence number), each closed once over
//! `--decision-log-max-bytes` and the next one opened. [`DecisionLog::close`]
//! writes what is queued, syncs the file and stops the thread: `run` calls
//! it after the last request is answered, so a SIGTERM loses nothing that
//! was answered.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{SystemTime, UNIX_EPOCH};

use metrics::Counter;
use serde::Serialize;

use super::config::ServerError;
use super::domain::{EpisodeId, rfc3339};
use crate::policy::Decision;

/// Where and how the decision log is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSettings {
    /// The directory of the log files (created if missing).
    pub dir: PathBuf,
    /// A file is closed and the next one opened once it holds this many bytes.
    pub max_file_bytes: u64,
    /// Entries waiting for the writer at most; more are dropped.
    pub queue: usize,
}

/// One decision, as the handler that made it hands it over.
#[derive(Debug)]
pub(crate) struct DecisionEntry {
    pub time: SystemTime,
    /// None: a stateless act.
    pub episode_id: Option<EpisodeId>,
    pub step: u64,
    pub model_version: Arc<str>,
    pub state: Vec<f64>,
    /// The budget the decision was asked with (before clamping).
    pub budget: f64,
    pub seed: u64,
    pub decision: Decision,
}

/// One feedback taken.
#[derive(Debug)]
pub(crate) struct FeedbackEntry {
    pub time: SystemTime,
    pub episode_id: EpisodeId,
    pub step: u64,
    pub model_version: Arc<str>,
    pub reward: f64,
    pub cost: f64,
    pub next_state: Option<Vec<f64>>,
    pub done: bool,
}

#[derive(Debug)]
pub(crate) enum Entry {
    Decision(DecisionEntry),
    Feedback(FeedbackEntry),
}

/// What the writer is sent: an entry, or `None` to close.
type Message = Option<Entry>;

/// A decision's line (docs/formats.md §8).
#[derive(Serialize)]
struct DecisionLine<'a> {
    kind: &'static str,
    time: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    episode_id: Option<EpisodeId>,
    step: u64,
    model_version: &'a str,
    state: &'a [f64],
    budget: f64,
    action: usize,
    action_name: &'a str,
    probabilities: &'a [f64],
    next_budgets: &'a [f64],
    next_budget: f64,
    propensity: f64,
    seed: u64,
    mode: &'a str,
    expected_reward: f64,
    expected_cost: f64,
    infeasible: bool,
    budget_clamped: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    floor: Option<f64>,
}

/// A feedback's line.
#[derive(Serialize)]
struct FeedbackLine<'a> {
    kind: &'static str,
    time: String,
    episode_id: EpisodeId,
    step: u64,
    model_version: &'a str,
    reward: f64,
    cost: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    next_state: Option<&'a [f64]>,
    done: bool,
}

impl Entry {
    fn write_line(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        match self {
            Entry::Decision(e) => {
                let d = &e.decision;
                serde_json::to_writer(
                    &mut *out,
                    &DecisionLine {
                        kind: "decision",
                        time: rfc3339(e.time),
                        episode_id: e.episode_id,
                        step: e.step,
                        model_version: &e.model_version,
                        state: &e.state,
                        budget: e.budget,
                        action: d.action,
                        action_name: &d.action_name,
                        probabilities: &d.probabilities,
                        next_budgets: &d.next_budgets,
                        next_budget: d.next_budget,
                        propensity: d.probabilities.get(d.action).copied().unwrap_or(0.0),
                        seed: e.seed,
                        mode: d.mode,
                        expected_reward: d.expected_reward,
                        expected_cost: d.expected_cost,
                        infeasible: d.infeasible,
                        budget_clamped: d.budget_clamped,
                        floor: d.floor.map(|f| f.price),
                    },
                )?;
            }
            Entry::Feedback(e) => {
                serde_json::to_writer(
                    &mut *out,
                    &FeedbackLine {
                        kind: "feedback",
                        time: rfc3339(e.time),
                        episode_id: e.episode_id,
                        step: e.step,
                        model_version: &e.model_version,
                        reward: e.reward,
                        cost: e.cost,
                        next_state: e.next_state.as_deref(),
                        done: e.done,
                    },
                )?;
            }
        }
        out.push(b'\n');
        Ok(())
    }
}

/// The series the log counts in `/metrics`.
#[derive(Debug, Clone)]
pub(crate) struct LogSeries {
    /// Lines written: decisions, feedback.
    pub written: [Counter; 2],
    pub dropped: Counter,
    pub errors: Counter,
}

/// The decision log of one server.
#[derive(Debug)]
pub(crate) struct DecisionLog {
    queue: SyncSender<Message>,
    writer: Mutex<Option<std::thread::JoinHandle<()>>>,
    dropped: Counter,
    /// Entries dropped since the last warning, and when it was (s).
    unreported: AtomicU64,
    last_warning: AtomicU64,
    dir: PathBuf,
}

impl DecisionLog {
    /// Creates `settings.dir` if needed, opens the first file (so that a
    /// directory that cannot be written stops the start) and starts the
    /// writer.
    pub(crate) fn open(settings: &LogSettings, series: LogSeries) -> Result<Self, ServerError> {
        let refuse = |why: String| ServerError::Config(format!("--decision-log {}: {why}", settings.dir.display()));
        if settings.max_file_bytes == 0 || settings.queue == 0 {
            return Err(refuse("the file size and the queue must be greater than 0".into()));
        }
        std::fs::create_dir_all(&settings.dir).map_err(|e| refuse(e.to_string()))?;
        let mut files = Files::new(&settings.dir, settings.max_file_bytes);
        files.open().map_err(|e| refuse(e.to_string()))?;
        let (queue, entries) = sync_channel(settings.queue);
        let dropped = series.dropped.clone();
        let writer = std::thread::Builder::new()
            .name("decision-log".into())
            .spawn(move || write_all(&entries, files, &series))
            .map_err(|e| refuse(format!("cannot start its writer: {e}")))?;
        Ok(DecisionLog {
            queue,
            writer: Mutex::new(Some(writer)),
            dropped,
            unreported: AtomicU64::new(0),
            last_warning: AtomicU64::new(0),
            dir: settings.dir.clone(),
        })
    }

    /// Queues an entry; never waits. A full queue drops it (counted and
    /// logged).
    pub(crate) fn record(&self, entry: Entry) {
        match self.queue.try_send(Some(entry)) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.drop_one(),
        }
    }

    fn drop_one(&self) {
        self.dropped.increment(1);
        let unreported = self.unreported.fetch_add(1, Ordering::Relaxed) + 1;
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default()
            .as_secs();
        let last = self.last_warning.load(Ordering::Relaxed);
        if now > last
            && self
                .last_warning
                .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            self.unreported.fetch_sub(unreported, Ordering::Relaxed);
            tracing::warn!(
                dropped = unreported,
                dir = %self.dir.display(),
                "decision log queue full: entries dropped"
            );
        }
    }

    /// Writes what is queued, syncs the file and stops the writer; later
    /// entries are dropped. Blocks until done: call it off the async
    /// threads (`run` does, once the last request is answered).
    pub(crate) fn close(&self) {
        let writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner).take();
        if let Some(writer) = writer {
            // Waits for room: everything queued before it is written.
            let _ = self.queue.send(None);
            let _ = writer.join();
        }
    }
}

/// The files of one server's log.
struct Files {
    dir: PathBuf,
    max_bytes: u64,
    /// `{start}-{instance}` of every file name.
    stem: String,
    seq: u64,
    current: Option<(BufWriter<File>, u64)>,
}

impl Files {
    fn new(dir: &Path, max_bytes: u64) -> Self {
        let start = rfc3339(SystemTime::now());
        // 2026-12-17T01:02:03.456Z -> 20261217T010203Z
        let compact: String = start
            .split('.')
            .next()
            .unwrap_or_default()
            .chars()
            .filter(|c| c.is_ascii_digit() || *c == 'T')
            .collect();
        let instance = super::domain::Entropy::from_os().rng().next_u64() as u32;
        Files {
            dir: dir.to_path_buf(),
            max_bytes,
            stem: format!("{compact}Z-{instance:08x}"),
            seq: 0,
            current: None,
        }
    }

    /// Opens the next file.
    fn open(&mut self) -> std::io::Result<()> {
        self.seq += 1;
        let path = self.dir.join(format!("decisions-{}-{:06}.jsonl", self.stem, self.seq));
        let file = OpenOptions::new().write(true).create_new(true).open(&path)?;
        self.current = Some((BufWriter::with_capacity(1 << 16, file), 0));
        Ok(())
    }

    fn write(&mut self, line: &[u8]) -> std::io::Result<()> {
        if self.current.is_none() {
            self.open()?;
        }
        let Some((out, bytes)) = self.current.as_mut() else {
            return Err(std::io::Error::other("no log file open"));
        };
        out.write_all(line)?;
        *bytes += line.len() as u64;
        if *bytes >= self.max_bytes {
            self.finish()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self.current.as_mut() {
            Some((out, _)) => out.flush(),
            None => Ok(()),
        }
    }

    /// Flushes and syncs the current file and closes it.
    fn finish(&mut self) -> std::io::Result<()> {
        if let Some((mut out, _)) = self.current.take() {
            out.flush()?;
            out.get_ref().sync_all()?;
        }
        Ok(())
    }
}

/// How long the writer lets entries gather between two writes while they
/// keep coming: one `write` and no wake-up per entry under load, at most
/// this much delay to the file.
const GATHER: std::time::Duration = std::time::Duration::from_millis(10);

/// The writer thread: waits for an entry, then, while entries keep coming,
/// writes what is queued, flushes and sleeps [`GATHER`] (a handler's
/// `try_send` then never wakes it), until `None` or every sender is gone.
fn write_all(entries: &Receiver<Message>, mut files: Files, series: &LogSeries) {
    let mut line = Vec::with_capacity(1024);
    let mut write = |entry: &Entry, files: &mut Files| {
        line.clear();
        let result = entry
            .write_line(&mut line)
            .map_err(std::io::Error::other)
            .and_then(|()| files.write(&line));
        match result {
            Ok(()) => series.written[usize::from(matches!(entry, Entry::Feedback(_)))].increment(1),
            Err(e) => {
                series.errors.increment(1);
                tracing::warn!("cannot write the decision log: {e}");
                // The next line opens a new file.
                files.current = None;
            }
        }
    };
    let flush = |files: &mut Files| {
        if let Err(e) = files.flush() {
            series.errors.increment(1);
            tracing::warn!("cannot write the decision log: {e}");
            files.current = None;
        }
    };
    // Idle: block until an entry comes.
    'idle: while let Ok(first) = entries.recv() {
        let mut next = Ok(first);
        loop {
            // Busy: everything queued, one flush, a pause to gather more.
            loop {
                match next {
                    Ok(Some(entry)) => write(&entry, &mut files),
                    Ok(None) | Err(TryRecvError::Disconnected) => break 'idle,
                    Err(TryRecvError::Empty) => break,
                }
                next = entries.try_recv();
            }
            flush(&mut files);
            std::thread::sleep(GATHER);
            next = entries.try_recv();
            if matches!(next, Err(TryRecvError::Empty)) {
                continue 'idle;
            }
        }
    }
    if let Err(e) = files.finish() {
        series.errors.increment(1);
        tracing::warn!("cannot write the decision log: {e}");
    }
}
