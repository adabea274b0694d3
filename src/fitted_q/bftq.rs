//! Budgeted Fitted-Q (Algorithm 2, eq. 5-6, with the policies of §4.4).

use std::time::Instant;

use rayon::prelude::*;

use super::iterate::iterate;
use super::{ByAction, FloorReport, Observer, TrainReport, fit_seed};
use crate::dataset::Batch;
use crate::hull::Hull;
use crate::params::ValidTrainParams;
use crate::policy::{BudgetModel, PolicyTargets, QFunctions, QScratch, Variant, hull_points};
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
    let bootstrap = |live: &[usize], select: &[f64], value: &[f64], targets: &mut [f64]| {
        bellman_targets(live, select, value, block, grid, floor, gamma, gamma_c, targets);
    };
    let (q, mut report) = iterate(batch, n_actions, by_action, grid, params, obs, &bootstrap);
    obs.stage("fitting π and b");
    let t = Instant::now();
    let pi_b = fit_policy(batch, n_actions, &q, params, floor);
    report.policy_fit_s = t.elapsed().as_secs_f64();
    report.total_s = started.elapsed().as_secs_f64();
    (q, pi_b, report)
}

/// Adds `γ V_r(s', β_j)` and `γ_c V_c(s', β_j)` to the targets of the live
/// rows. The mixture is chosen by SOLVE on the hull of `q_select` at the next
/// state (one hull per next state, read at every grid budget) and valued with
/// `q_value` at the same points: the same Q-functions for plain BFTQ, the
/// other fold's for cross-fitted targets, whose errors are independent of
/// the choice. With a price `floor`, the hull is cut where its slope falls
/// below it ([`Hull::price_floor`]).
#[allow(clippy::too_many_arguments)]
fn bellman_targets(
    live: &[usize],
    q_select: &[f64],
    q_value: &[f64],
    block: usize,
    grid: &[f64],
    floor: f64,
    gamma: f64,
    gamma_c: f64,
    targets: &mut [f64],
) {
    let k = grid.len();
    let k2 = k * 2;
    let additions: Vec<f64> = q_select
        .par_chunks(block)
        .zip(q_value.par_chunks(block))
        .map_init(
            || (Vec::new(), Hull::default()),
            |(points, hull), (select, value)| {
                hull_points(select, grid, points);
                hull.rebuild(points);
                hull.price_floor(floor);
                let mut add = Vec::with_capacity(k2);
                for &b in grid {
                    let (mut v_r, mut v_c) = (0.0, 0.0);
                    for (end, p) in hull.solve(b).ends() {
                        let j = (end.action * k + grid.partition_point(|g| *g < end.budget)) * 2;
                        v_r += p * value[j];
                        v_c += p * value[j + 1];
                    }
                    add.push(gamma * v_r);
                    add.push(gamma_c * v_c);
                }
                add
            },
        )
        .flatten()
        .collect();
    for (j, &i) in live.iter().enumerate() {
        let dst = &mut targets[i * k2..(i + 1) * k2];
        dst.iter_mut()
            .zip(&additions[j * k2..(j + 1) * k2])
            .for_each(|(t, a)| *t += a);
    }
}

/// SOLVE (cut at `floor`) at every batch state and grid budget, then one
/// fit of π and b.
fn fit_policy(batch: &Batch, n_actions: usize, q: &QFunctions, params: &ValidTrainParams, floor: f64) -> BudgetModel {
    let p = params.get();
    let grid = params.grid();
    let d = batch.state_dim;
    let (mut q_states, mut scratch) = (Vec::new(), QScratch::default());
    q.predict(&batch.states, d, grid, &mut q_states, &mut scratch);
    let width = PolicyTargets::width(n_actions);
    let targets: Vec<f64> = q_states
        .par_chunks(q.block_len(grid.len()))
        .map_init(
            || (Vec::new(), Hull::default()),
            |(points, hull), q_block| {
                hull_points(q_block, grid, points);
                hull.rebuild(points);
                hull.price_floor(floor);
                let mut out = vec![0.0; grid.len() * width];
                for (j, &b) in grid.iter().enumerate() {
                    let row = &mut out[j * width..(j + 1) * width];
                    for (end, prob) in hull.solve(b).ends() {
                        row[end.action] += prob;
                        row[n_actions + end.action] += prob * end.budget;
                    }
                }
                out
            },
        )
        .flatten()
        .collect();
    let seed = fit_seed(p.seed, usize::MAX >> 44, 0);
    BudgetModel::fit(
        p.budget_mode,
        params.forest(),
        Rows::new(&batch.states, d),
        &targets,
        grid,
        width,
        seed,
    )
}
