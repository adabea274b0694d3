//! The pair of Q-functions (Q_r, Q_c), one budget model per action.

use serde::{Deserialize, Serialize};

use super::BudgetModel;
use crate::hull::Point;

/// Q_r and Q_c for every action at every grid budget.
///
/// Predictions are laid out per state as `[action][grid budget][q_r, q_c]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QFunctions {
    per_action: Vec<BudgetModel>,
    /// Every Q_c read is the trees' mean plus this many times their spread
    /// ([`QFunctions::with_cost_kappa`]). Not in the policy's record: the
    /// training settings carry it (`cost_kappa`), and a model file with it
    /// set has a format of its own.
    #[serde(skip)]
    cost_kappa: f64,
}

/// Reusable buffers for [`QFunctions::predict`].
#[derive(Debug, Default)]
pub struct QScratch {
    one: Vec<f64>,
    aug: Vec<f64>,
}

impl QFunctions {
    /// Wraps one fitted model per action (each with 2 outputs per budget).
    pub fn new(per_action: Vec<BudgetModel>) -> Self {
        QFunctions {
            per_action,
            cost_kappa: 0.0,
        }
    }

    /// The same trees refitted on new targets, action by action:
    /// `rows(a)` are action `a`'s states (the rows its trees were grown on)
    /// and `targets(a)` their new targets.
    pub fn refit<'a>(
        &self,
        grid: &[f64],
        rows: impl Fn(usize) -> crate::regressor::Rows<'a>,
        targets: impl Fn(usize) -> Vec<f64>,
    ) -> QFunctions {
        let per_action = self
            .per_action
            .iter()
            .enumerate()
            .map(|(a, m)| m.refit(rows(a), &targets(a), grid))
            .collect();
        QFunctions {
            per_action,
            cost_kappa: self.cost_kappa,
        }
    }

    /// The same Q-functions read with Q_c as an upper bound: the trees'
    /// mean plus `kappa` times their standard deviation at the state and
    /// budget (0: the mean, the paper's Q_c). SOLVE, the zero-budget rule
    /// and the decisions' `expected_cost` all read this bound, so that where
    /// the trees disagree on the cost, an action is taken for costlier.
    pub fn with_cost_kappa(mut self, kappa: f64) -> Self {
        self.cost_kappa = kappa;
        self
    }

    /// The κ of [`QFunctions::with_cost_kappa`].
    pub fn cost_kappa(&self) -> f64 {
        self.cost_kappa
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.per_action.len()
    }

    /// The per-action models.
    pub fn models(&self) -> &[BudgetModel] {
        &self.per_action
    }

    /// Values per state (`n_actions * k * 2`).
    pub fn block_len(&self, k: usize) -> usize {
        self.per_action.len() * k * 2
    }

    /// Predicts every action at every grid budget for each row of `states`
    /// into `out`, resized to `n * n_actions * k * 2`.
    pub fn predict(&self, states: &[f64], state_dim: usize, grid: &[f64], out: &mut Vec<f64>, s: &mut QScratch) {
        let kappa = self.cost_kappa;
        let (n, k, a_n) = (states.len() / state_dim, grid.len(), self.per_action.len());
        out.resize(n * a_n * k * 2, 0.0);
        if n == 1 {
            // One state (serving): each action's block is contiguous.
            for (model, dst) in self.per_action.iter().zip(out.chunks_exact_mut(k * 2)) {
                model.predict_grid_bound(states, grid, dst, &mut s.aug, kappa);
            }
            return;
        }
        s.one.resize(n * k * 2, 0.0);
        for (a, model) in self.per_action.iter().enumerate() {
            model.predict_grid_bound(states, grid, &mut s.one, &mut s.aug, kappa);
            for i in 0..n {
                let dst = (i * a_n + a) * k * 2;
                out[dst..dst + k * 2].copy_from_slice(&s.one[i * k * 2..(i + 1) * k * 2]);
            }
        }
    }

    /// Predicts one action's (q_r, q_c) grid for each row of `states` into
    /// `out`, resized to `n * k * 2`.
    pub fn predict_action(
        &self,
        action: usize,
        states: &[f64],
        state_dim: usize,
        grid: &[f64],
        out: &mut Vec<f64>,
        s: &mut QScratch,
    ) {
        out.resize(states.len() / state_dim * grid.len() * 2, 0.0);
        self.per_action[action].predict_grid_bound(states, grid, out, &mut s.aug, self.cost_kappa);
    }

    /// One action's (q_r, q_c) at grid budgets `j` and `j + 1` for one state
    /// into `out` (4 values): [`BudgetModel::predict_pair`], with Q_c read as
    /// [`QFunctions::predict`] reads it.
    pub fn predict_pair(&self, action: usize, state: &[f64], grid: &[f64], j: usize, out: &mut [f64]) {
        self.per_action[action].predict_pair_bound(state, grid, j, out, self.cost_kappa);
    }

    /// Every action at every grid budget for one state, as
    /// [`QFunctions::predict`] lays them out, from the leaves' means and
    /// linear trends ([`BudgetModel::predict_trends`]; Q_c as the mean
    /// reads it, with no bound).
    pub fn predict_trends(&self, state: &[f64], grid: &[f64], out: &mut Vec<f64>) {
        let k = grid.len();
        out.resize(self.per_action.len() * k * 2, 0.0);
        for (model, dst) in self.per_action.iter().zip(out.chunks_exact_mut(k * 2)) {
            model.predict_trends(state, grid, dst);
        }
    }

    /// [`QFunctions::predict_trends`] for each row of `states` into `out`,
    /// laid out as [`QFunctions::predict`] lays them out (`n * n_actions *
    /// k * 2`).
    pub fn predict_trends_rows(&self, states: &[f64], state_dim: usize, grid: &[f64], out: &mut Vec<f64>) {
        let block = self.block_len(grid.len());
        out.resize(states.len() / state_dim * block, 0.0);
        let mut one = Vec::with_capacity(block);
        for (state, dst) in states.chunks_exact(state_dim).zip(out.chunks_exact_mut(block)) {
            self.predict_trends(state, grid, &mut one);
            dst.copy_from_slice(&one);
        }
    }

    /// Sets the leaves' trends read from a model file: per action, per
    /// tree.
    pub(crate) fn set_trends(&mut self, trends: Vec<Vec<Vec<f32>>>) -> Result<(), String> {
        if trends.len() != self.per_action.len() {
            return Err(format!(
                "leaf trends for {} actions of {}",
                trends.len(),
                self.per_action.len()
            ));
        }
        self.per_action
            .iter_mut()
            .zip(trends)
            .try_for_each(|(m, t)| m.set_trends(t))
    }

    /// True when the leaves hold linear trends.
    pub fn has_trends(&self) -> bool {
        self.per_action.iter().any(|m| m.forest().has_trends())
    }

    /// Checks models read from a file.
    pub(crate) fn validate(&self, state_dim: usize, n_actions: usize, k: usize) -> Result<(), String> {
        if self.per_action.len() != n_actions {
            return Err(format!(
                "{} Q-function models for {n_actions} actions",
                self.per_action.len()
            ));
        }
        self.per_action.iter().try_for_each(|m| m.validate(state_dim, k, 2))
    }
}

/// The (Q_c, Q_r) points of one state's prediction block, for the hull.
pub fn hull_points(block: &[f64], grid: &[f64], points: &mut Vec<Point>) {
    let k = grid.len();
    points.clear();
    for (j, pair) in block.chunks_exact(2).enumerate() {
        points.push(Point {
            q_r: pair[0],
            q_c: pair[1],
            action: j / k,
            budget: grid[j % k],
        });
    }
}
