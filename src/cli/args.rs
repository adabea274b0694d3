//! Flags of every subcommand.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::params::{Algorithm, BudgetMode};
use crate::policy::Mode;
use crate::regressor::RegressorKind;

/// Budgeted Fitted-Q: budgeted policies from logged transitions, served over HTTP.
#[derive(Debug, Parser)]
#[command(name = "bftq", version, about, long_about = None)]
pub struct Cli {
    /// More log output on stderr (or set BFTQ_LOG, e.g. BFTQ_LOG=debug).
    #[arg(long, short, global = true)]
    pub verbose: bool,
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate a batch of transitions in a 2-D world (states and actions uniform).
    Generate(GenerateArgs),
    /// Fit a model file from a batch CSV (BFTQ, or the FTQ(λ) baseline).
    Train(TrainArgs),
    /// Print one decision of a model as JSON.
    Act(ActArgs),
    /// Print what a model file holds (settings, training record, fingerprint) as JSON.
    Inspect(InspectArgs),
    /// Roll a model out in a 2-D world at several budgets.
    Eval(EvalArgs),
    /// Write a random 2-D world as JSON.
    World(WorldArgs),
    /// Check that a server answers GET /health with 200 (for container health checks).
    Health(HealthArgs),
    /// Serve a model over HTTP (the v1 API).
    Serve(crate::server::ServeArgs),
    /// The near-optimal reference frontier of a 2-D world (constrained-MDP LP).
    Optimum(OptimumArgs),
    /// Reproduce the paper's experiments (Fig. 6, 7, 8).
    Experiment(super::experiment::ExperimentArgs),
    /// Play a 2-D world against a running server over HTTP (a reference
    /// controller: episodes, acts and feedback), printing what it realised.
    Play(PlayArgs),
    /// Work with the decision log of `bftq serve --decision-log`.
    #[command(subcommand)]
    Logs(LogsCommand),
    /// Estimate a model's reward and cost at each budget from episodes
    /// another policy played (off-policy evaluation), before it serves.
    Ope(OpeArgs),
    /// Compare what a model expects of its own policy (reward, cost) with a
    /// fitted-Q evaluation of that policy on transitions it was not trained on.
    Calibrate(CalibrateArgs),
}

/// `bftq calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Model file.
    #[arg(long)]
    pub model: PathBuf,
    /// A batch CSV of transitions the model was not trained on (e.g. `bftq
    /// generate --seed` another seed, or held-out logs).
    #[arg(long)]
    pub data: PathBuf,
    /// Comma-separated budgets.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2,0.3")]
    pub budgets: Vec<f64>,
    /// fitted or hull.
    #[arg(long, default_value = "fitted")]
    pub mode: Mode,
    /// Print JSON rows instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `bftq play`.
#[derive(Debug, Args)]
pub struct PlayArgs {
    /// The server (a server still starting is waited for, up to 10 s).
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    pub server: String,
    /// World JSON; default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Comma-separated budgets.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2,0.3")]
    pub budgets: Vec<f64>,
    /// Episodes per budget.
    #[arg(long, default_value_t = 200)]
    pub episodes: usize,
    /// Seed: the episodes of `bftq eval --seed` with the same seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `bftq logs`.
#[derive(Debug, Subcommand)]
pub enum LogsCommand {
    /// Join the decisions and feedback of a decision log into a batch CSV
    /// (one row per step with feedback), which `bftq train` and `bftq ope` read.
    ToBatch(ToBatchArgs),
}

/// `bftq logs to-batch`.
#[derive(Debug, Args)]
pub struct ToBatchArgs {
    /// The decision-log directory (`bftq serve --decision-log DIR`).
    #[arg(long)]
    pub logs: PathBuf,
    /// Output batch CSV.
    #[arg(long)]
    pub out: PathBuf,
    /// Put this share of the episodes (by a hash of their id) in
    /// --holdout-out instead (by their seed): episodes to evaluate a model trained on --out
    /// with (`bftq ope`), which estimates on its own training episodes
    /// flatter.
    #[arg(long, requires = "holdout_out", value_name = "SHARE")]
    pub holdout: Option<f64>,
    /// The batch CSV of the held-out episodes.
    #[arg(long, requires = "holdout", value_name = "PATH")]
    pub holdout_out: Option<PathBuf>,
}

/// `bftq ope`.
#[derive(Debug, Args)]
pub struct OpeArgs {
    /// The candidate model file.
    #[arg(long)]
    pub model: PathBuf,
    /// A batch CSV of logged episodes (`bftq logs to-batch`): with
    /// `episode_id` and `step` columns, and `propensity` for importance sampling.
    #[arg(long)]
    pub data: PathBuf,
    /// Comma-separated budgets.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2,0.3")]
    pub budgets: Vec<f64>,
    /// The candidate's execution mode: fitted or hull.
    #[arg(long, default_value = "fitted")]
    pub mode: Mode,
    /// Refits of the fitted-Q evaluation on resampled episodes (its interval).
    #[arg(long, default_value_t = 20)]
    pub bootstrap: usize,
    /// Discount of the estimated reward sum (1: the sum `bftq eval` measures).
    #[arg(long, default_value_t = 1.0)]
    pub gamma: f64,
    /// Discount of the estimated cost sum.
    #[arg(long, default_value_t = 1.0)]
    pub gamma_c: f64,
    /// Fitted-Q evaluation iterations [default: the longest logged episode].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Seed of the bootstrap: the same seed gives the same intervals.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON rows instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `bftq generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// World JSON (docs/formats.md §2); default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Number of transitions.
    #[arg(long, default_value_t = 15_000)]
    pub transitions: usize,
    /// Seed: the same seed gives the same batch.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
}

/// `bftq train`. Flags override the `--config` file, which overrides the defaults.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Batch CSV (docs/formats.md §1).
    #[arg(long)]
    pub data: PathBuf,
    /// Output model file.
    #[arg(long)]
    pub out: PathBuf,
    /// JSON file of training settings (keys as the flags, with underscores).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// bftq (one model, every budget), ftq (penalised reward r - λc), or
    /// lagrange (one ftq policy per price of --lambdas, mixed at an
    /// episode's first step so that the expected cost is the budget). [default: bftq]
    #[arg(long)]
    pub algo: Option<Algorithm>,
    /// FTQ penalty on the cost. [default: 0]
    #[arg(long)]
    pub lambda: Option<f64>,
    /// lagrange: comma-separated prices λ (>= 0, increasing), one ftq
    /// policy each; they should span the trade-offs of the budgets served
    /// (0 for reward alone, up to a price at which no reward is worth a unit
    /// of cost). Training takes one ftq run per price.
    /// [default: 0,0.5,1,2,3,5,7,10,15,20,30,50,100]
    #[arg(long, value_delimiter = ',')]
    pub lambdas: Option<Vec<f64>>,
    /// Reward discount. [default: 0.98]
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Cost discount. [default: 1]
    #[arg(long)]
    pub gamma_c: Option<f64>,
    /// Top of the budget grid. [default: 1]
    #[arg(long)]
    pub budget_max: Option<f64>,
    /// Grid points from 0 to --budget-max, both included. [default: 21]
    #[arg(long)]
    pub budget_steps: Option<usize>,
    /// Iteration cap. [default: 15]
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Stop when the RMS change of the targets is below this. [default: 1e-4]
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Iterations that grow new trees; later ones keep those trees' splits
    /// and refit their leaves (faster, and the iteration converges). 0:
    /// every iteration grows its own. [default: 0]
    #[arg(long)]
    pub freeze_after: Option<usize>,
    /// How the budget reaches the regressor: axis (one output per grid budget) or feature (the paper's). [default: axis]
    #[arg(long)]
    pub budget_mode: Option<BudgetMode>,
    /// Cross-fitted targets (double Q): two folds value each other's
    /// choices. [default: true with --algo lagrange, else false]
    #[arg(long)]
    pub cross_fit: Option<bool>,
    /// Lagrangian model: the Q-functions' leaves also keep their rows'
    /// linear trend, read for the values of states (the Bellman targets'
    /// next states, and with --start-neighbours 0 the first step's
    /// estimates; greedy choices read the means): a leaf's mean is the
    /// value at its rows' centre, not at the edge of the states where
    /// episodes often start (docs/quality.md). Config key
    /// `regressor.leaf_trends`. [default: false]
    #[arg(long)]
    pub leaf_trends: Option<bool>,
    /// Lagrangian model: an episode's first step reads each price's
    /// estimates as the mean of the last Bellman targets of this many batch
    /// rows of its action nearest to the state (states scaled by their
    /// standard deviations), kept in the model (at most 131,072 rows),
    /// instead of the trees' leaves, whose mean at the edge of the states
    /// is that of rows on one side of it (docs/quality.md). `auto`: 10
    /// rows at 5,000 rows of an action, as their 2/3 power. Config key
    /// `start_neighbours`; 0 for the trees. [default: auto with --algo
    /// lagrange]
    #[arg(long)]
    pub start_neighbours: Option<crate::params::StartNeighbours>,
    /// The minimum rows of a leaf of the forests that value the next
    /// states in the Bellman targets, grown beside the Q-functions on the
    /// same targets (one per fold when cross-fitting); the Q-functions
    /// (--min-leaf) still choose the actions. Smaller leaves value a next
    /// state by fewer of its neighbours: with --algo lagrange, 2 keeps the
    /// budgets of the quality suite for more reward at 15,000 transitions
    /// (docs/quality.md), training 2 to 3 times as long. Config key
    /// `value_min_leaf`; 0 for the Q-functions. [default: 0]
    #[arg(long)]
    pub value_min_leaf: Option<usize>,
    /// BFTQ: read every Q_c as the trees' mean plus this many times their
    /// standard deviation (an upper bound where they disagree on the cost),
    /// in training and serving. [default: 0]
    #[arg(long)]
    pub cost_kappa: Option<f64>,
    /// BFTQ: comma-separated price floors (> 0, increasing), each trained as
    /// a variant beside the plain policy; past an episode's first step its
    /// variant never buys reward at less than its floor per unit of expected
    /// cost. Training takes one run per floor more. [default: none]
    #[arg(long, value_delimiter = ',')]
    pub floors: Option<Vec<f64>>,
    /// tree (one CART tree) or extra-trees. [default: extra-trees]
    #[arg(long)]
    pub regressor: Option<RegressorKind>,
    /// Trees of the extra-trees ensemble. [default: 10]
    #[arg(long)]
    pub trees: Option<usize>,
    /// Minimum samples per leaf. [default: 5]
    #[arg(long)]
    pub min_leaf: Option<usize>,
    /// Maximum tree depth, 0 for none. [default: 0]
    #[arg(long)]
    pub max_depth: Option<usize>,
    /// Leaves per tree of the Q-functions at most, 0 for no cap; a tree
    /// that would grow more makes the splits that lower its error most
    /// first. On large batches it keeps leaves large enough for honest cost
    /// estimates (a forest on fewer than this x min-leaf rows is the same
    /// without it). [default: 1024]
    #[arg(long)]
    pub max_leaves: Option<usize>,
    /// Leaves per tree of the π and b forests at most, 0 for no cap: bounds
    /// the model's size on large batches. [default: 4096]
    #[arg(long)]
    pub policy_max_leaves: Option<usize>,
    /// Grid budgets whose outputs choose the trees' splits (axis budget
    /// mode), evenly spaced from 0 to --budget-max; the leaves still hold
    /// every budget's value. 0 for every budget. [default: 0]
    #[arg(long)]
    pub split_budgets: Option<usize>,
    /// Rows a tree of a capped forest grows on at most, per leaf of its
    /// cap (--max-leaves, --policy-max-leaves), drawn per tree; its leaves
    /// then hold the means of every row. For large batches: 64 grows a
    /// million transitions' Q trees on 65,536 rows an action. Config key
    /// `regressor.growth_rows_per_leaf`; 0 for every row, else at least
    /// 2 x --min-leaf. [default: 0]
    #[arg(long)]
    pub growth_rows_per_leaf: Option<usize>,
    /// Seed of the randomised trees. [default: 0]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of actions (default: the largest index in the batch + 1).
    #[arg(long)]
    pub actions: Option<usize>,
    /// Comma-separated action names (default a0, a1, ...).
    #[arg(long, value_delimiter = ',')]
    pub action_names: Option<Vec<String>>,
    /// Refuse to train when the estimated peak memory (printed before
    /// training) is above this: bytes, or with a unit (`1.5G`, `800M`,
    /// `800MiB`; K, M, G, T are powers of 1024).
    #[arg(long, value_parser = parse_size)]
    pub max_memory: Option<u64>,
    /// No progress bar or summary.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A size in bytes: a number, optionally followed by K, M, G or T (powers
/// of 1024, with or without `B` or `iB`).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a size (e.g. 1.5G, 800M, 1048576)"))?;
    let shift = match unit.to_ascii_uppercase().as_str() {
        "" | "B" => 0,
        "K" | "KB" | "KIB" => 10,
        "M" | "MB" | "MIB" => 20,
        "G" | "GB" | "GIB" => 30,
        "T" | "TB" | "TIB" => 40,
        _ => return Err(format!("{text:?}: unknown unit {unit:?} (K, M, G or T)")),
    };
    let bytes = value * (1u64 << shift) as f64;
    if !(value.is_finite() && value > 0.0 && bytes < u64::MAX as f64) {
        return Err(format!("{text:?} is not a size above 0"));
    }
    Ok(bytes as u64)
}

/// `bftq act`.
#[derive(Debug, Args)]
pub struct ActArgs {
    /// Model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Comma-separated state values.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    pub state: Vec<f64>,
    /// The budget (finite, >= 0; above the model's grid it is clamped).
    #[arg(long, allow_negative_numbers = true)]
    pub budget: f64,
    /// fitted (π and b) or hull (exact SOLVE on Q_r, Q_c).
    #[arg(long, default_value = "fitted")]
    pub mode: Mode,
    /// Seed of the action draw.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The price floor to follow (a model trained with --floors), or the
    /// price λ of a Lagrangian model: the `floor` of an earlier decision.
    /// Without it, the decision is an episode's first step, which picks one.
    #[arg(long)]
    pub floor: Option<f64>,
}

/// `bftq inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Model file.
    #[arg(long)]
    pub model: PathBuf,
}

/// `bftq eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Model file.
    #[arg(long)]
    pub model: PathBuf,
    /// World JSON; default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Comma-separated budgets (an FTQ model ignores them and gives one row).
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2,0.3,0.5,1")]
    pub budgets: Vec<f64>,
    /// Episodes per budget.
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Seed: the same seed gives the same episodes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// fitted or hull.
    #[arg(long, default_value = "fitted")]
    pub mode: Mode,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write a reward-versus-cost SVG plot.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// `bftq optimum`.
#[derive(Debug, Args)]
pub struct OptimumArgs {
    /// World JSON; default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Comma-separated budgets.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2,0.3,0.5,1")]
    pub budgets: Vec<f64>,
    /// Lattice spacing (snapped to divide size - 1). Finer is closer to the
    /// continuous world and slower: 0.25 takes ~10 s per budget on 2 cores.
    #[arg(long, default_value_t = 0.25)]
    pub spacing: f64,
    /// Odd sub-sampling of the goal and hole test within a lattice cell.
    #[arg(long, default_value_t = 5)]
    pub subsamples: usize,
    /// Episodes simulating the LP policy in the continuous world, per budget.
    #[arg(long, default_value_t = 2000)]
    pub episodes: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `bftq health`.
#[derive(Debug, Args)]
pub struct HealthArgs {
    /// The server's address (an unspecified host such as 0.0.0.0 is asked on 127.0.0.1).
    #[arg(long, env = "BFTQ_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Seconds to wait for the answer.
    #[arg(long, default_value_t = 3)]
    pub timeout: u64,
}

/// `bftq world`.
#[derive(Debug, Args)]
pub struct WorldArgs {
    /// Side N of the N x N world.
    #[arg(long, default_value_t = 10)]
    pub size: usize,
    /// Number of holes (default: 20% of the cells).
    #[arg(long)]
    pub holes: Option<usize>,
    /// Seed: the same seed gives the same world.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output JSON (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::parse_size;

    #[test]
    fn sizes_read_as_bytes_with_binary_units() {
        assert_eq!(parse_size("1048576"), Ok(1 << 20));
        assert_eq!(parse_size("800M"), Ok(800 << 20));
        assert_eq!(parse_size("800MiB"), Ok(800 << 20));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("2k"), Ok(2048));
        assert_eq!(parse_size(" 3 GB "), Ok(3 << 30));
        for bad in ["", "G", "1.5X", "-1G", "0", "nanM", "1e30T"] {
            let e = parse_size(bad).expect_err(bad);
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
    }
}
