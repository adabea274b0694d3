//! What a training run will hold in memory at its peak, estimated before it
//! starts from the batch's shape and the settings, so that a long run can be
//! planned (and refused by `bftq train --max-memory`) instead of being
//! killed by the kernel half-way.
//!
//! The estimate adds up the large buffers the trainer allocates (the batch,
//! the Bellman targets, the per-action regression targets, the trees being
//! grown, the π/b targets, the encoded file) with the leaf counts an
//! extra-trees forest grows: about one leaf per [`ROWS_PER_LEAF`] × min-leaf
//! rows, up to the cap on leaves. `docs/performance.md` compares it with the measured peak.

use super::bftq::CHUNK_STATES;
use super::iterate::CHUNK_ROWS;
use crate::dataset::Batch;
use crate::params::{Algorithm, BudgetMode, ValidTrainParams};
use crate::regressor::{COPY_BYTES, COPY_MIN_BYTES};

/// Rows per leaf of a fitted tree, per unit of `min_leaf`: 1.9 on the
/// Q-functions and 2.2 on π and b of the default model (`bftq inspect`'s
/// `parts`); the smaller is taken, which counts more leaves.
const ROWS_PER_LEAF: f64 = 1.9;

/// Bytes of one tree node in memory (feature, threshold, children).
const NODE_BYTES: f64 = 24.0;

/// The process itself: code, allocator, thread stacks.
const BASE_BYTES: f64 = 16.0 * (1 << 20) as f64;

/// A training run's estimated peak, and the stage where it falls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    pub bytes: u64,
    pub stage: &'static str,
}

/// The estimated peak resident memory of training on `batch` with
/// `params`, `n_actions` actions.
pub fn estimate(batch: &Batch, n_actions: usize, params: &ValidTrainParams) -> MemoryEstimate {
    let p = params.get();
    let n = batch.len() as f64;
    let d = batch.state_dim as f64;
    let a = n_actions as f64;
    let f64s = 8.0;
    let k = match p.algo {
        Algorithm::Bftq => params.grid().len() as f64,
        Algorithm::Ftq | Algorithm::Lagrange => 1.0,
    };
    let threads = rayon::current_num_threads() as f64;
    let trees = p.regressor.trees as f64;
    let leaf_rows = ROWS_PER_LEAF * p.regressor.min_leaf.max(1) as f64;
    // The budget's place: an output axis (k outputs per row), or an input
    // (k times the rows, one output pair each).
    let (rows_per, outputs) = match p.budget_mode {
        BudgetMode::Axis => (1.0, 2.0 * k),
        BudgetMode::Feature => (k, 2.0),
    };
    let largest = batch_largest_action(batch, n_actions) as f64;
    // Every forest a run keeps: leaves of `outputs` f32 values and two nodes each.
    let cap_of = |max_leaves: usize| match max_leaves {
        0 => f64::INFINITY,
        l => l as f64,
    };
    let q_cap = cap_of(p.regressor.max_leaves);
    let pi_b_cap = cap_of(params.forest().for_policy().get().max_leaves);
    let forest = |rows: f64, values: f64, cap: f64| {
        trees * (rows / leaf_rows).clamp(1.0, cap) * (values * 4.0 + 2.0 * NODE_BYTES)
    };
    // A Q-function's leaf: its outputs, and with trends their block (the
    // centre and box of its rows, slopes and target range).
    let inputs = match p.budget_mode {
        BudgetMode::Axis => d,
        BudgetMode::Feature => d + 1.0,
    };
    let q_values = outputs
        + if p.regressor.leaf_trends {
            3.0 * inputs + outputs * (inputs + 2.0)
        } else {
            0.0
        };
    let q_set: f64 = (0..n_actions)
        .map(|i| forest(batch_count(batch, i) as f64 * rows_per, q_values, q_cap))
        .sum();
    let pi_b_outputs = match p.budget_mode {
        BudgetMode::Axis => 2.0 * a * k,
        BudgetMode::Feature => 2.0 * a,
    };
    let pi_b = if p.algo == Algorithm::Bftq {
        forest(n * rows_per, pi_b_outputs, pi_b_cap)
    } else {
        0.0
    };
    // BFTQ's floor variants, or a Lagrangian model's prices, trained one
    // after the other.
    let variants = match p.algo {
        Algorithm::Lagrange => p.lambdas.len().max(1) as f64,
        _ => 1.0 + p.floors.len() as f64,
    };
    // The batch as read, and its rows grouped by action.
    let data = n * (2.0 * d * f64s + 3.0 * f64s + 1.0) + n * (d * f64s + f64s);
    let targets = n * 2.0 * k * f64s;
    // Per tree growing: its row indices, or the copy of its rows when their
    // size is in the copied range (`COPY_MIN_BYTES..=COPY_BYTES`).
    // A tree grown best first also holds its open nodes' two sums each;
    // one grown on a sample of its rows (`growth_rows_per_leaf`) holds the
    // sample, drawn from every row's index.
    let growing = |rows: f64, outputs: f64, cap: f64| {
        let per_leaf = p.regressor.growth_rows_per_leaf as f64;
        let sampled = per_leaf > 0.0 && per_leaf * cap < rows && !p.regressor.leaf_trends;
        let (rows, drawing) = match sampled {
            true => (per_leaf * cap, rows * 4.0),
            false => (rows, 0.0),
        };
        let copy = rows * (inputs + outputs) * f64s;
        let copied =
            (COPY_MIN_BYTES as f64..=COPY_BYTES as f64).contains(&copy) || (sampled && copy <= COPY_BYTES as f64);
        // The copy holds the targets in single precision.
        let rows_held = drawing
            + if copied {
                rows * (inputs * f64s + outputs * 4.0)
            } else {
                rows * 4.0
            };
        let open = if rows / p.regressor.min_leaf.max(1) as f64 > cap {
            cap * 2.0 * outputs * f64s
        } else {
            0.0
        };
        threads * (rows_held + open)
    };
    // The Q-values of a chunk of next states (twice, and the two folds',
    // when cross-fitting), and of a chunk of states with their π/b targets.
    let chunk = n.min(CHUNK_ROWS as f64) * (a * 2.0 * k * f64s) * if p.cross_fit { 4.0 } else { 1.0 };
    let policy_chunk = n.min(CHUNK_STATES as f64) * (a * 2.0 * k + k * 2.0 * a + 2.0 * k) * f64s;
    let feature_rows = |rows: f64| match p.budget_mode {
        BudgetMode::Axis => 0.0,
        BudgetMode::Feature => rows * k * (d + 1.0) * f64s,
    };
    // The earlier variants' forests stay while the next one trains.
    let kept = (variants - 1.0) * (q_set + pi_b);
    // Fitting one action's Q: the current set, the new one, the action's
    // regression targets and the trees being grown; cross-fitting keeps
    // the two folds' sets beside the new one.
    // Value forests (`value_min_leaf`): as many sets beside them, of
    // leaves as much smaller.
    let value_sets = match p.value_min_leaf {
        0 => 0.0,
        v => (if p.cross_fit { 2.0 } else { 1.0 }) * (p.regressor.min_leaf.max(1) as f64 / v as f64).max(1.0),
    };
    let q_sets = if p.cross_fit { 3.0 } else { 2.0 } + value_sets;
    // With `split_budgets`, the trees grow on a copy of the scored
    // outputs alone (the share `scored` of them), beside the targets.
    let scored = match (p.budget_mode, p.regressor.split_budgets) {
        (BudgetMode::Axis, s) if s >= 2 && (s as f64) < k => s as f64 / k,
        _ => 1.0,
    };
    let scored_copy = |rows: f64, outputs: f64| {
        if scored < 1.0 {
            rows * outputs * scored * f64s
        } else {
            0.0
        }
    };
    let q_fit = data
        + targets
        + chunk
        + q_sets * q_set
        + largest * 2.0 * k * f64s
        + scored_copy(largest, outputs)
        + feature_rows(largest)
        + growing(largest * rows_per, outputs * scored, q_cap)
        + kept;
    // Fitting π and b: the final Q-functions, the π/b targets and trees.
    let pi_fit = data
        + q_set
        + n * k * 2.0 * a * f64s
        + scored_copy(n, pi_b_outputs)
        + policy_chunk
        + feature_rows(n)
        + growing(n * rows_per, pi_b_outputs * scored, pi_b_cap)
        + pi_b
        + kept;
    // Saving: every forest, and the file's bytes.
    let all = variants * (q_set + pi_b);
    let save = data + 2.0 * all;
    let (stage, peak) = [
        ("fitting the Q-functions", q_fit),
        ("fitting π and b", pi_fit),
        ("saving", save),
    ]
    .into_iter()
    .fold(("", 0.0), |best, (s, v)| if v > best.1 { (s, v) } else { best });
    MemoryEstimate {
        bytes: (BASE_BYTES + peak) as u64,
        stage,
    }
}

fn batch_count(batch: &Batch, action: usize) -> usize {
    batch.actions.iter().filter(|&&a| a == action).count()
}

fn batch_largest_action(batch: &Batch, n_actions: usize) -> usize {
    (0..n_actions).map(|a| batch_count(batch, a)).max().unwrap_or(0)
}
