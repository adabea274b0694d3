//! The budgeted policy, everything serving needs and nothing of training:
//! `decide(state, budget) -> Decision`, the Q-functions and the fitted π
//! and b it reads, and the [`Stepper`] that plays an episode's budget chain.
//!
//! A policy is FTQ's greedy one, BFTQ's with its price-floor variants, or a
//! Lagrangian mixture of FTQ(λ) policies ([`Kind`], [`lagrange`]), checked
//! whole when assembled. Models with price floors: an
//! episode's first step (no variant) solves every variant's hull and picks
//! the variant, which the decision's `floor` names and later steps follow.
//!
//! Two execution modes. `fitted` (the default) reads the fitted π and b
//! (paper eq. 9-10), interpolating between the two grid budgets around the
//! requested one. `hull` solves eq. 8 exactly at each call on the fitted
//! Q-functions (the hull of the state's (Q_c, Q_r) points and SOLVE). An FTQ
//! model answers with its greedy action in both modes.

mod act;
mod budget_model;
mod budgeted;
mod decision;
mod lagrange;
mod q;
mod start;
mod stepper;
mod variant;
mod zero_budget;

pub use act::Mode;
pub use budget_model::BudgetModel;
pub use budgeted::{BudgetedPolicy, Kind};
pub use decision::{Decision, Floor, VariantId};
pub use lagrange::{Price, free_in_batch};
pub use q::{QFunctions, QScratch, hull_points};
pub use start::{MAX_START_ROWS, StartRows, StartTable};
pub use stepper::Stepper;
pub use variant::{FTQ_GRID, PolicyTargets, Variant, greedy};
#[cfg(test)]
pub(crate) use zero_budget::ZERO_COST;
pub(crate) use zero_budget::zero_budget_actions;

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
    #[error("{floor} is not a price floor of this model (its floors, or a Lagrangian model's prices: {floors:?})")]
    NotAFloor { floor: f64, floors: Vec<f64> },
    #[error("no price floor of index {index}: the model has {count} (the plain policy and its floors, or its prices)")]
    UnknownFloor { index: usize, count: usize },
}

#[cfg(test)]
mod tests;
