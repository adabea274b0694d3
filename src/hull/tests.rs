//! Hand-computed hull and SOLVE cases, and properties checked by brute force.

use super::*;
use proptest::prelude::*;

fn pt(q_c: f64, q_r: f64, action: usize, budget: f64) -> Point {
    Point {
        q_c,
        q_r,
        action,
        budget,
    }
}

fn coords(h: &Hull) -> Vec<(f64, f64)> {
    h.points().iter().map(|p| (p.q_c, p.q_r)).collect()
}

#[test]
fn fig1_risky_vs_safe() {
    // Paper Fig. 1: safe = (0, 0), risky = (1, 10), each repeated over a grid.
    let mut pts: Vec<Point> = (0..5)
        .flat_map(|k| {
            let b = k as f64 * 0.25;
            [pt(0.0, 0.0, 0, b), pt(1.0, 10.0, 1, b)]
        })
        .collect();
    let h = Hull::build(&mut pts);
    assert_eq!(coords(&h), vec![(0.0, 0.0), (1.0, 10.0)]);
    // Among equal points the smallest budget is kept.
    assert_eq!(h.points()[0].budget, 0.0);
    assert_eq!(h.points()[1].budget, 0.0);
    let m = h.solve(0.5);
    assert_eq!(m.feasibility, Feasibility::Feasible);
    assert_eq!((m.bottom.action, m.top.action), (0, 1));
    assert!((m.p_top - 0.5).abs() < 1e-12);
    assert!((m.q_r() - 5.0).abs() < 1e-12);
    assert!((h.solve(0.25).q_r() - 2.5).abs() < 1e-12);
}

#[test]
fn fig3_state_s0() {
    // Paper Fig. 3 at s0 with an exact Q: a0 -> (2, 10) for every budget;
    // a1 -> (1 + min(b, 2), 2 + 4.5 min(b, 2)) over the grid 0, 0.5, ..., 5.
    let mut pts = Vec::new();
    for k in 0..=10 {
        let b = k as f64 * 0.5;
        let m = b.min(2.0);
        pts.push(pt(2.0, 10.0, 0, b));
        pts.push(pt(1.0 + m, 2.0 + 4.5 * m, 1, b));
    }
    let h = Hull::build(&mut pts);
    assert_eq!(coords(&h), vec![(1.0, 2.0), (2.0, 10.0), (3.0, 11.0)]);
    assert_eq!(h.points()[0].budget, 0.0);
    assert_eq!(h.points()[2].budget, 2.0); // the smallest budget reaching (3, 11)
    let m = h.solve(1.5);
    assert!((m.q_r() - 6.0).abs() < 1e-12);
    assert_eq!((m.bottom.action, m.top.action, m.p_top), (1, 0, 0.5));
    assert!((h.solve(2.5).q_r() - 10.5).abs() < 1e-12);
    let beyond = h.solve(3.0);
    assert_eq!(beyond.feasibility, Feasibility::BeyondHull);
    assert_eq!((beyond.top.action, beyond.top.budget, beyond.q_r()), (1, 2.0, 11.0));
    let below = h.solve(0.99);
    assert_eq!(below.feasibility, Feasibility::Infeasible);
    assert_eq!((below.top.q_c, below.top.q_r), (1.0, 2.0));
}

#[test]
fn dominated_collinear_and_duplicates() {
    let mut pts = vec![
        pt(0.0, 0.0, 0, 0.0),
        pt(0.5, 0.5, 1, 0.0), // collinear with (0,0)-(1,1): popped
        pt(1.0, 1.0, 1, 0.5),
        pt(1.0, 1.0, 2, 0.0), // equal point, smaller budget: kept instead
        pt(1.5, 0.9, 2, 1.0), // dominated (more cost, less reward)
        pt(2.0, 1.5, 0, 1.0),
        pt(0.2, -1.0, 1, 0.0), // dominated by (0, 0)
        pt(2.0, 1.2, 1, 1.0),  // same cost, less reward
    ];
    let h = Hull::build(&mut pts);
    assert_eq!(coords(&h), vec![(0.0, 0.0), (1.0, 1.0), (2.0, 1.5)]);
    assert_eq!((h.points()[1].action, h.points()[1].budget), (2, 0.0));
}

#[test]
fn equal_cost_keeps_the_highest_reward() {
    let mut pts = vec![pt(1.0, 1.0, 0, 0.0), pt(1.0, 3.0, 1, 0.0), pt(1.0, 2.0, 2, 0.0)];
    let h = Hull::build(&mut pts);
    assert_eq!(coords(&h), vec![(1.0, 3.0)]);
    assert_eq!(h.solve(1.0).feasibility, Feasibility::BeyondHull);
    assert_eq!(h.solve(0.5).feasibility, Feasibility::Infeasible);
}

#[test]
fn single_action_over_budgets_mixes_itself() {
    // One action whose value grows concavely with its budget.
    let mut pts: Vec<Point> = [0.0, 1.0, 2.0].iter().map(|&b| pt(b, (1.0 + b).ln(), 0, b)).collect();
    let h = Hull::build(&mut pts);
    assert_eq!(h.points().len(), 3);
    let m = h.solve(1.5);
    assert_eq!((m.bottom.action, m.top.action), (0, 0));
    assert_eq!((m.bottom.budget, m.top.budget), (1.0, 2.0));
    assert!((m.p_top - 0.5).abs() < 1e-12);
    assert!((m.q_c() - 1.5).abs() < 1e-12);
}

#[test]
fn budget_on_a_hull_point_plays_it_alone_in_effect() {
    let mut pts = vec![pt(0.0, 0.0, 0, 0.0), pt(1.0, 2.0, 1, 0.0), pt(2.0, 3.0, 1, 1.0)];
    let h = Hull::build(&mut pts);
    let m = h.solve(1.0);
    assert_eq!(m.feasibility, Feasibility::Feasible);
    assert_eq!(m.p_top, 0.0);
    assert_eq!(m.bottom.q_c, 1.0);
    assert_eq!((m.q_r(), m.q_c()), (2.0, 1.0));
}

#[test]
fn a_price_floor_cuts_the_hull_where_reward_gets_cheaper_than_it() {
    // Hull (0, 0) -> (1, 4) -> (2, 6) -> (4, 7): slopes 4, 2, 0.5.
    let hull = || {
        Hull::build(&mut [
            pt(0.0, 0.0, 0, 0.0),
            pt(1.0, 4.0, 1, 0.0),
            pt(2.0, 6.0, 1, 0.5),
            pt(4.0, 7.0, 1, 1.0),
        ])
    };
    let cut = |floor: f64| {
        let mut h = hull();
        h.price_floor(floor);
        coords(&h)
    };
    assert_eq!(cut(0.0), coords(&hull()));
    assert_eq!(cut(0.5), coords(&hull())); // slope 0.5 is not below 0.5
    assert_eq!(cut(1.0), vec![(0.0, 0.0), (1.0, 4.0), (2.0, 6.0)]);
    assert_eq!(cut(3.0), vec![(0.0, 0.0), (1.0, 4.0)]);
    assert_eq!(cut(5.0), vec![(0.0, 0.0)]);
    // With floor 3 a budget of 1.5 buys (1, 4) alone and leaves 0.5 unspent.
    let mut h = hull();
    h.price_floor(3.0);
    let m = h.solve(1.5);
    assert_eq!(m.feasibility, Feasibility::BeyondHull);
    assert_eq!((m.q_c(), m.q_r()), (1.0, 4.0));
    // Below the kept part nothing changes: β = 0.5 mixes (0, 0) and (1, 4).
    assert_eq!(h.solve(0.5).q_r(), hull().solve(0.5).q_r());
    let mut empty = Hull::default();
    empty.price_floor(1.0);
    assert!(empty.is_empty());
}

#[test]
fn non_finite_points_are_ignored() {
    let mut pts = vec![
        pt(f64::NAN, 5.0, 0, 0.0),
        pt(0.0, f64::INFINITY, 1, 0.0),
        pt(0.1, 0.2, 2, 0.0),
    ];
    let h = Hull::build(&mut pts);
    assert_eq!(coords(&h), vec![(0.1, 0.2)]);
}

/// The best expected reward reachable within `budget` by any single point or
/// any mixture of two points, by brute force.
fn brute_force_best(points: &[Point], budget: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut offer = |v: f64| best = Some(best.map_or(v, |b: f64| b.max(v)));
    for a in points {
        if a.q_c <= budget {
            offer(a.q_r);
            for b in points {
                if b.q_c > budget {
                    let p = (budget - a.q_c) / (b.q_c - a.q_c);
                    offer(a.q_r + p * (b.q_r - a.q_r));
                }
            }
        }
    }
    best
}

fn cloud() -> impl Strategy<Value = Vec<Point>> {
    prop::collection::vec((0u32..20, -10i32..10, 0usize..3, 0u32..5), 1..30).prop_map(|v| {
        v.into_iter()
            .map(|(c, r, a, b)| pt(c as f64 * 0.1, r as f64 * 0.5, a, b as f64 * 0.25))
            .collect()
    })
}

proptest! {
    #[test]
    fn solve_is_feasible_and_optimal(mut pts in cloud(), budget in 0.0f64..2.5) {
        let original = pts.clone();
        let h = Hull::build(&mut pts);
        let m = h.solve(budget);
        // Hull points are strictly increasing in both coordinates and concave.
        for w in h.points().windows(2) {
            prop_assert!(w[0].q_c < w[1].q_c && w[0].q_r < w[1].q_r);
        }
        for w in h.points().windows(3) {
            // Each point strictly above the chord of its neighbours, by the
            // builder's own (exact) test; the slopes, rounded apart, may tie
            // where that test finds a point 1e-16 above the chord (points on
            // one line at costs 0.1, 0.2 and 0.4).
            prop_assert!(!not_above(&w[0], &w[1], &w[2]), "{:?}", w);
            let s1 = (w[1].q_r - w[0].q_r) / (w[1].q_c - w[0].q_c);
            let s2 = (w[2].q_r - w[1].q_r) / (w[2].q_c - w[1].q_c);
            prop_assert!(s1 >= s2 - 1e-9 * s1.abs().max(1.0), "slopes {} then {}", s1, s2);
        }
        match brute_force_best(&original, budget) {
            Some(best) => {
                prop_assert!(m.feasibility != Feasibility::Infeasible);
                prop_assert!(m.q_c() <= budget + 1e-9, "cost {} > budget {}", m.q_c(), budget);
                prop_assert!(m.q_r() >= best - 1e-9, "solve {} < brute force {}", m.q_r(), best);
            }
            None => {
                prop_assert_eq!(m.feasibility, Feasibility::Infeasible);
                let cheapest = original.iter().map(|p| p.q_c).fold(f64::INFINITY, f64::min);
                prop_assert_eq!(m.q_c(), cheapest);
            }
        }
    }
}
