//! What the policy answers (CONTRACTS §3, "decision").

use serde::{Deserialize, Serialize};

/// One decision: the sampled action, the distribution it came from, the
/// budget each action passes on, and the policy's own estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// The sampled action's index.
    pub action: usize,
    /// The sampled action's name.
    pub action_name: String,
    /// One probability per action, summing to 1.
    pub probabilities: Vec<f64>,
    /// One budget per action: what is passed on if that action is taken
    /// (an action the policy does not play passes the current budget).
    pub next_budgets: Vec<f64>,
    /// The budget passed on with the sampled action.
    pub next_budget: f64,
    /// The policy's estimate of Q_r at this state and budget.
    pub expected_reward: f64,
    /// The policy's estimate of Q_c at this state and budget.
    pub expected_cost: f64,
    /// True when no action is expected to meet the budget: the safest one
    /// (least expected cost) is played.
    pub infeasible: bool,
    /// True when the budget was above the model's grid and was lowered to its top.
    pub budget_clamped: bool,
    /// The budget the decision was made for (after clamping).
    pub budget_used: f64,
    /// `fitted`, `hull` or `greedy` (FTQ).
    pub mode: String,
}
