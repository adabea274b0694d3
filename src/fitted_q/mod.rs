//! The trainers: Budgeted Fitted-Q (paper §4, Algorithm 2), FTQ(λ) (§3),
//! and the Lagrangian mixture (one FTQ(λ) per price).
//!
//! Both iterate: compute Bellman targets on the batch from the current
//! Q-functions, refit the Q-functions, until the targets stop moving or the
//! iteration cap is hit. BFTQ's targets at a next state come from SOLVE on
//! that state's hull, built once per iteration and read at every grid
//! budget. After the last iteration BFTQ fits the behaviour and budget
//! policies π and b on the SOLVE outputs at the batch states (§4.4), so that
//! serving needs no optimisation.

mod bftq;
mod ftq;
pub(crate) mod iterate;
mod memory;
mod report;

pub use memory::{MemoryEstimate, estimate as estimate_memory};
pub use report::{FloorReport, IterationReport, Observer, PriceReport, TrainReport};

use crate::dataset::Batch;
use crate::params::{Algorithm, ValidTrainParams};
use crate::policy::{BudgetedPolicy, free_in_batch};
use crate::regressor::Rows;

/// What a training run produces: the policy it fitted and how it went.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    pub policy: BudgetedPolicy,
    pub report: TrainReport,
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
    #[error(
        "cross-fitting (the default of --algo lagrange) needs every action in both folds (alternate rows); action {action} is missing from one: log it more, or train with --cross-fit false"
    )]
    CrossFitFold { action: usize },
    /// The fitted parts do not make a policy: a bug of the trainer.
    #[error("the trained parts do not make a policy ({0}); please report this")]
    Assemble(String),
}

/// Trains the algorithm `params` names on `batch` into a policy with the
/// actions `action_names` (their count is the model's action count; every
/// action must appear in the batch).
pub fn train(
    batch: &Batch,
    action_names: Vec<String>,
    params: &ValidTrainParams,
    observer: &mut dyn Observer,
) -> Result<Trained, TrainError> {
    let n_actions = action_names.len();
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
    let (policy, report) = match params.get().algo {
        Algorithm::Bftq => {
            let (variants, report) = bftq::train(batch, n_actions, params, observer);
            let grid = params.grid().to_vec();
            (
                BudgetedPolicy::bftq(batch.state_dim, action_names, grid, variants),
                report,
            )
        }
        Algorithm::Ftq => {
            let (q, report) = ftq::train(batch, n_actions, params, observer);
            (
                BudgetedPolicy::ftq(batch.state_dim, action_names, params.get().lambda, q),
                report,
            )
        }
        Algorithm::Lagrange => {
            let (prices, report, table) = ftq::train_prices(batch, n_actions, params, observer);
            let free = free_in_batch(
                n_actions,
                batch.actions.iter().copied().zip(batch.costs.iter().copied()),
            );
            let policy = BudgetedPolicy::lagrange(batch.state_dim, action_names, prices, free);
            let policy = match table {
                Some(t) => policy.and_then(|p| p.with_start(t)),
                None => policy,
            };
            (policy, report)
        }
    };
    Ok(Trained {
        policy: policy.map_err(TrainError::Assemble)?,
        report,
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

#[cfg(test)]
pub(crate) mod tests;
