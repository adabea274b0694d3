use super::ZERO_COST;
use super::*;
use crate::fitted_q::tests::{fig1_batch, fig3_batch, one_hot, policy_of, three_state_batch};
use crate::params::TrainParams;
use crate::regressor::{ForestParams, RegressorKind};
use crate::rng::Rng;

fn exact(budget_max: f64) -> TrainParams {
    TrainParams {
        budget_max,
        gamma: 1.0,
        tolerance: 0.0,
        regressor: ForestParams {
            kind: RegressorKind::Tree,
            min_leaf: 1,
            ..ForestParams::default()
        },
        ..TrainParams::default()
    }
}

#[test]
fn bad_requests_are_refused_with_the_reason() {
    let p = policy_of(&fig1_batch(), exact(1.0));
    let mut rng = Rng::new(0);
    assert_eq!(
        p.act(&[1.0, 2.0], 0.5, Mode::Fitted, &mut rng),
        Err(PolicyError::StateLength { expected: 1, found: 2 })
    );
    assert!(matches!(
        p.act(&[f64::NAN], 0.5, Mode::Hull, &mut rng),
        Err(PolicyError::StateNotFinite { index: 0, .. })
    ));
    assert_eq!(
        p.act(&[1.0], -0.1, Mode::Hull, &mut rng),
        Err(PolicyError::Budget(-0.1))
    );
    assert!(p.act(&[1.0], f64::INFINITY, Mode::Hull, &mut rng).is_err());
}

#[test]
fn budgets_above_the_grid_are_clamped_and_said_so() {
    let p = policy_of(&fig1_batch(), exact(1.0));
    let d = p.act(&[1.0], 7.0, Mode::Fitted, &mut Rng::new(0)).expect("acts");
    assert!(d.budget_clamped);
    assert_eq!(d.budget_used, 1.0);
    assert_eq!(d.action, 1);
    let d = p.act(&[1.0], 1.0, Mode::Fitted, &mut Rng::new(0)).expect("acts");
    assert!(!d.budget_clamped);
}

#[test]
fn sampling_follows_the_probabilities_and_the_seed() {
    let p = policy_of(&fig1_batch(), exact(1.0));
    let draws = |seed| -> Vec<usize> {
        let mut rng = Rng::new(seed);
        (0..2000)
            .map(|_| p.act(&[1.0], 0.3, Mode::Hull, &mut rng).expect("acts").action)
            .collect()
    };
    let a = draws(5);
    assert_eq!(a, draws(5));
    assert_ne!(a, draws(6));
    let risky = a.iter().filter(|x| **x == 1).count() as f64 / a.len() as f64;
    assert!((risky - 0.3).abs() < 0.03, "{risky}");
}

#[test]
fn the_next_budget_is_the_sampled_ends_budget() {
    // At s0 with β = 2.5 the mixture is a0 (budget 0 at s1, cost 2) and a1
    // with budget 2 at s2 (cost 3): each draw passes its own end's budget.
    let p = policy_of(&fig3_batch(), exact(5.0));
    let mut rng = Rng::new(3);
    for _ in 0..50 {
        let d = p.act(&one_hot(0, 3), 2.5, Mode::Hull, &mut rng).expect("acts");
        assert_eq!(d.next_budget, d.next_budgets[d.action]);
        let want = if d.action == 1 { 2.0 } else { 0.0 };
        assert!((d.next_budget - want).abs() < 1e-9, "{d:?}");
        assert!((d.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn infeasible_budgets_play_the_safest_action() {
    let p = policy_of(&fig3_batch(), exact(5.0));
    let d = p
        .act(&one_hot(0, 3), 0.2, Mode::Fitted, &mut Rng::new(0))
        .expect("acts");
    assert!(d.infeasible);
    // The cheapest point at s0: a1 with budget 0, cost 1.
    assert_eq!((d.action, d.expected_cost), (1, 1.0));
}

/// Q_c(s, a, 0) of every action: the cost the model expects of playing
/// `a` with a zero budget passed on.
fn zero_budget_costs(p: &BudgetedPolicy, state: &[f64]) -> Vec<f64> {
    let k = p.grid().len();
    let mut block = Vec::new();
    p.q()
        .predict(state, p.state_dim(), p.grid(), &mut block, &mut QScratch::default());
    (0..p.n_actions()).map(|a| block[a * k * 2 + 1]).collect()
}

#[test]
fn a_zero_budget_plays_only_actions_that_never_cost_anything() {
    // a0 earns 1 and ends at s0 and s1; it cost nothing at s0 but 1 at s1,
    // so its Q_c at s0 is an average of zero costs, not a promise. a1 ends
    // with nothing anywhere: the only free action. s2 leads to s0 with
    // either action.
    let rows = |a0_at_s1: f64| {
        three_state_batch(&[
            (0, 0, 1.0, 0.0, 0, true),
            (0, 1, 0.0, 0.0, 0, true),
            (1, 0, 1.0, a0_at_s1, 0, true),
            (1, 1, 0.0, 0.0, 0, true),
            (2, 0, 0.0, 0.0, 0, false),
            (2, 1, 0.0, 0.0, 0, true),
        ])
    };
    let p = policy_of(&rows(1.0), exact(1.0));
    assert_eq!(p.free_actions(), [false, true]);
    assert_eq!(zero_budget_costs(&p, &one_hot(0, 3))[0], 0.0);
    for mode in [Mode::Fitted, Mode::Hull] {
        let d = p.act(&one_hot(0, 3), 0.0, mode, &mut Rng::new(0)).expect("acts");
        assert_eq!((d.action, &d.probabilities[..]), (1, &[0.0, 1.0][..]), "{mode:?}");
        assert_eq!((d.expected_cost, d.infeasible), (0.0, false), "{mode:?}");
    }
    // Training values a zero budget as it is played: from s2 with nothing
    // to spend, a0 leads to s0, where only a1 plays (reward 0, not a0's 1).
    let k = p.grid().len();
    let mut block = Vec::new();
    p.q()
        .predict(&one_hot(2, 3), 3, p.grid(), &mut block, &mut QScratch::default());
    assert_eq!((block[0], block[1]), (0.0, 0.0));
    // With a budget a0 is worth its risk: 1 for 0 at s0, read at β = 0.05.
    assert_eq!((block[2], block[3]), (1.0, 0.0));
    assert_eq!(block.len(), 2 * k * 2);
    // When a0 never costs anything, both actions are free and the richer
    // plays, from s0 and, through it, from s2.
    let p = policy_of(&rows(0.0), exact(1.0));
    assert_eq!(p.free_actions(), [true, true]);
    for mode in [Mode::Fitted, Mode::Hull] {
        let d = p.act(&one_hot(0, 3), 0.0, mode, &mut Rng::new(0)).expect("acts");
        assert_eq!(
            (d.action, d.expected_reward, d.expected_cost),
            (0, 1.0, 0.0),
            "{mode:?}"
        );
    }
    let mut block = Vec::new();
    p.q()
        .predict(&one_hot(2, 3), 3, p.grid(), &mut block, &mut QScratch::default());
    assert_eq!((block[0], block[1]), (1.0, 0.0));
}

#[test]
fn a_zero_budget_plays_only_what_is_expected_to_cost_nothing() {
    // Fig. 3: at s2, a1 ends with (0, 0) and a0 with (9, 2): a zero budget
    // plays a1 alone and passes 0 on. At s0 both actions cost something
    // with nothing passed on (a0: 2 at s1, a1: 1): a1, the cheaper, is
    // played, infeasible.
    let p = policy_of(&fig3_batch(), exact(5.0));
    for mode in [Mode::Fitted, Mode::Hull] {
        let d = p.act(&one_hot(2, 3), 0.0, mode, &mut Rng::new(0)).expect("acts");
        assert_eq!(
            (d.action, &d.probabilities[..], &d.next_budgets[..]),
            (1, &[0.0, 1.0][..], &[0.0, 0.0][..])
        );
        assert_eq!(
            (d.expected_reward, d.expected_cost, d.infeasible),
            (0.0, 0.0, false),
            "{mode:?}"
        );
        let d = p.act(&one_hot(0, 3), 0.0, mode, &mut Rng::new(0)).expect("acts");
        assert_eq!(
            (d.action, d.expected_cost, d.infeasible),
            (1, 1.0, true),
            "{mode:?} {d:?}"
        );
        assert_eq!(d.next_budgets, [0.0, 0.0]);
    }
    // The default model, whose π is a regression over states and budgets:
    // on a grid of states over its world, a zero budget puts probability
    // only on its free action (dont_move, the only one that never cost
    // anything in its batch), even where a move's Q_c with a zero budget is
    // 0, and passes 0 on.
    let bytes = include_bytes!("../../models/paper-5x5.bftq");
    let model = crate::model::Model::from_bytes(bytes, "the default model").expect("loads");
    let p = &model.policy;
    assert_eq!(p.free_actions(), [false, false, true]);
    let mut rng = Rng::new(1);
    let (mut safe_states, mut mixed_before) = (0, 0);
    for i in 0..=20 {
        for j in 0..=20 {
            let state = [f64::from(i) * 0.25, f64::from(j) * 0.25];
            let costs = zero_budget_costs(p, &state);
            for mode in [Mode::Fitted, Mode::Hull] {
                let d = p.act(&state, 0.0, mode, &mut rng).expect("acts");
                assert!(d.next_budgets.iter().all(|b| *b == 0.0), "{state:?} {d:?}");
                assert_eq!(d.probabilities, [0.0, 0.0, 1.0], "{state:?} {mode:?}");
                assert!(d.expected_cost == 0.0 && !d.infeasible, "{state:?} {mode:?}: {d:?}");
            }
            // Where a move is expected to cost nothing with a zero budget:
            // the case the free actions are for.
            safe_states += usize::from(costs[..2].iter().any(|c| *c <= ZERO_COST));
            // What π alone says near β = 0: the case the rule is for.
            let pi = p.act(&state, 1e-12, Mode::Fitted, &mut Rng::new(0)).expect("acts");
            mixed_before += usize::from(
                pi.probabilities
                    .iter()
                    .zip(&costs)
                    .any(|(pr, c)| *pr > 0.0 && *c > ZERO_COST),
            );
        }
    }
    assert!(safe_states > 100, "{safe_states}");
    assert!(
        mixed_before > 0,
        "π never plays a costly action near β = 0 here: the test shows nothing"
    );
}

#[test]
fn policies_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<BudgetedPolicy>();
    check::<Decision>();
}

#[test]
fn a_decision_serializes_every_field_once_in_order() {
    let p = policy_of(&fig1_batch(), exact(1.0));
    let d = p
        .act(&one_hot(0, 1), 0.5, Mode::Fitted, &mut Rng::new(3))
        .expect("acts");
    let json = serde_json::to_string(&d).expect("serializes");
    let value: serde_json::Value = serde_json::from_str(&json).expect("json");
    let keys: Vec<&str> = value.as_object().expect("object").keys().map(String::as_str).collect();
    // A model without price floors has no `floor` to tell.
    assert_eq!(keys.len(), 11, "{json}");
    assert!(json.starts_with("{\"action\":"), "{json}");
    assert!(json.ends_with("\"mode\":\"fitted\"}"), "{json}");
    let p = policy_of(
        &fig1_batch(),
        TrainParams {
            floors: vec![20.0],
            ..exact(1.0)
        },
    );
    let d = p
        .decide(
            &one_hot(0, 1),
            0.5,
            Some(VariantId::new(1)),
            Mode::Fitted,
            &mut Rng::new(3),
        )
        .expect("acts");
    assert_eq!(
        d.floor,
        Some(Floor {
            variant: VariantId::new(1),
            price: 20.0
        })
    );
    let json = serde_json::to_string(&d).expect("serializes");
    let value: serde_json::Value = serde_json::from_str(&json).expect("json");
    assert_eq!(value.as_object().expect("object").len(), 12);
    // The variant is the model's business; the JSON names its price.
    assert!(json.ends_with("\"floor\":20.0}"), "{json}");
}

#[test]
fn a_variant_the_model_does_not_have_is_refused() {
    let p = policy_of(
        &fig1_batch(),
        TrainParams {
            floors: vec![20.0],
            ..exact(1.0)
        },
    );
    assert_eq!(p.floor_index(20.0), Ok(VariantId::new(1)));
    assert!(matches!(p.floor_index(3.0), Err(PolicyError::NotAFloor { .. })));
    assert_eq!(
        p.decide(&[0.0], 0.5, Some(VariantId::new(2)), Mode::Hull, &mut Rng::new(0)),
        Err(PolicyError::UnknownFloor { index: 2, count: 2 })
    );
}

/// One episode played twice by [`Stepper`]s with the same seed decides the
/// same at every step, whatever was drawn in between; step `k` draws from
/// stream `k` of the seed.
#[test]
fn a_stepper_draws_step_k_from_stream_k() {
    let p = policy_of(&fig3_batch(), exact(5.0));
    let states = [one_hot(0, 3), one_hot(2, 3), one_hot(0, 3)];
    let play = |seed| {
        let mut stepper = Stepper::new(2.5, seed);
        let mut chain = Vec::new();
        for s in &states {
            let d = stepper.decide(&p, s, Mode::Hull).expect("acts");
            assert_eq!(
                d,
                p.decide(
                    s,
                    stepper.budget(),
                    None,
                    Mode::Hull,
                    &mut Rng::stream(seed, stepper.step())
                )
                .expect("acts")
            );
            chain.push((d.action, stepper.budget()));
            stepper.advance(&d);
        }
        (chain, stepper.step())
    };
    let (a, steps) = play(11);
    assert_eq!(steps, 3);
    assert_eq!(a, play(11).0);
    // The chain: each step is decided with the budget the last one passed on.
    let seeds_differ = (0..40).any(|seed| play(seed).0 != a);
    assert!(seeds_differ, "the seed never changed a draw");
}

/// The fitted mode predicts the Q-functions of the actions it plays only,
/// and decides that SOLVE would find the budget feasible when one of the
/// grid points it read costs at most β (else it predicts every action and
/// checks them all). Checked against the full
/// prediction on a model of the paper's world: the same expected reward
/// and cost to the bit, and the infeasible flag SOLVE's full hull gives.
#[test]
fn fitted_decisions_value_their_mixture_as_the_full_prediction_does() {
    let world = crate::env::World::paper_5x5();
    let batch = crate::env::generate(&world, 3000, 4);
    let params = TrainParams {
        iterations: 4,
        ..TrainParams::default()
    };
    let p = policy_of(&batch, params);
    let (k, grid) = (p.grid().len(), p.grid().to_vec());
    let mut rng = Rng::new(9);
    let (mut checked, mut infeasible) = (0, 0);
    for i in 0..400 {
        let state = [(i % 20) as f64 * 0.21, (i / 20) as f64 * 0.21];
        let budget = [0.0, 0.01, 0.05, 0.12, 0.3, 0.77][i % 6];
        let d = p.act(&state, budget, Mode::Fitted, &mut rng).expect("acts");
        let mut q = Vec::new();
        p.q().predict(&state, 2, &grid, &mut q, &mut QScratch::default());
        let none_within = !q.chunks_exact(2).any(|x| x[1] <= budget);
        assert_eq!(d.infeasible, none_within, "{state:?} {budget}: {d:?}");
        if d.infeasible {
            infeasible += 1;
            continue;
        }
        assert_eq!(d.mode, "fitted");
        let (mut r, mut c) = (0.0, 0.0);
        for a in 0..p.n_actions() {
            let b = d.next_budgets[a];
            let j = grid.partition_point(|g| *g <= b).clamp(1, k - 1) - 1;
            let w = ((b - grid[j]) / (grid[j + 1] - grid[j])).clamp(0.0, 1.0);
            let at = |j: usize, o: usize| q[(a * k + j) * 2 + o];
            r += d.probabilities[a] * ((1.0 - w) * at(j, 0) + w * at(j + 1, 0));
            c += d.probabilities[a] * ((1.0 - w) * at(j, 1) + w * at(j + 1, 1));
        }
        assert_eq!((d.expected_reward, d.expected_cost), (r, c), "{state:?} {budget}");
        checked += 1;
    }
    // `dont_move` costs exactly 0 in this world, so no budget is infeasible
    // (the infeasible path has its own test above).
    assert_eq!((checked, infeasible), (400, 0));
}

/// Exploration mixes the uniform distribution into the decision and draws
/// the action from the mixture, with the budget the policy passes on with
/// that action; without it the decision is the policy's.
#[test]
fn exploring_mixes_the_uniform_distribution_into_the_decision() {
    let policy = crate::fitted_q::tests::policy_of(
        &crate::fitted_q::tests::gamble_batch(),
        crate::fitted_q::tests::exact_params(0.2, crate::params::BudgetMode::Feature),
    );
    let s0 = crate::fitted_q::tests::one_hot(0, 3);
    for mode in [Mode::Fitted, Mode::Hull] {
        let plain = Stepper::new(0.2, 9).decide(&policy, &s0, mode).expect("decides");
        assert_eq!(
            Stepper::new(0.2, 9)
                .decide_exploring(&policy, &s0, mode, 0.0)
                .expect("decides"),
            plain
        );
        // At 0.2 the policy goes (action 1) for sure: 0.7 x 1 + 0.3 / 2.
        let mut went = 0;
        for seed in 0..4000 {
            let d = Stepper::new(0.2, seed)
                .decide_exploring(&policy, &s0, mode, 0.3)
                .expect("decides");
            assert!((d.probabilities[0] - 0.15).abs() < 1e-9 && (d.probabilities[1] - 0.85).abs() < 1e-9);
            assert_eq!(d.next_budget, d.next_budgets[d.action]);
            assert_eq!(d.action_name, policy.action_names()[d.action]);
            went += usize::from(d.action == 1);
        }
        // Binomial(4000, 0.85): sd 22.6; 5 sd either side.
        assert!((went as f64 - 3400.0).abs() < 113.0, "{went}");
    }
}

/// One state, four terminal actions with exact (reward, cost): a0 (0, 0),
/// a1 (0.6, 0.25), a2 (0.9, 0.5), a3 (0.1, 0.125); a Lagrangian model at
/// prices 0, 1.5 and 10, whose greedy actions are a2 (0.9), a1 (0.6 − 1.5 ×
/// 0.25 = 0.225 against a2's 0.15) and a0 (every other action is below 0).
fn bandit_lagrange() -> BudgetedPolicy {
    bandit_at(
        &[(0, 0.0, 0.0), (1, 0.6, 0.25), (2, 0.9, 0.5), (3, 0.1, 0.125)],
        vec![0.0, 1.5, 10.0],
    )
}

/// A Lagrangian model at `lambdas` on one state whose terminal actions
/// have the exact `(action, reward, cost)`.
fn bandit_at(arms: &[(usize, f64, f64)], lambdas: Vec<f64>) -> BudgetedPolicy {
    let s = [1.0];
    let mut b = crate::dataset::Batch::new(1, arms.len());
    for &(a, r, c) in arms {
        b.push(crate::dataset::Transition {
            state: &s,
            action: a,
            reward: r,
            cost: c,
            next_state: &s,
            done: true,
        });
    }
    let params = TrainParams {
        algo: crate::params::Algorithm::Lagrange,
        lambdas,
        ..exact(1.0)
    };
    policy_of(&b, params)
}

#[test]
fn a_lagrangian_first_step_counts_an_action_both_ends_play_once_and_falls_back_on_free_actions() {
    // λ = 0 and 0.5 both play a2 (0.9 − 0.5 × 0.5 = 0.65 against a1's
    // 0.475): one point of the hull, a2 with probability 1.
    let arms = [(0, 0.0, 0.0), (1, 0.6, 0.25), (2, 0.9, 0.5)];
    let p = bandit_at(&arms, vec![0.0, 0.5]);
    let d = p.act(&[1.0], 0.6, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.probabilities.clone()), (2, vec![0.0, 0.0, 1.0]), "{d:?}");
    assert!(!d.infeasible, "{d:?}");
    // Every price above the budget (a2 costs 0.5 > 0.3): the free a0, and
    // a zero budget passed on for the rest of the episode.
    let d = p.act(&[1.0], 0.3, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.next_budgets.clone()), (0, vec![0.0; 3]), "{d:?}");
    let p = bandit_at(&arms, vec![0.0, 2.0]);
    let d = p.act(&[1.0], 0.1, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.probabilities.clone()), (0, vec![1.0, 0.0, 0.0]), "{d:?}");
    assert_eq!((d.next_budgets.clone(), d.infeasible), (vec![0.0; 3], false), "{d:?}");
    // One price: its greedy action at any budget it affords.
    let p = bandit_at(&arms, vec![2.0]);
    let d = p.act(&[1.0], 0.3, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.floor.map(|f| f.price)), (1, Some(2.0)), "{d:?}");
    // No free action (a0 costs too): a zero budget plays the cheapest,
    // infeasible; above the cheapest price's cost, that price.
    let costly = [(0, 0.0, 0.05), (1, 0.6, 0.25), (2, 0.9, 0.5)];
    let p = bandit_at(&costly, vec![0.0, 10.0]);
    assert_eq!(p.free_actions(), &[false, false, false]);
    let d = p.act(&[1.0], 0.0, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.infeasible), (0, true), "{d:?}");
    let d = p.act(&[1.0], 0.01, Mode::Fitted, &mut Rng::new(1)).expect("acts");
    assert_eq!((d.action, d.infeasible, d.next_budget), (0, true, 0.01), "{d:?}");
}

#[test]
fn a_lagrangian_first_step_mixes_the_two_prices_that_bracket_the_budget() {
    let p = bandit_lagrange();
    assert_eq!(p.floors(), vec![0.0, 1.5, 10.0]);
    assert_eq!(p.free_actions(), &[true, false, false, false]);
    // The prices' points (cost, reward): λ = 10 (0, 0), λ = 1.5 (0.25, 0.6),
    // λ = 0 (0.5, 0.9), all on the hull. β = 0.125: half λ = 10 (a0), half
    // λ = 1.5 (a1), estimated (0.3, 0.125); β = 0.375: half a1, half a2.
    // The leaves hold f32: 0.6 is 0.6 to 1e-7.
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    for (beta, want, reward) in [
        (0.125, [0.5, 0.5, 0.0, 0.0], 0.3),
        (0.375, [0.0, 0.5, 0.5, 0.0], 0.75),
        (0.25, [0.0, 1.0, 0.0, 0.0], 0.6),
        // Past the most rewarding point: λ = 0 alone.
        (1.0, [0.0, 0.0, 1.0, 0.0], 0.9),
    ] {
        let d = p.act(&[1.0], beta, Mode::Fitted, &mut Rng::new(0)).expect("acts");
        assert!(close(&d.probabilities, &want), "β {beta}: {d:?}");
        assert!((d.expected_reward - reward).abs() < 1e-6, "β {beta}: {d:?}");
        assert!((d.expected_cost - beta.min(0.5)).abs() < 1e-6, "β {beta}: {d:?}");
        assert_eq!(d.next_budgets, vec![beta; 4], "the budget passes on unchanged");
        assert_eq!((d.mode, d.infeasible, d.budget_clamped), ("lagrange", false, false));
    }
    // The price drawn is the episode's, and its greedy action is played.
    let mut drawn = [0usize; 3];
    for seed in 0..2000 {
        let d = p.act(&[1.0], 0.125, Mode::Hull, &mut Rng::new(seed)).expect("acts");
        let f = d.floor.expect("a price");
        drawn[f.variant.index()] += 1;
        assert_eq!(f.price, [0.0, 1.5, 10.0][f.variant.index()]);
        assert_eq!(d.action, [2, 1, 0][f.variant.index()], "{d:?}");
    }
    assert_eq!(drawn[0], 0);
    assert!((drawn[1] as f64 / 2000.0 - 0.5).abs() < 0.04, "{drawn:?}");
}

#[test]
fn a_lagrangian_first_step_reads_its_table_where_it_has_one() {
    // The bandit above, with a table of one row per action at its state
    // whose targets say a1 costs 0.125 at price 1.5 (its Q-functions say
    // 0.25): the hull's points are (0, 0), (0.125, 0.6) and (0.5, 0.9), so
    // β = 0.125 plays a1 alone where the trees' points mix a0 and a1.
    let states = [1.0, 1.0, 1.0, 1.0];
    let actions = [0, 1, 2, 3];
    let mut table = crate::policy::StartTable::new(&states, 1, &actions, 4, crate::params::StartNeighbours::Rows(3));
    let arms = [(0.0, 0.0), (0.6, 0.25), (0.9, 0.5), (0.1, 0.125)];
    for price in 0..3 {
        let mut t: Vec<f64> = arms.iter().flat_map(|&(r, c)| [r, c]).collect();
        if price == 1 {
            t[3] = 0.125;
        }
        table.push_price(&actions, &t);
    }
    let p = bandit_lagrange().with_start(table).expect("fits");
    let d = p.act(&[1.0], 0.125, Mode::Fitted, &mut Rng::new(0)).expect("acts");
    assert_eq!(d.probabilities, vec![0.0, 1.0, 0.0, 0.0], "{d:?}");
    assert!(
        (d.expected_reward - 0.6).abs() < 1e-6 && (d.expected_cost - 0.125).abs() < 1e-6,
        "{d:?}"
    );
    // A later step, and a zero budget, read the Q-functions as before.
    let later = p
        .decide(&[1.0], 0.125, Some(VariantId::new(1)), Mode::Fitted, &mut Rng::new(0))
        .expect("acts");
    assert!((later.expected_cost - 0.25).abs() < 1e-6, "{later:?}");
    let zero = p.act(&[1.0], 0.0, Mode::Fitted, &mut Rng::new(0)).expect("acts");
    assert_eq!(zero.probabilities, vec![1.0, 0.0, 0.0, 0.0]);
    // Only a Lagrangian model takes a table, and one that fits it.
    let wrong = crate::policy::StartTable::new(&states, 1, &actions, 4, crate::params::StartNeighbours::Auto);
    let e = bandit_lagrange().with_start(wrong).expect_err("no prices' targets");
    assert!(e.contains("action 0"), "{e}");
}

#[test]
fn a_lagrangian_episode_follows_its_price_and_a_zero_budget_plays_free_actions() {
    let p = bandit_lagrange();
    let mut rng = Rng::new(0);
    // Later steps: the price's greedy action alone, at any budget.
    for (k, a) in [(0, 2), (1, 1), (2, 0)] {
        let d = p
            .decide(&[1.0], 0.125, Some(VariantId::new(k)), Mode::Fitted, &mut rng)
            .expect("acts");
        let mut want = vec![0.0; 4];
        want[a] = 1.0;
        assert_eq!((d.action, d.probabilities), (a, want));
        assert_eq!(d.floor.map(|f| f.variant.index()), Some(k));
        // λ = 0's a2 costs 0.5 > 0.125, which the first step's mixture
        // allowed for: the episode's budget holds in expectation.
        assert!(!d.infeasible);
        assert_eq!(d.next_budgets, vec![0.125; 4]);
    }
    // A zero budget: the free a0 only, whatever the price followed.
    for variant in [None, Some(VariantId::new(0))] {
        let d = p.decide(&[1.0], 0.0, variant, Mode::Fitted, &mut rng).expect("acts");
        assert_eq!((d.action, d.probabilities.clone()), (0, vec![1.0, 0.0, 0.0, 0.0]));
        assert_eq!((d.next_budget, d.infeasible), (0.0, false));
    }
    // A Stepper keeps the price its first step drew.
    let mut stepper = Stepper::new(0.375, 9);
    let first = stepper.decide(&p, &[1.0], Mode::Fitted).expect("acts");
    stepper.advance(&first);
    let k = first.floor.expect("a price").variant;
    assert_eq!(stepper.variant(), Some(k));
    for _ in 0..5 {
        let d = stepper.decide(&p, &[1.0], Mode::Fitted).expect("acts");
        assert_eq!(d.floor.map(|f| f.variant), Some(k));
        assert_eq!(d.action, first.action);
        stepper.advance(&d);
    }
    assert_eq!(
        p.decide(&[1.0], 0.1, Some(VariantId::new(3)), Mode::Fitted, &mut rng),
        Err(PolicyError::UnknownFloor { index: 3, count: 3 })
    );
}
