//! The paper's experiments (§5): Fig. 6 (one 5x5 world, several batches),
//! Fig. 7 (many random 10x10 worlds) and Fig. 8 (trajectories).

use serde::{Deserialize, Serialize};

use super::{BudgetResult, Episode, episode_seed, evaluate, rollout};
use crate::env::{Env, World, generate};
use crate::model::Model;
use crate::params::{Algorithm, TrainParams};
use crate::policy::Mode;

/// Settings shared by the experiments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentConfig {
    /// Batches (Fig. 6) or worlds (Fig. 7).
    pub runs: usize,
    /// Transitions per batch.
    pub transitions: usize,
    /// Test episodes per budget or λ.
    pub episodes: usize,
    /// BFTQ budgets.
    pub budgets: Vec<f64>,
    /// FTQ penalties.
    pub lambdas: Vec<f64>,
    /// Training settings (the algorithm and λ are set per method).
    pub train: TrainParams,
    pub mode: Mode,
    pub seed: u64,
}

impl ExperimentConfig {
    /// The paper's Fig. 6 settings: 9 batches, β ∈ {0, 0.05, ..., 1},
    /// λ ∈ {0, 1, 5, 10, 50, 100, 150, 1000, 10^4}, 1000 test episodes.
    pub fn fig6() -> Self {
        ExperimentConfig {
            runs: 9,
            transitions: 15_000,
            episodes: 1000,
            budgets: (0..=20).map(|i| i as f64 / 20.0).collect(),
            lambdas: vec![0.0, 1.0, 5.0, 10.0, 50.0, 100.0, 150.0, 1000.0, 10_000.0],
            train: TrainParams::default(),
            mode: Mode::Fitted,
            seed: 0,
        }
    }

    /// The paper's Fig. 7 settings: 30 random 10x10 worlds (20% holes), the
    /// same methods; more transitions, and iterations enough for the ~18
    /// steps from the start to the goal.
    pub fn fig7() -> Self {
        ExperimentConfig {
            runs: 30,
            transitions: 20_000,
            train: TrainParams {
                iterations: 20,
                ..TrainParams::default()
            },
            ..ExperimentConfig::fig6()
        }
    }
}

/// One method at one setting, over all runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodPoint {
    /// `bftq` or `ftq`.
    pub method: String,
    /// β for BFTQ, λ for FTQ.
    pub setting: f64,
    pub reward_mean: f64,
    pub cost_mean: f64,
    /// Fig. 6: std over all test episodes; Fig. 7: std of the per-world means.
    pub reward_std: f64,
    pub cost_std: f64,
    /// Per run (batch or world), in run order.
    pub per_run: Vec<BudgetResult>,
}

/// Progress callback: `(runs done, runs in all)`.
pub type Tick<'a> = dyn FnMut(usize, usize) + 'a;

fn train(world: &World, cfg: &ExperimentConfig, run: usize, algo: Algorithm, lambda: f64) -> crate::Result<Model> {
    let batch = generate(world, cfg.transitions, cfg.seed.wrapping_add(run as u64));
    let params = TrainParams {
        algo,
        lambda,
        seed: cfg.seed.wrapping_add(run as u64),
        action_names: Some(world.action_names()),
        // Price floors are BFTQ's.
        floors: match algo {
            Algorithm::Bftq => cfg.train.floors.clone(),
            Algorithm::Ftq | Algorithm::Lagrange => Vec::new(),
        },
        ..cfg.train.clone()
    };
    Model::train(&batch, params, &mut ())
}

/// For each run: (the world, the BFTQ results per budget, the FTQ result per λ).
type RunResults = (Vec<BudgetResult>, Vec<BudgetResult>);

fn run_methods(world: &World, cfg: &ExperimentConfig, run: usize) -> crate::Result<RunResults> {
    let eval_seed = cfg.seed.wrapping_add(1_000_003 * (run as u64 + 1));
    let bftq = train(world, cfg, run, Algorithm::Bftq, 0.0)?;
    let b = evaluate(&bftq.policy, world, &cfg.budgets, cfg.episodes, cfg.mode, eval_seed)?;
    let mut f = Vec::new();
    for &lambda in &cfg.lambdas {
        let ftq = train(world, cfg, run, Algorithm::Ftq, lambda)?;
        let mut r = evaluate(&ftq.policy, world, &[0.0], cfg.episodes, cfg.mode, eval_seed)?;
        f.append(&mut r);
    }
    Ok((b, f))
}

/// Pools per-run results: means over runs; std either pooled over all
/// episodes (`across_runs == false`) or of the per-run means.
fn aggregate(method: &str, settings: &[f64], per_run: &[Vec<BudgetResult>], across_runs: bool) -> Vec<MethodPoint> {
    settings
        .iter()
        .enumerate()
        .map(|(j, &setting)| {
            let rows: Vec<BudgetResult> = per_run.iter().map(|r| r[j].clone()).collect();
            let n = rows.len() as f64;
            let rm = rows.iter().map(|r| r.reward_mean).sum::<f64>() / n;
            let cm = rows.iter().map(|r| r.cost_mean).sum::<f64>() / n;
            let std = |f: &dyn Fn(&BudgetResult) -> (f64, f64), mean: f64| -> f64 {
                if across_runs {
                    let v: f64 = rows.iter().map(|r| (f(r).0 - mean).powi(2)).sum::<f64>();
                    (v / (n - 1.0).max(1.0)).sqrt()
                } else {
                    // Pooled: within-run variances plus the spread of run means.
                    let e: f64 = rows.iter().map(|r| r.episodes as f64).sum();
                    let v: f64 = rows
                        .iter()
                        .map(|r| {
                            let (m, s) = f(r);
                            r.episodes as f64 * (s * s + (m - mean).powi(2))
                        })
                        .sum();
                    (v / e).sqrt()
                }
            };
            MethodPoint {
                method: method.to_string(),
                setting,
                reward_mean: rm,
                cost_mean: cm,
                reward_std: std(&|r| (r.reward_mean, r.reward_std), rm),
                cost_std: std(&|r| (r.cost_mean, r.cost_std), cm),
                per_run: rows,
            }
        })
        .collect()
}

/// Fig. 6: `cfg.runs` batches of one world; std over all test episodes.
pub fn fig6(world: &World, cfg: &ExperimentConfig, tick: &mut Tick<'_>) -> crate::Result<Vec<MethodPoint>> {
    let (mut b, mut f) = (Vec::new(), Vec::new());
    for run in 0..cfg.runs {
        let (br, fr) = run_methods(world, cfg, run)?;
        b.push(br);
        f.push(fr);
        tick(run + 1, cfg.runs);
    }
    let mut points = aggregate("bftq", &cfg.budgets, &b, false);
    points.extend(aggregate("ftq", &cfg.lambdas, &f, false));
    Ok(points)
}

/// Fig. 7: one random `size x size` world per run (seeded `cfg.seed + run`,
/// 20% holes); std of the per-world means.
pub fn fig7(size: usize, cfg: &ExperimentConfig, tick: &mut Tick<'_>) -> crate::Result<Vec<MethodPoint>> {
    let (mut b, mut f) = (Vec::new(), Vec::new());
    for run in 0..cfg.runs {
        let world = random_world(size, cfg.seed.wrapping_add(run as u64));
        let (br, fr) = run_methods(&world, cfg, run)?;
        b.push(br);
        f.push(fr);
        tick(run + 1, cfg.runs);
    }
    let mut points = aggregate("bftq", &cfg.budgets, &b, true);
    points.extend(aggregate("ftq", &cfg.lambdas, &f, true));
    Ok(points)
}

/// The random world of Fig. 7 and Fig. 8 for a seed.
pub fn random_world(size: usize, seed: u64) -> World {
    World::random(size, crate::env::default_hole_count(size), seed)
}

/// Fig. 8: `episodes` recorded trajectories per budget of one BFTQ model.
pub fn fig8(
    world: &World,
    cfg: &ExperimentConfig,
    budgets: &[f64],
    episodes: usize,
) -> crate::Result<Vec<(f64, Vec<Episode>)>> {
    let model = train(world, cfg, 0, Algorithm::Bftq, 0.0)?;
    budgets
        .iter()
        .enumerate()
        .map(|(j, &b)| {
            let eps = (0..episodes as u64)
                .map(|e| rollout(&model.policy, world, b, cfg.mode, episode_seed(cfg.seed, j, e), true))
                .collect::<Result<Vec<_>, _>>()?;
            Ok((b, eps))
        })
        .collect()
}
