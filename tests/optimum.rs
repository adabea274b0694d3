//! The reference frontier (`bftq::optimum`): the constrained-MDP LP on tiny
//! lattices whose answers are worked out by hand, its agreement with the
//! Lagrangian dynamic programme, and its policy simulated in the
//! continuous world.

#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

use bftq::env::{DONT_MOVE, Disc, MOVE_BOTTOM, MOVE_RIGHT, World};
use bftq::optimum::{Lattice, LatticePolicy, LpModel, OptimumError, OptimumParams, optimum, solve_lp};

/// Phi(1), the standard normal CDF at 1.
const PHI_1: f64 = 0.841_344_746_068_542_9;

fn disc(x: f64, y: f64, radius: f64) -> Disc {
    Disc { center: [x, y], radius }
}

fn world(size: usize, goal: Disc, holes: Vec<Disc>, noise_std: f64, horizon: usize) -> World {
    World {
        size,
        start: [0.0, 0.0],
        goal,
        holes,
        noise_std,
        horizon,
        distractors: 0,
    }
}

/// LP value `(reward, cost)` at `budget`.
fn lp(lattice: &Lattice, model: &LpModel, budget: f64) -> (f64, f64, LatticePolicy) {
    let x = solve_lp(model, Some(budget)).unwrap();
    let (r, c) = model.value(&x);
    (r, c, LatticePolicy::new(lattice, model, &x))
}

/// min over lambda >= 0 of the Lagrangian bound, by golden-section search
/// (the bound is convex in lambda) on [0, 1000].
fn dual_value(lattice: &Lattice, budget: f64) -> f64 {
    let g = |l: f64| lattice.lagrangian_bound(l, budget);
    let (mut a, mut b) = (0.0, 1000.0);
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (c, d) = (b - phi * (b - a), a + phi * (b - a));
        if g(c) <= g(d) {
            b = d;
        } else {
            a = c;
        }
    }
    g(0.5 * (a + b)).min(g(0.0)).min(g(1000.0))
}

/// The 2x2 world of the hand-worked case: lattice points (0,0), (1,0),
/// (0,1), (1,1) with spacing 1, the goal on (1,0) and a hole on (1,1)
/// (radius 0.4: each disc holds only its own lattice point), noise
/// sigma = 0.5, one step.
///
/// With spacing 1 a coordinate lands on 1 when it ends above 0.5. Let
/// q = Phi(0.5 / sigma) = Phi(1). From the start (0,0):
/// - move_right: x ~ N(1, 0.25) lands on 1 w.p. q, y ~ N(0, 0.25) lands on
///   0 w.p. q. Goal (1,0): q^2; hole (1,1): q(1-q); (0,0): q(1-q);
///   (0,1): (1-q)^2.
/// - move_bottom: goal (1,0): (1-q)^2; hole (1,1): q(1-q).
///
/// With one step the LP is: maximise q^2 a + (1-q)^2 b subject to
/// a + b <= 1 and q(1-q)(a + b) <= beta. Both moves cost the same and
/// move_right pays more, so b = 0 and a = min(1, beta / (q(1-q))):
/// V(beta) = min(q^2, beta q / (1-q)), with cost min(beta, q(1-q)). Below
/// the kink the optimal policy is randomised: move_right w.p. a, stop
/// otherwise.
fn hand_world() -> World {
    world(2, disc(1.0, 0.0, 0.4), vec![disc(1.0, 1.0, 0.4)], 0.5, 1)
}

#[test]
fn one_step_transitions_match_the_hand_computation() {
    let lattice = Lattice::new(&hand_world(), 1.0, 1).unwrap();
    assert_eq!(lattice.points_per_axis(), 2);
    assert_eq!(lattice.n_states(), 4);
    let q = PHI_1;
    let start = lattice.start_state();
    let right = lattice.transition(start, MOVE_RIGHT).unwrap();
    assert!((right.reward - q * q).abs() < 1e-12, "{right:?}");
    assert!((right.cost - q * (1.0 - q)).abs() < 1e-12, "{right:?}");
    // Non-terminal landings: (0,0) is state 0, (0,1) is state 2.
    assert_eq!(right.next.len(), 2);
    assert_eq!(right.next[0].0, 0);
    assert!((right.next[0].1 - q * (1.0 - q)).abs() < 1e-12);
    assert_eq!(right.next[1].0, 2);
    assert!((right.next[1].1 - (1.0 - q) * (1.0 - q)).abs() < 1e-12);
    let bottom = lattice.transition(start, MOVE_BOTTOM).unwrap();
    assert!((bottom.reward - (1.0 - q) * (1.0 - q)).abs() < 1e-12, "{bottom:?}");
    assert!((bottom.cost - q * (1.0 - q)).abs() < 1e-12, "{bottom:?}");
    assert!(lattice.transition(start, DONT_MOVE).is_none());
}

#[test]
fn one_step_lp_frontier_matches_the_hand_computation() {
    let lattice = Lattice::new(&hand_world(), 1.0, 1).unwrap();
    let model = LpModel::new(&lattice);
    assert_eq!(model.size().variables, 2);
    let q = PHI_1;
    let kink = q * (1.0 - q);
    for beta in [0.0, 0.02, 0.05, 0.1, kink, 0.2, 0.5, 1.0] {
        let (r, c, policy) = lp(&lattice, &model, beta);
        let want_r = (q * q).min(beta * q / (1.0 - q));
        let want_c = beta.min(kink);
        assert!((r - want_r).abs() < 1e-6, "beta {beta}: reward {r}, want {want_r}");
        assert!((c - want_c).abs() < 1e-6, "beta {beta}: cost {c}, want {want_c}");
        let p = policy.probabilities(0, lattice.start_state()).unwrap();
        let a = (beta / kink).min(1.0);
        assert!((p[MOVE_RIGHT] - a).abs() < 1e-5, "beta {beta}: {p:?}");
        assert!(p[MOVE_BOTTOM].abs() < 1e-5, "beta {beta}: {p:?}");
        assert!((p[DONT_MOVE] - (1.0 - a)).abs() < 1e-5, "beta {beta}: {p:?}");
        assert!((dual_value(&lattice, beta) - want_r).abs() < 1e-6, "beta {beta}");
    }
}

/// A noise-free 3x3 world: the goal at (2,2), a hole at (1,0). The
/// shortest safe paths (BRRB, BRBR, BBRR) take 4 moves; every path starting
/// with move_right falls in the hole. With 4 steps the goal is reached
/// safely at any budget (value 1, cost 0); with 3 it cannot be reached.
#[test]
fn noise_free_world_is_all_or_nothing_by_the_horizon() {
    for (horizon, want) in [(4, 1.0), (3, 0.0), (8, 1.0)] {
        let w = world(3, disc(2.0, 2.0, 0.4), vec![disc(1.0, 0.0, 0.4)], 0.0, horizon);
        let lattice = Lattice::new(&w, 1.0, 1).unwrap();
        let model = LpModel::new(&lattice);
        for beta in [0.0, 0.5] {
            let (r, c, _) = lp(&lattice, &model, beta);
            assert!((r - want).abs() < 1e-6, "horizon {horizon} beta {beta}: {r}");
            // No risk is taken for nothing, even where the budget allows it
            // (up to the solver's tolerance over the cost tie-break).
            assert!(c.abs() < 1e-4, "horizon {horizon} beta {beta}: {c}");
        }
        // The world is deterministic: every simulated episode does exactly that.
        let params = OptimumParams {
            spacing: 1.0,
            subsamples: 1,
            episodes: 200,
            seed: 3,
        };
        let report = optimum(&w, &[0.0], &params).unwrap();
        let sim = &report.points[0].simulated;
        assert!((sim.reward_mean - want).abs() < 1e-12, "{sim:?}");
        assert_eq!(sim.cost_mean, 0.0, "{sim:?}");
        assert_eq!(report.points[0].fallback_rate, 0.0);
    }
}

/// A noisy 3x3 world over several steps: no hand answer, but the LP must
/// equal the minimum of the Lagrangian bound (computed by an independent
/// dynamic programme) and its frontier must be non-decreasing and concave.
#[test]
fn lp_equals_the_lagrangian_dual_and_the_frontier_is_concave() {
    let w = world(3, disc(2.0, 2.0, 0.5), vec![disc(1.0, 1.0, 0.5)], 0.3, 5);
    let lattice = Lattice::new(&w, 0.5, 3).unwrap();
    let model = LpModel::new(&lattice);
    let budgets = [0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0];
    let values: Vec<(f64, f64)> = budgets
        .iter()
        .map(|&b| {
            let (r, c, _) = lp(&lattice, &model, b);
            assert!(c <= b + 1e-7, "beta {b}: cost {c}");
            let dual = dual_value(&lattice, b);
            assert!((r - dual).abs() < 1e-5, "beta {b}: LP {r} vs dual {dual}");
            for l in [0.0, 0.3, 1.0, 3.0, 10.0] {
                assert!(r <= lattice.lagrangian_bound(l, b) + 1e-6, "beta {b} lambda {l}");
            }
            (r, c)
        })
        .collect();
    assert_frontier_shape(&budgets, &values);
    assert!(values[budgets.len() - 1].0 > values[0].0 + 0.1, "{values:?}");
}

fn assert_frontier_shape(budgets: &[f64], values: &[(f64, f64)]) {
    for i in 1..budgets.len() {
        assert!(values[i].0 >= values[i - 1].0 - 1e-6, "not monotone: {values:?}");
    }
    for i in 1..budgets.len() - 1 {
        let (b0, b1, b2) = (budgets[i - 1], budgets[i], budgets[i + 1]);
        let chord = values[i - 1].0 + (values[i + 1].0 - values[i - 1].0) * (b1 - b0) / (b2 - b0);
        assert!(values[i].0 >= chord - 1e-6, "not concave at {b1}: {values:?}");
    }
}

/// One step from the exact start: the lattice's only approximation is the
/// goal and hole test on the sub-lattice (spacing 1/51), so the simulated
/// policy must collect what the LP promises up to Monte Carlo error (2
/// CI half-widths) plus 0.01 for the sub-lattice (the landing density near
/// the rims is below 1 and the rims are about 1.5 long: a band of width
/// 1/51 holds well under 0.03 of mass, and the midpoint test errs both ways).
#[test]
fn simulated_one_step_policy_collects_the_lp_value() {
    let params = OptimumParams {
        spacing: 1.0,
        subsamples: 51,
        episodes: 20_000,
        seed: 11,
    };
    let q = PHI_1;
    let report = optimum(&hand_world(), &[0.0, 0.05, 0.1, 1.0], &params).unwrap();
    for p in &report.points {
        let s = &p.simulated;
        assert_eq!(s.episodes, 20_000);
        assert!(p.lp_cost <= p.budget + 1e-7, "{p:?}");
        assert!(
            (s.reward_mean - p.lp_reward).abs() <= 2.0 * s.reward_ci95 + 0.01,
            "{p:?}"
        );
        assert!((s.cost_mean - p.lp_cost).abs() <= 2.0 * s.cost_ci95 + 0.01, "{p:?}");
        assert!(s.cost_mean <= p.budget + 2.0 * s.cost_ci95 + 0.01, "{p:?}");
        assert_eq!(p.fallback_rate, 0.0);
    }
    // At budget 1 the policy is move_right, and its reward is the
    // probability that the clipped landing point (min(x, 1), max(y, 0)),
    // x ~ N(1, 0.25), y ~ N(0, 0.25), is within 0.4 of (1, 0). With
    // u = 1 - x and v = y (iid N(0, 0.25)): both <= 0 (1/4), one <= 0 and the
    // other in (0, 0.4] (2 * 1/2 * (Phi(0.8) - 1/2)), or both > 0 and
    // u^2 + v^2 <= 0.16 (1/4 * (1 - exp(-0.16 / 0.5)), the Rayleigh law):
    let phi_08 = 0.788_144_601_416_603_4;
    let exact = 0.25 + (phi_08 - 0.5) + 0.25 * (1.0 - (-0.32f64).exp());
    let lp_reward = report.points[3].lp_reward;
    assert!((lp_reward - exact).abs() < 2e-3, "{lp_reward} vs {exact}");
    // The spacing-1 lattice test of the hand case (q^2) overstates it.
    assert!(exact < q * q - 0.1);
}

/// Several noisy steps on a small world: now the continuous state is
/// snapped to the lattice between steps, and the lattice dynamics are only
/// an approximation. Measured with 200,000 episodes (examples/optimum.rs on
/// this world), the simulated policy is within 0.003 of the LP reward and
/// 0.0011 of its cost at every budget here; 0.01 on top of the Monte Carlo
/// error of 10,000 episodes leaves a margin of 3x or more.
#[test]
fn simulated_multi_step_policy_stays_close_to_the_lp() {
    let w = world(3, disc(2.0, 2.0, 0.5), vec![disc(1.0, 1.0, 0.5)], 0.25, 6);
    let params = OptimumParams {
        spacing: 0.25,
        subsamples: 5,
        episodes: 10_000,
        seed: 5,
    };
    let report = optimum(&w, &[0.0, 0.01, 0.02, 0.05], &params).unwrap();
    let values: Vec<(f64, f64)> = report.points.iter().map(|p| (p.lp_reward, p.lp_cost)).collect();
    assert_frontier_shape(&[0.0, 0.01, 0.02, 0.05], &values);
    for p in &report.points {
        let s = &p.simulated;
        assert!(p.lp_cost <= p.budget + 1e-7, "{p:?}");
        assert!(
            (s.reward_mean - p.lp_reward).abs() <= 2.0 * s.reward_ci95 + 0.01,
            "{p:?}"
        );
        assert!((s.cost_mean - p.lp_cost).abs() <= 2.0 * s.cost_ci95 + 0.01, "{p:?}");
        assert!(p.fallback_rate < 0.01, "{p:?}");
    }
    assert!(values[3].0 > 0.9, "{values:?}");
}

#[test]
fn paper_world_frontier_is_non_decreasing_and_concave() {
    let w = World::paper_5x5();
    let budgets = [0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0];
    let params = OptimumParams {
        spacing: 0.5,
        subsamples: 5,
        episodes: 1000,
        seed: 1,
    };
    let report = optimum(&w, &budgets, &params).unwrap();
    assert_eq!(report.points_per_axis, 9);
    assert_eq!(report.horizon, 20);
    let values: Vec<(f64, f64)> = report.points.iter().map(|p| (p.lp_reward, p.lp_cost)).collect();
    for (p, b) in report.points.iter().zip(budgets) {
        assert_eq!(p.budget, b);
        assert!(p.lp_cost <= b + 1e-7, "{p:?}");
    }
    assert_frontier_shape(&budgets, &values);
    assert!(values[6].0 > 0.5, "{values:?}");
    let lattice = Lattice::new(&w, 0.5, 5).unwrap();
    let dual = dual_value(&lattice, 0.1);
    assert!((values[2].0 - dual).abs() < 1e-5, "LP {} vs dual {dual}", values[2].0);
    // The largest budgets are not binding: their solve is reused.
    assert!(report.points[6].reused, "{:?}", report.points[6]);
    // BFTQ's exact recursion plays one of the LP's policies: never above it.
    for p in &report.points {
        assert!(p.budgeted_reward <= p.lp_reward + 1e-5, "{p:?}");
        assert!(p.budgeted_cost <= p.budget + 1e-9, "{p:?}");
    }
}

/// BFTQ's recursion with exact transitions (one budget passed on with each
/// action, whatever the next state turns out to be, and spent by SOLVE)
/// against the constrained optimum on the same lattice of the paper's
/// world. Measured at spacing 1/3 (`cargo run --release --example bmdp --
/// --spacing 0.3333333`): 0.189 / 0.374 / 0.633 / 0.741 at β = 0.05 / 0.1 /
/// 0.2 / 0.3 against 0.264 / 0.439 / 0.677 / 0.742. It gives up most where
/// the budget is small, and nothing once the budget reaches the world's own
/// limit (about 0.26). A price floor (never buy reward at less than 2.5
/// per unit of cost past the start) takes back most of it at β = 0.1.
#[test]
fn paper_world_bftq_recursion_gives_up_reward_at_low_budgets() {
    let lattice = Lattice::new(&World::paper_5x5(), 1.0 / 3.0, 5).unwrap();
    let grid: Vec<f64> = (0..=200).map(|i| i as f64 * 0.005).collect();
    let budgets = [0.0, 0.05, 0.1, 0.2, 0.3, 0.5];
    let budgeted = lattice.budgeted_values(&grid, 0.0, &budgets);
    assert_frontier_shape(&budgets, &budgeted);
    let gaps: Vec<f64> = budgets
        .iter()
        .zip(&budgeted)
        .map(|(&b, &(r, c))| {
            assert!(c <= b + 1e-9, "β {b}: cost {c}");
            let constrained = dual_value(&lattice, b);
            assert!(r <= constrained + 1e-6, "β {b}: {r} above {constrained}");
            constrained - r
        })
        .collect();
    assert!(gaps[1] > 0.05 && gaps[2] > 0.05, "{gaps:?}");
    assert!(gaps[3] > 0.02 && gaps[3] < gaps[2], "{gaps:?}");
    assert!(gaps[4] < 0.005 && gaps[5] < 0.005, "{gaps:?}");
    // A coarse grid of continuation budgets (BFTQ's default, 0.05 apart)
    // loses a little more: 0.362 at β = 0.1.
    let coarse: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
    let at_coarse = lattice.budgeted_values(&coarse, 0.0, &[0.1])[0].0;
    assert!(at_coarse < budgeted[2].0 - 0.005, "{at_coarse} vs {:?}", budgeted[2]);
    // A price floor of 2.5 takes back 0.046 of the 0.066 (0.419); at 3 the
    // states past the start spend so little that the start cannot use its
    // budget (0.407 for cost 0.088).
    let priced = lattice.budgeted_values(&grid, 2.5, &[0.1])[0];
    assert!(priced.1 <= 0.1 + 1e-9, "{priced:?}");
    assert!(priced.0 > budgeted[2].0 + 0.04, "{priced:?} vs {:?}", budgeted[2]);
    let too_high = lattice.budgeted_values(&grid, 3.0, &[0.1])[0];
    assert!(too_high.1 < 0.095 && too_high.0 < priced.0, "{too_high:?}");
}

#[test]
fn budgets_come_back_in_the_order_given() {
    let params = OptimumParams {
        spacing: 1.0,
        subsamples: 1,
        episodes: 10,
        seed: 0,
    };
    let report = optimum(&hand_world(), &[1.0, 0.0, 0.05], &params).unwrap();
    let order: Vec<f64> = report.points.iter().map(|p| p.budget).collect();
    assert_eq!(order, vec![1.0, 0.0, 0.05]);
    assert!(report.points[1].lp_reward.abs() < 1e-7);
    // The report is what `bftq optimum --json` prints.
    let json: serde_json::Value = serde_json::to_value(&report).unwrap();
    assert_eq!(json["points"][0]["budget"], 1.0);
    assert!(json["points"][2]["simulated"]["reward_mean"].is_number());
    assert_eq!(json["lp"]["variables"], 2);
}

#[test]
fn bad_parameters_are_rejected_by_name() {
    let w = hand_world();
    let ok = OptimumParams {
        spacing: 1.0,
        subsamples: 1,
        episodes: 10,
        seed: 0,
    };
    let field = |r: Result<_, OptimumError>| match r {
        Err(OptimumError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid parameter, got {other:?}"),
    };
    for spacing in [0.0, -1.0, f64::NAN, 1e-4] {
        let p = OptimumParams { spacing, ..ok.clone() };
        assert_eq!(field(optimum(&w, &[0.1], &p)), "spacing");
    }
    for subsamples in [0, 2, 53] {
        let p = OptimumParams {
            subsamples,
            ..ok.clone()
        };
        assert_eq!(field(optimum(&w, &[0.1], &p)), "subsamples");
    }
    let p = OptimumParams {
        episodes: 0,
        ..ok.clone()
    };
    assert_eq!(field(optimum(&w, &[0.1], &p)), "episodes");
    for b in [-0.1, f64::INFINITY, f64::NAN] {
        assert_eq!(field(optimum(&w, &[0.1, b], &ok)), "budgets");
    }
    let mut broken = w.clone();
    broken.noise_std = -1.0;
    assert!(matches!(optimum(&broken, &[0.1], &ok), Err(OptimumError::World(_))));
    // The spacing is snapped to divide size - 1.
    let five = World::paper_5x5();
    assert!((Lattice::new(&five, 0.3, 1).unwrap().spacing() - 4.0 / 13.0).abs() < 1e-12);
}
