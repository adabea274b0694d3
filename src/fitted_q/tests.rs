//! The paper's toy problems, solved exactly by one tree with leaf size 1.

use super::*;
use crate::dataset::{Batch, Transition};
use crate::params::{BudgetMode, TrainParams};
use crate::policy::{BudgetModel, BudgetedPolicy, Mode, VariantId};
use crate::regressor::{ForestParams, RegressorKind, Rows};
use crate::rng::Rng;

pub(crate) fn one_hot(i: usize, d: usize) -> Vec<f64> {
    (0..d).map(|j| if i == j { 1.0 } else { 0.0 }).collect()
}

pub(crate) fn exact_params(budget_max: f64, mode: BudgetMode) -> TrainParams {
    TrainParams {
        budget_max,
        gamma: 1.0,
        budget_steps: 21,
        iterations: 10,
        tolerance: 1e-12,
        budget_mode: mode,
        regressor: ForestParams {
            kind: RegressorKind::Tree,
            trees: 1,
            min_leaf: 1,
            max_depth: 0,
            candidates: 0,
            max_leaves: 0,
            policy_max_leaves: None,
            split_budgets: 0,
            leaf_trends: false,
            growth_rows_per_leaf: 0,
        },
        ..TrainParams::default()
    }
}

/// Fig. 1: from s0, `safe` ends with (0, 0), `risky` with (10, 1).
pub(crate) fn fig1_batch() -> Batch {
    let s0 = one_hot(0, 1);
    let mut b = Batch::new(1, 2);
    for (a, r, c) in [(0, 0.0, 0.0), (1, 10.0, 1.0)] {
        b.push(Transition {
            state: &s0,
            action: a,
            reward: r,
            cost: c,
            next_state: &s0,
            done: true,
        });
    }
    b
}

/// Fig. 3 (§4.1): s0 -a0-> s1 (0, 0); s0 -a1-> s2 (2, 1); from s1, a0 ends
/// with (10, 2) and a1 with (5, 5); from s2, a0 ends with (9, 2), a1 with (0, 0).
pub(crate) fn fig3_batch() -> Batch {
    three_state_batch(&[
        (0, 0, 0.0, 0.0, 1, false),
        (0, 1, 2.0, 1.0, 2, false),
        (1, 0, 10.0, 2.0, 0, true),
        (1, 1, 5.0, 5.0, 0, true),
        (2, 0, 9.0, 2.0, 0, true),
        (2, 1, 0.0, 0.0, 0, true),
    ])
}

pub(crate) fn policy_of(batch: &Batch, params: TrainParams) -> BudgetedPolicy {
    let params = params.check().expect("valid params");
    train(batch, names(batch.n_actions), &params, &mut ())
        .expect("trains")
        .policy
}

pub(crate) fn names(n: usize) -> Vec<String> {
    (0..n).map(|a| format!("a{a}")).collect()
}

fn price(d: &crate::policy::Decision) -> Option<f64> {
    d.floor.map(|f| f.price)
}

fn variant(d: &crate::policy::Decision) -> Option<usize> {
    d.floor.map(|f| f.variant.index())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn fig1_mixes_safe_and_risky() {
    for mode in [BudgetMode::Feature, BudgetMode::Axis] {
        let policy = policy_of(&fig1_batch(), exact_params(1.0, mode));
        for exec in [Mode::Fitted, Mode::Hull] {
            let mut rng = Rng::new(0);
            let d = policy.act(&[1.0], 0.5, exec, &mut rng).expect("acts");
            assert!(close(d.probabilities[1], 0.5), "{mode:?} {exec:?} {d:?}");
            assert!(close(d.expected_reward, 5.0) && close(d.expected_cost, 0.5), "{d:?}");
            let d = policy.act(&[1.0], 0.25, exec, &mut rng).expect("acts");
            assert!(
                close(d.expected_reward, 2.5) && close(d.probabilities[1], 0.25),
                "{d:?}"
            );
            assert!(!d.infeasible);
        }
    }
}

#[test]
fn fig3_passes_the_right_budget_down() {
    for mode in [BudgetMode::Feature, BudgetMode::Axis] {
        let policy = policy_of(&fig3_batch(), exact_params(5.0, mode));
        let s0 = one_hot(0, 3);
        let s2 = one_hot(2, 3);
        for exec in [Mode::Fitted, Mode::Hull] {
            let mut rng = Rng::new(1);
            let d = policy.act(&s0, 1.5, exec, &mut rng).expect("acts");
            assert!(close(d.expected_reward, 6.0), "{mode:?} {exec:?} {d:?}");
            assert!(close(d.probabilities[0], 0.5), "{d:?}");
            // Taking a1 passes budget 0 to s2, where a1 (reward 0) is played.
            assert!(close(d.next_budgets[1], 0.0), "{d:?}");
            let at_s2 = policy.act(&s2, d.next_budgets[1], exec, &mut rng).expect("acts");
            assert!(close(at_s2.probabilities[1], 1.0), "{at_s2:?}");
            let d = policy.act(&s0, 2.5, exec, &mut rng).expect("acts");
            assert!(close(d.expected_reward, 10.5), "{mode:?} {exec:?} {d:?}");
            for beta in [3.0, 4.0, 5.0] {
                let d = policy.act(&s0, beta, exec, &mut rng).expect("acts");
                assert!(close(d.expected_reward, 11.0), "β={beta} {d:?}");
                assert!(close(d.probabilities[1], 1.0) && close(d.next_budgets[1], 2.0), "{d:?}");
            }
            for beta in [0.0, 0.5, 0.99] {
                let d = policy.act(&s0, beta, exec, &mut rng).expect("acts");
                assert!(d.infeasible, "β={beta} {d:?}");
            }
        }
    }
}

/// A gamble where BFTQ spends badly: from s0, `a1` leads to s1 or s2 with
/// probability 1/2 each, for nothing. In s1, `a1` buys reward 1 for cost
/// 0.1 (10 per unit of cost), in s2 reward 0.1 for cost 0.1 (1 per unit).
/// `a0` stops, for nothing, everywhere.
pub(crate) fn gamble_batch() -> Batch {
    three_state_batch(&[
        (0, 0, 0.0, 0.0, 0, true),
        (0, 1, 0.0, 0.0, 1, false),
        (0, 1, 0.0, 0.0, 2, false),
        (1, 0, 0.0, 0.0, 0, true),
        (1, 1, 1.0, 0.1, 0, true),
        (2, 0, 0.0, 0.0, 0, true),
        (2, 1, 0.1, 0.1, 0, true),
    ])
}

/// A batch over the one-hot states of 3 with 2 actions, from rows
/// `(state, action, reward, cost, next state, done)`.
pub(crate) fn three_state_batch(rows: &[(usize, usize, f64, f64, usize, bool)]) -> Batch {
    let s = |i| one_hot(i, 3);
    let mut b = Batch::new(3, 2);
    for &(from, a, r, c, to, done) in rows {
        b.push(Transition {
            state: &s(from),
            action: a,
            reward: r,
            cost: c,
            next_state: &s(to),
            done,
        });
    }
    b
}

#[test]
fn a_price_floor_keeps_the_budget_for_the_outcome_that_pays() {
    // β = 0.05 at s0. BFTQ passes budget m <= 0.1 on with a1 to both
    // outcomes and spends it in both: reward (10 m + m) / 2 for cost m, so
    // 0.275 for 0.05. With floor 2, s2's purchase (price 1) is off its hull:
    // a1 with budget 0.1 costs (0.1 + 0) / 2 = 0.05 and earns (1 + 0) / 2 =
    // 0.5, the constrained optimum. With floor 20 nothing is bought past
    // s0: reward 0. The first step picks floor 2, the best within β.
    let params = |floors: Vec<f64>| TrainParams {
        floors,
        ..exact_params(0.2, BudgetMode::Axis)
    };
    let (s0, s1, s2) = (one_hot(0, 3), one_hot(1, 3), one_hot(2, 3));
    let plain = policy_of(&gamble_batch(), params(Vec::new()));
    let floored = policy_of(&gamble_batch(), params(vec![2.0, 20.0]));
    assert_eq!(floored.floors(), vec![0.0, 2.0, 20.0]);
    for exec in [Mode::Fitted, Mode::Hull] {
        let mut rng = Rng::new(0);
        let d = plain.act(&s0, 0.05, exec, &mut rng).expect("acts");
        assert!(
            close(d.expected_reward, 0.275) && close(d.expected_cost, 0.05),
            "{exec:?} {d:?}"
        );
        assert_eq!(d.floor, None);
        let d = floored.act(&s0, 0.05, exec, &mut rng).expect("acts");
        assert!(
            close(d.expected_reward, 0.5) && close(d.expected_cost, 0.05),
            "{exec:?} {d:?}"
        );
        assert_eq!((price(&d), variant(&d), d.action), (Some(2.0), Some(1), 1), "{d:?}");
        assert!(close(d.next_budget, 0.1), "{d:?}");
        // Past the first step the variant holds: s1 buys, s2 stops and
        // leaves its budget unspent; the plain variant would buy in both.
        for (state, buys_with_floor) in [(&s1, true), (&s2, false)] {
            let d = floored
                .decide(state, 0.1, Some(VariantId::new(1)), exec, &mut rng)
                .expect("acts");
            let want = if buys_with_floor { 1 } else { 0 };
            assert!(close(d.probabilities[want], 1.0), "{exec:?} {state:?} {d:?}");
            assert_eq!(price(&d), Some(2.0));
            let d = floored
                .decide(state, 0.1, Some(VariantId::new(0)), exec, &mut rng)
                .expect("acts");
            assert!(close(d.probabilities[1], 1.0), "{exec:?} {state:?} {d:?}");
            assert_eq!(price(&d), Some(0.0));
        }
        // Floor 20 buys nothing, and its start is worth nothing.
        let d = floored
            .decide(&s1, 0.1, Some(VariantId::new(2)), exec, &mut rng)
            .expect("acts");
        assert!(close(d.probabilities[0], 1.0) && close(d.expected_reward, 0.0), "{d:?}");
        // At β = 0 only stopping (or going and then stopping) is affordable:
        // every variant is worth 0, and the tie goes to the plain policy.
        let d = floored.act(&s0, 0.0, exec, &mut rng).expect("acts");
        assert_eq!(price(&d), Some(0.0), "{d:?}");
    }
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let batch = fig3_batch();
    let params = TrainParams {
        regressor: ForestParams {
            trees: 4,
            min_leaf: 1,
            ..ForestParams::default()
        },
        budget_max: 5.0,
        gamma: 1.0,
        seed: 9,
        ..TrainParams::default()
    }
    .check()
    .expect("valid");
    let a = train(&batch, names(2), &params, &mut ()).expect("trains");
    let b = train(&batch, names(2), &params, &mut ()).expect("trains");
    assert_eq!(a.policy, b.policy);
    let floored = TrainParams {
        floors: vec![1.0, 3.0],
        ..params.get().clone()
    }
    .check()
    .expect("valid");
    let a = train(&batch, names(2), &floored, &mut ()).expect("trains");
    let b = train(&batch, names(2), &floored, &mut ()).expect("trains");
    assert_eq!(a.policy.variants().len(), 3);
    assert_eq!(a.policy, b.policy);
}

#[test]
fn ftq_trades_reward_for_cost_by_lambda() {
    let batch = fig1_batch();
    for (lambda, action) in [(0.0, 1), (5.0, 1), (20.0, 0)] {
        let params = TrainParams {
            algo: crate::params::Algorithm::Ftq,
            lambda,
            ..exact_params(1.0, BudgetMode::Axis)
        };
        let policy = policy_of(&batch, params);
        let d = policy.act(&[1.0], 0.3, Mode::Fitted, &mut Rng::new(0)).expect("acts");
        assert_eq!(d.action, action, "λ={lambda} {d:?}");
        assert_eq!(d.probabilities[action], 1.0);
        assert_eq!(d.mode, "greedy");
    }
}

#[test]
fn a_batch_missing_an_action_is_refused() {
    let batch = fig1_batch();
    let params = TrainParams::default().check().expect("valid");
    let err = train(&batch, names(3), &params, &mut ()).expect_err("action 2 is never logged");
    assert_eq!(err, TrainError::UnseenAction { action: 2 });
}

#[test]
fn cross_fitting_solves_the_toy_problems_too() {
    // Each row appears twice, so both folds (alternate rows) see every
    // transition and cross-fitting must give the exact answer again.
    let mut batch = Batch::new(3, 2);
    let fig3 = fig3_batch();
    for t in fig3.iter() {
        batch.push(t);
        batch.push(t);
    }
    let params = TrainParams {
        cross_fit: true,
        ..exact_params(5.0, BudgetMode::Axis)
    };
    let policy = policy_of(&batch, params.clone());
    let d = policy
        .act(&one_hot(0, 3), 1.5, Mode::Hull, &mut Rng::new(0))
        .expect("acts");
    assert!(close(d.expected_reward, 6.0), "{d:?}");
    let d = policy
        .act(&one_hot(0, 3), 2.5, Mode::Fitted, &mut Rng::new(0))
        .expect("acts");
    assert!(close(d.expected_reward, 10.5), "{d:?}");
    // A fold without an action is refused.
    let checked = params.check().expect("valid");
    let err = train(&fig1_batch(), names(2), &checked, &mut ()).expect_err("one row per action");
    assert!(matches!(err, TrainError::CrossFitFold { .. }), "{err}");
}

#[test]
fn predict_pair_reads_two_grid_budgets_of_the_full_prediction() {
    // Random states and targets; extra-trees so that leaves differ per tree.
    let (d, k, m, n) = (2, 5, 3, 200);
    let mut rng = Rng::new(11);
    let states: Vec<f64> = (0..n * d).map(|_| rng.uniform()).collect();
    let targets: Vec<f64> = (0..n * k * m).map(|_| rng.uniform()).collect();
    let grid = [0.0, 0.1, 0.25, 0.5, 1.0];
    let params = ForestParams {
        kind: RegressorKind::ExtraTrees,
        trees: 4,
        min_leaf: 3,
        max_depth: 0,
        candidates: 2,
        max_leaves: 0,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid");
    for mode in [BudgetMode::Axis, BudgetMode::Feature] {
        let model = BudgetModel::fit(mode, &params, Rows::new(&states, d), &targets, &grid, m, 5);
        let state = [0.3, 0.7];
        let mut full = vec![0.0; k * m];
        model.predict_grid(&state, &grid, &mut full, &mut Vec::new());
        for j in 0..k - 1 {
            let mut pair = vec![0.0; 2 * m];
            model.predict_pair(&state, &grid, j, &mut pair);
            assert_eq!(pair, full[j * m..(j + 2) * m].to_vec(), "{mode:?}, j = {j}");
        }
    }
}

#[test]
fn chunking_the_targets_changes_no_bit_of_a_model() {
    // A random batch of the built-in world, trained with every row in one
    // chunk and with chunks of 7 rows (the last one short): plain, with
    // floors, cross-fitted and FTQ, the same policies and reports.
    let batch = crate::env::generate(&crate::env::World::paper_5x5(), 300, 4);
    let base = TrainParams {
        iterations: 4,
        tolerance: 0.0,
        regressor: ForestParams {
            trees: 3,
            ..ForestParams::default()
        },
        ..TrainParams::default()
    };
    let settings = [
        base.clone(),
        TrainParams {
            floors: vec![2.0],
            ..base.clone()
        },
        TrainParams {
            cross_fit: true,
            ..base.clone()
        },
        TrainParams {
            algo: crate::params::Algorithm::Ftq,
            lambda: 3.0,
            ..base
        },
    ];
    for params in settings {
        let checked = params.clone().check().expect("valid");
        let whole = train(&batch, names(3), &checked, &mut ()).expect("trains");
        iterate::TEST_CHUNK.with(|c| c.set(Some(7)));
        let chunked = train(&batch, names(3), &checked, &mut ());
        iterate::TEST_CHUNK.with(|c| c.set(None));
        let chunked = chunked.expect("trains");
        assert_eq!(whole.policy, chunked.policy, "{params:?}");
        let residuals = |t: &Trained| {
            t.report
                .iterations
                .iter()
                .map(|r| (r.residual_r, r.residual_c, r.target_change))
                .collect::<Vec<_>>()
        };
        assert_eq!(residuals(&whole), residuals(&chunked), "{params:?}");
    }
}

#[test]
fn the_q_functions_and_pi_b_grow_to_their_own_leaf_caps() {
    let world = crate::env::World::paper_5x5();
    let batch = crate::env::generate(&world, 600, 3);
    let params = |policy_max_leaves| TrainParams {
        iterations: 2,
        regressor: ForestParams {
            trees: 2,
            min_leaf: 2,
            max_leaves: 4,
            policy_max_leaves,
            ..ForestParams::default()
        },
        ..TrainParams::default()
    };
    let per_tree = |f: &crate::regressor::Forest| -> Vec<usize> {
        f.trees()
            .iter()
            .map(|t| t.leaf_values().len() / f.n_outputs())
            .collect()
    };
    let policy = policy_of(&batch, params(Some(12)));
    let v = &policy.variants()[0];
    // The moves' Q-functions reach the cap; `dont_move`'s (always 0, 0)
    // is one leaf.
    let q: Vec<Vec<usize>> = v.q.models().iter().map(|m| per_tree(m.forest())).collect();
    assert_eq!(q, [vec![4, 4], vec![4, 4], vec![1, 1]]);
    assert!(
        per_tree(v.pi_b.forest()).iter().all(|&l| l == 12),
        "{:?}",
        per_tree(v.pi_b.forest())
    );
    // Without a cap of their own, π and b take the Q-functions'.
    let policy = policy_of(&batch, params(None));
    let pi_b = &policy.variants()[0].pi_b;
    assert!(
        per_tree(pi_b.forest()).iter().all(|&l| l == 4),
        "{:?}",
        per_tree(pi_b.forest())
    );
}

#[test]
fn frozen_trees_keep_the_splits_of_their_last_growth_and_take_new_leaves() {
    let world = crate::env::World::paper_5x5();
    let batch = crate::env::generate(&world, 1500, 4);
    let params = |iterations, freeze_after| {
        TrainParams {
            iterations,
            freeze_after,
            tolerance: 0.0,
            regressor: ForestParams {
                trees: 3,
                ..ForestParams::default()
            },
            ..TrainParams::default()
        }
        .check()
        .expect("valid")
    };
    let names = names(3);
    let run = |p| train(&batch, names.clone(), &p, &mut ()).expect("trains");
    let grown = run(params(3, 0));
    let frozen = run(params(8, 3));
    let shape = |t: &Trained| -> Vec<(usize, usize)> {
        t.policy.variants()[0]
            .q
            .models()
            .iter()
            .flat_map(|m| {
                m.forest()
                    .trees()
                    .iter()
                    .map(|t| (t.node_count(), t.leaf_values().len()))
            })
            .collect()
    };
    // Iterations 4 to 8 refit the trees of the third: the same nodes and
    // leaves, other values.
    assert_eq!(shape(&frozen), shape(&grown));
    let at = |t: &Trained| {
        t.policy
            .act(&[0.3, 0.2], 0.2, Mode::Hull, &mut Rng::new(0))
            .expect("acts")
            .expected_reward
    };
    assert_ne!(at(&frozen), at(&grown));
    // Every growth draws new trees: without freezing, 8 iterations' trees
    // are not the third's.
    assert_ne!(shape(&run(params(8, 0))), shape(&grown));
    // The frozen iteration contracts: its targets move less each time.
    let change: Vec<f64> = frozen.report.iterations[4..]
        .iter()
        .map(|r| r.target_change.expect("a change"))
        .collect();
    assert!(change.windows(2).all(|w| w[1] <= w[0] * 1.01), "{change:?}");
}

#[test]
fn leaf_trends_value_the_next_states_of_the_bellman_targets() {
    // `rising_to_five`; one tree whose leaf holds all six rows (min leaf 4: no
    // split), γ = 0.5, two iterations. Iteration 1 fits Q1 = r: mean 6,
    // ridge slope 35 / (17.5 · 1.1) = 20/11 about the centre 2.5, so its
    // trend at x = 5 is 6 + 50/11 (inside the targets' range 1..11).
    // Iteration 2's targets are r + 0.5 · Q1(5): with the trend's value the
    // leaf's mean is 6 + 3 + 25/11 = 124/11; with the mean's, 6 + 3 = 9.
    let batch = rising_to_five();
    let trended = two_lagrange_iterations(&batch, 4, false, true);
    assert!((trended[0] - 124.0 / 11.0).abs() < 1e-5, "{trended:?}");
    assert_eq!(trended[1], 0.0);
    let means = two_lagrange_iterations(&batch, 4, false, false);
    assert!((means[0] - 9.0).abs() < 1e-5, "{means:?}");
}

#[test]
fn the_first_steps_neighbours_average_the_last_targets_of_the_rows_nearest_to_it() {
    // The batch of the test above: x = 0..5, r = 2x + 1, every row moving
    // to x = 5, one leaf of all six rows, γ = 0.5, two iterations. Q1 is
    // the leaf's mean 6, so the last targets are r + 0.5 · 6 = 2x + 4 and
    // the served leaf's mean is 9. With two neighbours the first step reads
    // the mean target of the two rows nearest to its state: 5 at x = 0
    // (rows 0 and 1), 13 at x = 4.6 (rows 5 and 4); a later step, 9.
    let batch = rising_to_five();
    let mut p = two_lagrange_params(4, false, false);
    p.start_neighbours = crate::params::StartNeighbours::Rows(2);
    let policy = policy_of(&batch, p);
    let table = policy.start_table().expect("a table");
    assert_eq!(
        table.actions[0].targets,
        vec![vec![4.0, 0.0, 6.0, 0.0, 8.0, 0.0, 10.0, 0.0, 12.0, 0.0, 14.0, 0.0]]
    );
    // Cross-fitted (rows alternate folds: x = 0, 2, 4 and 1, 3, 5, one
    // leaf each, means 5 and 7 after iteration 1): each fold's rows are
    // valued by the other fold's Q at x = 5, so the last targets are
    // 2x + 1 + 3.5 for even x and 2x + 1 + 2.5 for odd x.
    let mut crossed = two_lagrange_params(4, true, false);
    crossed.start_neighbours = crate::params::StartNeighbours::Rows(1);
    let crossed = policy_of(&batch, crossed);
    let t = &crossed.start_table().expect("a table").actions[0].targets;
    assert_eq!(
        t,
        &vec![vec![4.5, 0.0, 5.5, 0.0, 8.5, 0.0, 9.5, 0.0, 12.5, 0.0, 13.5, 0.0]]
    );
    let d = crossed.act(&[5.0], 1.0, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!(d.expected_reward, 13.5);
    let mut rng = Rng::new(1);
    for (x, want) in [(0.0, 5.0), (4.6, 13.0)] {
        let d = policy.act(&[x], 1.0, Mode::Fitted, &mut rng).expect("acts");
        assert_eq!((d.expected_reward, d.expected_cost), (want, 0.0), "x = {x}");
        let later = policy
            .decide(
                &[x],
                1.0,
                Some(d.floor.expect("a price").variant),
                Mode::Fitted,
                &mut rng,
            )
            .expect("acts");
        assert!((later.expected_reward - 9.0).abs() < 1e-5, "{later:?}");
    }
}

#[test]
fn cross_fitted_leaf_trends_value_each_fold_by_the_others() {
    // Rows alternate folds. Fold 0: x = 0..5, r = 2x + 1, each moving to
    // x = 5; fold 1: x = 0..5, r = 4x, each moving to x = 0. One leaf per
    // fold (min leaf 7), γ = 0.5, two iterations. Iteration 1's folds:
    // fold 0 mean 6, slope 20/11; fold 1 mean 10, slope 4 / 1.1 = 40/11,
    // about the centre 2.5. Iteration 2 values fold 0's rows by fold 1's
    // trend at 5 (10 + 100/11 = 210/11) and fold 1's by fold 0's at 0
    // (6 - 50/11 = 16/11): the served leaf's mean is
    // (36 + 60 + 0.5 · 6 · (210 + 16)/11) / 12 = 289/22. Valued by their own
    // fold's trends it would be (96 + 3 · (116 + 10)/11) / 12 = 8 + 31.5/11;
    // by the other fold's means (96 + 3 · 16) / 12 = 12.
    let batch = two_folds();
    let trended = two_lagrange_iterations(&batch, 7, true, true)[0];
    assert!((trended - 289.0 / 22.0).abs() < 1e-5, "{trended}");
    assert!((two_lagrange_iterations(&batch, 7, true, false)[0] - 12.0).abs() < 1e-5);
}

/// One action, rows alternating folds: fold 0 x = 0..5 with r = 2x + 1,
/// each moving to x = 5; fold 1 x = 0..5 with r = 4x, each moving to x = 0;
/// no cost.
fn two_folds() -> Batch {
    let mut batch = Batch::new(1, 1);
    for i in 0..12 {
        let x = [(i / 2) as f64];
        let (reward, next) = match i % 2 {
            0 => (2.0 * x[0] + 1.0, [5.0]),
            _ => (4.0 * x[0], [0.0]),
        };
        batch.push(Transition {
            state: &x,
            action: 0,
            reward,
            cost: 0.0,
            next_state: &next,
            done: false,
        });
    }
    batch
}

/// One action, states x = 0..5 with r = 2x + 1 and no cost, each moving
/// to x = 5.
fn rising_to_five() -> Batch {
    let mut batch = Batch::new(1, 1);
    for i in 0..6 {
        let x = [i as f64];
        batch.push(Transition {
            state: &x,
            action: 0,
            reward: 2.0 * i as f64 + 1.0,
            cost: 0.0,
            next_state: &[5.0],
            done: false,
        });
    }
    batch
}

/// A one-price Lagrangian model's settings (λ = 0): two iterations with
/// γ = 0.5, one CART tree of leaves of at least `min_leaf` rows.
fn two_lagrange_params(min_leaf: usize, cross_fit: bool, trends: bool) -> TrainParams {
    let mut p = exact_params(1.0, BudgetMode::Axis);
    p.algo = crate::params::Algorithm::Lagrange;
    p.lambdas = vec![0.0];
    p.gamma = 0.5;
    p.gamma_c = 0.5;
    p.iterations = 2;
    p.tolerance = 0.0;
    p.cross_fit = cross_fit;
    p.regressor.min_leaf = min_leaf;
    p.regressor.leaf_trends = trends;
    p
}

/// The served (Q_r, Q_c) of [`two_lagrange_params`]' model, read at x = 0.
fn two_lagrange_iterations(batch: &Batch, min_leaf: usize, cross_fit: bool, trends: bool) -> Vec<f64> {
    let policy = policy_of(batch, two_lagrange_params(min_leaf, cross_fit, trends));
    let mut q = Vec::new();
    policy.prices()[0]
        .q
        .predict(&[0.0], 1, &crate::policy::FTQ_GRID, &mut q, &mut Default::default());
    q
}

/// [`two_lagrange_iterations`] with value forests of leaves of at least
/// `value_min_leaf` rows.
fn two_valued_iterations(batch: &Batch, min_leaf: usize, cross_fit: bool, value_min_leaf: usize) -> f64 {
    let mut p = two_lagrange_params(min_leaf, cross_fit, false);
    p.value_min_leaf = value_min_leaf;
    let policy = policy_of(batch, p);
    let mut q = Vec::new();
    policy.prices()[0]
        .q
        .predict(&[0.0], 1, &crate::policy::FTQ_GRID, &mut q, &mut Default::default());
    assert_eq!(q[1], 0.0, "no cost");
    q[0]
}

#[test]
fn value_forests_value_the_next_states_and_the_q_functions_keep_their_leaves() {
    // `rising_to_five`: x = 0..5, r = 2x + 1, every row moving to x = 5;
    // γ = 0.5, two iterations, the Q-functions one leaf of all six rows
    // (min leaf 4). A value forest of leaves of one row is iteration 1's
    // targets at each row: r = 11 at x = 5, so iteration 2's targets are
    // r + 5.5 and the served leaf's mean 6 + 5.5 = 11.5. Valued by the
    // Q-functions' own leaf (mean 6): 6 + 3 = 9. A value forest of leaves
    // of 4 rows is that one leaf again: 9.
    let batch = rising_to_five();
    assert!((two_valued_iterations(&batch, 4, false, 1) - 11.5).abs() < 1e-9);
    assert!((two_valued_iterations(&batch, 4, false, 0) - 9.0).abs() < 1e-9);
    assert!((two_valued_iterations(&batch, 4, false, 4) - 9.0).abs() < 1e-9);
}

#[test]
fn cross_fitted_value_forests_value_each_fold_by_the_others() {
    // Rows alternate folds. Fold 0: x = 0..5, r = 2x + 1, each moving to
    // x = 5; fold 1: x = 0..5, r = 4x, each moving to x = 0. The
    // Q-functions one leaf per fold (min leaf 7), γ = 0.5, two iterations;
    // value forests of one-row leaves: fold 0's is 2x + 1, fold 1's 4x.
    // Iteration 2 values fold 0's rows by fold 1's forest at 5 (20) and
    // fold 1's by fold 0's at 0 (1): the served leaf's mean is
    // (36 + 6 · 10 + 60 + 6 · 0.5) / 12 = 13.25. By their own fold's value
    // forests it would be (36 + 6 · 5.5 + 60 + 0) / 12 = 10.75; by the
    // other fold's one-leaf Q-functions (means 6 and 10), 12.
    let batch = two_folds();
    let valued = two_valued_iterations(&batch, 7, true, 1);
    assert!((valued - 13.25).abs() < 1e-9, "{valued}");
    assert!((two_valued_iterations(&batch, 7, true, 0) - 12.0).abs() < 1e-9);
}

#[test]
fn value_forests_are_refused_beside_leaf_trends_and_left_out_of_a_record_at_0() {
    let mut p = two_lagrange_params(4, false, true);
    p.value_min_leaf = 2;
    let e = p.check().expect_err("refused");
    assert!(e.to_string().contains("value_min_leaf"), "{e}");
    let json = |p: &TrainParams| serde_json::to_string(p).expect("json");
    let mut q = TrainParams::default();
    assert!(!json(&q).contains("value_min_leaf"));
    q.value_min_leaf = 2;
    assert!(json(&q).contains("\"value_min_leaf\":2"), "{}", json(&q));
    assert_eq!(serde_json::from_str::<TrainParams>(&json(&q)).expect("read back"), q);
}
