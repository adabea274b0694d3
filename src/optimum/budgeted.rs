//! BFTQ's Bellman recursion with the true transition probabilities of a
//! lattice MDP: what its policies reach at cost ≤ β with no estimation
//! error, set beside the constrained-MDP optimum of the LP on the same
//! lattice.
//!
//! A budgeted policy decides at (state, budget) and passes a budget on with
//! the action, before the next state is known (docs/formats.md §4: "the episode's
//! budget becomes `next_budget`"): every outcome of the move continues with
//! that same budget. BFTQ's SOLVE then spends all of it wherever it buys any
//! reward at all. The LP's optimum may instead give each outcome its own
//! budget, more where going on is cheap and none where it is nearly
//! hopeless, so at low budgets it earns more for the same expected cost.
//! This module computes BFTQ's recursion exactly, by backward induction
//! over (step, state, grid budget) with SOLVE on the upper concave hull of
//! each state's (Q_c, Q_r) points, with no regression error; optionally
//! with a *price floor*: past the start, a state never buys reward at less
//! than `floor` per unit of expected cost, and leaves the rest of its budget
//! unspent (the budget stays an upper bound).

use super::lattice::{Lattice, Transition};
use crate::hull::{Hull, Point};

/// `(reward, cost)` from `start` at each of `budgets` of BFTQ's recursion
/// over `horizon` steps of the MDP whose state `s` has the two move
/// transitions `rows[s]` (the third action, stopping, earns and costs
/// nothing and ends the episode).
///
/// A move played with grid budget `β_j` continues at every non-terminal
/// outcome with `β_j` (`grid` sorted, from 0); a state's value at a budget
/// is SOLVE's mixture of two such points, on its hull cut where the slope
/// falls below `floor` (0: the whole hull, BFTQ's SOLVE). The start is
/// solved at each of `budgets` exactly, on its whole hull.
///
/// A finer or longer grid is not always better here: SOLVE spends whatever
/// budget it is handed wherever it buys any reward, so more budgets to pass
/// on can also mean more spent for almost nothing in nearly hopeless
/// states, which a parent state then pays for (on the paper's world at
/// lattice spacing 0.25, grid 0.01 up to 1 gives 0.6290 at β = 0.2, up to
/// 0.5 gives 0.6306). The
/// floor is the remedy.
fn budgeted_values(
    rows: &[[Transition; 2]],
    start: usize,
    horizon: usize,
    grid: &[f64],
    floor: f64,
    budgets: &[f64],
) -> Vec<(f64, f64)> {
    if horizon == 0 {
        return vec![(0.0, 0.0); budgets.len()];
    }
    let k = grid.len();
    // `next[s * k + j]`: (reward, cost) of SOLVE at state s, budget grid[j],
    // with the steps after this one; nothing is left after the horizon.
    let mut next = vec![(0.0, 0.0); rows.len() * k];
    let mut now = next.clone();
    let mut points = Vec::with_capacity(2 * k + 1);
    let mut hull = Hull::default();
    for _ in 1..horizon {
        for (s, moves) in rows.iter().enumerate() {
            state_points(moves, &next, grid, &mut points);
            hull.rebuild(&mut points);
            hull.price_floor(floor);
            for (j, &b) in grid.iter().enumerate() {
                now[s * k + j] = hull.value_at(b);
            }
        }
        std::mem::swap(&mut now, &mut next);
    }
    state_points(&rows[start], &next, grid, &mut points);
    hull.rebuild(&mut points);
    budgets.iter().map(|&b| hull.value_at(b)).collect()
}

/// One state's points into `points`: stopping, and each move at each grid
/// budget valued with `next` (the values one step later).
fn state_points(moves: &[Transition; 2], next: &[(f64, f64)], grid: &[f64], points: &mut Vec<Point>) {
    let k = grid.len();
    points.clear();
    points.push(Point {
        q_r: 0.0,
        q_c: 0.0,
        action: moves.len(),
        budget: 0.0,
    });
    for (action, t) in moves.iter().enumerate() {
        for (j, &budget) in grid.iter().enumerate() {
            let (mut q_r, mut q_c) = (t.reward, t.cost);
            for &(s2, p) in &t.next {
                let (v_r, v_c) = next[s2 * k + j];
                q_r += p * v_r;
                q_c += p * v_c;
            }
            points.push(Point {
                q_r,
                q_c,
                action,
                budget,
            });
        }
    }
}

impl Lattice {
    /// `(reward, cost)` from the start at each of `budgets` of BFTQ's
    /// Bellman recursion with this lattice's exact transitions: every
    /// outcome of a move continues with the budget the move passed on,
    /// chosen among `grid`, and SOLVE spends it (with `floor > 0`, never at
    /// less than `floor` reward per unit of cost past the start; see
    /// [`self`](super::budgeted)). Each of its policies is a feasible policy of
    /// the lattice's constrained MDP, whose optimum the LP is, so the LP is
    /// at least as high; with `floor = 0` the difference is what BFTQ's
    /// formulation gives up with no estimation error (undiscounted, on this
    /// lattice and this grid).
    pub fn budgeted_values(&self, grid: &[f64], floor: f64, budgets: &[f64]) -> Vec<(f64, f64)> {
        budgeted_values(&self.rows, self.start_state(), self.horizon, grid, floor, budgets)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn terminal(reward: f64, cost: f64) -> Transition {
        Transition {
            next: Vec::new(),
            reward,
            cost,
        }
    }

    /// The hand-worked case. From the start S (state 0) either move lands
    /// on A (state 1) or B (state 2) with probability 1/2 each, earning and
    /// costing nothing. At A a move reaches the goal w.p. 0.9 and falls
    /// w.p. 0.1; at B it is 0.5 and 0.5; both end the episode. Two steps.
    ///
    /// Budgeted: going from S with budget β' leaves β' at both A and B. At A
    /// the best with β' ≤ 0.1 is to move w.p. β'/0.1 (reward 9β'), at B w.p.
    /// β'/0.5 (reward β'): from S, reward (9β' + β')/2 = 5β' for cost β',
    /// so V(β) = 5β up to β = 0.1 (then slope 1: cost (0.1 + β')/2,
    /// reward (0.9 + β')/2). V(0.05) = 0.25, V(0.1) = 0.5, V(0.3) = 0.7.
    ///
    /// Constrained (each outcome its own budget): spend everything at A
    /// first (9 reward per cost), V(β) = 9β up to β = 0.05, then 0.45 +
    /// (β - 0.05): V(0.05) = 0.45, V(0.1) = 0.5. The budgeted policy gets
    /// 0.25 where the constrained one gets 0.45, and they meet at 0.1.
    fn hand_rows() -> Vec<[Transition; 2]> {
        let go = Transition {
            next: vec![(1, 0.5), (2, 0.5)],
            reward: 0.0,
            cost: 0.0,
        };
        vec![
            [go.clone(), go],
            [terminal(0.9, 0.1), terminal(0.9, 0.1)],
            [terminal(0.5, 0.5), terminal(0.5, 0.5)],
        ]
    }

    #[test]
    fn budgeted_values_match_the_hand_computation() {
        let grid: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
        let cases = [
            (0.0, 0.0, 0.0),
            (0.05, 0.25, 0.05),
            (0.07, 0.35, 0.07),
            (0.1, 0.5, 0.1),
            (0.3, 0.7, 0.3),
            (0.5, 0.7, 0.3),
        ];
        let budgets: Vec<f64> = cases.iter().map(|c| c.0).collect();
        let v = budgeted_values(&hand_rows(), 0, 2, &grid, 0.0, &budgets);
        for ((b, want_r, want_c), (r, c)) in cases.into_iter().zip(v) {
            assert!(
                (r - want_r).abs() < 1e-12 && (c - want_c).abs() < 1e-12,
                "β {b}: ({r}, {c})"
            );
        }
    }

    #[test]
    fn one_step_short_of_the_goal_nothing_is_earned() {
        // With one step the start's moves only reach A or B: no reward.
        let v = budgeted_values(&hand_rows(), 0, 1, &[0.0, 0.5, 1.0], 0.0, &[0.0, 0.3, 1.0]);
        assert_eq!(v, vec![(0.0, 0.0); 3]);
        assert_eq!(
            budgeted_values(&hand_rows(), 0, 0, &[0.0, 1.0], 0.0, &[0.5]),
            vec![(0.0, 0.0)]
        );
    }

    #[test]
    fn a_coarse_grid_loses_the_chord() {
        // Grid {0, 0.2}: at A budget 0.2 buys the move (0.9, 0.1), at B a
        // 0.4 chance of it (0.2, 0.2), so going from S with 0.2 is the point
        // (reward 0.55, cost 0.15). At budget 0.1 SOLVE mixes it with
        // stopping, 2/3 of the way: reward 0.3667 against 0.5 on the fine
        // grid; at 0.2 the point is played alone and 0.05 is left unspent.
        let v = budgeted_values(&hand_rows(), 0, 2, &[0.0, 0.2], 0.0, &[0.1, 0.2]);
        assert!(
            (v[0].0 - 0.55 * 2.0 / 3.0).abs() < 1e-12 && (v[0].1 - 0.1).abs() < 1e-12,
            "{v:?}"
        );
        assert!((v[1].0 - 0.55).abs() < 1e-12 && (v[1].1 - 0.15).abs() < 1e-12, "{v:?}");
    }

    #[test]
    fn a_price_floor_reaches_the_constrained_optimum_of_the_hand_case() {
        // Floor 2: B's move buys reward at 1 per unit of cost, so B never
        // moves; A's buys it at 9. Going from S with β' ≤ 0.1 now costs
        // β'/2 (only A spends) and earns 9β'/2: V(β) = 9β up to 0.05, the
        // constrained optimum (0.45 at 0.05), where the floorless recursion
        // gets 0.25. Past 0.05 B's budget is never used: V stays 0.45.
        let grid: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
        let v = budgeted_values(&hand_rows(), 0, 2, &grid, 2.0, &[0.025, 0.05, 0.3]);
        let want = [(0.225, 0.025), (0.45, 0.05), (0.45, 0.05)];
        for ((r, c), (wr, wc)) in v.into_iter().zip(want) {
            assert!(
                (r - wr).abs() < 1e-12 && (c - wc).abs() < 1e-12,
                "({r}, {c}) vs ({wr}, {wc})"
            );
        }
    }
}
