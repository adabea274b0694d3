//! Deciding: from a state and a budget to a [`Decision`].

use serde::{Deserialize, Serialize};

use super::budgeted::Kind;
use super::{
    BudgetModel, BudgetedPolicy, Decision, Floor, PolicyError, PolicyTargets, QFunctions, QScratch, Variant, VariantId,
    greedy, hull_points, zero_budget_actions,
};
use crate::hull::{Feasibility, Hull, Mixture};
use crate::rng::Rng;

/// How a BFTQ policy decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The fitted π and b: no optimisation at run time.
    #[default]
    Fitted,
    /// Exact SOLVE on the fitted Q-functions at each call.
    Hull,
}

kebab_enum_str!(Mode, Fitted => "fitted", Hull => "hull");

/// A probability below this is treated as "not played" when recovering a
/// budget from the π/b model's probability-weighted budget.
const TINY: f64 = 1e-9;

impl BudgetedPolicy {
    /// Decides at `state` with `budget`, drawing the action from `rng`: an
    /// episode's first step ([`BudgetedPolicy::decide`] with no variant).
    pub fn act(&self, state: &[f64], budget: f64, mode: Mode, rng: &mut Rng) -> Result<Decision, PolicyError> {
        self.decide(state, budget, None, mode, rng)
    }

    /// Decides at `state` with `budget` following `variant`, or, with
    /// `None`, as an episode's first step: a model with price floors then
    /// solves each variant's hull exactly (unfloored: the floor holds past
    /// the first step) and plays the variant whose mixture earns most within
    /// the budget (the cheapest when none is within it), which the
    /// decision's `floor` names for the rest of the episode; a model without
    /// floors decides with its plain policy.
    ///
    /// `variant` must be one of the model's ([`BudgetedPolicy::floors`];
    /// map a floor's price with [`BudgetedPolicy::floor_index`]), else
    /// [`PolicyError::UnknownFloor`]. An episode is best played with a
    /// [`super::Stepper`], which keeps the budget, the step's draw and the
    /// variant.
    pub fn decide(
        &self,
        state: &[f64],
        budget: f64,
        variant: Option<VariantId>,
        mode: Mode,
        rng: &mut Rng,
    ) -> Result<Decision, PolicyError> {
        self.check(state, budget)?;
        let count = self.floors().len();
        if let Some(v) = variant.filter(|v| v.index() >= count) {
            return Err(PolicyError::UnknownFloor {
                index: v.index(),
                count,
            });
        }
        let variants = match &self.kind {
            Kind::Ftq { lambda, q } => return Ok(self.greedy_decision(q, *lambda, state, budget)),
            Kind::Lagrange { prices } => return Ok(self.lagrange_decide(prices, state, budget, variant, rng)),
            Kind::Bftq { variants } => variants,
        };
        let clamped = budget > self.budget_max();
        let beta = budget.min(self.budget_max());
        let (mut d, chosen) = match variant {
            // Nothing to spend: no variant can do better than spend nothing.
            _ if beta <= 0.0 => {
                let chosen = variant.unwrap_or(VariantId::PLAIN);
                (self.zero_budget(chosen.index(), state, mode, rng), chosen)
            }
            None if variants.len() > 1 => self.first_step(variants, state, beta, rng),
            _ => {
                let chosen = variant.unwrap_or(VariantId::PLAIN);
                (self.follow(&variants[chosen.index()], state, beta, mode, rng), chosen)
            }
        };
        if variants.len() > 1 {
            d.floor = Some(Floor {
                variant: chosen,
                price: variants[chosen.index()].floor,
            });
        }
        d.budget_clamped = clamped;
        Ok(d)
    }

    /// One variant's decision at `beta` (at most the top of the grid).
    fn follow(&self, v: &Variant, state: &[f64], beta: f64, mode: Mode, rng: &mut Rng) -> Decision {
        // The fitted mode first reads π and b, and the Q-functions only of
        // the actions it plays, at the grid budgets around their next
        // budgets: when one of those points costs at most β by Q_c, SOLVE
        // would find the budget feasible, and no other prediction is needed.
        let mut fitted = (mode == Mode::Fitted).then(|| self.fitted_mixture(&v.q, &v.pi_b, state, beta));
        if let Some(m) = fitted.take_if(|m| m.cheapest <= beta) {
            return self.fitted_decision(m, beta, rng);
        }
        let q_block = self.predict(&v.q, state);
        // SOLVE finds no feasible mixture exactly when every point of the
        // hull, whose cheapest point is the cheapest of all, costs more than
        // β: the fitted mode needs no hull to know it.
        let infeasible = !q_block
            .chunks_exact(2)
            .any(|p| p[0].is_finite() && p[1].is_finite() && p[1] <= beta);
        let mut d = match (fitted, infeasible) {
            (Some(m), false) => self.fitted_decision(m, beta, rng),
            _ => {
                let mut hull = self.hull(&q_block);
                hull.price_floor(v.floor);
                let mixture = hull.solve(beta);
                debug_assert_eq!(infeasible, mixture.feasibility == Feasibility::Infeasible);
                self.hull_decision(&mixture, beta, mode, rng)
            }
        };
        d.infeasible = infeasible;
        d
    }

    /// A zero budget ([`super::zero_budget`]): only the free actions are
    /// played (else those whose Q_c with a zero budget is 0 here), and every
    /// next budget is 0, whatever π and b say (their regression smooths the
    /// probabilities across states and budgets, and the hull's points at
    /// other budgets may cost nothing by their estimate and pass a budget on
    /// that the next step spends). The fitted mode plays π's probabilities
    /// among those actions, the hull mode the one with the most Q_r. When
    /// none may be played, the cheapest is, infeasible.
    fn zero_budget(&self, index: usize, state: &[f64], mode: Mode, rng: &mut Rng) -> Decision {
        let v = &self.variants()[index];
        let n = self.n_actions();
        let mut pair = [0.0; 4];
        let q: Vec<(f64, f64)> = (0..n)
            .map(|a| {
                // The grid starts at 0: its first point is the zero budget.
                v.q.predict_pair(a, state, &self.grid, 0, &mut pair);
                (pair[0], pair[1])
            })
            .collect();
        let zeros = vec![0.0; n];
        let mut p = vec![0.0; n];
        let (safe, best) = zero_budget_actions(&q, self.free.get(index).map_or(&[][..], |f| &f[..]));
        let Some(safe) = safe else {
            p[best] = 1.0;
            let _ = rng.categorical(&p);
            let mut d = self.decision(best, p, zeros, 0.0, mode.as_str(), q[best]);
            d.infeasible = true;
            return d;
        };
        if mode == Mode::Fitted {
            let width = PolicyTargets::width(n);
            let mut out = vec![0.0; 2 * width];
            v.pi_b.predict_pair(state, &self.grid, 0, &mut out);
            let total: f64 = safe.iter().map(|&a| out[a].max(0.0)).sum();
            if total > TINY {
                safe.iter().for_each(|&a| p[a] = out[a].max(0.0) / total);
            } else {
                p[best] = 1.0;
            }
        } else {
            p[best] = 1.0;
        }
        let action = rng.categorical(&p);
        let reward = (0..n).map(|a| p[a] * q[a].0).sum();
        let cost = (0..n).map(|a| p[a] * q[a].1).sum();
        self.decision(action, p, zeros, 0.0, mode.as_str(), (reward, cost))
    }

    /// An episode's first step with price floors: every variant's whole
    /// hull solved at `beta`, the best within it played.
    fn first_step(&self, variants: &[Variant], state: &[f64], beta: f64, rng: &mut Rng) -> (Decision, VariantId) {
        let solved: Vec<Mixture> = variants
            .iter()
            .map(|v| self.hull(&self.predict(&v.q, state)).solve(beta))
            .collect();
        let feasible = |m: &Mixture| m.feasibility != Feasibility::Infeasible;
        // A feasible mixture beats an infeasible one; then the most reward,
        // or (none feasible) the least cost. Ties go to the lower floor.
        let rank = |m: &Mixture| if feasible(m) { (1, m.q_r()) } else { (0, -m.q_c()) };
        let i = (1..solved.len()).fold(0, |best, i| {
            if rank(&solved[i]) > rank(&solved[best]) {
                i
            } else {
                best
            }
        });
        let mut d = self.hull_decision(&solved[i], beta, Mode::Hull, rng);
        d.infeasible = !feasible(&solved[i]);
        (d, VariantId::new(i))
    }

    /// Every action at every grid budget, by `q`, at one state.
    pub(super) fn predict(&self, q: &QFunctions, state: &[f64]) -> Vec<f64> {
        let mut q_block = Vec::new();
        q.predict(
            state,
            self.state_dim,
            &self.grid,
            &mut q_block,
            &mut QScratch::default(),
        );
        q_block
    }

    /// The hull of one state's prediction block.
    fn hull(&self, q_block: &[f64]) -> Hull {
        let mut points = Vec::new();
        hull_points(q_block, &self.grid, &mut points);
        Hull::build(&mut points)
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn decision(
        &self,
        action: usize,
        probabilities: Vec<f64>,
        next_budgets: Vec<f64>,
        budget: f64,
        mode: &'static str,
        (expected_reward, expected_cost): (f64, f64),
    ) -> Decision {
        Decision {
            action,
            action_name: self.action_names[action].clone(),
            next_budget: next_budgets[action],
            probabilities,
            next_budgets,
            expected_reward,
            expected_cost,
            infeasible: false,
            budget_clamped: false,
            budget_used: budget,
            mode,
            floor: None,
        }
    }

    fn greedy_decision(&self, q: &QFunctions, lambda: f64, state: &[f64], budget: f64) -> Decision {
        let q_block = self.predict(q, state);
        let a = greedy(&q_block, lambda);
        let mut p = vec![0.0; self.n_actions()];
        p[a] = 1.0;
        let estimates = (q_block[2 * a], q_block[2 * a + 1]);
        self.decision(a, p, vec![budget; self.n_actions()], budget, "greedy", estimates)
    }

    /// Exact SOLVE: sample an end of the mixture, pass that end's budget.
    fn hull_decision(&self, m: &Mixture, beta: f64, mode: Mode, rng: &mut Rng) -> Decision {
        let n = self.n_actions();
        let (mut p, mut mass) = (vec![0.0; n], vec![0.0; n]);
        for (end, prob) in m.ends() {
            p[end.action] += prob;
            mass[end.action] += prob * end.budget;
        }
        let ends = m.ends();
        let end = ends[rng.categorical(&[ends[0].1, ends[1].1])].0;
        let mut next: Vec<f64> = p
            .iter()
            .zip(&mass)
            .map(|(&p, &m)| budget_from_mass(p, m, beta))
            .collect();
        next[end.action] = end.budget;
        self.decision(end.action, p, next, beta, mode.as_str(), (m.q_r(), m.q_c()))
    }

    /// π and b read at the two grid budgets around `beta`, mixed linearly:
    /// a mixture of the two grid solutions, whose expected cost is the same
    /// mix of theirs; valued with the Q-functions of the actions it plays.
    fn fitted_mixture(&self, q: &QFunctions, pi_b: &BudgetModel, state: &[f64], beta: f64) -> FittedMixture {
        let n = self.n_actions();
        let width = PolicyTargets::width(n);
        let (j, w) = self.bracket(beta);
        // On the stack for up to 8 actions: π and b are read without an
        // allocation.
        let mut stack = [0.0; 32];
        let mut heap = Vec::new();
        let out = if 2 * width <= stack.len() {
            &mut stack[..2 * width]
        } else {
            heap.resize(2 * width, 0.0);
            &mut heap[..]
        };
        pi_b.predict_pair(state, &self.grid, j, out);
        let (lo, hi) = out.split_at(width);
        let mix = |i: usize| ((1.0 - w) * lo[i] + w * hi[i]).max(0.0);
        let mut p: Vec<f64> = (0..n).map(mix).collect();
        let total: f64 = p.iter().sum();
        if total > TINY {
            p.iter_mut().for_each(|x| *x /= total);
        } else {
            p.iter_mut().for_each(|x| *x = 1.0 / n as f64);
        }
        let next: Vec<f64> = (0..n)
            .map(|a| budget_from_mass(p[a], mix(n + a), beta))
            .map(|b| b.clamp(0.0, self.budget_max()))
            .collect();
        let (mut reward, mut cost, mut cheapest) = (0.0, 0.0, f64::INFINITY);
        let mut pair = [0.0; 4];
        for a in (0..n).filter(|&a| p[a] != 0.0) {
            // (Q_r, Q_c) of `a` at its next budget, linear between the two
            // grid budgets around it.
            let (j, w) = self.bracket(next[a]);
            q.predict_pair(a, state, &self.grid, j, &mut pair);
            reward += p[a] * ((1.0 - w) * pair[0] + w * pair[2]);
            cost += p[a] * ((1.0 - w) * pair[1] + w * pair[3]);
            cheapest = cheapest.min(pair[1]).min(pair[3]);
        }
        FittedMixture {
            p,
            next,
            reward,
            cost,
            cheapest,
        }
    }

    /// Draws the action of a fitted mixture.
    fn fitted_decision(&self, m: FittedMixture, beta: f64, rng: &mut Rng) -> Decision {
        let action = rng.categorical(&m.p);
        self.decision(action, m.p, m.next, beta, "fitted", (m.reward, m.cost))
    }

    /// The grid interval holding `beta`: index `j` and weight `w` of `j + 1`.
    fn bracket(&self, beta: f64) -> (usize, f64) {
        let k = self.grid.len();
        let j = self.grid.partition_point(|g| *g <= beta).clamp(1, k - 1) - 1;
        let w = ((beta - self.grid[j]) / (self.grid[j + 1] - self.grid[j])).clamp(0.0, 1.0);
        (j, w)
    }
}

/// The fitted π and b at one state and budget, with the Q-functions' value
/// of the mixture.
struct FittedMixture {
    p: Vec<f64>,
    next: Vec<f64>,
    reward: f64,
    cost: f64,
    /// The lowest Q_c of the grid points the Q-functions were read at.
    cheapest: f64,
}

/// The budget an action passes on, from its probability and its
/// probability-weighted budget: `current` when it is not played.
fn budget_from_mass(p: f64, mass: f64, current: f64) -> f64 {
    if p > TINY { mass / p } else { current }
}
