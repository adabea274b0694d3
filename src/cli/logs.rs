//! `bftq logs to-batch` and `bftq ope`: from what a server decided to the
//! next model's estimates.

use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::args::{CalibrateArgs, OpeArgs, ToBatchArgs};
use crate::dataset::{LoggedRow, join_logs, read_csv, read_logged_episodes, write_logged_batch};
use crate::eval::{OpeConfig, OpeRow, calibrate, off_policy_evaluation};
use crate::model::Model;

/// Joins a decision log into a batch CSV (and a held-out one); what was
/// left out goes to stderr.
pub(super) fn to_batch_cmd(a: ToBatchArgs) -> Result<()> {
    let (rows, report) = join_logs(&a.logs)?;
    if rows.is_empty() {
        bail!(
            "{}: no step has both a decision and its feedback ({} decisions in {} files): nothing to write",
            a.logs.display(),
            report.decisions,
            report.files
        );
    }
    let rows = match (a.holdout, &a.holdout_out) {
        (Some(share), Some(path)) => {
            if !(share > 0.0 && share < 1.0) {
                bail!("--holdout {share}: a share strictly between 0 and 1");
            }
            let (held, kept): (Vec<LoggedRow>, Vec<LoggedRow>) = rows.into_iter().partition(|r| held_out(r, share));
            if kept.is_empty() || held.is_empty() {
                bail!(
                    "--holdout {share}: one of the two batches would have no episode (episodes split by their seed: do they share one?)"
                );
            }
            write_logged_batch(path, &held)?;
            eprintln!(
                "held out {} transitions of {} episodes in {}",
                held.len(),
                episodes(&held),
                path.display()
            );
            kept
        }
        _ => rows,
    };
    write_logged_batch(&a.out, &rows)?;
    eprintln!(
        "wrote {} transitions of {} episodes to {} ({} files, {} decisions; left out: {} stateless decisions, {} decisions without feedback, {} steps without a next state, {} lines being written)",
        rows.len(),
        episodes(&rows),
        a.out.display(),
        report.files,
        report.decisions,
        report.stateless,
        report.without_feedback,
        report.without_next_state,
        report.partial_lines,
    );
    Ok(())
}

/// Whether an episode is held out, for a share `share`: by a hash of its
/// seed (SplitMix64), so that the same episodes split the same way
/// whatever ids the server drew for them.
fn held_out(row: &LoggedRow, share: f64) -> bool {
    let mut h = row.seed;
    let draw = (crate::rng::splitmix64(&mut h) >> 11) as f64 / (1u64 << 53) as f64;
    draw < share
}

/// The episodes of `rows` (each episode's rows are contiguous).
fn episodes(rows: &[LoggedRow]) -> usize {
    rows.iter()
        .enumerate()
        .filter(|(i, r)| *i == 0 || rows[i - 1].episode_id != r.episode_id)
        .count()
}

/// Off-policy evaluation of a model on logged episodes.
pub(super) fn ope_cmd(a: OpeArgs) -> Result<()> {
    if let Some(b) = a.budgets.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        bail!("budget {b} is not a finite number >= 0");
    }
    if a.budgets.is_empty() {
        bail!("--budgets: give at least one budget");
    }
    for (name, g) in [("--gamma", a.gamma), ("--gamma-c", a.gamma_c)] {
        if !(0.0..=1.0).contains(&g) {
            bail!("{name} {g}: a discount is in [0, 1]");
        }
    }
    let model = Model::load(&a.model)?;
    if !model.policy.prices().is_empty() {
        return Err(crate::eval::OpeError::Lagrange.into());
    }
    let n_actions = model.policy.n_actions();
    let batch = read_csv(&a.data, Some(n_actions))?;
    let (logged, left_out) = read_logged_episodes(&a.data, batch.len(), n_actions)?;
    if format!("{:016x}", batch.fingerprint()) == model.info.data_fingerprint {
        eprintln!(
            "bftq: warning: {} is the batch the model was trained on: its estimates there flatter it (its training picked the actions its errors favour); evaluate on held-out episodes (bftq logs to-batch --holdout)",
            a.data.display()
        );
    }
    if left_out > 0 {
        eprintln!("bftq: warning: {left_out} episodes left out: they do not start at step 0 or skip a step");
    }
    let config = OpeConfig {
        budgets: a.budgets.clone(),
        mode: a.mode,
        gamma: a.gamma,
        gamma_c: a.gamma_c,
        iterations: a.iterations,
        fqe_resamples: a.bootstrap,
        is_resamples: 1000,
        seed: a.seed,
    };
    let bar = ProgressBar::new_spinner();
    if a.json {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{spinner} ope {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let started = Instant::now();
    let report = off_policy_evaluation(
        &model.policy,
        &model.info.params,
        &batch,
        &logged,
        &config,
        &mut |stage| bar.set_message(stage.to_string()),
    )?;
    bar.finish_and_clear();
    for w in &report.warnings {
        eprintln!("bftq: warning: {w}");
    }
    if a.json {
        say!("{}", serde_json::to_string_pretty(&report.rows)?);
    } else {
        say!("{}", table(&report.rows));
        eprintln!(
            "{} episodes ({} transitions), {:.1} s",
            logged.episodes.len(),
            batch.len(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn table(rows: &[OpeRow]) -> String {
    let mut out = format!(
        "{:>8} {:>6} {:>26} {:>26} {:>8}",
        "budget", "method", "reward [95%]", "cost [95%]", "ESS"
    );
    for r in rows {
        let reward = format!("{:.3} [{:.3}, {:.3}]", r.reward, r.reward_low, r.reward_high);
        let cost = format!("{:.3} [{:.3}, {:.3}]", r.cost, r.cost_low, r.cost_high);
        out.push_str(&format!(
            "\n{:>8} {:>6} {:>26} {:>26} {:>8.1}",
            r.budget, r.method, reward, cost, r.ess
        ));
    }
    out
}

/// A model's own estimates against a fitted-Q evaluation of its policy on
/// held-out transitions.
pub(super) fn calibrate_cmd(a: CalibrateArgs) -> Result<()> {
    if let Some(b) = a.budgets.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        bail!("budget {b} is not a finite number >= 0");
    }
    let model = Model::load(&a.model)?;
    if !model.policy.prices().is_empty() {
        return Err(crate::eval::OpeError::Lagrange.into());
    }
    let batch = read_csv(&a.data, Some(model.policy.n_actions()))?;
    if format!("{:016x}", batch.fingerprint()) == model.info.data_fingerprint {
        eprintln!(
            "bftq: warning: {} is the batch the model was trained on: calibrate on transitions it has not seen",
            a.data.display()
        );
    }
    eprintln!(
        "fitted-Q evaluation of the model's policy on {} transitions ({} iterations)",
        batch.len(),
        model.info.params.iterations
    );
    let rows = calibrate(&model.policy, &model.info.params, &batch, &a.budgets, a.mode)?;
    if a.json {
        say!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    let mut out = format!(
        "{:>8} {:>10} {:>10} {:>10} {:>10} {:>10}  cost by fifths of the predicted (predicted → evaluated)",
        "budget", "cost pred", "cost eval", "optimism", "reward pred", "reward eval"
    );
    for r in &rows {
        let bins: Vec<String> = r
            .bins
            .iter()
            .map(|b| format!("{:.3}→{:.3}", b.predicted_cost, b.evaluated_cost))
            .collect();
        out.push_str(&format!(
            "\n{:>8} {:>10.4} {:>10.4} {:>+10.4} {:>10.4} {:>10.4}  {}",
            r.budget,
            r.predicted_cost,
            r.evaluated_cost,
            r.cost_optimism,
            r.predicted_reward,
            r.evaluated_reward,
            bins.join(" ")
        ));
    }
    say!("{out}");
    Ok(())
}
