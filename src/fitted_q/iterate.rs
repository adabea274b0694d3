//! The fitted-Q loop shared by BFTQ and FTQ: targets, fit, report, stop.

use std::time::Instant;

use super::{ByAction, IterationReport, Observer, TrainReport, fit_seed};
use crate::dataset::Batch;
use crate::params::ValidTrainParams;
use crate::policy::{BudgetModel, QFunctions, QScratch};

/// Adds the discounted next-state values to the targets of the live rows:
/// `(live rows, Q choosing at their next states, Q valuing there, targets
/// n x k x 2)`. Both Q blocks are `n_live x n_actions x k x 2`. The
/// choosing Q is the leaves' means; the valuing one is the other fold's
/// when cross-fitting, and the leaves' trends where they have them.
pub(crate) type Bootstrap<'a> = dyn Fn(&[usize], &[f64], &[f64], &mut [f64]) + 'a;

/// The current Q-functions: one set, or one per fold when cross-fitting.
enum Current {
    None,
    One(QFunctions),
    Folds(Box<[QFunctions; 2]>),
}

/// Rows whose targets are updated together: the Q-values of a chunk's next
/// states (`rows x actions x k x 2`, twice when cross-fitting) are all the
/// loop holds beside the targets, whatever the batch's size.
pub(crate) const CHUNK_ROWS: usize = 1 << 14;

/// Rows the Bellman residual of an iteration is measured on, at most
/// (every `n / RESIDUAL_ROWS`-th row of a larger batch): the residual is a
/// report, and predicting the Q-functions at every row for it took a third
/// of the prediction time at a million rows.
const RESIDUAL_ROWS: usize = 1 << 16;

#[cfg(test)]
thread_local! {
    /// A test's chunk size for [`CHUNK_ROWS`] and the π/b fit's chunks, on
    /// the thread that trains: chunking must not change a bit of a model.
    pub(crate) static TEST_CHUNK: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

/// `default`, or a test's chunk size.
pub(crate) fn chunk_size(default: usize) -> usize {
    #[cfg(test)]
    if let Some(c) = TEST_CHUNK.with(std::cell::Cell::get) {
        return c;
    }
    default
}

/// What [`iterate`] fitted: the last Q-functions, how it went, and with
/// `keep_targets` the targets they were fitted on (`n x k x [r, c]`).
pub(crate) struct Iterated {
    pub q: QFunctions,
    pub report: TrainReport,
    pub targets: Option<Vec<f64>>,
}

/// Iterates fitted-Q on `batch` over `grid` until the targets move less than
/// the tolerance or the cap is hit. Returns the last Q-functions, and the
/// targets they were fitted on when `keep_targets` (a batch's worth of
/// them: asked only by a Lagrangian model's first-step table).
#[allow(clippy::too_many_arguments)]
pub(crate) fn iterate(
    batch: &Batch,
    n_actions: usize,
    by_action: &ByAction,
    grid: &[f64],
    params: &ValidTrainParams,
    obs: &mut dyn Observer,
    bootstrap: &Bootstrap<'_>,
    keep_targets: bool,
) -> Iterated {
    let p = params.get();
    let (n, d, k) = (batch.len(), batch.state_dim, grid.len());
    // Cross-fitting folds: alternate rows.
    let folds = p
        .cross_fit
        .then(|| [0, 1].map(|f| ByAction::of_rows(batch, n_actions, (0..n).filter(move |&i| fold(i) == f))));
    // Targets, `n x k x [r, c]`; with Q = 0 they are the immediate (r, c).
    let mut targets: Vec<f64> = (0..n).flat_map(|i| immediate(batch, i, k)).collect();
    let mut q = Current::None;
    // The forests that value the next states when they are not `q`
    // (`value_min_leaf`): one, or one per fold, each valuing the rows it
    // was not fitted on.
    let mut valuers: Vec<QFunctions> = Vec::new();
    let mut report = TrainReport::default();
    let mut chunk = Chunk::default();
    obs.start(p.iterations);

    for iteration in 1..=p.iterations {
        let mut sums = Sums::default();
        let size = chunk_size(CHUNK_ROWS);
        for lo in (0..n).step_by(size) {
            let rows = lo..(lo + size).min(n);
            chunk.update(
                batch,
                n_actions,
                grid,
                (&q, &valuers),
                rows,
                bootstrap,
                &mut targets,
                &mut sums,
            );
        }
        let (prediction_s, solve_s) = (sums.prediction_s, sums.solve_s);
        let residual = |o: usize| sums.residual[o].rms();
        let target_change = (iteration > 1).then(|| sums.change.rms());
        let t = Instant::now();
        let converged = target_change.is_some_and(|c| c < p.tolerance);
        let last = converged || iteration == p.iterations;
        // Past `freeze_after`, the trees keep the splits they had and their
        // leaves take the new targets' means.
        let frozen = p.freeze_after > 0 && iteration > p.freeze_after;
        // The last iteration's Q-functions value nothing.
        let value_forest = params.value_forest().filter(|_| !last);
        let previous = std::mem::replace(&mut q, Current::None);
        q = if let Some(folds) = folds.as_ref().filter(|_| !last) {
            let old = match previous {
                Current::Folds(qs) if frozen => Some(qs),
                _ => None,
            };
            let [a, b] = [0, 1].map(|f| old.as_ref().map(|qs| &qs[f]));
            valuers = match value_forest {
                Some(&vf) => vec![
                    fit_q(&folds[0], &targets, d, grid, params, iteration + (1 << 13), None, vf),
                    fit_q(&folds[1], &targets, d, grid, params, iteration + (3 << 12), None, vf),
                ],
                None => Vec::new(),
            };
            Current::Folds(Box::new([
                fit_q(&folds[0], &targets, d, grid, params, iteration, a, *params.forest()),
                fit_q(
                    &folds[1],
                    &targets,
                    d,
                    grid,
                    params,
                    iteration + (1 << 12),
                    b,
                    *params.forest(),
                ),
            ]))
        } else {
            let old = match &previous {
                Current::One(q) if frozen => Some(q),
                _ => None,
            };
            valuers = match value_forest {
                Some(&vf) => vec![fit_q(
                    by_action,
                    &targets,
                    d,
                    grid,
                    params,
                    iteration + (1 << 13),
                    None,
                    vf,
                )],
                None => Vec::new(),
            };
            Current::One(fit_q(
                by_action,
                &targets,
                d,
                grid,
                params,
                iteration,
                old,
                *params.forest(),
            ))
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
    }
    let Current::One(q) = q else {
        unreachable!("the last iteration fits one set of Q-functions")
    };
    Iterated {
        q,
        report,
        targets: keep_targets.then_some(targets),
    }
}

/// The cross-fitting fold of batch row `i`.
fn fold(i: usize) -> usize {
    i % 2
}

/// Row `i`'s immediate (r, c) at each of `k` grid budgets.
fn immediate(batch: &Batch, i: usize, k: usize) -> impl Iterator<Item = f64> + '_ {
    (0..k).flat_map(move |_| [batch.rewards[i], batch.costs[i]])
}

/// A sum of squared differences, summed in row order so that the root mean
/// square is the same bit for bit however the rows are chunked.
#[derive(Default)]
struct SquaredSum {
    sum: f64,
    count: usize,
}

impl SquaredSum {
    fn add(&mut self, a: f64, b: f64) {
        self.sum += (a - b) * (a - b);
        self.count += 1;
    }

    fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum / self.count as f64).sqrt()
        }
    }
}

/// What one iteration measures while it updates the targets.
#[derive(Default)]
struct Sums {
    /// The targets against the current Q at the measured rows: reward, cost.
    residual: [SquaredSum; 2],
    /// The targets against the previous iteration's.
    change: SquaredSum,
    prediction_s: f64,
    solve_s: f64,
}

/// Reusable buffers of one chunk of rows.
#[derive(Default)]
struct Chunk {
    live: Vec<usize>,
    live_next: Vec<f64>,
    q_next: Vec<f64>,
    q_other: Vec<f64>,
    folds: [Vec<f64>; 2],
    /// The next states of the rows a fold values (with leaf trends).
    valued: Vec<f64>,
    q_here: Vec<f64>,
    old: Vec<f64>,
    states: Vec<f64>,
    one: Vec<f64>,
    scratch: QScratch,
}

impl Chunk {
    /// The new targets of `rows`, with the residual and the change of
    /// their targets added to `sums`.
    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        batch: &Batch,
        n_actions: usize,
        grid: &[f64],
        (q, valuers): (&Current, &[QFunctions]),
        rows: std::ops::Range<usize>,
        bootstrap: &Bootstrap<'_>,
        targets: &mut [f64],
        sums: &mut Sums,
    ) {
        let k2 = grid.len() * 2;
        let span = rows.start * k2..rows.end * k2;
        let stride = batch.len().div_ceil(RESIDUAL_ROWS);
        let measured = |i: usize| i.is_multiple_of(stride);
        // Only non-terminal rows bootstrap from their next state.
        self.live.clear();
        self.live.extend(rows.clone().filter(|&i| !batch.dones[i]));
        self.live_next.clear();
        for &i in &self.live {
            self.live_next.extend_from_slice(batch.next_state(i));
        }
        self.q_here.clear();
        self.q_here.resize(span.len(), 0.0);
        let t = Instant::now();
        match q {
            Current::None => {}
            Current::One(q) => {
                q.predict(
                    &self.live_next,
                    batch.state_dim,
                    grid,
                    &mut self.q_next,
                    &mut self.scratch,
                );
                self.predict_here(q, batch, n_actions, grid, rows.clone(), measured);
                if q.has_trends() {
                    // Greedy choices by the leaves' means, values from
                    // their trends.
                    q.predict_trends_rows(&self.live_next, batch.state_dim, grid, &mut self.q_other);
                }
            }
            Current::Folds(qs) => {
                // Row i of `q_next` chooses with its own fold's Q, `q_other`
                // values with the other fold's.
                for (f, q) in qs.iter().enumerate() {
                    let mut out = std::mem::take(&mut self.folds[f]);
                    q.predict(&self.live_next, batch.state_dim, grid, &mut out, &mut self.scratch);
                    self.folds[f] = out;
                    self.predict_here(q, batch, n_actions, grid, rows.clone(), |i| measured(i) && fold(i) == f);
                }
                let block = n_actions * k2;
                self.q_next.resize(self.folds[0].len(), 0.0);
                self.q_other.resize(self.folds[0].len(), 0.0);
                for (j, &i) in self.live.iter().enumerate() {
                    let r = j * block..(j + 1) * block;
                    self.q_next[r.clone()].copy_from_slice(&self.folds[fold(i)][r.clone()]);
                    self.q_other[r.clone()].copy_from_slice(&self.folds[1 - fold(i)][r]);
                }
                for (f, q) in qs.iter().enumerate() {
                    // Fold f values the other fold's rows by its value
                    // forest, or from its trends; otherwise by its leaves'
                    // means, copied above.
                    let value = valuers.get(f);
                    if value.is_none() && !q.has_trends() {
                        continue;
                    }
                    let mine = || self.live.iter().enumerate().filter(|&(_, &i)| fold(i) != f);
                    self.valued.clear();
                    for (j, _) in mine() {
                        let d = batch.state_dim;
                        self.valued.extend_from_slice(&self.live_next[j * d..(j + 1) * d]);
                    }
                    let mut out = std::mem::take(&mut self.folds[f]);
                    match value {
                        Some(v) => v.predict(&self.valued, batch.state_dim, grid, &mut out, &mut self.scratch),
                        None => q.predict_trends_rows(&self.valued, batch.state_dim, grid, &mut out),
                    }
                    for ((j, _), v) in mine().zip(out.chunks_exact(block)) {
                        self.q_other[j * block..(j + 1) * block].copy_from_slice(v);
                    }
                    self.folds[f] = out;
                }
            }
        }
        if let ([v], Current::One(_)) = (valuers, q) {
            v.predict(
                &self.live_next,
                batch.state_dim,
                grid,
                &mut self.q_other,
                &mut self.scratch,
            );
        }
        sums.prediction_s += t.elapsed().as_secs_f64();
        self.old.clear();
        self.old.extend_from_slice(&targets[span.clone()]);
        if !matches!(q, Current::None) {
            let t = Instant::now();
            for i in rows.clone() {
                let dst = &mut targets[i * k2..(i + 1) * k2];
                dst.iter_mut()
                    .zip(immediate(batch, i, grid.len()))
                    .for_each(|(t, v)| *t = v);
            }
            let value = match q {
                _ if !valuers.is_empty() => &self.q_other,
                Current::Folds(_) => &self.q_other,
                Current::One(q) if q.has_trends() => &self.q_other,
                _ => &self.q_next,
            };
            bootstrap(&self.live, &self.q_next, value, targets);
            sums.solve_s += t.elapsed().as_secs_f64();
        }
        let new = &targets[span];
        for i in rows.clone().filter(|&i| measured(i)) {
            let at = (i - rows.start) * k2..(i - rows.start + 1) * k2;
            for (o, sum) in sums.residual.iter_mut().enumerate() {
                new[at.clone()]
                    .iter()
                    .skip(o)
                    .step_by(2)
                    .zip(self.q_here[at.clone()].iter().skip(o).step_by(2))
                    .for_each(|(a, b)| sum.add(*a, *b));
            }
        }
        new.iter().zip(&self.old).for_each(|(a, b)| sums.change.add(*a, *b));
    }

    /// Q(s_i, a_i, β_j) into `q_here` for the rows of `rows` that `keep`.
    fn predict_here(
        &mut self,
        q: &QFunctions,
        batch: &Batch,
        n_actions: usize,
        grid: &[f64],
        rows: std::ops::Range<usize>,
        keep: impl Fn(usize) -> bool,
    ) {
        let k2 = grid.len() * 2;
        for a in 0..n_actions {
            let mine = || rows.clone().filter(|&i| batch.actions[i] == a && keep(i));
            self.states.clear();
            for i in mine() {
                self.states.extend_from_slice(batch.state(i));
            }
            if self.states.is_empty() {
                continue;
            }
            q.predict_action(a, &self.states, batch.state_dim, grid, &mut self.one, &mut self.scratch);
            for (j, i) in mine().enumerate() {
                let dst = (i - rows.start) * k2;
                self.q_here[dst..dst + k2].copy_from_slice(&self.one[j * k2..(j + 1) * k2]);
            }
        }
    }
}

/// Fits one (Q_r, Q_c) budget model per action on its rows' targets; with
/// `frozen` (the same rows' Q-functions of the previous iteration), refits
/// their trees' leaves instead of growing new trees. The regressor is
/// `forest`: the settings', or the value forests'.
#[allow(clippy::too_many_arguments)]
fn fit_q(
    by: &ByAction,
    targets: &[f64],
    d: usize,
    grid: &[f64],
    params: &ValidTrainParams,
    iteration: usize,
    frozen: Option<&QFunctions>,
    forest: crate::params::ValidForestParams,
) -> QFunctions {
    let p = params.get();
    let k2 = grid.len() * 2;
    let y = |a: usize| -> Vec<f64> {
        by.rows[a]
            .iter()
            .flat_map(|&i| targets[i * k2..(i + 1) * k2].iter().copied())
            .collect()
    };
    if let Some(q) = frozen {
        return q.refit(grid, |a| by.state_rows(a, d), y);
    }
    let models = (0..by.rows.len())
        .map(|a| {
            let seed = fit_seed(p.seed, iteration, a);
            BudgetModel::fit(p.budget_mode, &forest, by.state_rows(a, d), &y(a), grid, 2, seed)
        })
        .collect();
    QFunctions::new(models).with_cost_kappa(p.cost_kappa)
}
