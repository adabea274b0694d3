#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

use std::sync::Arc;
use std::time::Duration;

use super::*;

fn store(ttl_ms: u64, max: usize) -> EpisodeStore {
    let config = StoreConfig {
        ttl: Duration::from_millis(ttl_ms),
        max_episodes: max,
        sweep_every: Duration::from_millis(1),
    };
    EpisodeStore::new(config, "v1")
}

/// A decision passing on 90% of the budget; its action is the step mod 3.
fn halve(input: ActInput) -> Result<Decision, ApiError> {
    let (budget, step) = (input.budget, input.step);
    Ok(Decision {
        action: (step % 3) as usize,
        action_name: "a".into(),
        probabilities: vec![1.0],
        next_budgets: vec![budget * 0.9],
        next_budget: budget * 0.9,
        expected_reward: 0.0,
        expected_cost: 0.0,
        infeasible: false,
        budget_clamped: false,
        budget_used: budget,
        mode: "fitted".into(),
        floor: None,
        variant: 0,
    })
}

fn budget(b: f64) -> Budget {
    Budget::new(b).unwrap()
}

#[test]
fn acts_advance_the_step_and_the_budget() {
    let s = store(60_000, 10);
    let e = s.start(budget(1.0), Some(7)).unwrap();
    assert_eq!((e.step, e.seed, e.budget, e.ended), (0, 7, 1.0, false));
    let a = s.act(e.episode_id, &[0.0], None, halve).unwrap();
    assert_eq!((a.step, a.budget), (0, 1.0));
    let b = s.act(e.episode_id, &[0.0], Some(1), halve).unwrap();
    assert_eq!((b.step, b.budget), (1, 0.9));
    let v = s.get(e.episode_id).unwrap();
    assert_eq!(v.step, 2);
    assert!((v.budget - 0.81).abs() < 1e-12);
}

#[test]
fn the_first_decision_names_the_floor_every_later_one_gets() {
    let s = store(60_000, 10);
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let mut seen = Vec::new();
    for _ in 0..3 {
        s.act(id, &[0.0], None, |input| {
            seen.push(input.floor);
            // The first decision picks variant 2; later ones follow theirs.
            let mut d = halve(input)?;
            d.variant = input.floor.unwrap_or(2);
            Ok(d)
        })
        .unwrap();
    }
    assert_eq!(seen, vec![None, Some(2), Some(2)]);
}

#[test]
fn a_retry_returns_the_same_act_and_changes_nothing() {
    let s = store(60_000, 10);
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let first = s.act(id, &[1.0, 2.0], Some(0), halve).unwrap();
    // A retry of step 0 decides without a floor, as step 0 did.
    let retried = s
        .act(id, &[1.0, 2.0], Some(0), |input| {
            assert_eq!(
                (input.step, input.budget, input.floor, input.retry),
                (0, 1.0, None, true)
            );
            halve(input)
        })
        .unwrap();
    assert_eq!(retried, first);
    s.act(id, &[1.0, 2.0], Some(1), halve).unwrap();
    let before = s.get(id).unwrap();
    let mut asked = Vec::new();
    let again = s
        .act(id, &[1.0, 2.0], Some(1), |input| {
            asked.push(input);
            halve(input)
        })
        .unwrap();
    // Decided again from the inputs of step 1 (the budget it had then), as
    // a retry; the episode does not move on.
    assert_eq!(asked.len(), 1);
    // Its floor is the one step 0 picked (`halve` picks variant 0).
    assert_eq!(
        (asked[0].step, asked[0].budget, asked[0].floor, asked[0].retry),
        (1, first.decision.next_budget, Some(0), true)
    );
    assert_eq!((again.step, again.budget), (1, first.decision.next_budget));
    let after = s.get(id).unwrap();
    assert_eq!(
        (after.step, after.budget, after.floor),
        (before.step, before.budget, before.floor)
    );
    assert_eq!(after.step, 2);
    // Only the last step can be retried.
    assert_eq!(
        s.act(id, &[1.0, 2.0], Some(0), halve).unwrap_err().code(),
        "step_conflict"
    );
    let other_state = s.act(id, &[9.0, 2.0], Some(1), halve).unwrap_err();
    assert_eq!(other_state.code(), "step_conflict");
}

#[test]
fn gaps_and_stale_steps_conflict() {
    let s = store(60_000, 10);
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    for _ in 0..3 {
        s.act(id, &[0.0], None, halve).unwrap();
    }
    for bad in [0, 1, 4, 9, u64::MAX] {
        let e = s.act(id, &[0.0], Some(bad), halve).unwrap_err();
        assert!(
            matches!(e, ApiError::StepConflict { expected: 3, found, .. } if found == bad),
            "{e:?}"
        );
    }
    assert_eq!(s.get(id).unwrap().step, 3);
}

#[test]
fn a_failed_decision_does_not_advance() {
    let s = store(60_000, 10);
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let e = s
        .act(id, &[0.0], None, |_| Err(ApiError::invalid("state", None, "bad")))
        .unwrap_err();
    assert_eq!(e.code(), "invalid_value");
    assert_eq!(s.get(id).unwrap().step, 0);
}

#[test]
fn parallel_acts_are_serialized() {
    let s = Arc::new(store(60_000, 10));
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let handles: Vec<_> = (0..8)
        .map(|_| {
            let s = s.clone();
            std::thread::spawn(move || {
                (0..50)
                    .map(|_| s.act(id, &[0.0], None, halve).unwrap())
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    let mut acts: Vec<Acted> = handles.into_iter().flat_map(|h| h.join().unwrap()).collect();
    acts.sort_by_key(|a| a.step);
    assert_eq!(
        acts.iter().map(|a| a.step).collect::<Vec<_>>(),
        (0..400).collect::<Vec<_>>()
    );
    for w in acts.windows(2) {
        assert_eq!(w[1].budget, w[0].decision.next_budget);
    }
}

#[test]
fn ended_episodes_conflict_and_free_their_slot() {
    let s = store(60_000, 2);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    s.start(budget(1.0), None).unwrap();
    assert_eq!(s.start(budget(1.0), None).unwrap_err().code(), "too_many_episodes");
    s.end(a).unwrap();
    assert!(s.get(a).unwrap().ended);
    assert_eq!(s.act(a, &[0.0], None, halve).unwrap_err().code(), "episode_ended");
    assert_eq!(s.end(a).unwrap_err().code(), "episode_ended");
    assert_eq!(s.live(), 1);
    s.start(budget(1.0), None).unwrap();
}

#[test]
fn ended_episodes_beyond_the_cap_are_forgotten() {
    let s = store(60_000, 1);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(a).unwrap();
    let b = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(b).unwrap();
    assert!(s.get(a).unwrap().ended);
    assert_eq!(s.get(b).unwrap_err().code(), "unknown_episode");
}

#[test]
fn idle_episodes_expire_lazily_and_by_sweep() {
    let s = store(20, 2);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    let b = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(b).unwrap();
    std::thread::sleep(Duration::from_millis(60));
    assert_eq!(s.get(a).unwrap_err().code(), "unknown_episode");
    assert_eq!(s.live(), 0);
    assert_eq!(s.sweep(), 1); // the ended one
    assert_eq!(s.get(b).unwrap_err().code(), "unknown_episode");
}

#[test]
fn a_full_store_sweeps_before_refusing() {
    let s = store(20, 1);
    s.start(budget(1.0), None).unwrap();
    std::thread::sleep(Duration::from_millis(60));
    s.start(budget(1.0), None).unwrap();
}
