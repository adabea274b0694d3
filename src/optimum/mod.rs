//! A near-optimal reference frontier for the 2-D world: the constrained-MDP
//! linear programme over occupation measures (Altman 1999) on a discretised
//! lattice, solved with good_lp's pure-Rust Clarabel backend, and its policy
//! checked by simulation in the continuous world.
//!
//! - [`Lattice`]: the world discretised: lattice states, the landing
//!   distribution of each move (Gaussian masses of lattice cells, the
//!   clipped tails lumped on the border, the goal and holes tested on a finer
//!   sub-lattice), and the Lagrangian dynamic programme
//!   ([`Lattice::lagrangian_bound`]), an independent upper bound of the LP.
//! - [`LpModel`]: the time-expanded LP, built once, solved for any budget.
//! - [`LatticePolicy`]: the LP's randomised time-dependent policy
//!   `pi(a | t, s) = x[t][s][a] / sum_a x[t][s][a]`, played in the
//!   continuous world by snapping the state to the nearest lattice point.
//! - [`optimum`]: all of it for a list of budgets, `bftq optimum`'s engine.
//!
//! The LP value is the optimum of the *lattice* MDP, which approximates the
//! continuous world (a landing point is snapped to the lattice); the
//! simulated value is what its policy really collects in the continuous
//! world, so it is the achievable reference.
//!
//! Measured on the paper's 5x5 world (`cargo run --release --example
//! optimum`, 2 cores shared with other work, so times are rough):
//!
//! | spacing | points | LP variables / non-zeros | solve per budget |
//! |---|---|---|---|
//! | 0.5 | 9 x 9 | 2,734 / 62k | 0.3-0.8 s |
//! | 1/3 | 13 x 13 | 5,202 / 197k | 2-6 s |
//! | 0.25 (default) | 17 x 17 | 8,946 / 600k | 8-16 s |
//! | 0.2 | 21 x 21 | 13,734 / 1.33M | ~100 s |
//!
//! At the default the LP and the simulation agree within the Monte Carlo
//! error (0.006 for 20,000 episodes) at every budget; between spacings 1/3
//! and 1/4 the values move by up to 0.015, an estimate of what is left of the
//! discretisation error. At spacing 0.5 the lattice is too coarse: the
//! simulated cost exceeds the budget by up to 0.045. With the goal and hole
//! test at the lattice points themselves (`subsamples = 1`) the LP misjudges
//! the discs' areas: it is off by up to 0.3 at spacing 0.5 and 0.06 at
//! 0.25; 5 sub-samples fix that for 9% more LP variables.
//!
//! Clarabel (interior point) was chosen over good_lp's other pure-Rust
//! backend, microlp (simplex): both give the same values, microlp takes 5x
//! longer at spacing 0.5 and 7x (95 s) at 0.25. The time goes into Clarabel's
//! sparse LDL factorisation, whose fill is set by the dense coupling of the
//! states within the noise's reach at consecutive steps.

mod budgeted;
mod gauss;
mod lattice;
mod lp;
mod policy;

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use lattice::{Lattice, MAX_POINTS_PER_AXIS, MAX_SUB_POINTS_PER_AXIS, MAX_SUBSAMPLES, MIN_TRANSITION, Transition};
pub use lp::{COST_TIE_BREAK, LpModel, LpSize};
pub use policy::{LatticePolicy, OCCUPANCY_FLOOR, Simulation};

use crate::env::World;
use crate::eval::BudgetResult;

/// Spacing of the continuation budgets of [`Lattice::budgeted_values`] in
/// [`optimum`], from 0 to 1 (an expected cost of this world is a fall
/// probability). Measured on the paper's 5x5 world at lattice spacing 0.25
/// (`cargo run --release --example bmdp`): at β = 0.1 BFTQ's recursion
/// gives 0.3603 with spacing 0.05 (BFTQ's default grid), 0.3689 with 0.01
/// and 0.3690 with 0.005.
pub const BUDGETED_GRID_STEP: f64 = 0.005;

/// A budget row with at least this much slack is not binding: the solution
/// is then optimal for every larger budget too, and is reused.
const SLACK: f64 = 1e-6;

/// What can go wrong.
#[derive(Debug, Error)]
pub enum OptimumError {
    #[error("invalid world: {0}")]
    World(String),
    #[error("invalid `{field}`: {message}")]
    Invalid { field: String, message: String },
    #[error("the LP solver failed at budget {budget}: {message}")]
    Solver { budget: f64, message: String },
}

impl OptimumError {
    pub(crate) fn invalid(field: &str, message: String) -> Self {
        OptimumError::Invalid {
            field: field.to_string(),
            message,
        }
    }
}

/// Settings of [`optimum`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimumParams {
    /// Lattice spacing, snapped so that it divides `size - 1` (see [`Lattice::new`]).
    pub spacing: f64,
    /// Odd sub-sampling factor of the goal and hole test (1: at the lattice points).
    pub subsamples: usize,
    /// Episodes simulated per budget.
    pub episodes: usize,
    /// Seed of the simulation.
    pub seed: u64,
}

impl Default for OptimumParams {
    fn default() -> Self {
        OptimumParams {
            spacing: 0.25,
            subsamples: 5,
            episodes: 2000,
            seed: 0,
        }
    }
}

/// The reference at one budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimumPoint {
    pub budget: f64,
    /// The LP optimum: expected reward of the lattice MDP.
    pub lp_reward: f64,
    /// Expected cost of the LP solution (<= budget up to solver tolerance).
    pub lp_cost: f64,
    /// The LP policy played in the continuous world.
    pub simulated: BudgetResult,
    /// See [`Simulation::fallback_rate`].
    pub fallback_rate: f64,
    /// Time spent in the LP solver for this budget (0 when reused).
    pub solve_seconds: f64,
    /// The solution of a smaller budget was reused: its budget row was slack.
    pub reused: bool,
    /// BFTQ's Bellman recursion on the same lattice with its exact
    /// transitions ([`Lattice::budgeted_values`], no price floor): what
    /// BFTQ's policies reach with no estimation error. Its expected reward.
    #[serde(default)]
    pub budgeted_reward: f64,
    /// Its expected cost.
    #[serde(default)]
    pub budgeted_cost: f64,
}

/// The frontier and what it was computed on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimumReport {
    /// The spacing used (after snapping).
    pub spacing: f64,
    pub points_per_axis: usize,
    pub subsamples: usize,
    pub horizon: usize,
    pub lp: LpSize,
    /// Time to discretise the world and build the LP.
    pub build_seconds: f64,
    /// One point per budget, in the order given.
    pub points: Vec<OptimumPoint>,
}

/// Solves the LP of `model` with `budget` (`None`: no budget row) with the
/// crate's LP backend, good_lp's Clarabel (interior point, pure Rust).
pub fn solve_lp(model: &LpModel, budget: Option<f64>) -> Result<Vec<f64>, OptimumError> {
    model
        .solve_with(budget, good_lp::clarabel)
        .map_err(|message| OptimumError::Solver {
            budget: budget.unwrap_or(f64::INFINITY),
            message,
        })
}

/// The reference frontier of `world` at each budget: the LP optimum on the
/// lattice of `params.spacing` and its policy simulated for
/// `params.episodes` episodes in the continuous world.
///
/// Budgets are solved in increasing order, as many at once as rayon has
/// threads (the solver is single-threaded); once the budget row is slack
/// the solution is reused for the larger budgets (it is then optimal for
/// them).
pub fn optimum(world: &World, budgets: &[f64], params: &OptimumParams) -> Result<OptimumReport, OptimumError> {
    if let Some(b) = budgets.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        return Err(OptimumError::invalid(
            "budgets",
            format!("every budget must be a finite number >= 0, found {b}"),
        ));
    }
    if params.episodes == 0 {
        return Err(OptimumError::invalid(
            "episodes",
            "must be at least 1, found 0".to_string(),
        ));
    }
    let started = Instant::now();
    let lattice = Lattice::new(world, params.spacing, params.subsamples)?;
    let model = LpModel::new(&lattice);
    let build_seconds = started.elapsed().as_secs_f64();

    // Solve in increasing budget order, a batch of one budget per thread at
    // a time; once a solution's budget row is slack, it is optimal for every
    // larger budget, which reuses it.
    let mut order: Vec<usize> = (0..budgets.len()).collect();
    order.sort_by(|&a, &b| budgets[a].total_cmp(&budgets[b]));
    let mut solved: Vec<Option<(Vec<f64>, f64, bool)>> = vec![None; budgets.len()];
    let mut pending = order.as_slice();
    while !pending.is_empty() {
        let (batch, rest) = pending.split_at(rayon::current_num_threads().clamp(1, pending.len()));
        let results: Vec<Result<(Vec<f64>, f64), OptimumError>> = batch
            .par_iter()
            .map(|&i| {
                let t = Instant::now();
                let x = solve_lp(&model, Some(budgets[i]))?;
                Ok((x, t.elapsed().as_secs_f64()))
            })
            .collect();
        let mut slack: Option<Vec<f64>> = None;
        for (&i, result) in batch.iter().zip(results) {
            let (x, seconds) = result?;
            if slack.is_none() && model.value(&x).1 < budgets[i] - SLACK {
                slack = Some(x.clone());
            }
            solved[i] = Some((x, seconds, false));
        }
        pending = rest;
        if let Some(x) = slack {
            for &i in pending {
                solved[i] = Some((x.clone(), 0.0, true));
            }
            pending = &[];
        }
    }

    let grid: Vec<f64> = (0..=(1.0 / BUDGETED_GRID_STEP).round() as usize)
        .map(|i| i as f64 * BUDGETED_GRID_STEP)
        .collect();
    let budgeted = lattice.budgeted_values(&grid, 0.0, budgets);
    let points = budgets
        .iter()
        .zip(solved)
        .zip(budgeted)
        .filter_map(|((&budget, solution), (budgeted_reward, budgeted_cost))| {
            let (x, solve_seconds, reused) = solution?;
            let (lp_reward, lp_cost) = model.value(&x);
            let policy = LatticePolicy::new(&lattice, &model, &x);
            let sim = policy.simulate(world, budget, params.episodes, params.seed);
            Some(OptimumPoint {
                budget,
                lp_reward,
                lp_cost,
                simulated: sim.result,
                fallback_rate: sim.fallback_rate,
                solve_seconds,
                reused,
                budgeted_reward,
                budgeted_cost,
            })
        })
        .collect();
    Ok(OptimumReport {
        spacing: lattice.spacing(),
        points_per_axis: lattice.points_per_axis(),
        subsamples: lattice.subsamples(),
        horizon: lattice.horizon(),
        lp: model.size(),
        build_seconds,
        points,
    })
}
