//! The fitted-Q loop shared by BFTQ and FTQ: targets, fit, report, stop.

use std::time::Instant;

use super::{ByAction, IterationReport, Observer, TrainReport, fit_seed, rms_diff};
use crate::dataset::Batch;
use crate::params::ValidTrainParams;
use crate::policy::{BudgetModel, QFunctions, QScratch};

/// Adds the discounted next-state values to the targets of the live rows:
/// `(live rows, Q choosing at their next states, Q valuing there, targets
/// n x k x 2)`. Both Q blocks are `n_live x n_actions x k x 2`.
pub(crate) type Bootstrap<'a> = dyn Fn(&[usize], &[f64], &[f64], &mut [f64]) + 'a;

/// The current Q-functions: one set, or one per fold when cross-fitting.
enum Current {
    None,
    One(QFunctions),
    Folds(Box<[QFunctions; 2]>),
}

/// Iterates fitted-Q on `batch` over `grid` until the targets move less than
/// the tolerance or the cap is hit. Returns the last Q-functions.
pub(crate) fn iterate(
    batch: &Batch,
    n_actions: usize,
    by_action: &ByAction,
    grid: &[f64],
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
    bootstrap: &Bootstrap<'_>,
) -> (QFunctions, TrainReport) {
    let p = params.get();
    let (n, d, k) = (batch.len(), batch.state_dim, grid.len());
    let block = n_actions * k * 2;
    // Only non-terminal rows bootstrap from their next state.
    let live: Vec<usize> = (0..n).filter(|&i| !batch.dones[i]).collect();
    let live_next: Vec<f64> = live.iter().flat_map(|&i| batch.next_state(i).iter().copied()).collect();
    // Cross-fitting folds: alternate rows.
    let fold = |i: usize| i % 2;
    let folds = [
        ByAction::of_rows(batch, n_actions, (0..n).filter(|&i| fold(i) == 0)),
        ByAction::of_rows(batch, n_actions, (0..n).filter(|&i| fold(i) == 1)),
    ];
    // Targets, `n x k x [r, c]`; with Q = 0 they are the immediate (r, c).
    let immediate: Vec<f64> = (0..n)
        .flat_map(|i| (0..k).flat_map(move |_| [batch.rewards[i], batch.costs[i]]))
        .collect();
    let mut targets = immediate.clone();
    let mut previous: Option<Vec<f64>> = None;
    let mut q = Current::None;
    let mut report = TrainReport::default();
    let (mut q_next, mut q_other) = (Vec::new(), Vec::new());
    let mut q_here = vec![0.0; n * k * 2];
    let mut scratch = QScratch::default();
    obs.start(p.iterations);

    for iteration in 1..=p.iterations {
        let (mut prediction_s, mut solve_s) = (0.0, 0.0);
        let t = Instant::now();
        match &q {
            Current::None => {}
            Current::One(q) => {
                q.predict(&live_next, d, grid, &mut q_next, &mut scratch);
                predict_at_rows(q, by_action, d, grid, &mut q_here, &mut scratch);
            }
            Current::Folds(qs) => {
                // Row j of `q_next` chooses with its own fold's Q, `q_other`
                // values with the other fold's.
                let mut ab = [Vec::new(), Vec::new()];
                for (f, q) in qs.iter().enumerate() {
                    q.predict(&live_next, d, grid, &mut ab[f], &mut scratch);
                    predict_at_rows(q, &folds[f], d, grid, &mut q_here, &mut scratch);
                }
                q_next.resize(ab[0].len(), 0.0);
                q_other.resize(ab[0].len(), 0.0);
                for (j, &i) in live.iter().enumerate() {
                    let r = j * block..(j + 1) * block;
                    q_next[r.clone()].copy_from_slice(&ab[fold(i)][r.clone()]);
                    q_other[r.clone()].copy_from_slice(&ab[1 - fold(i)][r]);
                }
            }
        }
        if !matches!(q, Current::None) {
            prediction_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            targets.copy_from_slice(&immediate);
            let value = if matches!(q, Current::Folds(_)) {
                &q_other
            } else {
                &q_next
            };
            bootstrap(&live, &q_next, value, &mut targets);
            solve_s = t.elapsed().as_secs_f64();
        }
        let residual = |o: usize| {
            rms_diff(
                targets.iter().skip(o).step_by(2).copied(),
                q_here.iter().skip(o).step_by(2).copied(),
            )
        };
        let target_change = previous
            .as_ref()
            .map(|prev| rms_diff(targets.iter().copied(), prev.iter().copied()));
        let t = Instant::now();
        let converged = target_change.is_some_and(|c| c < p.tolerance);
        let last = converged || iteration == p.iterations;
        q = if p.cross_fit && !last {
            Current::Folds(Box::new([
                fit_q(&folds[0], &targets, d, grid, params, iteration),
                fit_q(&folds[1], &targets, d, grid, params, iteration + (1 << 12)),
            ]))
        } else {
            Current::One(fit_q(by_action, &targets, d, grid, params, iteration))
        };
        let r = IterationReport {
            iteration,
            residual_r: residual(0),
            residual_c: residual(1),
            target_change,
            regression_s: t.elapsed().as_secs_f64(),
            prediction_s,
            solve_s,
        };
        obs.iteration(&r);
        report.iterations.push(r);
        if converged {
            report.converged = true;
            break;
        }
        previous = Some(targets.clone());
    }
    let Current::One(q) = q else {
        unreachable!("the last iteration fits one set of Q-functions")
    };
    (q, report)
}

/// Q(s_i, a_i, β_j) for the rows of `by`, into their places in `out` (`n x k x 2`).
fn predict_at_rows(q: &QFunctions, by: &ByAction, d: usize, grid: &[f64], out: &mut [f64], s: &mut QScratch) {
    let k2 = grid.len() * 2;
    let mut one = Vec::new();
    for (a, rows) in by.rows.iter().enumerate() {
        if rows.is_empty() {
            continue;
        }
        q.predict_action(a, &by.states[a], d, grid, &mut one, s);
        for (j, &i) in rows.iter().enumerate() {
            out[i * k2..(i + 1) * k2].copy_from_slice(&one[j * k2..(j + 1) * k2]);
        }
    }
}

/// Fits one (Q_r, Q_c) budget model per action on its rows' targets.
fn fit_q(
    by: &ByAction,
    targets: &[f64],
    d: usize,
    grid: &[f64],
    params: &ValidTrainParams,
    iteration: usize,
) -> QFunctions {
    let p = params.get();
    let k2 = grid.len() * 2;
    let models = by
        .rows
        .iter()
        .enumerate()
        .map(|(a, rows)| {
            let y: Vec<f64> = rows
                .iter()
                .flat_map(|&i| targets[i * k2..(i + 1) * k2].iter().copied())
                .collect();
            let seed = fit_seed(p.seed, iteration, a);
            BudgetModel::fit(p.budget_mode, params.forest(), by.state_rows(a, d), &y, grid, 2, seed)
        })
        .collect();
    QFunctions::new(models).with_cost_kappa(p.cost_kappa)
}
