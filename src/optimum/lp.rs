//! The constrained-MDP linear programme over occupation measures (Altman
//! 1999, Ch. 3-4), time-expanded over the finite horizon.
//!
//! Variables: `x[t][s][k] >= 0`, the probability of being at lattice state
//! `s` at step `t`, not yet stopped, and playing move `k`. `dont_move` needs
//! no variable: it is the slack of the flow rows, the mass that stops.
//!
//! ```text
//! maximise   sum x[t][s][k] (R(s,k) - COST_TIE_BREAK C(s,k))
//! subject to sum_k x[0][start][k] <= 1
//!            sum_k x[t][s][k] <= sum_{s0,k0} P(s | s0,k0) x[t-1][s0][k0]   t = 1..T-1
//!            sum x[t][s][k] C(s,k) <= budget
//! ```
//!
//! An episode cut by the horizon simply has no variables after `T - 1`.

use good_lp::{Expression, ProblemVariables, Solution, Solver, SolverModel, variable};

use super::lattice::{Lattice, MOVES};

/// The objective is `reward - COST_TIE_BREAK * cost`: among solutions of
/// (nearly) equal reward the one with the least cost is taken. Without it an
/// interior-point solver returns the centre of the optimal face, which
/// mixes in moves that risk a hole for no reward (at the last step, say)
/// and so overstates the cost of the optimum at a slack budget. The reward
/// given up is at most `COST_TIE_BREAK * budget`.
pub const COST_TIE_BREAK: f64 = 1e-5;

/// The LP of a lattice, built once and solved for any budget.
#[derive(Debug, Clone)]
pub struct LpModel {
    /// `(t, s, k)` of each variable.
    vars: Vec<(usize, usize, usize)>,
    /// `first[t][s]`: index of `x[t][s][0]` (then `x[t][s][1]`), if `s` is reachable at `t`.
    first: Vec<Vec<Option<usize>>>,
    reward: Vec<f64>,
    cost: Vec<f64>,
    /// The flow rows, each `(terms, rhs)` meaning `sum coef x <= rhs`.
    flows: Vec<(Vec<(usize, f64)>, f64)>,
}

/// The size of an LP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LpSize {
    pub variables: usize,
    /// Flow rows plus the budget row (the `x >= 0` bounds not counted).
    pub constraints: usize,
    /// Non-zero coefficients of the constraint matrix.
    pub nonzeros: usize,
}

impl LpModel {
    /// The LP of `lattice`.
    pub fn new(lattice: &Lattice) -> LpModel {
        let steps = lattice.reachable_steps();
        let n_rows = lattice.n_states() + 1;
        let mut vars = Vec::new();
        let mut first = Vec::with_capacity(steps.len());
        for (t, states) in steps.iter().enumerate() {
            let mut map = vec![None; n_rows];
            for &s in states {
                map[s] = Some(vars.len());
                for k in 0..MOVES.len() {
                    vars.push((t, s, k));
                }
            }
            first.push(map);
        }
        let transition = |s: usize, k: usize| lattice.transition(s, MOVES[k].0);
        let reward = vars
            .iter()
            .map(|&(_, s, k)| transition(s, k).map_or(0.0, |tr| tr.reward))
            .collect();
        let cost = vars
            .iter()
            .map(|&(_, s, k)| transition(s, k).map_or(0.0, |tr| tr.cost))
            .collect();

        let mut flows = Vec::new();
        for (t, states) in steps.iter().enumerate() {
            // Row index of each state of step t, then the outflow terms.
            let mut row_of = vec![usize::MAX; n_rows];
            let base = flows.len();
            for (i, &s) in states.iter().enumerate() {
                row_of[s] = base + i;
                let terms: Vec<(usize, f64)> = (0..MOVES.len())
                    .filter_map(|k| first[t][s].map(|j| (j + k, 1.0)))
                    .collect();
                flows.push((terms, if t == 0 { 1.0 } else { 0.0 }));
            }
            if t == 0 {
                continue;
            }
            for &s0 in &steps[t - 1] {
                let Some(j0) = first[t - 1][s0] else { continue };
                for k in 0..MOVES.len() {
                    let Some(tr) = transition(s0, k) else { continue };
                    for &(s, p) in &tr.next {
                        if let Some(row) = flows.get_mut(row_of[s]) {
                            row.0.push((j0 + k, -p));
                        }
                    }
                }
            }
        }
        LpModel {
            vars,
            first,
            reward,
            cost,
            flows,
        }
    }

    /// Its size.
    pub fn size(&self) -> LpSize {
        LpSize {
            variables: self.vars.len(),
            constraints: self.flows.len() + 1,
            nonzeros: self.flows.iter().map(|r| r.0.len()).sum::<usize>()
                + self.cost.iter().filter(|c| **c != 0.0).count(),
        }
    }

    /// The index of `x[t][s][k]`, if that variable exists.
    pub fn variable(&self, t: usize, s: usize, k: usize) -> Option<usize> {
        let j = self.first.get(t)?.get(s).copied().flatten()?;
        (k < MOVES.len()).then_some(j + k)
    }

    /// `(t, s, k)` of each variable, in index order.
    pub fn variables(&self) -> &[(usize, usize, usize)] {
        &self.vars
    }

    /// Expected reward of each variable's (state, move).
    pub fn rewards(&self) -> &[f64] {
        &self.reward
    }

    /// Expected cost of each variable's (state, move).
    pub fn costs(&self) -> &[f64] {
        &self.cost
    }

    /// Solves the LP with `budget` (`None`: no budget row) using `solver`,
    /// a good_lp solver function such as `good_lp::clarabel`. Returns the
    /// values of the variables, negative round-off clipped to 0.
    pub fn solve_with<S: Solver>(&self, budget: Option<f64>, solver: S) -> Result<Vec<f64>, String> {
        let mut problem_vars = ProblemVariables::new();
        let x = problem_vars.add_vector(variable().min(0.0), self.vars.len());
        let mut objective = Expression::with_capacity(self.vars.len());
        for ((v, r), c) in x.iter().zip(&self.reward).zip(&self.cost) {
            let w = r - COST_TIE_BREAK * c;
            if w != 0.0 {
                objective.add_mul(w, *v);
            }
        }
        let mut model = problem_vars.maximise(objective).using(solver);
        for (terms, rhs) in &self.flows {
            let mut e = Expression::with_capacity(terms.len());
            for &(j, c) in terms {
                e.add_mul(c, x[j]);
            }
            model.add_constraint(e.leq(*rhs));
        }
        if let Some(b) = budget {
            let mut e = Expression::with_capacity(self.vars.len());
            for (v, c) in x.iter().zip(&self.cost) {
                if *c != 0.0 {
                    e.add_mul(*c, *v);
                }
            }
            model.add_constraint(e.leq(b));
        }
        let solution = model.solve().map_err(|e| e.to_string())?;
        Ok(x.iter().map(|v| solution.value(*v).max(0.0)).collect())
    }

    /// `(sum x R, sum x C)`.
    pub fn value(&self, x: &[f64]) -> (f64, f64) {
        let dot = |w: &[f64]| w.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        (dot(&self.reward), dot(&self.cost))
    }
}
