//! Episodes and per-budget statistics.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::policy::{BudgetedPolicy, Mode, PolicyError, Stepper};
use crate::rng::Rng;

/// The stream of an episode's seed its simulator draws from. The policy's
/// draws take streams 0, 1, 2, ... (step `k` draws from stream `k`, as
/// [`Stepper`] does, and as the server's episodes do), so the same seed
/// plays the same episode here and over HTTP.
pub const WORLD_STREAM: u64 = u64::MAX;

/// The seed of episode `e` at budget index `j` of an evaluation with `seed`.
pub fn episode_seed(seed: u64, j: usize, e: u64) -> u64 {
    Rng::stream(seed, ((j as u64) << 32) | e).next_u64()
}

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
    /// The policy's own estimates at the first step, `[expected_reward,
    /// expected_cost]` of its decision (none where no model decided).
    pub estimate: Option<[f64; 2]>,
    /// Every step, when asked for.
    pub steps: Vec<StepRecord>,
}

impl Episode {
    /// An episode before its first step.
    pub fn empty() -> Self {
        Episode {
            reward: 0.0,
            cost: 0.0,
            length: 0,
            last_state: Vec::new(),
            steps: Vec::new(),
            estimate: None,
        }
    }
}

/// Plays one episode from the start state with `budget` and `seed`: the
/// policy's step `k` draws from stream `k` of the seed (a [`Stepper`]), the
/// simulator from stream [`WORLD_STREAM`].
pub fn rollout(
    policy: &BudgetedPolicy,
    env: &dyn Env,
    budget: f64,
    mode: Mode,
    seed: u64,
    record: bool,
) -> Result<Episode, PolicyError> {
    let mut state = env.start();
    let mut stepper = Stepper::new(budget, seed);
    let mut world = Rng::stream(seed, WORLD_STREAM);
    let mut ep = Episode::empty();
    for _ in 0..env.horizon() {
        let d = stepper.decide(policy, &state, mode)?;
        if ep.length == 0 {
            ep.estimate = Some([d.expected_reward, d.expected_cost]);
        }
        let step = env.step(&state, d.action, &mut world);
        ep.reward += step.reward;
        ep.cost += step.cost;
        ep.length += 1;
        if record {
            ep.steps.push(StepRecord {
                state: state.clone(),
                action: d.action,
                budget: stepper.budget(),
                reward: step.reward,
                cost: step.cost,
            });
        }
        // The first step picks the price-floor variant (models with
        // floors); the stepper keeps it.
        stepper.advance(&d);
        state = step.next_state;
        if step.done {
            break;
        }
    }
    ep.last_state = state;
    Ok(ep)
}

/// Statistics of the episodes played at one budget (docs/formats.md §3, `eval --json`).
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
    /// The mean over the episodes of the policy's own first-step estimate
    /// of the reward (discounted by its γ) and of the cost (by its γ_c):
    /// what it expected to earn and spend, beside what it did. Left out
    /// where no model's estimates were recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_reward_mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_cost_mean: Option<f64>,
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
        let estimates: Option<Vec<[f64; 2]>> = episodes.iter().map(|e| e.estimate).collect();
        let estimate = |k: usize| estimates.as_ref().map(|v| v.iter().map(|e| e[k]).sum::<f64>() / n);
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
            expected_reward_mean: estimate(0),
            expected_cost_mean: estimate(1),
        }
    }
}

/// Plays `episodes` episodes at each budget, in parallel. Episode `e` of
/// budget `j` has the seed [`episode_seed`]`(seed, j, e)`, so results depend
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
                .map(|e| rollout(policy, env, budget, mode, episode_seed(seed, j, e), false))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(BudgetResult::of(budget, &eps))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Step;
    use crate::fitted_q::tests::{exact_params, gamble_batch, one_hot, policy_of};
    use crate::params::{BudgetMode, TrainParams};

    /// The gamble of `gamble_batch` as a simulator: from s0, `a1` reaches
    /// s1 or s2 with probability 1/2; there `a1` earns 1 (s1) or 0.1 (s2)
    /// for cost 0.1 and ends; `a0` ends for nothing.
    struct Gamble;

    impl Env for Gamble {
        fn state_dim(&self) -> usize {
            3
        }
        fn n_actions(&self) -> usize {
            2
        }
        fn action_names(&self) -> Vec<String> {
            vec!["stop".into(), "go".into()]
        }
        fn start(&self) -> Vec<f64> {
            one_hot(0, 3)
        }
        fn step(&self, state: &[f64], action: usize, rng: &mut Rng) -> Step {
            let at = state.iter().position(|&x| x == 1.0).unwrap_or(0);
            let end = |reward, cost| Step {
                next_state: one_hot(0, 3),
                reward,
                cost,
                done: true,
            };
            match (at, action) {
                (_, 0) => end(0.0, 0.0),
                (0, _) => Step {
                    next_state: one_hot(if rng.uniform() < 0.5 { 1 } else { 2 }, 3),
                    reward: 0.0,
                    cost: 0.0,
                    done: false,
                },
                (1, _) => end(1.0, 0.1),
                _ => end(0.1, 0.1),
            }
        }
        fn horizon(&self) -> usize {
            3
        }
        fn sample_state(&self, rng: &mut Rng) -> Vec<f64> {
            one_hot(rng.below(3), 3)
        }
    }

    #[test]
    fn results_without_a_model_have_no_estimates() {
        let mut ep = Episode::empty();
        ep.length = 1;
        let r = BudgetResult::of(0.1, &[ep.clone()]);
        assert_eq!((r.expected_reward_mean, r.expected_cost_mean), (None, None));
        let json = serde_json::to_value(&r).expect("serializes");
        assert!(json.get("expected_cost_mean").is_none(), "{json}");
        // One episode without an estimate leaves the mean out.
        let mut with = ep.clone();
        with.estimate = Some([0.5, 0.25]);
        let r = BudgetResult::of(0.1, &[with.clone(), with.clone()]);
        assert_eq!((r.expected_reward_mean, r.expected_cost_mean), (Some(0.5), Some(0.25)));
        assert_eq!(BudgetResult::of(0.1, &[with, ep]).expected_cost_mean, None);
    }

    #[test]
    fn episodes_keep_the_floor_their_first_step_picked() {
        // At β = 0.05 the plain policy earns 0.275 (it spends in both
        // outcomes); floor 2 keeps the budget for s1 and earns 0.5 for the
        // same cost 0.05, but only if every step after the first follows it.
        let params = |floors| TrainParams {
            floors,
            ..exact_params(0.2, BudgetMode::Axis)
        };
        for (floors, want) in [(vec![], 0.275), (vec![2.0], 0.5)] {
            let policy = policy_of(&gamble_batch(), params(floors));
            for mode in [Mode::Fitted, Mode::Hull] {
                let r = &evaluate(&policy, &Gamble, &[0.05], 8000, mode, 3).expect("plays")[0];
                // 8,000 episodes: within two 95% half-widths (4 standard errors).
                assert!((r.reward_mean - want).abs() < 2.0 * r.reward_ci95, "{mode:?} {r:?}");
                assert!((r.cost_mean - 0.05).abs() < 2.0 * r.cost_ci95, "{mode:?} {r:?}");
                // The first step's own estimates are exact here (up to the leaves' f32 rounding): every
                // episode expected what the mixture earns and spends.
                let (er, ec) = (
                    r.expected_reward_mean.expect("a model decided"),
                    r.expected_cost_mean.expect("estimated"),
                );
                assert!((er - want).abs() < 1e-6 && (ec - 0.05).abs() < 1e-6, "{mode:?} {r:?}");
            }
        }
    }
}
