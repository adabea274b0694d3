//! FTQ(λ): Fitted-Q on the penalised reward, greedy (paper §3).
//!
//! Each action's model predicts the pair (Q_r, Q_c) of the greedy policy on
//! `Q_r - λ Q_c`, each with its own discount, so that an FTQ model reports
//! the cost it expects as well as the reward. With γ = γ_c this is exactly
//! Fitted-Q on `r - λ c`.

use std::time::Instant;

use super::iterate::iterate;
use super::{ByAction, Observer, TrainReport};
use crate::dataset::Batch;
use crate::params::ValidTrainParams;
use crate::policy::{FTQ_GRID, QFunctions, greedy};

pub(super) fn train(
    batch: &Batch,
    n_actions: usize,
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
) -> (QFunctions, TrainReport) {
    let started = Instant::now();
    let p = params.get();
    let (gamma, gamma_c, lambda) = (p.gamma, p.gamma_c, p.lambda);
    let by_action = ByAction::new(batch, n_actions);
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
    let (q, mut report) = iterate(batch, n_actions, &by_action, &FTQ_GRID, params, obs, &bootstrap);
    report.total_s = started.elapsed().as_secs_f64();
    (q, report)
}
