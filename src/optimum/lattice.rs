//! The discretised world: a lattice of states, the landing distribution of
//! each move from each lattice state, and the Lagrangian dynamic programme
//! used as an independent check of the LP.

use super::OptimumError;
use super::gauss::landing_1d;
use crate::env::World;

/// Transition probabilities below this are dropped (and the row is
/// renormalised): it keeps the LP sparse. Measured on the paper's 5x5 world
/// at spacing 0.25: 1e-13 instead changes the LP values by less than 1e-6,
/// with 35% more non-zeros and twice the solve time.
pub const MIN_TRANSITION: f64 = 1e-9;

/// The largest number of lattice points per axis accepted. The LP's solve
/// time grows about as the cube of the number of states (see the module
/// docs): 101 points per axis is already far beyond what solves in a day.
pub const MAX_POINTS_PER_AXIS: usize = 101;

/// The largest number of sub-lattice points per axis (`intervals *
/// subsamples + 1`): the goal and hole test keeps one entry per sub-lattice
/// point, the square of this.
pub const MAX_SUB_POINTS_PER_AXIS: usize = 2001;

/// The largest odd sub-sampling factor accepted.
pub const MAX_SUBSAMPLES: usize = 51;

/// The two moves, as (action index, dx, dy); `dont_move` is the LP's slack.
pub(crate) const MOVES: [(usize, f64, f64); 2] =
    [(crate::env::MOVE_RIGHT, 1.0, 0.0), (crate::env::MOVE_BOTTOM, 0.0, 1.0)];

/// What a landing point is: tested goal first, as in docs/formats.md §2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Goal,
    Hole,
    Free,
}

/// The outcome distribution of one move from one lattice state.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// `(lattice state, probability)` of landing on a non-terminal point
    /// that snaps to that state, in increasing state order.
    pub next: Vec<(usize, f64)>,
    /// Probability of landing in the goal: the expected reward.
    pub reward: f64,
    /// Probability of landing in a hole and not in the goal: the expected cost.
    pub cost: f64,
}

/// A finite-horizon MDP on a square lattice approximating a [`World`].
///
/// States are the `points^2` lattice points `(ix h, iy h)`, index
/// `iy * points + ix`, plus one extra state, [`Lattice::start_state`], for
/// the exact (continuous) start of an episode.
///
/// A move from state `s` lands, per coordinate, on a finer *sub-lattice* of
/// spacing `h / subsamples` (Gaussian mass of each sub-cell, the clipped
/// tails lumped onto the border points, which are exactly 0 and `size - 1`
/// as the clipping makes them). Each sub-point is tested against the goal
/// and the holes as the continuous world tests a landing point; a
/// non-terminal sub-point continues from the lattice state nearest to it.
/// With `subsamples == 1` the terminal test is made at the lattice points
/// themselves; a larger odd factor measures the discs' areas more finely
/// without adding LP variables. The factor is odd so that sub-cells never
/// straddle two lattice cells.
#[derive(Debug, Clone)]
pub struct Lattice {
    points: usize,
    spacing: f64,
    subsamples: usize,
    pub(super) horizon: usize,
    /// `rows[s][k]` is the transition of move `MOVES[k]` from state `s`.
    pub(super) rows: Vec<[Transition; 2]>,
    /// For each step `t < horizon`, the states that can be occupied then.
    reachable: Vec<Vec<usize>>,
}

impl Lattice {
    /// The lattice of `world` with spacing close to `spacing`: the number of
    /// intervals per axis is `round((size - 1) / spacing)` (at least 1), and
    /// the spacing actually used is `(size - 1)` divided by it (see
    /// [`Lattice::spacing`]). `subsamples` must be odd, 1 to 51.
    pub fn new(world: &World, spacing: f64, subsamples: usize) -> Result<Lattice, OptimumError> {
        world.validate().map_err(|e| OptimumError::World(e.to_string()))?;
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(OptimumError::invalid(
                "spacing",
                format!("must be a finite number > 0, found {spacing}"),
            ));
        }
        if subsamples == 0 || subsamples.is_multiple_of(2) || subsamples > MAX_SUBSAMPLES {
            return Err(OptimumError::invalid(
                "subsamples",
                format!("must be an odd integer from 1 to {MAX_SUBSAMPLES}, found {subsamples}"),
            ));
        }
        let extent = world.max_coord();
        let intervals = (extent / spacing).round().max(1.0);
        if intervals + 1.0 > MAX_POINTS_PER_AXIS as f64 {
            return Err(OptimumError::invalid(
                "spacing",
                format!(
                    "{spacing} gives {intervals} intervals per axis on a world of size {}; \
                     at most {} are supported",
                    world.size,
                    MAX_POINTS_PER_AXIS - 1
                ),
            ));
        }
        let intervals = intervals as usize;
        let points = intervals + 1;
        let h = extent / intervals as f64;
        let sub_points = intervals * subsamples + 1;
        if sub_points > MAX_SUB_POINTS_PER_AXIS {
            return Err(OptimumError::invalid(
                "subsamples",
                format!(
                    "{subsamples} sub-samples of {intervals} intervals give {sub_points} sub-lattice points \
                     per axis; at most {MAX_SUB_POINTS_PER_AXIS} are supported"
                ),
            ));
        }
        let g = h / subsamples as f64;
        let sigma = world.noise_std;

        // The kind of every sub-lattice point, and the lattice state of each
        // sub-lattice coordinate (subsamples is odd: no ties).
        let kinds: Vec<Kind> = (0..sub_points * sub_points)
            .map(|i| {
                let p = [(i % sub_points) as f64 * g, (i / sub_points) as f64 * g];
                if world.goal.contains(p) {
                    Kind::Goal
                } else if world.holes.iter().any(|d| d.contains(p)) {
                    Kind::Hole
                } else {
                    Kind::Free
                }
            })
            .collect();
        let coarse: Vec<usize> = (0..sub_points).map(|u| (u + subsamples / 2) / subsamples).collect();

        // 1-D landing tables for each lattice coordinate, without and with the +1.
        let table = |c: f64, delta: f64| landing_1d(c, delta, sigma, g, sub_points);
        let tables: Vec<[Vec<(usize, f64)>; 2]> = (0..points)
            .map(|i| [table(i as f64 * h, 0.0), table(i as f64 * h, 1.0)])
            .collect();

        let n_states = points * points;
        let mut scratch = vec![0.0; n_states];
        let mut row = |xs: &[(usize, f64)], ys: &[(usize, f64)]| -> Transition {
            let (mut reward, mut cost) = (0.0, 0.0);
            for &(v, pv) in ys {
                for &(u, pu) in xs {
                    let w = pu * pv;
                    match kinds[v * sub_points + u] {
                        Kind::Goal => reward += w,
                        Kind::Hole => cost += w,
                        Kind::Free => scratch[coarse[v] * points + coarse[u]] += w,
                    }
                }
            }
            let mut next = Vec::new();
            for (s, m) in scratch.iter_mut().enumerate() {
                if *m >= MIN_TRANSITION {
                    next.push((s, *m));
                }
                *m = 0.0;
            }
            let drop = |m: f64| if m >= MIN_TRANSITION { m } else { 0.0 };
            let (reward, cost) = (drop(reward), drop(cost));
            let total = reward + cost + next.iter().map(|(_, m)| m).sum::<f64>();
            for entry in &mut next {
                entry.1 /= total;
            }
            Transition {
                next,
                reward: reward / total,
                cost: cost / total,
            }
        };

        let mut rows = Vec::with_capacity(n_states + 1);
        for s in 0..n_states {
            let (ix, iy) = (s % points, s / points);
            rows.push([row(&tables[ix][1], &tables[iy][0]), row(&tables[ix][0], &tables[iy][1])]);
        }
        let [x, y] = world.start;
        rows.push([row(&table(x, 1.0), &table(y, 0.0)), row(&table(x, 0.0), &table(y, 1.0))]);

        let mut reachable = Vec::with_capacity(world.horizon);
        reachable.push(vec![n_states]);
        let mut seen = vec![false; n_states];
        while reachable.len() < world.horizon {
            seen.iter_mut().for_each(|b| *b = false);
            let last = reachable.last().map(Vec::as_slice).unwrap_or_default();
            for &s in last {
                for t in &rows[s] {
                    for &(s2, _) in &t.next {
                        seen[s2] = true;
                    }
                }
            }
            let now: Vec<usize> = (0..n_states).filter(|&s| seen[s]).collect();
            if now.is_empty() {
                break;
            }
            reachable.push(now);
        }

        Ok(Lattice {
            points,
            spacing: h,
            subsamples,
            horizon: world.horizon,
            rows,
            reachable,
        })
    }

    /// Lattice points per axis.
    pub fn points_per_axis(&self) -> usize {
        self.points
    }

    /// The spacing actually used: `(size - 1) / (points_per_axis - 1)`.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// The sub-sampling factor of the terminal test.
    pub fn subsamples(&self) -> usize {
        self.subsamples
    }

    /// Steps of an episode (the world's horizon).
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of lattice states, `points_per_axis^2` (the start state not counted).
    pub fn n_states(&self) -> usize {
        self.points * self.points
    }

    /// The index of the exact start state (the only state at step 0).
    pub fn start_state(&self) -> usize {
        self.n_states()
    }

    /// The coordinates of lattice state `s` (`s < n_states()`).
    pub fn point(&self, s: usize) -> [f64; 2] {
        [
            (s % self.points) as f64 * self.spacing,
            (s / self.points) as f64 * self.spacing,
        ]
    }

    /// The lattice state nearest to the continuous point `p`.
    pub fn snap(&self, p: [f64; 2]) -> usize {
        let last = self.points - 1;
        let index = |v: f64| ((v / self.spacing).round().max(0.0) as usize).min(last);
        index(p[1]) * self.points + index(p[0])
    }

    /// The transition of `action` (0 = move_right, 1 = move_bottom) from
    /// state `s` (a lattice state or the start state); `None` for
    /// `dont_move` or an index out of range.
    pub fn transition(&self, s: usize, action: usize) -> Option<&Transition> {
        let k = MOVES.iter().position(|m| m.0 == action)?;
        self.rows.get(s).map(|r| &r[k])
    }

    /// The states that can be occupied at step `t` (sorted); empty past the
    /// last step anything can be occupied.
    pub fn reachable(&self, t: usize) -> &[usize] {
        self.reachable.get(t).map(Vec::as_slice).unwrap_or_default()
    }

    /// All `(step, states)` with something reachable.
    pub(crate) fn reachable_steps(&self) -> &[Vec<usize>] {
        &self.reachable
    }

    /// The Lagrangian dual bound of the budgeted problem:
    /// `max over policies of E[reward - lambda cost] + lambda budget`,
    /// computed by backward dynamic programming over the time-expanded
    /// lattice (`dont_move` is worth 0). For every `lambda >= 0` it is an
    /// upper bound of the LP value at `budget`, and its minimum over
    /// `lambda` equals it (LP duality): an independent check of the LP.
    pub fn lagrangian_bound(&self, lambda: f64, budget: f64) -> f64 {
        let mut next = vec![0.0; self.rows.len()];
        let mut now = vec![0.0; self.rows.len()];
        for _ in 0..self.horizon {
            for (s, v) in now.iter_mut().enumerate() {
                let q = |t: &Transition| {
                    t.reward - lambda * t.cost + t.next.iter().map(|&(s2, p)| p * next[s2]).sum::<f64>()
                };
                *v = self.rows[s].iter().map(q).fold(0.0, f64::max);
            }
            std::mem::swap(&mut now, &mut next);
        }
        next[self.start_state()] + lambda * budget
    }
}
