//! What the policy answers (docs/formats.md §3, "decision").

use serde::{Serialize, Serializer};

/// A variant of a BFTQ model, by its index in
/// [`BudgetedPolicy::floors`](super::BudgetedPolicy::floors): 0 is the
/// plain policy, `i` the variant of the `i`-th price floor; or a price of a
/// Lagrangian model, by its index in its prices λ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VariantId(usize);

impl VariantId {
    /// The plain policy (no price floor).
    pub const PLAIN: VariantId = VariantId(0);

    /// The variant at `index` of the model's floors (checked when deciding).
    pub fn new(index: usize) -> Self {
        VariantId(index)
    }

    /// Its index in the model's floors.
    pub fn index(self) -> usize {
        self.0
    }
}

/// The price floor a decision followed (a Lagrangian model's price λ):
/// which variant, and its price. In JSON, the price alone (`"floor": 1.0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub variant: VariantId,
    pub price: f64,
}

impl Serialize for Floor {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.price)
    }
}

/// One decision: the sampled action, the distribution it came from, the
/// budget each action passes on, and the policy's own estimates. Its JSON
/// (`Serialize`) is the decision of `bftq act` and of the HTTP act answers.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// `fitted`, `hull`, `greedy` (FTQ) or `lagrange`.
    pub mode: &'static str,
    /// Models with price floors (and Lagrangian ones, the price λ) only:
    /// the variant that decided, which the episode keeps (the first step
    /// picks it; pass its price back to a stateless act to continue the
    /// episode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor: Option<Floor>,
}
