//! Rollouts and budget sweeps: how a policy does in a simulator.
//!
//! An episode starts at the simulator's start state with the requested
//! budget; at each step the policy decides with the budget it has, the
//! simulator moves, and the next budget is the decision's `next_budget` (the
//! budget the sampled action passes on). Returns are undiscounted sums.

mod experiment;
mod ope;
mod plot;
mod rollout;
mod suite;
mod world_plot;

pub use experiment::{ExperimentConfig, MethodPoint, Tick, fig6, fig7, fig8, random_world};
pub use ope::{
    CalibrationBin, CalibrationRow, LoggedEpisodes, OpeConfig, OpeError, OpeReport, OpeRow, calibrate,
    off_policy_evaluation,
};
pub use plot::{Series, SvgPlot};
pub use rollout::{BudgetResult, Episode, StepRecord, WORLD_STREAM, episode_seed, evaluate, rollout};
pub use suite::{
    SUITE_METHODS, SuiteConfig, SuiteReport, SuiteRow, WorldOptimum, reward_at_cost, suite, suite_table, suite_world,
};
pub use world_plot::trajectories_svg;
