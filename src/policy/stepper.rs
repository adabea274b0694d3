//! One episode's budget chain, played the same way everywhere: by
//! `bftq eval`, by the server's episodes and by any controller that keeps
//! its own.

use super::{BudgetedPolicy, Decision, Mode, PolicyError, VariantId};
use crate::rng::Rng;

/// An episode's state between decisions: the budget the next step is
/// decided with, the step number, the seed, and (models with price floors)
/// the variant its first step picked.
///
/// The draw of step `k` comes from stream `k` of the seed
/// ([`Rng::stream`]`(seed, k)`), so the same seed and the same states give
/// the same actions and budgets in any process, whatever else drew random
/// numbers in between. A stateless act with seed `s` draws from stream 0
/// of `s`: without a floor it decides as step 0 of an episode with seed
/// `s`; with one ([`Stepper::following`]) it follows that floor's variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepper {
    seed: u64,
    step: u64,
    budget: f64,
    /// The variant to follow: none until a model with floors picks one.
    variant: Option<VariantId>,
    /// The price of the last decision's floor (models with floors).
    floor: Option<f64>,
}

impl Stepper {
    /// The first step of an episode with `budget` and `seed`.
    pub fn new(budget: f64, seed: u64) -> Self {
        Stepper {
            seed,
            step: 0,
            budget,
            variant: None,
            floor: None,
        }
    }

    /// An episode's stepper as it was kept elsewhere (an episode store):
    /// the parts [`Stepper::budget`], [`step`](Stepper::step),
    /// [`seed`](Stepper::seed), [`variant`](Stepper::variant) and
    /// [`floor`](Stepper::floor) read.
    pub fn resume(budget: f64, seed: u64, step: u64, variant: Option<VariantId>, floor: Option<f64>) -> Self {
        Stepper {
            seed,
            step,
            budget,
            variant,
            floor,
        }
    }

    /// The same step, following `variant` instead of letting the step pick
    /// one (a stateless act that continues an episode of a model with
    /// floors).
    pub fn following(self, variant: Option<VariantId>) -> Self {
        Stepper { variant, ..self }
    }

    /// The budget the next step is decided with.
    pub fn budget(&self) -> f64 {
        self.budget
    }

    /// The next step (the number of steps played).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The episode's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The price floor its first step picked (models with floors), once played.
    pub fn floor(&self) -> Option<f64> {
        self.floor
    }

    /// The variant later steps follow (models with floors, once picked).
    pub fn variant(&self) -> Option<VariantId> {
        self.variant
    }

    /// The generator of this step's draw.
    pub fn rng(&self) -> Rng {
        Rng::stream(self.seed, self.step)
    }

    /// This step's decision at `state`; the stepper is unchanged (a retry
    /// of the step decides the same).
    pub fn decide(&self, policy: &BudgetedPolicy, state: &[f64], mode: Mode) -> Result<Decision, PolicyError> {
        policy.decide(state, self.budget, self.variant(), mode, &mut self.rng())
    }

    /// This step's decision with exploration (`bftq serve --explore`): the
    /// policy's probabilities mixed with the uniform distribution over the
    /// actions, `explore` of it, and the action drawn from the mixture by
    /// this step's draw; each action passes on the budget the policy gives
    /// it, and the estimates are the policy's. A logging policy that
    /// explores lets off-policy evaluation see actions the policy would not
    /// play; exploring spends beyond the budget. `explore = 0` is
    /// [`Stepper::decide`].
    pub fn decide_exploring(
        &self,
        policy: &BudgetedPolicy,
        state: &[f64],
        mode: Mode,
        explore: f64,
    ) -> Result<Decision, PolicyError> {
        let mut d = self.decide(policy, state, mode)?;
        if explore > 0.0 {
            let uniform = explore / d.probabilities.len() as f64;
            d.probabilities
                .iter_mut()
                .for_each(|p| *p = (1.0 - explore) * *p + uniform);
            let a = self.rng().categorical(&d.probabilities);
            d.action = a;
            d.action_name.clone_from(&policy.action_names()[a]);
            d.next_budget = d.next_budgets[a];
        }
        Ok(d)
    }

    /// Moves on after `decision` was played: its budget for the sampled
    /// action, the next step, and the variant the first step picked.
    pub fn advance(&mut self, decision: &Decision) {
        self.budget = decision.next_budget;
        self.step += 1;
        if let Some(floor) = decision.floor {
            self.variant.get_or_insert(floor.variant);
            self.floor = Some(floor.price);
        }
    }
}
