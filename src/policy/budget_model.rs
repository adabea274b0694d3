//! A regressor over (state, budget) for the grid budgets, in either budget mode.

use serde::{Deserialize, Serialize};

use crate::params::BudgetMode;
use crate::regressor::{Forest, Rows, ValidForestParams};

/// The outputs (of `k` blocks of `m`) that choose the splits when `budgets`
/// of the `k` grid budgets do (0: all), evenly spaced from the first to the
/// last.
fn scored_outputs(k: usize, m: usize, budgets: usize) -> Vec<usize> {
    if budgets == 0 || budgets >= k || k < 2 {
        return (0..k * m).collect();
    }
    let mut js: Vec<usize> = (0..budgets)
        .map(|i| ((i * (k - 1)) as f64 / (budgets - 1) as f64).round() as usize)
        .collect();
    js.dedup();
    js.iter().flat_map(|&j| j * m..(j + 1) * m).collect()
}

/// `m` outputs for every state and every budget of a `k`-point grid.
///
/// Targets and predictions share one layout: for each state, `k` blocks of
/// `m` values, grid budget `β_0` first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BudgetModel {
    mode: BudgetMode,
    state_dim: usize,
    k: usize,
    m: usize,
    forest: Forest,
}

impl BudgetModel {
    /// Fits on `states` (`n x d`) with `targets` (`n x k x m`).
    ///
    /// - [`BudgetMode::Feature`]: each state is duplicated over the grid as
    ///   the row `[s, β_j]`, with `m` outputs (the paper's augmentation).
    /// - [`BudgetMode::Axis`]: one row per state, `k * m` outputs.
    pub fn fit(
        mode: BudgetMode,
        params: &ValidForestParams,
        states: Rows<'_>,
        targets: &[f64],
        grid: &[f64],
        m: usize,
        seed: u64,
    ) -> BudgetModel {
        let (d, k) = (states.cols, grid.len());
        debug_assert_eq!(targets.len(), states.len() * k * m);
        let forest = match mode {
            BudgetMode::Axis => {
                let scored = scored_outputs(k, m, params.get().split_budgets);
                params.fit_scored(states, Rows::new(targets, k * m), seed, &scored)
            }
            BudgetMode::Feature => {
                let x = augment(states.data, d, grid);
                params.fit(Rows::new(&x, d + 1), Rows::new(targets, m), seed)
            }
        };
        BudgetModel {
            mode,
            state_dim: d,
            k,
            m,
            forest,
        }
    }

    /// The same trees with their leaves refitted on `states` (`n x d`, the
    /// rows they were grown on) and new `targets` (`n x k x m`): each leaf
    /// the mean of the targets of the rows that reach it, the splits kept.
    pub fn refit(&self, states: Rows<'_>, targets: &[f64], grid: &[f64]) -> BudgetModel {
        let (d, k, m) = (states.cols, grid.len(), self.m);
        debug_assert_eq!(targets.len(), states.len() * k * m);
        let forest = match self.mode {
            BudgetMode::Axis => self.forest.refit(states, Rows::new(targets, k * m)),
            BudgetMode::Feature => {
                let x = augment(states.data, d, grid);
                self.forest.refit(Rows::new(&x, d + 1), Rows::new(targets, m))
            }
        };
        BudgetModel {
            mode: self.mode,
            state_dim: self.state_dim,
            k: self.k,
            m: self.m,
            forest,
        }
    }

    /// Predicts every grid budget for every state of `states` (`n x d`) into
    /// `out` (`n x k x m`). `scratch` holds the augmented rows of the feature
    /// mode between calls, so repeated calls do not allocate.
    pub fn predict_grid(&self, states: &[f64], grid: &[f64], out: &mut [f64], scratch: &mut Vec<f64>) {
        self.predict_grid_bound(states, grid, out, scratch, 0.0);
    }

    /// [`BudgetModel::predict_grid`] with `kappa` times the trees' spread
    /// added to every odd output ([`Forest::predict_bound_into`]): the
    /// costs of a Q-function's `[q_r, q_c]` pairs.
    pub fn predict_grid_bound(
        &self,
        states: &[f64],
        grid: &[f64],
        out: &mut [f64],
        scratch: &mut Vec<f64>,
        kappa: f64,
    ) {
        match self.mode {
            BudgetMode::Axis => self.forest.predict_bound_into(states, out, kappa),
            BudgetMode::Feature => {
                augment_into(states, self.state_dim, grid, scratch);
                self.forest.predict_bound_into(scratch, out, kappa);
            }
        }
    }

    /// Predicts grid budgets `j` and `j + 1` for one state into `out`
    /// (`2 x m`): the same values as [`BudgetModel::predict_grid`] there, at
    /// a fraction of the work (the serving path reads two budgets).
    ///
    /// # Panics
    /// If `j + 1` is not a grid index or `out` is not `2 * m` long.
    pub fn predict_pair(&self, state: &[f64], grid: &[f64], j: usize, out: &mut [f64]) {
        self.predict_pair_bound(state, grid, j, out, 0.0);
    }

    /// [`BudgetModel::predict_pair`] with `kappa` times the trees' spread
    /// added to every odd output, as [`BudgetModel::predict_grid_bound`].
    ///
    /// # Panics
    /// As [`BudgetModel::predict_pair`], and with `kappa > 0` if `m` is odd.
    pub fn predict_pair_bound(&self, state: &[f64], grid: &[f64], j: usize, out: &mut [f64], kappa: f64) {
        assert!(j + 1 < self.k && out.len() == 2 * self.m, "grid pair out of range");
        match self.mode {
            BudgetMode::Axis => self.forest.predict_row_range_bound(state, j * self.m, out, kappa),
            BudgetMode::Feature => {
                let mut x = Vec::with_capacity(2 * (self.state_dim + 1));
                for &b in &grid[j..j + 2] {
                    x.extend_from_slice(state);
                    x.push(b);
                }
                self.forest.predict_bound_into(&x, out, kappa);
            }
        }
    }

    /// Predicts every grid budget for one state into `out` (`k x m`) from
    /// the leaves' means and linear trends ([`Forest::predict_row_trends`]);
    /// without trends, [`BudgetModel::predict_grid`]'s values.
    pub fn predict_trends(&self, state: &[f64], grid: &[f64], out: &mut [f64]) {
        match self.mode {
            BudgetMode::Axis => self.forest.predict_row_trends(state, out),
            BudgetMode::Feature => {
                let mut x = state.to_vec();
                x.push(0.0);
                for (&b, dst) in grid.iter().zip(out.chunks_exact_mut(self.m)) {
                    x[self.state_dim] = b;
                    self.forest.predict_row_trends(&x, dst);
                }
            }
        }
    }

    /// Sets the trees' leaf trends read from a model file, one per tree.
    pub(crate) fn set_trends(&mut self, trends: Vec<Vec<f32>>) -> Result<(), String> {
        self.forest.set_trends(trends)
    }

    /// The largest magnitude output `j` (of the `m`) takes with a zero
    /// budget at any state: exact in the axis mode (the zero budget's
    /// outputs are leaf values of their own), an upper bound in the feature
    /// mode (a leaf may hold the zero budget with others).
    ///
    /// # Panics
    /// If `j >= m`.
    pub fn zero_budget_bound(&self, j: usize) -> f64 {
        assert!(j < self.m, "output out of range");
        self.forest.output_bound(j)
    }

    /// Grid size.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Outputs per grid budget.
    pub fn m(&self) -> usize {
        self.m
    }

    /// The budget mode.
    pub fn mode(&self) -> BudgetMode {
        self.mode
    }

    /// The underlying forest.
    pub fn forest(&self) -> &Forest {
        &self.forest
    }

    /// Checks a model read from a file.
    pub(crate) fn validate(&self, state_dim: usize, k: usize, m: usize) -> Result<(), String> {
        if self.state_dim != state_dim || self.k != k || self.m != m {
            return Err(format!(
                "a budget model has shape (d={}, k={}, m={}), expected (d={state_dim}, k={k}, m={m})",
                self.state_dim, self.k, self.m
            ));
        }
        match self.mode {
            BudgetMode::Axis => self.forest.validate(state_dim, k * m),
            BudgetMode::Feature => self.forest.validate(state_dim + 1, m),
        }
    }
}

fn augment(states: &[f64], d: usize, grid: &[f64]) -> Vec<f64> {
    let mut x = Vec::new();
    augment_into(states, d, grid, &mut x);
    x
}

/// Rows `[s_i, β_j]` for every state `i` and grid budget `j`, in that order.
fn augment_into(states: &[f64], d: usize, grid: &[f64], x: &mut Vec<f64>) {
    x.clear();
    x.reserve(states.len() / d * grid.len() * (d + 1));
    for s in states.chunks_exact(d) {
        for &b in grid {
            x.extend_from_slice(s);
            x.push(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::scored_outputs;

    #[test]
    fn the_scored_budgets_are_spread_from_the_first_to_the_last() {
        // 21 budgets, 6 scored: 0, 4, 8, 12, 16, 20, two outputs each.
        let s = scored_outputs(21, 2, 6);
        assert_eq!(s, [0, 1, 8, 9, 16, 17, 24, 25, 32, 33, 40, 41]);
        // 5 budgets, 3 scored: 0, 2, 4 (of 3 outputs each).
        assert_eq!(scored_outputs(5, 3, 3), [0, 1, 2, 6, 7, 8, 12, 13, 14]);
        // 0, or as many as the grid: every output.
        assert_eq!(scored_outputs(3, 2, 0), [0, 1, 2, 3, 4, 5]);
        assert_eq!(scored_outputs(3, 2, 7), [0, 1, 2, 3, 4, 5]);
    }
}
