//! `bftq logs to-batch`: the files of a decision log (docs/formats.md §8)
//! joined into a batch CSV (§1) with the columns off-policy evaluation
//! needs (§8): each step with feedback becomes one transition.
//!
//! The join: a decision and the feedback of the same episode and step make
//! a row; its next state is the feedback's `next_state`, else the state of
//! the episode's next decision, else (a last step with `done`) its own
//! state, which a terminal row never uses. A step with feedback but no next
//! state (an episode left before its end) is skipped, and counted; so are
//! decisions without feedback and stateless decisions (no episode to join).
//! Logs that contradict themselves are refused with the file and line: a
//! line that is not a log entry, feedback for a step never decided, a step
//! decided or fed back twice with other values, states of different
//! lengths, a decision after a step that ended its episode.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Why logs cannot be joined.
#[derive(Debug, thiserror::Error)]
pub enum LogsError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{dir}: no decision-log file (decisions-*.jsonl) in it")]
    NoFiles { dir: PathBuf },
    #[error("{file}:{line}: {message}")]
    Line { file: String, line: usize, message: String },
    #[error("{0}")]
    Csv(String),
}

/// One line of a decision log, as far as the join reads it.
#[derive(Debug, Deserialize)]
struct LogLine {
    kind: String,
    episode_id: Option<String>,
    step: u64,
    model_version: String,
    state: Option<Vec<f64>>,
    budget: Option<f64>,
    action: Option<usize>,
    propensity: Option<f64>,
    seed: Option<u64>,
    probabilities: Option<Vec<f64>>,
    reward: Option<f64>,
    cost: Option<f64>,
    next_state: Option<Vec<f64>>,
    done: Option<bool>,
}

/// Where a line is, for messages.
#[derive(Debug, Clone)]
struct At {
    file: usize,
    line: usize,
}

#[derive(Debug)]
struct Decided {
    state: Vec<f64>,
    budget: f64,
    action: usize,
    propensity: f64,
    probabilities: Vec<f64>,
    model_version: String,
    seed: u64,
    at: At,
}

#[derive(Debug)]
struct FedBack {
    reward: f64,
    cost: f64,
    next_state: Option<Vec<f64>>,
    done: bool,
    model_version: String,
    at: At,
}

/// One transition of the batch, with its log columns.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedRow {
    pub state: Vec<f64>,
    pub action: usize,
    pub reward: f64,
    pub cost: f64,
    pub next_state: Vec<f64>,
    pub done: bool,
    pub budget: f64,
    pub propensity: f64,
    pub model_version: String,
    pub episode_id: String,
    pub step: u64,
    /// The episode's seed.
    pub seed: u64,
    /// The logging policy's probability of every action.
    pub probabilities: Vec<f64>,
}

/// What the join found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JoinReport {
    pub files: usize,
    pub rows: usize,
    pub episodes: usize,
    pub decisions: usize,
    /// Stateless decisions: no episode, no feedback to join.
    pub stateless: usize,
    /// Episode decisions without feedback.
    pub without_feedback: usize,
    /// Steps with feedback but no next state (episodes left unfinished).
    pub without_next_state: usize,
    /// Last lines cut short (a file being written).
    pub partial_lines: usize,
}

/// The decision-log files of `dir`, by name (start time, instance, sequence).
fn log_files(dir: &Path) -> Result<Vec<PathBuf>, LogsError> {
    let io = |source| LogsError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("decisions-") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(LogsError::NoFiles { dir: dir.to_path_buf() });
    }
    Ok(files)
}

/// Reads and joins the decision log in `dir`.
pub fn join_logs(dir: &Path) -> Result<(Vec<LoggedRow>, JoinReport), LogsError> {
    let files = log_files(dir)?;
    let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    let fail = |at: &At, message: String| LogsError::Line {
        file: names[at.file].clone(),
        line: at.line,
        message,
    };
    let mut report = JoinReport {
        files: files.len(),
        ..JoinReport::default()
    };
    // Episodes in the order their first line appears.
    let mut order: Vec<String> = Vec::new();
    let mut known: std::collections::HashSet<String> = std::collections::HashSet::new();
    let mut decisions: HashMap<(String, u64), Decided> = HashMap::new();
    let mut feedback: HashMap<(String, u64), FedBack> = HashMap::new();
    let mut state_dim: Option<(usize, At)> = None;
    for (f, path) in files.iter().enumerate() {
        let file = std::fs::File::open(path).map_err(|source| LogsError::Io {
            path: path.clone(),
            source,
        })?;
        let mut reader = BufReader::new(file);
        let mut text = String::new();
        let mut line = 0;
        loop {
            text.clear();
            let read = reader.read_line(&mut text).map_err(|source| LogsError::Io {
                path: path.clone(),
                source,
            })?;
            if read == 0 {
                break;
            }
            line += 1;
            let at = At { file: f, line };
            if !text.ends_with('\n') {
                // The writer appends whole lines: a last line without its
                // newline is being written now.
                report.partial_lines += 1;
                break;
            }
            if text.trim().is_empty() {
                continue;
            }
            let entry: LogLine =
                serde_json::from_str(&text).map_err(|e| fail(&at, format!("not a decision-log line: {e}")))?;
            match entry.kind.as_str() {
                "decision" => {
                    report.decisions += 1;
                    let missing = |field: &str| fail(&at, format!("a decision without `{field}`"));
                    let state = entry.state.ok_or_else(|| missing("state"))?;
                    let probabilities = entry.probabilities.ok_or_else(|| missing("probabilities"))?;
                    let action = entry.action.ok_or_else(|| missing("action"))?;
                    if action >= probabilities.len() {
                        return Err(fail(
                            &at,
                            format!("action {action} but {} probabilities", probabilities.len()),
                        ));
                    }
                    match &state_dim {
                        None => state_dim = Some((state.len(), at.clone())),
                        Some((d, first)) if *d != state.len() => {
                            return Err(fail(
                                &at,
                                format!(
                                    "a state of {} numbers, where {}:{} has {d}",
                                    state.len(),
                                    names[first.file],
                                    first.line
                                ),
                            ));
                        }
                        Some(_) => {}
                    }
                    let Some(id) = entry.episode_id else {
                        report.stateless += 1;
                        continue;
                    };
                    let decided = Decided {
                        state,
                        budget: entry.budget.ok_or_else(|| missing("budget"))?,
                        action,
                        propensity: entry.propensity.ok_or_else(|| missing("propensity"))?,
                        probabilities,
                        model_version: entry.model_version,
                        seed: entry.seed.ok_or_else(|| missing("seed"))?,
                        at: at.clone(),
                    };
                    let key = (id.clone(), entry.step);
                    if let Some(first) = decisions.get(&key) {
                        if first.state != decided.state || first.action != decided.action {
                            return Err(fail(
                                &at,
                                format!(
                                    "step {} of episode {id} decided again with another state or action (first at {}:{})",
                                    entry.step, names[first.at.file], first.at.line
                                ),
                            ));
                        }
                        continue;
                    }
                    if known.insert(id.clone()) {
                        order.push(id);
                    }
                    decisions.insert(key, decided);
                }
                "feedback" => {
                    let missing = |field: &str| fail(&at, format!("a feedback without `{field}`"));
                    let id = entry.episode_id.ok_or_else(|| missing("episode_id"))?;
                    let fed = FedBack {
                        reward: entry.reward.ok_or_else(|| missing("reward"))?,
                        cost: entry.cost.ok_or_else(|| missing("cost"))?,
                        next_state: entry.next_state,
                        done: entry.done.unwrap_or(false),
                        model_version: entry.model_version,
                        at: at.clone(),
                    };
                    let key = (id.clone(), entry.step);
                    if let Some(first) = feedback.get(&key) {
                        let same = first.reward.to_bits() == fed.reward.to_bits()
                            && first.cost.to_bits() == fed.cost.to_bits()
                            && first.next_state == fed.next_state
                            && first.done == fed.done;
                        if !same {
                            return Err(fail(
                                &at,
                                format!(
                                    "step {} of episode {id} has other feedback at {}:{}",
                                    entry.step, names[first.at.file], first.at.line
                                ),
                            ));
                        }
                        continue;
                    }
                    feedback.insert(key, fed);
                }
                other => return Err(fail(&at, format!("unknown kind {other:?} (decision or feedback)"))),
            }
        }
    }
    // Every feedback joins a decision of the same model.
    for ((id, step), fed) in &feedback {
        match decisions.get(&(id.clone(), *step)) {
            None => {
                return Err(fail(
                    &fed.at,
                    format!("feedback for step {step} of episode {id}, which no decision in the log made"),
                ));
            }
            Some(d) if d.model_version != fed.model_version => {
                return Err(fail(
                    &fed.at,
                    format!(
                        "feedback of model {} for a decision of model {} ({}:{})",
                        fed.model_version, d.model_version, names[d.at.file], d.at.line
                    ),
                ));
            }
            Some(_) => {}
        }
        if let Some(next) = &fed.next_state
            && let Some((d, first)) = &state_dim
            && next.len() != *d
        {
            return Err(fail(
                &fed.at,
                format!(
                    "a next state of {} numbers, where {}:{} has {d}",
                    next.len(),
                    names[first.file],
                    first.line
                ),
            ));
        }
    }
    let mut steps_of: HashMap<&str, Vec<u64>> = HashMap::new();
    for (id, step) in decisions.keys() {
        steps_of.entry(id.as_str()).or_default().push(*step);
    }
    let mut rows = Vec::new();
    for id in &order {
        let Some(steps) = steps_of.get_mut(id.as_str()) else {
            continue;
        };
        steps.sort_unstable();
        let mut any = false;
        for &step in steps.iter() {
            let key = (id.clone(), step);
            let d = &decisions[&key];
            let Some(fed) = feedback.get(&key) else {
                report.without_feedback += 1;
                continue;
            };
            let after = decisions.get(&(id.clone(), step + 1));
            if fed.done
                && let Some(after) = after
            {
                return Err(fail(
                    &after.at,
                    format!(
                        "step {} of episode {id} decided after step {step} ended it ({}:{})",
                        step + 1,
                        names[fed.at.file],
                        fed.at.line
                    ),
                ));
            }
            let next_state = match (&fed.next_state, after) {
                (Some(next), _) => next.clone(),
                (None, Some(after)) => after.state.clone(),
                (None, None) if fed.done => d.state.clone(),
                (None, None) => {
                    report.without_next_state += 1;
                    continue;
                }
            };
            any = true;
            rows.push(LoggedRow {
                state: d.state.clone(),
                action: d.action,
                reward: fed.reward,
                cost: fed.cost,
                next_state,
                done: fed.done,
                budget: d.budget,
                propensity: d.propensity,
                model_version: d.model_version.clone(),
                episode_id: id.clone(),
                step,
                seed: d.seed,
                probabilities: d.probabilities.clone(),
            });
        }
        report.episodes += usize::from(any);
    }
    report.rows = rows.len();
    Ok((rows, report))
}

/// Writes `rows` as a batch CSV (docs/formats.md §1) with the log columns
/// `budget`, `propensity`, `model_version`, `episode_id`, `step` and
/// `probability_0..`.
pub fn write_logged_batch(path: &Path, rows: &[LoggedRow]) -> Result<(), LogsError> {
    let csv_error = |e: csv::Error| LogsError::Csv(format!("{}: {e}", path.display()));
    let mut out = csv::Writer::from_path(path).map_err(csv_error)?;
    let d = rows.first().map_or(0, |r| r.state.len());
    let a = rows.iter().map(|r| r.probabilities.len()).max().unwrap_or(0);
    let mut header: Vec<String> = (0..d).map(|k| format!("state_{k}")).collect();
    header.extend(["action", "reward", "cost"].map(String::from));
    header.extend((0..d).map(|k| format!("next_state_{k}")));
    header.extend(["done", "budget", "propensity", "model_version", "episode_id", "step"].map(String::from));
    header.extend((0..a).map(|k| format!("probability_{k}")));
    out.write_record(&header).map_err(csv_error)?;
    let mut record: Vec<String> = Vec::with_capacity(header.len());
    for r in rows {
        record.clear();
        record.extend(r.state.iter().map(f64::to_string));
        record.push(r.action.to_string());
        record.push(r.reward.to_string());
        record.push(r.cost.to_string());
        record.extend(r.next_state.iter().map(f64::to_string));
        record.push(u8::from(r.done).to_string());
        record.push(r.budget.to_string());
        record.push(r.propensity.to_string());
        record.push(r.model_version.clone());
        record.push(r.episode_id.clone());
        record.push(r.step.to_string());
        record.extend((0..a).map(|k| r.probabilities.get(k).copied().unwrap_or(0.0).to_string()));
        out.write_record(&record).map_err(csv_error)?;
    }
    out.flush().map_err(|e| LogsError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// The episodes of a batch CSV written by [`write_logged_batch`] (or any
/// batch with `episode_id` and `step` columns), for `bftq ope`: rows by
/// episode and step, with `propensity` and `probability_k` when present.
/// Episodes that do not start at step 0 or skip a step are left out; their
/// count is returned.
pub fn read_logged_episodes(
    path: &Path,
    rows: usize,
    n_actions: usize,
) -> Result<(crate::eval::LoggedEpisodes, usize), LogsError> {
    let csv_error = |e: csv::Error| LogsError::Csv(format!("{}: {e}", path.display()));
    let mut reader = csv::Reader::from_path(path).map_err(csv_error)?;
    let header = reader.headers().map_err(csv_error)?.clone();
    let column = |name: &str| header.iter().position(|h| h.trim() == name);
    let missing = |name: &str| {
        LogsError::Csv(format!(
            "{}: no `{name}` column: off-policy evaluation needs logged episodes (bftq logs to-batch writes them)",
            path.display()
        ))
    };
    let episode = column("episode_id").ok_or_else(|| missing("episode_id"))?;
    let step = column("step").ok_or_else(|| missing("step"))?;
    let propensity = column("propensity");
    let probability: Option<Vec<usize>> = (0..n_actions).map(|k| column(&format!("probability_{k}"))).collect();
    let mut by_episode: HashMap<String, Vec<(u64, usize)>> = HashMap::new();
    let mut order = Vec::new();
    let mut propensities = propensity.map(|_| Vec::with_capacity(rows));
    let mut probabilities = probability.as_ref().map(|_| Vec::with_capacity(rows * n_actions));
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(csv_error)?;
        // Line 1 is the header.
        let line = i + 2;
        let field = |c: usize| record.get(c).unwrap_or("").trim();
        let number = |c: usize, what: &str| -> Result<f64, LogsError> {
            field(c)
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| LogsError::Line {
                    file: path.display().to_string(),
                    line,
                    message: format!("`{what}` is {:?}, not a finite number", field(c)),
                })
        };
        let id = field(episode).to_string();
        let k: u64 = field(step).parse().map_err(|_| LogsError::Line {
            file: path.display().to_string(),
            line,
            message: format!("`step` is {:?}, not a whole number", field(step)),
        })?;
        if !by_episode.contains_key(&id) {
            order.push(id.clone());
        }
        by_episode.entry(id).or_default().push((k, i));
        if let (Some(c), Some(p)) = (propensity, propensities.as_mut()) {
            p.push(number(c, "propensity")?);
        }
        if let (Some(cs), Some(p)) = (&probability, probabilities.as_mut()) {
            for &c in cs {
                p.push(number(c, "probability")?);
            }
        }
    }
    let mut episodes = Vec::new();
    let mut left_out = 0;
    for id in order {
        let mut steps = by_episode.remove(&id).unwrap_or_default();
        steps.sort_unstable();
        if steps.iter().enumerate().all(|(j, (k, _))| *k == j as u64) {
            episodes.push(steps.into_iter().map(|(_, i)| i).collect());
        } else {
            left_out += 1;
        }
    }
    Ok((
        crate::eval::LoggedEpisodes {
            episodes,
            propensities,
            probabilities,
        },
        left_out,
    ))
}
