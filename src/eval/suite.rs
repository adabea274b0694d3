//! The quality suite: every method on random 5x5 worlds the project never
//! saw, against each world's LP optimum (docs/quality.md).
//!
//! Per world (seeded from the suite's seed and its index, holes redrawn
//! until a hole-free path of right and down moves joins the start to the
//! goal, so that the start is never walled in) and per batch size: one
//! batch, the LP optimum at every budget, and every method evaluated at
//! every budget from the world's start:
//! - `bftq-fitted` and `bftq-hull`: one BFTQ model, both execution modes;
//! - `bftq-floors`: BFTQ with price floors (`--floors`);
//! - `lagrange`: a Lagrangian model (`bftq train --algo lagrange`, its
//!   FTQ(λ) policies over the grid `lambdas`, cross-fitted unless the
//!   suite is told `--cross-fit false`), served as `bftq serve` serves it:
//!   each episode's first step draws the price from the mixture on the
//!   hull of the prices' estimates at the start;
//! - `ftq`: the same FTQ(λ) policies alone, the λ picked per budget by
//!   their own estimates at the start (the most estimated reward among
//!   those whose estimated cost is within β, else the least estimated
//!   cost): what a user without a simulator can do with FTQ.
//!
//! Per method, batch size and budget: the mean reward and cost over worlds,
//! the mean and worst overspend (cost − β), and the mean gap to the optimum
//! at β and at the cost spent (the optimum's simulated frontier read at that
//! cost).

use serde::{Deserialize, Serialize};

use super::{BudgetResult, evaluate};
use crate::env::{Env, World, generate};
use crate::model::Model;
use crate::optimum::{OptimumParams, OptimumReport, optimum};
use crate::params::{Algorithm, StartNeighbours, TrainParams};
use crate::policy::{BudgetedPolicy, Mode};
use crate::rng::Rng;

/// What the suite runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteConfig {
    pub worlds: usize,
    /// Batch sizes, each a batch per world.
    pub transitions: Vec<usize>,
    /// Test episodes per method and budget.
    pub episodes: usize,
    pub budgets: Vec<f64>,
    /// The prices λ of the Lagrangian model (`lagrange`, and `ftq`'s).
    pub lambdas: Vec<f64>,
    /// The price floors of `bftq-floors`.
    pub floors: Vec<f64>,
    /// Training settings of every method (algorithm, λ and floors set per method).
    pub train: TrainParams,
    /// Cross-fitted targets for `lagrange` and `ftq` (`bftq train --algo
    /// lagrange`'s default); `train.cross_fit` is the BFTQ methods'.
    #[serde(default = "yes")]
    pub lagrange_cross_fit: bool,
    /// Leaf trends for `lagrange` and `ftq` (`bftq train --leaf-trends`);
    /// the BFTQ methods never have them.
    #[serde(default)]
    pub lagrange_leaf_trends: bool,
    /// First-step neighbours for `lagrange` (`bftq train
    /// --start-neighbours`; `ftq` picks its prices by their trees): `auto`,
    /// as `bftq train --algo lagrange`; 0 (left out when written, and what
    /// a record without the key ran): the trees.
    #[serde(default, skip_serializing_if = "StartNeighbours::is_off")]
    pub lagrange_start_neighbours: StartNeighbours,
    /// The LP optimum's settings (its seed is the suite's).
    pub optimum_spacing: f64,
    pub optimum_episodes: usize,
    pub seed: u64,
    /// The methods run, of [`SUITE_METHODS`], in table order (empty: all).
    #[serde(default)]
    pub methods: Vec<String>,
}

impl Default for SuiteConfig {
    /// The committed run's settings (docs/quality.md).
    fn default() -> Self {
        SuiteConfig {
            worlds: 10,
            transitions: vec![15_000, 100_000],
            episodes: 2000,
            budgets: vec![0.0, 0.05, 0.1, 0.2, 0.3],
            lambdas: crate::params::DEFAULT_LAMBDAS.to_vec(),
            floors: vec![1.0, 2.0, 4.0],
            train: TrainParams::default(),
            lagrange_cross_fit: true,
            lagrange_leaf_trends: false,
            lagrange_start_neighbours: StartNeighbours::Auto,
            optimum_spacing: 0.25,
            optimum_episodes: 2000,
            seed: 0,
            methods: Vec::new(),
        }
    }
}

fn yes() -> bool {
    true
}

/// The methods, in table order.
pub const SUITE_METHODS: [&str; 5] = ["bftq-fitted", "bftq-hull", "bftq-floors", "ftq", "lagrange"];

/// One method at one batch size and budget, over the worlds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteRow {
    pub method: String,
    pub transitions: usize,
    pub budget: f64,
    pub reward_mean: f64,
    pub cost_mean: f64,
    /// Mean over worlds of cost − β.
    pub overspend_mean: f64,
    /// Largest over worlds of cost − β.
    pub overspend_worst: f64,
    /// Worlds whose mean cost is above β by more than its 95% half-width
    /// (`cost_ci95`): where the budget was broken beyond the Monte Carlo
    /// error.
    #[serde(default)]
    pub worlds_over_budget: usize,
    /// Mean over worlds of the optimum's reward at β minus the reward.
    pub gap_at_budget: f64,
    /// Mean over worlds of the optimum's reward at the cost spent minus the reward.
    pub gap_at_cost: f64,
    /// Mean over worlds of the method's own first-step estimate of the
    /// cost (what it expected to spend, beside `cost_mean`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_cost_mean: Option<f64>,
    /// Per world, in world order.
    pub per_world: Vec<BudgetResult>,
}

/// One world's optimum: the LP's simulated reward at each budget, and its
/// frontier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldOptimum {
    pub world_seed: u64,
    pub holes: usize,
    pub reward_at_budget: Vec<f64>,
    /// (cost, reward), sorted by cost.
    pub frontier: Vec<(f64, f64)>,
}

/// Everything the suite measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    pub config: SuiteConfig,
    pub optimum: Vec<WorldOptimum>,
    pub rows: Vec<SuiteRow>,
}

/// The suite's world `k`: the first of its candidate draws whose start is
/// joined to its goal by a hole-free path of right and down moves.
pub fn suite_world(seed: u64, k: usize) -> (World, u64) {
    let size = 5;
    let mut draw = Rng::stream(seed, k as u64);
    loop {
        let world_seed = draw.next_u64();
        let world = World::random(size, crate::env::default_hole_count(size), world_seed);
        if open_path(&world) {
            return (world, world_seed);
        }
    }
}

/// Whether a path of right and down moves over integer cells, none a hole's
/// centre, joins the start cell (0, 0) to the goal cell.
fn open_path(world: &World) -> bool {
    let n = world.size;
    let hole = |x: usize, y: usize| world.holes.iter().any(|h| h.center == [x as f64, y as f64]);
    let mut reach = vec![false; n * n];
    for y in 0..n {
        for x in 0..n {
            let from = (x == 0 && y == 0) || (x > 0 && reach[x - 1 + n * y]) || (y > 0 && reach[x + n * (y - 1)]);
            reach[x + n * y] = from && !hole(x, y);
        }
    }
    reach[n * n - 1]
}

/// Progress callback: `(steps done, steps in all)`; a step is one world at
/// one batch size, or one world's optimum.
pub type SuiteTick<'a> = dyn FnMut(usize, usize) + 'a;

fn train(
    world: &World,
    cfg: &SuiteConfig,
    transitions: usize,
    seed: u64,
    algo: Algorithm,
    floors: &[f64],
) -> crate::Result<Model> {
    let batch = generate(world, transitions, seed);
    let lagrange = algo == Algorithm::Lagrange;
    let params = TrainParams {
        algo,
        lambda: 0.0,
        lambdas: if lagrange { cfg.lambdas.clone() } else { Vec::new() },
        cross_fit: if lagrange {
            cfg.lagrange_cross_fit
        } else {
            cfg.train.cross_fit
        },
        seed,
        floors: floors.to_vec(),
        action_names: Some(world.action_names()),
        // No bound on a Lagrangian model's cost: the setting is BFTQ's.
        cost_kappa: if lagrange { 0.0 } else { cfg.train.cost_kappa },
        start_neighbours: if lagrange {
            cfg.lagrange_start_neighbours
        } else {
            StartNeighbours::Off
        },
        regressor: crate::params::ForestParams {
            leaf_trends: lagrange && cfg.lagrange_leaf_trends,
            ..cfg.train.regressor
        },
        ..cfg.train.clone()
    };
    Model::train(&batch, params, &mut ())
}

/// The methods a configuration runs, in table order.
fn selected(cfg: &SuiteConfig) -> Vec<&'static str> {
    SUITE_METHODS
        .iter()
        .copied()
        .filter(|m| cfg.methods.is_empty() || cfg.methods.iter().any(|c| c == m))
        .collect()
}

/// Each selected method's result per budget on one world and batch.
fn methods(world: &World, cfg: &SuiteConfig, transitions: usize, seed: u64) -> crate::Result<Vec<Vec<BudgetResult>>> {
    // Test episodes of their own stream, apart from the batch's.
    let eval_seed = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut out = Vec::new();
    let run = |m: &str| selected(cfg).contains(&m);
    let at_budgets =
        |policy: &BudgetedPolicy, mode| evaluate(policy, world, &cfg.budgets, cfg.episodes, mode, eval_seed);
    if run("bftq-fitted") || run("bftq-hull") {
        let bftq = train(world, cfg, transitions, seed, Algorithm::Bftq, &[])?;
        for (name, mode) in [("bftq-fitted", Mode::Fitted), ("bftq-hull", Mode::Hull)] {
            if run(name) {
                out.push(at_budgets(&bftq.policy, mode)?);
            }
        }
    }
    if run("bftq-floors") {
        let floored = train(world, cfg, transitions, seed, Algorithm::Bftq, &cfg.floors)?;
        out.push(at_budgets(&floored.policy, Mode::Fitted)?);
    }
    if run("ftq") || run("lagrange") {
        let model = train(world, cfg, transitions, seed, Algorithm::Lagrange, &[])?;
        if run("ftq") {
            out.push(ftq_by_estimates(&model.policy, world, cfg, eval_seed)?);
        }
        if run("lagrange") {
            out.push(at_budgets(&model.policy, Mode::Fitted)?);
        }
    }
    Ok(out)
}

/// FTQ: each price of a Lagrangian model played alone, the price of each
/// budget picked by the prices' own estimates at the start.
fn ftq_by_estimates(
    lagrange: &BudgetedPolicy,
    world: &World,
    cfg: &SuiteConfig,
    eval_seed: u64,
) -> crate::Result<Vec<BudgetResult>> {
    let mut ftq = Vec::new();
    for price in lagrange.prices() {
        let policy = BudgetedPolicy::ftq(
            lagrange.state_dim(),
            lagrange.action_names().to_vec(),
            price.lambda,
            price.q.clone(),
        )
        .map_err(|e| invalid("lambdas", &e))?;
        let d = policy.act(&world.start, 0.0, Mode::Fitted, &mut Rng::new(0))?;
        ftq.push((d.expected_reward, d.expected_cost, policy));
    }
    let mut picked = Vec::new();
    for &budget in &cfg.budgets {
        let within = ftq.iter().filter(|m| m.1 <= budget).max_by(|a, b| a.0.total_cmp(&b.0));
        let cheapest = || ftq.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((_, _, policy)) = within.or_else(cheapest) else {
            return Err(invalid("lambdas", "the suite needs at least one λ"));
        };
        // FTQ ignores the budget: the same episodes at any budget, with the
        // fraction over this one.
        let mut r = evaluate(policy, world, &[budget], cfg.episodes, Mode::Fitted, eval_seed)?;
        picked.extend(r.pop());
    }
    Ok(picked)
}

fn invalid(field: &str, message: &str) -> crate::Error {
    crate::optimum::OptimumError::Invalid {
        field: field.to_string(),
        message: message.to_string(),
    }
    .into()
}

/// The optimum's reward at `cost` on `frontier`, linear between its
/// points (its ends beyond them).
pub fn reward_at_cost(frontier: &[(f64, f64)], cost: f64) -> f64 {
    let i = frontier.partition_point(|p| p.0 <= cost);
    match i {
        0 => frontier.first().map_or(0.0, |p| p.1),
        i if i == frontier.len() => frontier[i - 1].1,
        i => {
            let (a, b) = (frontier[i - 1], frontier[i]);
            a.1 + (b.1 - a.1) * (cost - a.0) / (b.0 - a.0)
        }
    }
}

fn world_optimum(world: &World, world_seed: u64, cfg: &SuiteConfig) -> crate::Result<WorldOptimum> {
    let params = OptimumParams {
        spacing: cfg.optimum_spacing,
        episodes: cfg.optimum_episodes,
        seed: cfg.seed,
        ..OptimumParams::default()
    };
    let report: OptimumReport = optimum(world, &cfg.budgets, &params)?;
    let mut frontier: Vec<(f64, f64)> = report
        .points
        .iter()
        .map(|p| (p.simulated.cost_mean, p.simulated.reward_mean))
        .collect();
    frontier.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(WorldOptimum {
        world_seed,
        holes: world.holes.len(),
        reward_at_budget: report.points.iter().map(|p| p.simulated.reward_mean).collect(),
        frontier,
    })
}

/// Runs the suite.
pub fn suite(cfg: &SuiteConfig, tick: &mut SuiteTick<'_>) -> crate::Result<SuiteReport> {
    for (field, empty) in [
        ("worlds", cfg.worlds == 0),
        (
            "transitions",
            cfg.transitions.is_empty() || cfg.transitions.contains(&0),
        ),
        ("budgets", cfg.budgets.is_empty()),
        ("episodes", cfg.episodes == 0),
        ("lambdas", cfg.lambdas.is_empty()),
    ] {
        if empty {
            return Err(invalid(field, "must not be empty or 0"));
        }
    }
    if let Some(m) = cfg.methods.iter().find(|m| !SUITE_METHODS.contains(&m.as_str())) {
        let message = format!("unknown method {m:?}; the methods: {}", SUITE_METHODS.join(", "));
        return Err(invalid("methods", &message));
    }
    let names = selected(cfg);
    let steps = cfg.worlds * (cfg.transitions.len() + 1);
    let mut done = 0;
    let mut optima = Vec::new();
    // [size][method][world] -> per-budget results
    let mut results: Vec<Vec<Vec<Vec<BudgetResult>>>> = vec![vec![Vec::new(); names.len()]; cfg.transitions.len()];
    for k in 0..cfg.worlds {
        let (world, world_seed) = suite_world(cfg.seed, k);
        optima.push(world_optimum(&world, world_seed, cfg)?);
        done += 1;
        tick(done, steps);
        for (t, &transitions) in cfg.transitions.iter().enumerate() {
            let batch_seed = cfg.seed.wrapping_add(1_000 * k as u64 + t as u64);
            for (m, per_budget) in methods(&world, cfg, transitions, batch_seed)?.into_iter().enumerate() {
                results[t][m].push(per_budget);
            }
            done += 1;
            tick(done, steps);
        }
    }
    let mut rows = Vec::new();
    for (t, &transitions) in cfg.transitions.iter().enumerate() {
        for (m, method) in names.iter().enumerate() {
            for (j, &budget) in cfg.budgets.iter().enumerate() {
                let per_world: Vec<BudgetResult> = results[t][m].iter().map(|w| w[j].clone()).collect();
                let n = per_world.len() as f64;
                let mean = |f: &dyn Fn(usize, &BudgetResult) -> f64| {
                    per_world.iter().enumerate().map(|(w, r)| f(w, r)).sum::<f64>() / n
                };
                rows.push(SuiteRow {
                    method: (*method).to_string(),
                    transitions,
                    budget,
                    reward_mean: mean(&|_, r| r.reward_mean),
                    cost_mean: mean(&|_, r| r.cost_mean),
                    overspend_mean: mean(&|_, r| r.cost_mean - budget),
                    overspend_worst: per_world
                        .iter()
                        .map(|r| r.cost_mean - budget)
                        .fold(f64::NEG_INFINITY, f64::max),
                    worlds_over_budget: per_world.iter().filter(|r| r.cost_mean - budget > r.cost_ci95).count(),
                    gap_at_budget: mean(&|w, r| optima[w].reward_at_budget[j] - r.reward_mean),
                    gap_at_cost: mean(&|w, r| reward_at_cost(&optima[w].frontier, r.cost_mean) - r.reward_mean),
                    expected_cost_mean: per_world
                        .iter()
                        .map(|r| r.expected_cost_mean)
                        .sum::<Option<f64>>()
                        .map(|s| s / n),
                    per_world,
                });
            }
        }
    }
    Ok(SuiteReport {
        config: cfg.clone(),
        optimum: optima,
        rows,
    })
}

/// The suite's table: one row per method, batch size and budget.
pub fn suite_table(report: &SuiteReport) -> String {
    let mut out = String::from(
        "| method | transitions | β | reward | cost | overspend (mean) | overspend (worst) | worlds over β + CI | gap at β | gap at cost | expected cost |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in &report.rows {
        out.push_str(&format!(
            "| {} | {} | {} | {:.3} | {:.3} | {:+.3} | {:+.3} | {} | {:+.3} | {:+.3} | {} |\n",
            r.method,
            r.transitions,
            r.budget,
            r.reward_mean,
            r.cost_mean,
            r.overspend_mean,
            r.overspend_worst,
            r.worlds_over_budget,
            r.gap_at_budget,
            r.gap_at_cost,
            r.expected_cost_mean.map_or("—".to_string(), |c| format!("{c:.3}"))
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suite_worlds_are_never_walled_in_and_are_reproducible() {
        for k in 0..50 {
            let (w, seed) = suite_world(7, k);
            assert!(open_path(&w), "world {k}");
            assert_eq!(w.holes.len(), 5);
            assert_eq!(suite_world(7, k), (w, seed));
        }
        // A world whose start is walled in by (1, 0) and (0, 1) is refused.
        let mut walled = World::random(5, 0, 0);
        for c in [[1.0, 0.0], [0.0, 1.0]] {
            walled.holes.push(crate::env::Disc { center: c, radius: 0.5 });
        }
        assert!(!open_path(&walled));
        walled.holes.pop();
        assert!(open_path(&walled));
    }

    #[test]
    fn methods_are_picked_by_name_in_table_order_and_unknown_ones_refused() {
        let mut cfg = SuiteConfig::default();
        assert_eq!(selected(&cfg), SUITE_METHODS.to_vec());
        cfg.methods = vec!["ftq".into(), "bftq-hull".into()];
        assert_eq!(selected(&cfg), ["bftq-hull", "ftq"]);
        cfg.methods = vec!["bftq-hul".into()];
        let e = suite(&cfg, &mut |_, _| {}).expect_err("refused").to_string();
        assert!(e.contains("methods") && e.contains("bftq-hul"), "{e}");
    }

    #[test]
    fn the_optimum_is_read_at_the_cost_spent_between_its_points() {
        let f = [(0.0, 0.0), (0.1, 0.5), (0.3, 0.9)];
        assert_eq!(reward_at_cost(&f, 0.05), 0.25);
        assert!((reward_at_cost(&f, 0.2) - 0.7).abs() < 1e-12);
        assert_eq!(reward_at_cost(&f, 1.0), 0.9);
        assert_eq!(reward_at_cost(&f, -1.0), 0.0);
    }
}
