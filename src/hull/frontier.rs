//! Hull construction and SOLVE.

use std::cmp::Ordering;

/// One (Q_c, Q_r) point: what playing `action` with budget `budget` costs and earns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub q_c: f64,
    pub q_r: f64,
    pub action: usize,
    pub budget: f64,
}

/// How the budget relates to the hull.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feasibility {
    /// The budget lies between two hull points (or on one): the mixture meets it.
    Feasible,
    /// Every point costs more than the budget: the cheapest point is played.
    Infeasible,
    /// The budget is at or beyond the most rewarding point, which is played alone.
    BeyondHull,
}

/// The SOLVE output: play `top` with probability `p_top`, else `bottom`.
/// When one point is played alone, `bottom == top` and `p_top == 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixture {
    pub bottom: Point,
    pub top: Point,
    pub p_top: f64,
    pub feasibility: Feasibility,
}

impl Mixture {
    fn single(p: Point, feasibility: Feasibility) -> Self {
        Mixture {
            bottom: p,
            top: p,
            p_top: 1.0,
            feasibility,
        }
    }

    /// The mixture's expected Q_r.
    pub fn q_r(&self) -> f64 {
        (1.0 - self.p_top) * self.bottom.q_r + self.p_top * self.top.q_r
    }

    /// The mixture's expected Q_c.
    pub fn q_c(&self) -> f64 {
        (1.0 - self.p_top) * self.bottom.q_c + self.p_top * self.top.q_c
    }

    /// The two ends with their probabilities (the bottom first).
    pub fn ends(&self) -> [(Point, f64); 2] {
        [(self.bottom, 1.0 - self.p_top), (self.top, self.p_top)]
    }
}

/// The upper concave frontier of a point cloud, in increasing Q_c (and Q_r).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Hull {
    points: Vec<Point>,
}

fn by_cost_then_reward(a: &Point, b: &Point) -> Ordering {
    a.q_c
        .total_cmp(&b.q_c)
        .then(b.q_r.total_cmp(&a.q_r))
        .then(a.budget.total_cmp(&b.budget))
        .then(a.action.cmp(&b.action))
}

/// True when `b` is on or below the segment from `a` to `c` (with a.q_c < b.q_c < c.q_c).
pub(super) fn not_above(a: &Point, b: &Point, c: &Point) -> bool {
    (b.q_c - a.q_c) * (c.q_r - a.q_r) - (b.q_r - a.q_r) * (c.q_c - a.q_c) >= 0.0
}

impl Hull {
    /// The hull of `points` (which it sorts in place; any order, any length).
    ///
    /// Points with a non-finite coordinate are ignored. The rule:
    /// 1. sort by Q_c, then Q_r descending, then budget and action ascending;
    /// 2. keep a point only if its Q_r beats every point of lower or equal Q_c
    ///    (this drops dominated points, and of equal points keeps the one with
    ///    the smallest budget);
    /// 3. build the upper concave chain, popping points on or below the chord
    ///    of their neighbours (collinear points go). The chain ends at the
    ///    most rewarding point.
    pub fn build(points: &mut [Point]) -> Hull {
        let mut hull = Hull::default();
        hull.rebuild(points);
        hull
    }

    /// Like [`Hull::build`], reusing this hull's allocation.
    pub fn rebuild(&mut self, points: &mut [Point]) {
        // The order (`total_cmp` on the costs, rewards and budgets, then the
        // action) is total: only bit-identical points compare equal, so any
        // sort gives the same sequence; the stable one merges the runs that
        // each action's points, rising with the budget, mostly already are
        // (training's hull+SOLVE in 0.6-0.7x the time: docs/performance.md).
        points.sort_by(by_cost_then_reward);
        self.points.clear();
        let mut best_r = f64::NEG_INFINITY;
        for p in points.iter() {
            if !(p.q_c.is_finite() && p.q_r.is_finite()) || p.q_r <= best_r {
                continue;
            }
            best_r = p.q_r;
            while self.points.len() >= 2 {
                let n = self.points.len();
                if not_above(&self.points[n - 2], &self.points[n - 1], p) {
                    self.points.pop();
                } else {
                    break;
                }
            }
            self.points.push(*p);
        }
    }

    /// Cuts the hull at the first segment whose slope, the reward it buys
    /// per unit of expected cost, is below `floor`: SOLVE then never buys
    /// reward at less than that price, and a budget past the last point kept
    /// is left unspent (the budget stays an upper bound). `floor <= 0` keeps
    /// the whole hull.
    pub fn price_floor(&mut self, floor: f64) {
        if floor > 0.0 {
            let keep = self
                .points
                .windows(2)
                .position(|w| w[1].q_r - w[0].q_r < floor * (w[1].q_c - w[0].q_c))
                .map_or(self.points.len(), |i| i + 1);
            self.points.truncate(keep);
        }
    }

    /// The hull points, cheapest first.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// True when no finite point was given.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// SOLVE: the best mixture of two hull points whose expected Q_c is at
    /// most `budget`.
    ///
    /// Let `i` be the first hull point with Q_c > budget. `i == 0`: nothing is
    /// affordable, the cheapest point is played and the mixture is flagged
    /// [`Feasibility::Infeasible`]. `i == len`: the budget reaches past the
    /// most rewarding point, which is played with its own budget. Otherwise
    /// `H[i-1]` and `H[i]` are mixed with `p_top = (β - c_bot) / (c_top - c_bot)`,
    /// which spends the budget exactly.
    ///
    /// # Panics
    /// On an empty hull (a hull of at least one finite point is the caller's
    /// invariant: Q-functions predict finite values).
    pub fn solve(&self, budget: f64) -> Mixture {
        let h = &self.points;
        assert!(!h.is_empty(), "SOLVE on an empty hull");
        let i = h.partition_point(|p| p.q_c <= budget);
        if i == 0 {
            Mixture::single(h[0], Feasibility::Infeasible)
        } else if i == h.len() {
            Mixture::single(h[i - 1], Feasibility::BeyondHull)
        } else {
            let (bot, top) = (h[i - 1], h[i]);
            let p_top = (budget - bot.q_c) / (top.q_c - bot.q_c);
            Mixture {
                bottom: bot,
                top,
                p_top: p_top.clamp(0.0, 1.0),
                feasibility: Feasibility::Feasible,
            }
        }
    }

    /// The frontier's (Q_r, Q_c) at `budget` without building a [`Mixture`]:
    /// what the Bellman targets of BFTQ need.
    pub fn value_at(&self, budget: f64) -> (f64, f64) {
        let m = self.solve(budget);
        (m.q_r(), m.q_c())
    }
}
