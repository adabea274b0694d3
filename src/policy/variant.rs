//! What one budgeted policy is made of (its Q-functions and its fitted π
//! and b), FTQ's greedy rule, and the layout of π/b's outputs.

use serde::{Deserialize, Serialize};

use super::{BudgetModel, QFunctions};

/// One BFTQ policy: the Q-functions and the fitted π and b. The plain
/// policy has floor 0; a variant trained with a price floor never buys
/// reward at less than `floor` per unit of expected cost past an episode's
/// first step (its hulls are cut there, in the Bellman targets and in π
/// and b).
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

/// The one-point grid of an FTQ model: its Q-functions ignore the budget.
pub const FTQ_GRID: [f64; 1] = [0.0];

/// The greedy action on `q_r - λ q_c` in a block `[action][q_r, q_c]`
/// (ties: the lowest index).
pub fn greedy(block: &[f64], lambda: f64) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (a, pair) in block.chunks_exact(2).enumerate() {
        let v = pair[0] - lambda * pair[1];
        if v > best.1 {
            best = (a, v);
        }
    }
    best.0
}
