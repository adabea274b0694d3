//! Budgeted Fitted-Q (Algorithm 2, eq. 5-6, with the policies of §4.4).

use std::time::Instant;

use rayon::prelude::*;

use super::iterate::iterate;
use super::{ByAction, FloorReport, Observer, TrainReport, fit_seed};
use crate::dataset::Batch;
use crate::hull::Hull;
use crate::params::ValidTrainParams;
use crate::policy::{BudgetModel, PolicyTargets, QFunctions, QScratch, Variant, hull_points, zero_budget_actions};
use crate::regressor::Rows;

/// Runs BFTQ on `batch`: the plain policy, then one variant per price floor.
pub(super) fn train(
    batch: &Batch,
    n_actions: usize,
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
) -> (Vec<Variant>, TrainReport) {
    let started = Instant::now();
    let by_action = ByAction::new(batch, n_actions);
    let (q, pi_b, mut report) = train_variant(batch, n_actions, &by_action, params, 0.0, obs);
    let mut variants = vec![Variant { floor: 0.0, q, pi_b }];
    for &floor in &params.get().floors {
        obs.variant(&format!("price floor {floor}"));
        let (q, pi_b, r) = train_variant(batch, n_actions, &by_action, params, floor, obs);
        report.floored.push(FloorReport {
            floor,
            iterations: r.iterations,
            converged: r.converged,
            policy_fit_s: r.policy_fit_s,
            total_s: r.total_s,
        });
        variants.push(Variant { floor, q, pi_b });
    }
    report.total_s = started.elapsed().as_secs_f64();
    (variants, report)
}

/// Fitted-Q and the fit of π and b with SOLVE cut at `floor` at the next
/// states (0: the paper's SOLVE).
fn train_variant(
    batch: &Batch,
    n_actions: usize,
    by_action: &ByAction,
    params: &ValidTrainParams,
    floor: f64,
    obs: &mut dyn Observer,
) -> (QFunctions, BudgetModel, TrainReport) {
    let started = Instant::now();
    let p = params.get();
    let grid = params.grid();
    let (gamma, gamma_c) = (p.gamma, p.gamma_c);
    let block = n_actions * grid.len() * 2;
    let free = free_actions(batch, by_action);
    let solve = Solve {
        grid,
        floor,
        free: &free,
    };
    let bootstrap = |live: &[usize], select: &[f64], value: &[f64], targets: &mut [f64]| {
        bellman_targets(live, select, value, block, &solve, gamma, gamma_c, targets);
    };
    let super::iterate::Iterated { q, mut report, .. } =
        iterate(batch, n_actions, by_action, grid, params, obs, &bootstrap, false);
    obs.stage("fitting π and b");
    let t = Instant::now();
    let pi_b = fit_policy(batch, n_actions, &q, params, &solve);
    report.policy_fit_s = t.elapsed().as_secs_f64();
    report.total_s = started.elapsed().as_secs_f64();
    (q, pi_b, report)
}

/// The actions whose cost was 0 in every row of the batch: the free
/// actions, the only ones a zero budget plays while there is one
/// ([`crate::policy::BudgetedPolicy::free_actions`] reads the same set off
/// the trained Q_c, whose every leaf is then 0 with a zero budget).
fn free_actions(batch: &Batch, by_action: &ByAction) -> Vec<bool> {
    by_action
        .rows
        .iter()
        .map(|rows| !rows.is_empty() && rows.iter().all(|&i| batch.costs[i] == 0.0))
        .collect()
}

/// SOLVE as training runs it at one state: on the hull of the state's
/// (Q_c, Q_r) points cut at the price `floor`, and with a zero budget by
/// the serving rule ([`zero_budget_actions`]: the free actions only, the
/// one with the most Q_r), so that a zero budget is valued as it is played.
struct Solve<'a> {
    grid: &'a [f64],
    floor: f64,
    free: &'a [bool],
}

impl Solve<'_> {
    /// Calls `end(j, action, at, probability)` for every end of the mixture
    /// played at grid budget `j` (in grid order), where `at` is the grid
    /// index of the budget that end passes on. `block` is the state's
    /// predictions (`[action][grid budget][q_r, q_c]`).
    fn each(
        &self,
        block: &[f64],
        points: &mut Vec<crate::hull::Point>,
        hull: &mut Hull,
        mut end: impl FnMut(usize, usize, usize, f64),
    ) {
        let k = self.grid.len();
        let n = block.len() / (2 * k);
        let zero: Vec<(f64, f64)> = (0..n).map(|a| (block[a * k * 2], block[a * k * 2 + 1])).collect();
        let (_, best) = zero_budget_actions(&zero, self.free);
        end(0, best, 0, 1.0);
        hull_points(block, self.grid, points);
        hull.rebuild(points);
        hull.price_floor(self.floor);
        for (j, &b) in self.grid.iter().enumerate().skip(1) {
            for (e, p) in hull.solve(b).ends() {
                end(j, e.action, self.grid.partition_point(|g| *g < e.budget), p);
            }
        }
    }
}

/// Adds `γ V_r(s', β_j)` and `γ_c V_c(s', β_j)` to the targets of the live
/// rows. The mixture is chosen by [`Solve`] on `q_select` at the next state
/// (one hull per next state, read at every grid budget) and valued with
/// `q_value` at the same points: the same Q-functions for plain BFTQ, the
/// other fold's for cross-fitted targets, whose errors are independent of
/// the choice.
#[allow(clippy::too_many_arguments)]
fn bellman_targets(
    live: &[usize],
    q_select: &[f64],
    q_value: &[f64],
    block: usize,
    solve: &Solve<'_>,
    gamma: f64,
    gamma_c: f64,
    targets: &mut [f64],
) {
    let k = solve.grid.len();
    let k2 = k * 2;
    debug_assert!(q_select.len() == live.len() * block && q_value.len() == live.len() * block);
    let mut additions = vec![0.0; live.len() * k2];
    additions
        .par_chunks_mut(k2)
        .zip(q_select.par_chunks(block).zip(q_value.par_chunks(block)))
        .for_each_init(
            || (Vec::new(), Hull::default()),
            |(points, hull), (add, (select, value))| {
                solve.each(select, points, hull, |j, action, at, p| {
                    let i = (action * k + at) * 2;
                    add[j * 2] += gamma * p * value[i];
                    add[j * 2 + 1] += gamma_c * p * value[i + 1];
                });
            },
        );
    for (j, &i) in live.iter().enumerate() {
        let dst = &mut targets[i * k2..(i + 1) * k2];
        dst.iter_mut()
            .zip(&additions[j * k2..(j + 1) * k2])
            .for_each(|(t, a)| *t += a);
    }
}

/// States whose Q-values [`fit_policy`] holds at once.
pub(crate) const CHUNK_STATES: usize = 1 << 14;

/// [`Solve`] at every batch state and grid budget, then one fit of π and b.
fn fit_policy(
    batch: &Batch,
    n_actions: usize,
    q: &QFunctions,
    params: &ValidTrainParams,
    solve: &Solve<'_>,
) -> BudgetModel {
    let p = params.get();
    let grid = params.grid();
    let d = batch.state_dim;
    let (mut q_states, mut scratch) = (Vec::new(), QScratch::default());
    let width = PolicyTargets::width(n_actions);
    let per_state = grid.len() * width;
    let mut targets = vec![0.0; batch.len() * per_state];
    // A chunk of states at a time: their Q-values are all this holds at once.
    let chunk = super::iterate::chunk_size(CHUNK_STATES);
    for (states, out) in batch
        .states
        .chunks(chunk * d)
        .zip(targets.chunks_mut(chunk * per_state))
    {
        q.predict(states, d, grid, &mut q_states, &mut scratch);
        out.par_chunks_mut(per_state)
            .zip(q_states.par_chunks(q.block_len(grid.len())))
            .for_each_init(
                || (Vec::new(), Hull::default()),
                |(points, hull), (out, q_block)| {
                    solve.each(q_block, points, hull, |j, action, at, prob| {
                        let row = &mut out[j * width..(j + 1) * width];
                        row[action] += prob;
                        row[n_actions + action] += prob * grid[at];
                    });
                },
            );
    }
    let seed = fit_seed(p.seed, usize::MAX >> 44, 0);
    BudgetModel::fit(
        p.budget_mode,
        &params.forest().for_policy(),
        Rows::new(&batch.states, d),
        &targets,
        grid,
        width,
        seed,
    )
}
