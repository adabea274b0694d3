//! The LP's randomised, time-dependent policy and its simulation in the
//! continuous world.

use rayon::prelude::*;

use super::lattice::{Lattice, MOVES};
use super::lp::LpModel;
use crate::env::{DONT_MOVE, Env, World};
use crate::eval::{BudgetResult, Episode};
use crate::rng::Rng;

/// States whose occupation probability is below this get no policy of their
/// own: the LP solver's round-off (about 1e-9 absolute) would dominate
/// `x / occupation` there. The simulation plays the policy of the nearest
/// occupied state instead.
pub const OCCUPANCY_FLOOR: f64 = 1e-7;

/// `pi(a | t, s) = x[t][s][a] / sum_a x[t][s][a]`, with `dont_move` taking
/// the mass that stops, on the lattice states occupied at each step.
#[derive(Debug, Clone)]
pub struct LatticePolicy {
    lattice: Lattice,
    /// `probs[t][s]`: the action probabilities (by action index) where `s` is occupied at `t`.
    probs: Vec<Vec<Option<[f64; 3]>>>,
    /// `occupation[t][s]`: the probability of being at `s` at step `t` and not stopped.
    occupation: Vec<Vec<f64>>,
    /// Lattice states with a policy at each step (the start state excluded).
    occupied: Vec<Vec<usize>>,
}

/// One simulation: the statistics, and how often the snapped state had no
/// policy of its own.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub result: BudgetResult,
    /// Fraction of the steps played where the nearest lattice state was not
    /// occupied by the LP solution, so the policy of the nearest occupied
    /// state was used (or `dont_move` if none was occupied at that step).
    pub fallback_rate: f64,
}

impl LatticePolicy {
    /// The policy of an LP solution `x` of `model` (built on `lattice`).
    pub fn new(lattice: &Lattice, model: &LpModel, x: &[f64]) -> LatticePolicy {
        let horizon = lattice.horizon();
        let n_rows = lattice.n_states() + 1;
        let mut occupation = vec![vec![0.0; n_rows]; horizon];
        if let Some(first) = occupation.first_mut() {
            first[lattice.start_state()] = 1.0;
        }
        for (&(t, s, k), &xj) in model.variables().iter().zip(x) {
            if t + 1 >= horizon || xj == 0.0 {
                continue;
            }
            if let Some(tr) = lattice.transition(s, MOVES[k].0) {
                for &(s2, p) in &tr.next {
                    occupation[t + 1][s2] += p * xj;
                }
            }
        }
        let mut probs = vec![vec![None; n_rows]; horizon];
        let mut occupied = vec![Vec::new(); horizon];
        for t in 0..horizon {
            for s in 0..n_rows {
                let occ = occupation[t][s];
                if occ < OCCUPANCY_FLOOR {
                    continue;
                }
                let mut p = [0.0; 3];
                for (k, m) in MOVES.iter().enumerate() {
                    p[m.0] = model.variable(t, s, k).map_or(0.0, |j| x[j] / occ);
                }
                let moving: f64 = MOVES.iter().map(|m| p[m.0]).sum();
                if moving > 1.0 {
                    MOVES.iter().for_each(|m| p[m.0] /= moving);
                } else {
                    p[DONT_MOVE] = 1.0 - moving;
                }
                probs[t][s] = Some(p);
                if s < lattice.n_states() {
                    occupied[t].push(s);
                }
            }
        }
        LatticePolicy {
            lattice: lattice.clone(),
            probs,
            occupation,
            occupied,
        }
    }

    /// The action probabilities at lattice state `s` (or the start state) at
    /// step `t`, if the LP occupies it.
    pub fn probabilities(&self, t: usize, s: usize) -> Option<[f64; 3]> {
        self.probs.get(t)?.get(s).copied().flatten()
    }

    /// The occupation probability of `s` at step `t`.
    pub fn occupation(&self, t: usize, s: usize) -> f64 {
        self.occupation.get(t).and_then(|o| o.get(s)).copied().unwrap_or(0.0)
    }

    /// The action probabilities at continuous state `p` at step `t`, and
    /// whether a fallback was needed.
    pub fn decide(&self, t: usize, p: [f64; 2]) -> ([f64; 3], bool) {
        const STOP: [f64; 3] = [0.0, 0.0, 1.0];
        if t == 0 {
            let start = self.lattice.start_state();
            return self.probabilities(0, start).map_or((STOP, true), |q| (q, false));
        }
        let s = self.lattice.snap(p);
        if let Some(q) = self.probabilities(t, s) {
            return (q, false);
        }
        let n = self.lattice.points_per_axis() as i64;
        let d2 = |a: usize| {
            let (dx, dy) = ((a as i64 % n) - (s as i64 % n), (a as i64 / n) - (s as i64 / n));
            dx * dx + dy * dy
        };
        let nearest = self
            .occupied
            .get(t)
            .and_then(|o| o.iter().copied().min_by_key(|&a| d2(a)));
        let q = nearest.and_then(|a| self.probabilities(t, a)).unwrap_or(STOP);
        (q, true)
    }

    /// Plays `episodes` episodes of this policy in the continuous `world`
    /// (which must be the lattice's world), episode `e` drawing from
    /// `Rng::stream(seed, e)`: the same seed gives the same episodes at
    /// every budget (common random numbers) and on any thread count.
    /// `episodes` must be at least 1.
    pub fn simulate(&self, world: &World, budget: f64, episodes: usize, seed: u64) -> Simulation {
        let runs: Vec<(Episode, usize)> = (0..episodes as u64)
            .into_par_iter()
            .map(|e| {
                let mut rng = Rng::stream(seed, e);
                let mut state = world.start();
                let mut ep = Episode::empty();
                let mut fallbacks = 0;
                for t in 0..world.horizon() {
                    let (p, fell_back) = self.decide(t, [state[0], state[1]]);
                    fallbacks += usize::from(fell_back);
                    let action = rng.categorical(&p);
                    let step = world.step(&state, action, &mut rng);
                    ep.reward += step.reward;
                    ep.cost += step.cost;
                    ep.length += 1;
                    state = step.next_state;
                    if step.done {
                        break;
                    }
                }
                ep.last_state = state;
                (ep, fallbacks)
            })
            .collect();
        let steps: usize = runs.iter().map(|(e, _)| e.length).sum();
        let fallbacks: usize = runs.iter().map(|(_, f)| f).sum();
        let eps: Vec<Episode> = runs.into_iter().map(|(e, _)| e).collect();
        Simulation {
            result: BudgetResult::of(budget, &eps),
            fallback_rate: fallbacks as f64 / steps.max(1) as f64,
        }
    }
}
