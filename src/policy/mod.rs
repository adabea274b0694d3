//! The budgeted policy: `act(state, budget) -> Decision`, and
//! `decide(state, budget, floor)` for models with price floors: an
//! episode's first step (no floor) solves every variant's hull and picks
//! the variant, whose index the decision carries; later steps pass it back.
//!
//! Two execution modes. `fitted` (the default) reads the fitted π and b
//! (paper eq. 9-10), interpolating between the two grid budgets around the
//! requested one. `hull` solves eq. 8 exactly at each call on the fitted
//! Q-functions (the hull of the state's (Q_c, Q_r) points and SOLVE). An FTQ
//! model answers with its greedy action in both modes.

mod act;
mod decision;

pub use act::{BudgetedPolicy, Mode};
pub use decision::Decision;

use thiserror::Error;

/// A request the policy cannot answer.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PolicyError {
    #[error("state has {found} values, the model expects {expected}")]
    StateLength { expected: usize, found: usize },
    #[error("state value {index} is not a finite number ({value})")]
    StateNotFinite { index: usize, value: f64 },
    #[error("budget must be a finite number >= 0, found {0}")]
    Budget(f64),
    #[error("{floor} is not a price floor of this model (its floors: {floors:?})")]
    NotAFloor { floor: f64, floors: Vec<f64> },
    #[error("no price floor of index {index}: the model has {count} (the plain policy and its floors)")]
    UnknownFloor { index: usize, count: usize },
}

#[cfg(test)]
mod tests;
