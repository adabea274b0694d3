//! What the policy answers (docs/formats.md §3, "decision").

use std::borrow::Cow;

use serde::ser::{SerializeStruct, Serializer};
use serde::{Deserialize, Serialize};

/// One decision: the sampled action, the distribution it came from, the
/// budget each action passes on, and the policy's own estimates.
#[derive(Debug, Clone, PartialEq, Deserialize)]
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
    pub mode: Cow<'static, str>,
    /// Models with price floors only: the floor of the variant that decided,
    /// which the episode keeps (the first step picks it; pass it back to a
    /// stateless act to continue the episode).
    #[serde(default)]
    pub floor: Option<f64>,
    /// The index of that variant in the model's floors, to pass back to
    /// [`BudgetedPolicy::decide`](super::BudgetedPolicy::decide). Not in the
    /// JSON: a decision read back from JSON has 0 here; map its `floor`
    /// with [`BudgetedPolicy::floor_index`](super::BudgetedPolicy::floor_index).
    #[serde(skip)]
    pub variant: usize,
}

impl Decision {
    /// How many fields [`Decision::serialize_fields`] writes, at most.
    pub const FIELDS: usize = 12;

    /// Writes the decision's fields, in declaration order, into a struct
    /// being serialized. Answers that put a decision beside fields of their
    /// own use this rather than `#[serde(flatten)]`, which goes through a
    /// map and costs an act a good share of its serialization time.
    pub fn serialize_fields<S: SerializeStruct>(&self, s: &mut S) -> Result<(), S::Error> {
        s.serialize_field("action", &self.action)?;
        s.serialize_field("action_name", &self.action_name)?;
        s.serialize_field("probabilities", &self.probabilities)?;
        s.serialize_field("next_budgets", &self.next_budgets)?;
        s.serialize_field("next_budget", &self.next_budget)?;
        s.serialize_field("expected_reward", &self.expected_reward)?;
        s.serialize_field("expected_cost", &self.expected_cost)?;
        s.serialize_field("infeasible", &self.infeasible)?;
        s.serialize_field("budget_clamped", &self.budget_clamped)?;
        s.serialize_field("budget_used", &self.budget_used)?;
        s.serialize_field("mode", &self.mode)?;
        match self.floor {
            Some(floor) => s.serialize_field("floor", &floor),
            None => s.skip_field("floor"),
        }
    }
}

impl Decision {
    /// Writes the same fields as [`Decision::serialize_fields`], as
    /// `serde_json` would, into an object being written: the act answers.
    pub fn write_fields(&self, o: &mut crate::json::Object<'_>) {
        o.u64("action", self.action as u64);
        o.str("action_name", &self.action_name);
        o.f64s("probabilities", &self.probabilities);
        o.f64s("next_budgets", &self.next_budgets);
        o.f64("next_budget", self.next_budget);
        o.f64("expected_reward", self.expected_reward);
        o.f64("expected_cost", self.expected_cost);
        o.bool("infeasible", self.infeasible);
        o.bool("budget_clamped", self.budget_clamped);
        o.f64("budget_used", self.budget_used);
        o.str("mode", &self.mode);
        if let Some(floor) = self.floor {
            o.f64("floor", floor);
        }
    }
}

impl Serialize for Decision {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut s = serializer.serialize_struct("Decision", Self::FIELDS)?;
        self.serialize_fields(&mut s)?;
        s.end()
    }
}
