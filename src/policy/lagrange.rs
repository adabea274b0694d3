//! A Lagrangian mixture: one FTQ(λ) policy per price, mixed at an
//! episode's first step.
//!
//! With one expected-cost constraint, an optimal policy mixes at most two
//! deterministic ones that are greedy for `r - λ c` at the same price λ
//! (Beutler and Ross, 1985). A Lagrangian model holds one greedy policy per
//! price of its grid, each with its own Q_r and Q_c (the reward and the
//! cost of *that* policy). The first step of an episode reads every price's
//! (Q_c, Q_r) at its state, builds their upper concave hull and solves it
//! at the budget (SOLVE of the paper, over policies instead of actions):
//! the two prices whose segment holds β, drawn with the weights that make
//! the estimated cost β. The episode then follows the price drawn, greedy,
//! to its end; the budget passes on unchanged (the promise is the
//! episode's expected cost, kept by the first step's mixture).
//!
//! With a start table ([`super::start`]), the first step reads each
//! price's estimates at its greedy action off the batch rows nearest to the
//! state instead of the trees' leaves.
//!
//! A zero budget plays only free actions at every step
//! ([`super::zero_budget`]): the actions that cost nothing in every row of
//! the batch, recorded in the model. So does a first step whose every price
//! is estimated above the budget, when the model has a free action: it
//! passes a zero budget on.

use serde::{Deserialize, Serialize};

use super::{BudgetedPolicy, Decision, Floor, QFunctions, VariantId, greedy, zero_budget_actions};
use crate::hull::{Feasibility, Hull, Point};
use crate::rng::Rng;

/// One price of a Lagrangian model: its greedy policy's Q-functions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Price {
    pub lambda: f64,
    pub q: QFunctions,
}

impl BudgetedPolicy {
    /// Decides for a Lagrangian model at `state` with `budget`: following
    /// price `variant`, or with `None` (an episode's first step) drawing the
    /// price from the mixture on the prices' hull.
    pub(super) fn lagrange_decide(
        &self,
        prices: &[Price],
        state: &[f64],
        budget: f64,
        variant: Option<VariantId>,
        rng: &mut Rng,
    ) -> Decision {
        let n = self.n_actions();
        // Every price's greedy action here and that policy's estimates.
        let greedy_of = |k: usize| {
            let block = self.predict(&prices[k].q, state);
            let a = greedy(&block, prices[k].lambda);
            (a, block[2 * a], block[2 * a + 1], block)
        };
        let floor = |k: usize| Floor {
            variant: VariantId::new(k),
            price: prices[k].lambda,
        };
        let unchanged = vec![budget; n];
        // Spending nothing: the free actions only, and a zero budget passed
        // on, so that every later step spends nothing too. The dearest
        // price ranks the free actions by its Q_r (its policy is the one
        // that spends least; the episode's own continuation plays free
        // actions only, which no price's Q_r values exactly).
        let nothing = |k: usize| {
            let block = greedy_of(k).3;
            let q: Vec<(f64, f64)> = block.chunks_exact(2).map(|p| (p[0], p[1])).collect();
            let (safe, best) = zero_budget_actions(&q, self.free_actions());
            let mut p = vec![0.0; n];
            p[best] = 1.0;
            let mut d = self.decision(best, p, vec![0.0; n], budget, "lagrange", q[best]);
            d.infeasible = safe.is_none();
            d.floor = Some(floor(k));
            d
        };
        if budget <= 0.0 {
            return nothing(variant.map_or(prices.len() - 1, VariantId::index));
        }
        if let Some(v) = variant {
            let (a, q_r, q_c, _) = greedy_of(v.index());
            let mut p = vec![0.0; n];
            p[a] = 1.0;
            // The budget is the episode's, kept by its first step's mixture
            // in expectation: one end may cost more than it from here.
            let mut d = self.decision(a, p, unchanged, budget, "lagrange", (q_r, q_c));
            d.floor = Some(floor(v.index()));
            return d;
        }
        // Each price's greedy action by its Q-functions' means, its
        // estimates from the start table's nearest rows where the model has
        // one, else from the leaves' trends where they have them: a leaf's
        // mean is the value at the centre of its rows, and an episode often
        // starts at the edge of the states (docs/quality.md).
        let means: Vec<(usize, f64, f64)> = (0..prices.len())
            .map(|k| {
                let (a, q_r, q_c, _) = greedy_of(k);
                (a, q_r, q_c)
            })
            .collect();
        let near = match &self.start {
            Some(table) => table.estimates(state, &means.iter().map(|g| g.0).collect::<Vec<_>>()),
            None => vec![None; prices.len()],
        };
        let greedy: Vec<(usize, f64, f64)> = means
            .iter()
            .zip(near)
            .enumerate()
            .map(|(k, (&(a, q_r, q_c), near))| match near {
                Some((q_r, q_c)) => (a, q_r, q_c),
                None if prices[k].q.has_trends() => {
                    let mut block = Vec::new();
                    prices[k].q.predict_trends(state, &self.grid, &mut block);
                    (a, block[2 * a], block[2 * a + 1])
                }
                None => (a, q_r, q_c),
            })
            .collect();
        let mut points: Vec<Point> = greedy
            .iter()
            .enumerate()
            .map(|(k, &(_, q_r, q_c))| Point {
                q_c,
                q_r,
                action: k,
                budget,
            })
            .collect();
        let mixture = Hull::build(&mut points).solve(budget);
        // Every price is estimated above the budget: where an action never
        // cost anything, the episode spends nothing instead of playing the
        // cheapest price over its budget.
        if mixture.feasibility == Feasibility::Infeasible && self.free_actions().iter().any(|&f| f) {
            return nothing(prices.len() - 1);
        }
        let ends = mixture.ends();
        let mut p = vec![0.0; n];
        for (end, w) in ends {
            p[greedy[end.action].0] += w;
        }
        let k = ends[rng.categorical(&[ends[0].1, ends[1].1])].0.action;
        let estimates = (mixture.q_r(), mixture.q_c());
        let mut d = self.decision(greedy[k].0, p, unchanged, budget, "lagrange", estimates);
        d.infeasible = mixture.feasibility == Feasibility::Infeasible;
        d.floor = Some(floor(k));
        d
    }

    /// The prices of a Lagrangian model (none for the others).
    pub fn prices(&self) -> &[Price] {
        match &self.kind {
            super::Kind::Lagrange { prices } => prices,
            _ => &[],
        }
    }
}

/// Per action, whether it cost nothing in every row of a batch of
/// `(action, cost)` rows: what a zero budget may play.
pub fn free_in_batch(n_actions: usize, rows: impl Iterator<Item = (usize, f64)>) -> Vec<bool> {
    let mut free = vec![true; n_actions];
    for (a, c) in rows {
        if c != 0.0
            && let Some(f) = free.get_mut(a)
        {
            *f = false;
        }
    }
    free
}
