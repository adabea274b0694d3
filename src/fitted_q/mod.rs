//! The trainers: Budgeted Fitted-Q (paper §4, Algorithm 2) and FTQ(λ) (§3).
//!
//! Both iterate: compute Bellman targets on the batch from the current
//! Q-functions, refit the Q-functions, until the targets stop moving or the
//! iteration cap is hit. BFTQ's targets at a next state come from SOLVE on
//! that state's hull, built once per iteration and read at every grid
//! budget. After the last iteration BFTQ fits the behaviour and budget
//! policies π and b on the SOLVE outputs at the batch states (§4.4), so that
//! serving needs no optimisation.

mod bftq;
mod budget_model;
mod ftq;
mod iterate;
mod q;
mod report;

pub use budget_model::BudgetModel;
pub use ftq::{FTQ_GRID, greedy};
pub use q::{QFunctions, QScratch, hull_points};
pub use report::{FloorReport, IterationReport, Observer, TrainReport};

use serde::{Deserialize, Serialize};

use crate::dataset::Batch;
use crate::params::{Algorithm, ValidTrainParams};
use crate::regressor::Rows;

/// What a training run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    /// The budget grid of the Q-functions (for FTQ, the single budget 0).
    pub grid: Vec<f64>,
    /// Q_r and Q_c per action over the grid (for FTQ, a one-point grid).
    pub q: QFunctions,
    /// BFTQ only: π and b at every grid budget (see [`PolicyTargets`]).
    pub pi_b: Option<BudgetModel>,
    /// BFTQ only: one variant per price floor of the settings, in order.
    pub floored: Vec<Variant>,
    pub report: TrainReport,
}

/// A BFTQ policy trained with a price floor: past an episode's first step
/// its SOLVE never buys reward at less than `floor` per unit of expected
/// cost (its hulls are cut there, in the Bellman targets and in π and b).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    pub floor: f64,
    pub q: QFunctions,
    pub pi_b: BudgetModel,
}

/// Layout of the π/b model's outputs at each grid budget: the probability of
/// each action, then each action's probability times the budget it passes on.
/// Regressing the product keeps leaf averages consistent: the budget of an
/// action is recovered as `mass / p`, a probability-weighted mean.
#[derive(Debug, Clone, Copy)]
pub struct PolicyTargets;

impl PolicyTargets {
    /// Outputs per grid budget for `n_actions` actions.
    pub fn width(n_actions: usize) -> usize {
        2 * n_actions
    }
}

/// Why a batch cannot be trained on.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum TrainError {
    #[error("the batch holds no transition")]
    Empty,
    #[error(
        "action {action} never appears in the batch: nothing can be learned of it (log it, or lower the action count)"
    )]
    UnseenAction { action: usize },
    #[error("the batch uses action {action} but the model has {n_actions} actions")]
    TooFewActions { action: usize, n_actions: usize },
    #[error("cross-fitting needs every action in both folds (alternate rows); action {action} is missing from one")]
    CrossFitFold { action: usize },
}

/// Trains the algorithm `params` names on `batch`. `n_actions` is the action
/// count the model will have; every action must appear in the batch.
pub fn train(
    batch: &Batch,
    n_actions: usize,
    params: &ValidTrainParams,
    observer: &mut dyn Observer,
) -> Result<Trained, TrainError> {
    if batch.is_empty() {
        return Err(TrainError::Empty);
    }
    let mut seen = vec![false; n_actions];
    for &a in &batch.actions {
        match seen.get_mut(a) {
            Some(s) => *s = true,
            None => return Err(TrainError::TooFewActions { action: a, n_actions }),
        }
    }
    if let Some(action) = seen.iter().position(|s| !s) {
        return Err(TrainError::UnseenAction { action });
    }
    if params.get().cross_fit {
        for parity in 0..2 {
            let mut in_fold = vec![false; n_actions];
            batch
                .actions
                .iter()
                .skip(parity)
                .step_by(2)
                .for_each(|&a| in_fold[a] = true);
            if let Some(action) = in_fold.iter().position(|s| !s) {
                return Err(TrainError::CrossFitFold { action });
            }
        }
    }
    Ok(match params.get().algo {
        Algorithm::Bftq => bftq::train(batch, n_actions, params, observer),
        Algorithm::Ftq => ftq::train(batch, n_actions, params, observer),
    })
}

/// Rows of the batch grouped by action: indices, and their states packed.
pub(crate) struct ByAction {
    pub rows: Vec<Vec<usize>>,
    pub states: Vec<Vec<f64>>,
}

impl ByAction {
    pub fn new(batch: &Batch, n_actions: usize) -> Self {
        Self::of_rows(batch, n_actions, 0..batch.len())
    }

    /// Only the rows `rows` (indices into the batch, kept as they are).
    pub fn of_rows(batch: &Batch, n_actions: usize, rows_in: impl Iterator<Item = usize>) -> Self {
        let mut rows = vec![Vec::new(); n_actions];
        let mut states = vec![Vec::new(); n_actions];
        for i in rows_in {
            let a = batch.actions[i];
            rows[a].push(i);
            states[a].extend_from_slice(batch.state(i));
        }
        ByAction { rows, states }
    }

    pub fn state_rows(&self, a: usize, d: usize) -> Rows<'_> {
        Rows::new(&self.states[a], d)
    }
}

/// A seed for the fit of `action` at `iteration`, derived from the run's seed.
pub(crate) fn fit_seed(seed: u64, iteration: usize, action: usize) -> u64 {
    crate::rng::Rng::stream(seed, ((iteration as u64) << 20) | action as u64).next_u64()
}

/// Root mean square of `a - b`.
pub(crate) fn rms_diff(a: impl Iterator<Item = f64>, b: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (x, y) in a.zip(b) {
        s += (x - y) * (x - y);
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

#[cfg(test)]
pub(crate) mod tests;
