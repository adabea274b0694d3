//! What a zero budget may play, the same rule in training and serving.
//!
//! A zero budget is a promise to spend nothing. An action is *free* when
//! its Q_c with a zero budget is 0 at every state: every leaf of its cost
//! model there is 0, which the trainer makes exactly the actions whose cost
//! was 0 in every row of the batch (a zero budget plays only free actions,
//! so their cost-to-go with a zero budget is 0 too). A leaf's average of
//! zero costs says nothing of a rare cost its few rows did not draw, so an
//! action that was ever seen to cost something is never played with a zero
//! budget while a free one exists. A batch without a free action falls back
//! on the actions whose Q_c with a zero budget is 0 at the state, and
//! without any, on the cheapest action (infeasible).

use super::QFunctions;

/// A cost estimate at most this is no cost: the trees' averages of zero
/// costs come out within a few ulps of 0, either side.
pub(crate) const ZERO_COST: f64 = 1e-12;

impl QFunctions {
    /// Per action: whether it is free (its Q_c with a zero budget is 0 at
    /// every state).
    pub fn free_actions(&self) -> Vec<bool> {
        self.models()
            .iter()
            .map(|m| m.zero_budget_bound(1) <= ZERO_COST)
            .collect()
    }
}

/// The actions a zero budget may play at a state whose `(Q_r, Q_c)` with a
/// zero budget are `q` (by action), given the `free` actions; and the one
/// with the most Q_r among them (ties: the lowest index). `None` when none
/// may be played: then the second value is the cheapest action (ties: the
/// most Q_r, then the lowest index), to be played as infeasible.
pub(crate) fn zero_budget_actions(q: &[(f64, f64)], free: &[bool]) -> (Option<Vec<usize>>, usize) {
    let n = q.len();
    let mut safe: Vec<usize> = (0..n).filter(|&a| free.get(a).copied().unwrap_or(false)).collect();
    if safe.is_empty() {
        safe = (0..n).filter(|&a| q[a].1 <= ZERO_COST).collect();
    }
    let first_best = |better: &dyn Fn(usize, usize) -> bool, among: &mut dyn Iterator<Item = usize>| {
        among
            .fold(None, |best: Option<usize>, a| match best {
                Some(b) if !better(a, b) => Some(b),
                _ => Some(a),
            })
            .unwrap_or(0)
    };
    if safe.is_empty() {
        let cheaper = |a: usize, b: usize| q[a].1 < q[b].1 || (q[a].1 == q[b].1 && q[a].0 > q[b].0);
        return (None, first_best(&cheaper, &mut (0..n)));
    }
    let richer = |a: usize, b: usize| q[a].0 > q[b].0;
    let best = first_best(&richer, &mut safe.iter().copied());
    (Some(safe), best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_free_action_wins_over_one_whose_estimate_happens_to_be_zero() {
        // Action 0 estimates no cost here and more reward, but is not free
        // (it cost something somewhere in the batch); action 2 is free.
        let q = [(0.4, 0.0), (0.6, 0.2), (0.0, 0.0)];
        assert_eq!(zero_budget_actions(&q, &[false, false, true]), (Some(vec![2]), 2));
        // Two free actions: the richer plays.
        let q = [(0.3, 0.0), (0.6, 0.2), (0.1, 0.0)];
        assert_eq!(zero_budget_actions(&q, &[true, false, true]), (Some(vec![0, 2]), 0));
    }

    #[test]
    fn without_a_free_action_the_states_zero_estimates_then_the_cheapest_play() {
        let q = [(0.4, 0.0), (0.6, 0.2), (0.5, 1e-13)];
        assert_eq!(zero_budget_actions(&q, &[false; 3]), (Some(vec![0, 2]), 2));
        // Nothing costs nothing: the cheapest, the richer of two as cheap.
        let q = [(0.4, 0.3), (0.6, 0.1), (0.7, 0.1)];
        assert_eq!(zero_budget_actions(&q, &[false; 3]), (None, 2));
        assert_eq!(zero_budget_actions(&q, &[]), (None, 2));
    }
}
