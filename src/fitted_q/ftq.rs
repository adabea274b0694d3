//! FTQ(λ): Fitted-Q on the penalised reward, greedy (paper §3).
//!
//! Each action's model predicts the pair (Q_r, Q_c) of the greedy policy on
//! `Q_r - λ Q_c`, each with its own discount, so that an FTQ model reports
//! the cost it expects as well as the reward. With γ = γ_c this is exactly
//! Fitted-Q on `r - λ c`.

use std::time::Instant;

use super::iterate::iterate;
use super::{ByAction, Observer, PriceReport, TrainReport};
use crate::dataset::Batch;
use crate::params::ValidTrainParams;
use crate::policy::{FTQ_GRID, Price, QFunctions, StartTable, greedy};

pub(super) fn train(
    batch: &Batch,
    n_actions: usize,
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
) -> (QFunctions, TrainReport) {
    let by_action = ByAction::new(batch, n_actions);
    let (q, report, _) = train_at(batch, n_actions, &by_action, params, params.get().lambda, obs, false);
    (q, report)
}

/// A Lagrangian model's prices: FTQ(λ) at each λ of the settings, in
/// order, with the same seed. The report's iterations are the first
/// price's; `prices` has the others'. With `start_neighbours`, the table
/// of the batch's rows and each price's last targets that the first step
/// reads ([`StartTable`]).
pub(super) fn train_prices(
    batch: &Batch,
    n_actions: usize,
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
) -> (Vec<Price>, TrainReport, Option<StartTable>) {
    let started = Instant::now();
    let by_action = ByAction::new(batch, n_actions);
    let neighbours = params.get().start_neighbours;
    let mut table = (!neighbours.is_off())
        .then(|| StartTable::new(&batch.states, batch.state_dim, &batch.actions, n_actions, neighbours));
    let mut prices = Vec::new();
    let mut report = TrainReport::default();
    for (i, &lambda) in params.get().lambdas.iter().enumerate() {
        if i > 0 {
            obs.variant(&format!("price λ = {lambda}"));
        }
        let (q, r, t) = train_at(batch, n_actions, &by_action, params, lambda, obs, table.is_some());
        if let (Some(table), Some(t)) = (table.as_mut(), t) {
            table.push_price(&batch.actions, &t);
        }
        if i == 0 {
            report = r;
        } else {
            report.prices.push(PriceReport {
                lambda,
                iterations: r.iterations,
                converged: r.converged,
                total_s: r.total_s,
            });
        }
        prices.push(Price { lambda, q });
    }
    report.total_s = started.elapsed().as_secs_f64();
    (prices, report, table)
}

fn train_at(
    batch: &Batch,
    n_actions: usize,
    by_action: &ByAction,
    params: &ValidTrainParams,
    lambda: f64,
    obs: &mut dyn Observer,
    keep_targets: bool,
) -> (QFunctions, TrainReport, Option<Vec<f64>>) {
    let started = Instant::now();
    let p = params.get();
    let (gamma, gamma_c) = (p.gamma, p.gamma_c);
    let bootstrap = |live: &[usize], select: &[f64], value: &[f64], targets: &mut [f64]| {
        let blocks = select
            .chunks_exact(n_actions * 2)
            .zip(value.chunks_exact(n_actions * 2));
        for (&i, (select, value)) in live.iter().zip(blocks) {
            let a = greedy(select, lambda);
            targets[2 * i] += gamma * value[2 * a];
            targets[2 * i + 1] += gamma_c * value[2 * a + 1];
        }
    };
    let it = iterate(
        batch,
        n_actions,
        by_action,
        &FTQ_GRID,
        params,
        obs,
        &bootstrap,
        keep_targets,
    );
    let mut report = it.report;
    report.total_s = started.elapsed().as_secs_f64();
    (it.q, report, it.targets)
}
