//! The first step's neighbours (`start_neighbours`): a Lagrangian model's
//! estimates at an episode's start read off the batch rows nearest to it.
//!
//! A tree's leaf holds the mean of its rows' targets, the value at the
//! centre of the box they fill. Episodes often start at the edge of the
//! states (the corner of a grid, a full battery), where a leaf's rows all
//! lie on one side of the start and its mean is a neighbourhood's value,
//! not the start's (docs/quality.md). The table keeps, per action, the
//! batch rows' states and, per price, their last Bellman targets (the ones
//! the final Q-functions were fitted on); the first step reads each
//! price's (Q_r, Q_c) at its greedy action as the mean of the targets of
//! that action's rows nearest to the state (a number of them per action,
//! set by the training), in states divided by their standard deviations
//! over the batch.

use serde::{Deserialize, Serialize};

use crate::params::StartNeighbours;

/// Rows a model keeps for its first step at most: a larger batch keeps
/// every `⌈n / MAX_START_ROWS⌉`-th row of each action (counted in the
/// action's own rows, so that no order of the batch's actions leaves one
/// without rows).
pub const MAX_START_ROWS: usize = 1 << 17;

/// The rows an episode's first step reads its estimates from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartTable {
    /// Per state value, what its differences are divided by: its standard
    /// deviation over the batch (1 where it is 0).
    pub scale: Vec<f64>,
    /// Per action, its rows, in batch order.
    pub actions: Vec<StartRows>,
}

/// One action's rows of a [`StartTable`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartRows {
    /// The rows averaged (at least 1 and at most the rows, 0 without rows).
    pub neighbours: usize,
    /// The rows' states divided by [`StartTable::scale`], row after row.
    pub states: Vec<f32>,
    /// Per price, the rows' last Bellman targets `(r, c)`, row after row.
    pub targets: Vec<Vec<f32>>,
}

impl StartTable {
    /// The table of a batch's states (`n x d`) and actions, with no price
    /// yet ([`StartTable::push_price`] adds each); each action averages
    /// `neighbours.rows` of its batch rows, at most the rows it keeps.
    pub fn new(states: &[f64], d: usize, actions: &[usize], n_actions: usize, neighbours: StartNeighbours) -> Self {
        let n = actions.len();
        let scale: Vec<f64> = (0..d)
            .map(|j| {
                let mean = (0..n).map(|i| states[i * d + j]).sum::<f64>() / n.max(1) as f64;
                let var = (0..n).map(|i| (states[i * d + j] - mean).powi(2)).sum::<f64>() / n.max(1) as f64;
                let sd = var.sqrt();
                if sd > 0.0 && sd.is_finite() { sd } else { 1.0 }
            })
            .collect();
        let mut rows: Vec<StartRows> = (0..n_actions)
            .map(|_| StartRows {
                neighbours: 0,
                states: Vec::new(),
                targets: Vec::new(),
            })
            .collect();
        for i in kept_rows(actions, n_actions) {
            rows[actions[i]]
                .states
                .extend((0..d).map(|j| (states[i * d + j] / scale[j]) as f32));
        }
        let mut count = vec![0; n_actions];
        actions.iter().for_each(|&a| count[a] += 1);
        for (r, &n_a) in rows.iter_mut().zip(&count) {
            r.neighbours = neighbours.rows(n_a).min(r.states.len() / d.max(1));
        }
        StartTable { scale, actions: rows }
    }

    /// Adds the next price's last targets (`n x 2`, `(r, c)` per row of the
    /// batch of [`StartTable::new`], whose `actions` they take again).
    pub fn push_price(&mut self, actions: &[usize], targets: &[f64]) {
        for r in &mut self.actions {
            r.targets
                .push(Vec::with_capacity(r.states.len() / self.scale.len().max(1) * 2));
        }
        for i in kept_rows(actions, self.actions.len()) {
            let t = self.actions[actions[i]].targets.last_mut().expect("pushed above");
            t.extend([targets[2 * i] as f32, targets[2 * i + 1] as f32]);
        }
    }

    /// Shapes and values: `d` state values, `n_actions` actions, `n_prices`
    /// prices' targets for every row, all finite.
    pub fn validate(&self, d: usize, n_actions: usize, n_prices: usize) -> Result<(), String> {
        if d == 0 || self.scale.len() != d || self.scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err("the first step's scales do not fit the states".into());
        }
        if self.actions.len() != n_actions {
            return Err(format!(
                "the first step's rows for {} actions of {n_actions}",
                self.actions.len()
            ));
        }
        for (a, r) in self.actions.iter().enumerate() {
            let n = r.states.len() / d;
            let fits = r.states.len() == n * d
                && r.neighbours <= n
                && (r.neighbours > 0) == (n > 0)
                && r.targets.len() == n_prices
                && r.targets.iter().all(|t| t.len() == 2 * n)
                && r.states.iter().chain(r.targets.iter().flatten()).all(|v| v.is_finite());
            if !fits {
                return Err(format!("the first step's rows of action {a} do not fit"));
            }
        }
        Ok(())
    }

    /// Per price `k`, its estimates `(q_r, q_c)` at `state` for the action
    /// `actions[k]` it plays there: the mean of the targets of that
    /// action's rows nearest to the state (ties by batch order). `None`
    /// where the action has no row.
    pub fn estimates(&self, state: &[f64], actions: &[usize]) -> Vec<Option<(f64, f64)>> {
        let d = self.scale.len();
        let x: Vec<f64> = state.iter().zip(&self.scale).map(|(v, s)| v / s).collect();
        let mut nearest: Vec<Option<Vec<u32>>> = vec![None; self.actions.len()];
        actions
            .iter()
            .enumerate()
            .map(|(k, &a)| {
                let rows = &self.actions[a];
                let near = nearest[a].get_or_insert_with(|| nearest_rows(&rows.states, d, &x, rows.neighbours));
                if near.is_empty() {
                    return None;
                }
                let t = &rows.targets[k];
                let (r, c) = near.iter().fold((0.0, 0.0), |(r, c), &i| {
                    let i = i as usize;
                    (r + f64::from(t[2 * i]), c + f64::from(t[2 * i + 1]))
                });
                let m = near.len() as f64;
                Some((r / m, c / m))
            })
            .collect()
    }

    /// The table's bytes in memory (states and targets), for `bftq inspect`.
    pub fn bytes(&self) -> usize {
        self.actions
            .iter()
            .map(|r| 4 * (r.states.len() + r.targets.iter().map(Vec::len).sum::<usize>()))
            .sum()
    }
}

/// The batch rows a table keeps, in batch order: every one, or of each
/// action every `⌈n / MAX_START_ROWS⌉`-th of its rows.
fn kept_rows(actions: &[usize], n_actions: usize) -> impl Iterator<Item = usize> + '_ {
    let stride = actions.len().div_ceil(MAX_START_ROWS).max(1);
    let mut seen = vec![0usize; n_actions];
    actions.iter().enumerate().filter_map(move |(i, &a)| {
        seen[a] += 1;
        (seen[a] - 1).is_multiple_of(stride).then_some(i)
    })
}

/// The `k` rows of `states` (`d` values each) nearest to `x`, in row order.
fn nearest_rows(states: &[f32], d: usize, x: &[f64], k: usize) -> Vec<u32> {
    let mut dist: Vec<(f64, u32)> = states
        .chunks_exact(d)
        .enumerate()
        .map(|(i, s)| {
            let d2 = s.iter().zip(x).map(|(&v, &y)| (f64::from(v) - y).powi(2)).sum::<f64>();
            (d2, i as u32)
        })
        .collect();
    let k = k.min(dist.len());
    if k == 0 {
        return Vec::new();
    }
    let order = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if k < dist.len() {
        dist.select_nth_unstable_by(k - 1, order);
    }
    let mut near: Vec<u32> = dist[..k].iter().map(|&(_, i)| i).collect();
    near.sort_unstable();
    near
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four rows of two state values and three actions: (0, 0) a0, (2, 0)
    /// a0, (0, 4) a1, (2, 4) a0. x has mean 1 and standard deviation 1, y
    /// mean 2 and deviation 2, so the scaled states are (0, 0), (2, 0),
    /// (0, 2), (2, 2). Price 0's targets (r, c) are (1, 0.1) to (4, 0.4)
    /// by row, price 1's ten times those.
    fn table(neighbours: usize) -> StartTable {
        let neighbours = StartNeighbours::Rows(neighbours);
        let states = [0.0, 0.0, 2.0, 0.0, 0.0, 4.0, 2.0, 4.0];
        let actions = [0, 0, 1, 0];
        let mut t = StartTable::new(&states, 2, &actions, 3, neighbours);
        t.push_price(&actions, &[1.0, 0.1, 2.0, 0.2, 3.0, 0.3, 4.0, 0.4]);
        t.push_price(&actions, &[10.0, 1.0, 20.0, 2.0, 30.0, 3.0, 40.0, 4.0]);
        t
    }

    fn close(got: Option<(f64, f64)>, want: (f64, f64)) -> bool {
        got.is_some_and(|(r, c)| (r - want.0).abs() < 1e-6 && (c - want.1).abs() < 1e-6)
    }

    #[test]
    fn the_first_step_reads_the_mean_target_of_its_actions_nearest_rows() {
        let t = table(2);
        assert_eq!(t.scale, vec![1.0, 2.0]);
        assert_eq!(t.actions[0].states, vec![0.0, 0.0, 2.0, 0.0, 2.0, 2.0]);
        assert_eq!(t.actions[1].states, vec![0.0, 2.0]);
        let per_action: Vec<usize> = t.actions.iter().map(|r| r.neighbours).collect();
        assert_eq!(per_action, [2, 1, 0]);
        t.validate(2, 3, 2).expect("fits");
        // At (0, 0): a0's rows 0 and 1 (squared scaled distances 0 and 4;
        // row 3 is at 8); price 0 reads (1 + 2) / 2, (0.1 + 0.2) / 2.
        // Price 1 plays a1 there: its one row, whatever the setting.
        let e = t.estimates(&[0.0, 0.0], &[0, 1]);
        assert!(close(e[0], (1.5, 0.15)), "{e:?}");
        assert!(close(e[1], (30.0, 3.0)), "{e:?}");
        // At (2, 4), scaled (2, 2): a0's rows 3 and 1 (0 and 4), price 1's
        // targets (40 + 20) / 2. An action without rows has no estimate.
        let e = t.estimates(&[2.0, 4.0], &[2, 0]);
        assert_eq!(e[0], None);
        assert!(close(e[1], (30.0, 3.0)), "{e:?}");
        // At (1, 0), rows 0 and 1 tie at 1 (row 3 at 5): one neighbour is
        // the first in batch order.
        let e = table(1).estimates(&[1.0, 0.0], &[0, 0]);
        assert!(close(e[0], (1.0, 0.1)) && close(e[1], (10.0, 1.0)), "{e:?}");
    }

    #[test]
    fn a_table_that_does_not_fit_is_refused() {
        let t = table(2);
        assert!(t.validate(3, 3, 2).is_err());
        assert!(t.validate(2, 2, 2).expect_err("refused").contains("3 actions of 2"));
        assert!(t.validate(2, 3, 3).expect_err("refused").contains("action 0"));
        let mut short = t.clone();
        short.actions[1].targets[0].pop();
        assert!(short.validate(2, 3, 2).expect_err("refused").contains("action 1"));
        let mut nan = t.clone();
        nan.actions[0].states[0] = f32::NAN;
        assert!(nan.validate(2, 3, 2).is_err());
        let mut zero = t.clone();
        zero.actions[0].neighbours = 0;
        assert!(zero.validate(2, 3, 2).expect_err("refused").contains("action 0"));
        let mut over = t;
        over.actions[1].neighbours = 2;
        assert!(over.validate(2, 3, 2).expect_err("refused").contains("action 1"));
    }

    #[test]
    fn a_large_batch_keeps_every_other_row_past_the_cap() {
        let alike = vec![0; MAX_START_ROWS];
        assert_eq!(kept_rows(&alike, 1).count(), MAX_START_ROWS);
        // One row more: every other row of each action, counted in its own
        // rows, so that actions alternating in the batch both keep rows.
        let alternating: Vec<usize> = (0..=MAX_START_ROWS).map(|i| i % 2).collect();
        let kept: Vec<usize> = kept_rows(&alternating, 2).collect();
        assert_eq!(&kept[..4], &[0, 1, 4, 5]);
        assert_eq!(kept.len(), MAX_START_ROWS / 2 + 1);
        // A table of it: its states and each price's targets stay aligned.
        let states: Vec<f64> = (0..alternating.len()).map(|i| i as f64).collect();
        let targets: Vec<f64> = (0..alternating.len()).flat_map(|i| [i as f64, 0.5]).collect();
        let mut t = StartTable::new(&states, 1, &alternating, 2, StartNeighbours::Auto);
        t.push_price(&alternating, &targets);
        for r in &t.actions {
            let back: Vec<f32> = r
                .states
                .iter()
                .map(|&x| (f64::from(x) * t.scale[0]).round() as f32)
                .collect();
            let rewards: Vec<f32> = r.targets[0].iter().step_by(2).copied().collect();
            assert_eq!(back, rewards);
        }
        // `auto` counts each action's batch rows (65,537 and 65,536: 56 at
        // 10 · (n / 5000)^(2/3)), within the rows it keeps.
        assert_eq!([t.actions[0].neighbours, t.actions[1].neighbours], [56, 56]);
        // A constant state value scales by 1.
        let t = StartTable::new(&[3.0, 3.0], 1, &[0, 0], 1, StartNeighbours::Rows(1));
        assert_eq!(t.scale, vec![1.0]);
        // `auto`: 10 rows at 5,000, as the rows' 2/3 power, at least 1.
        let auto = StartNeighbours::Auto;
        assert_eq!(
            [auto.rows(0), auto.rows(3), auto.rows(5000), auto.rows(40_000)],
            [0, 1, 10, 40]
        );
        assert_eq!(
            [StartNeighbours::Rows(20).rows(7), StartNeighbours::Off.rows(7)],
            [7, 0]
        );
    }
}
