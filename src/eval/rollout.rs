//! Episodes and per-budget statistics.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::policy::{BudgetedPolicy, Mode, PolicyError};
use crate::rng::Rng;

/// One step of an episode, for trajectory plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub state: Vec<f64>,
    pub action: usize,
    pub budget: f64,
    pub reward: f64,
    pub cost: f64,
}

/// One episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub reward: f64,
    pub cost: f64,
    pub length: usize,
    /// The state the episode ended in.
    pub last_state: Vec<f64>,
    /// Every step, when asked for.
    pub steps: Vec<StepRecord>,
}

/// Plays one episode from the start state with `budget`, drawing from `rng`.
pub fn rollout(
    policy: &BudgetedPolicy,
    env: &dyn Env,
    budget: f64,
    mode: Mode,
    rng: &mut Rng,
    record: bool,
) -> Result<Episode, PolicyError> {
    let mut state = env.start();
    let mut budget = budget;
    let mut ep = Episode {
        reward: 0.0,
        cost: 0.0,
        length: 0,
        last_state: Vec::new(),
        steps: Vec::new(),
    };
    // The first step picks the price-floor variant (models with floors);
    // the episode keeps it.
    let mut floor = None;
    for _ in 0..env.horizon() {
        let d = policy.decide(&state, budget, floor, mode, rng)?;
        floor = Some(d.variant);
        let step = env.step(&state, d.action, rng);
        ep.reward += step.reward;
        ep.cost += step.cost;
        ep.length += 1;
        if record {
            ep.steps.push(StepRecord {
                state: state.clone(),
                action: d.action,
                budget,
                reward: step.reward,
                cost: step.cost,
            });
        }
        budget = d.next_budget;
        state = step.next_state;
        if step.done {
            break;
        }
    }
    ep.last_state = state;
    Ok(ep)
}

/// Statistics of the episodes played at one budget (CONTRACTS §3, `eval --json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BudgetResult {
    pub budget: f64,
    pub reward_mean: f64,
    pub cost_mean: f64,
    pub reward_std: f64,
    pub cost_std: f64,
    pub episodes: usize,
    /// Half-width of the 95% confidence interval of the mean reward.
    pub reward_ci95: f64,
    /// Half-width of the 95% confidence interval of the mean cost.
    pub cost_ci95: f64,
    pub length_mean: f64,
    /// Fraction of episodes whose cost exceeded the budget.
    pub over_budget_fraction: f64,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

impl BudgetResult {
    /// Statistics of `episodes` played with `budget` (at least one episode).
    pub fn of(budget: f64, episodes: &[Episode]) -> Self {
        let rewards: Vec<f64> = episodes.iter().map(|e| e.reward).collect();
        let costs: Vec<f64> = episodes.iter().map(|e| e.cost).collect();
        let (reward_mean, reward_std) = mean_std(&rewards);
        let (cost_mean, cost_std) = mean_std(&costs);
        let n = episodes.len() as f64;
        BudgetResult {
            budget,
            reward_mean,
            cost_mean,
            reward_std,
            cost_std,
            episodes: episodes.len(),
            reward_ci95: 1.96 * reward_std / n.sqrt(),
            cost_ci95: 1.96 * cost_std / n.sqrt(),
            length_mean: episodes.iter().map(|e| e.length as f64).sum::<f64>() / n,
            over_budget_fraction: costs.iter().filter(|c| **c > budget + 1e-12).count() as f64 / n,
        }
    }
}

/// Plays `episodes` episodes at each budget, in parallel. Episode `e` of
/// budget `j` draws from `Rng::stream(seed, j << 32 | e)`, so results depend
/// on the seed only, not on the thread count.
pub fn evaluate(
    policy: &BudgetedPolicy,
    env: &dyn Env,
    budgets: &[f64],
    episodes: usize,
    mode: Mode,
    seed: u64,
) -> Result<Vec<BudgetResult>, PolicyError> {
    budgets
        .iter()
        .enumerate()
        .map(|(j, &budget)| {
            let eps = (0..episodes as u64)
                .into_par_iter()
                .map(|e| {
                    let mut rng = Rng::stream(seed, ((j as u64) << 32) | e);
                    rollout(policy, env, budget, mode, &mut rng, false)
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(BudgetResult::of(budget, &eps))
        })
        .collect()
}
