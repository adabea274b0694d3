#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

use std::sync::Arc;
use std::time::Duration;

use super::*;
use crate::policy::{Floor, VariantId};
use crate::server::domain::Budget;

/// A store with `ttl`, room for `max` live episodes and a clock that moves
/// only when the test says.
fn store(ttl: Duration, max: usize) -> (EpisodeStore, Arc<ManualClock>) {
    let config = StoreConfig {
        ttl,
        max_episodes: max,
        sweep_every: Duration::from_millis(1),
    };
    let clock = Arc::new(ManualClock::default());
    (EpisodeStore::with_clock(config, "v1", clock.clone()), clock)
}

fn roomy() -> EpisodeStore {
    store(Duration::from_secs(60), 10).0
}

/// A decision passing on 90% of the budget; its action is the step mod 3.
fn halve(stepper: &Stepper) -> Result<Decision, PolicyError> {
    let budget = stepper.budget();
    Ok(Decision {
        action: (stepper.step() % 3) as usize,
        action_name: "a".into(),
        probabilities: vec![1.0],
        next_budgets: vec![budget * 0.9],
        next_budget: budget * 0.9,
        expected_reward: 0.0,
        expected_cost: 0.0,
        infeasible: false,
        budget_clamped: false,
        budget_used: budget,
        mode: "fitted",
        floor: None,
    })
}

/// `halve` on a model with floors, whose first step picks variant 2.
fn halve_floored(stepper: &Stepper) -> Result<Decision, PolicyError> {
    let variant = stepper.variant().unwrap_or(VariantId::new(2));
    Ok(Decision {
        floor: Some(Floor {
            variant,
            price: variant.index() as f64,
        }),
        ..halve(stepper)?
    })
}

fn budget(b: f64) -> Budget {
    Budget::new(b).unwrap()
}

#[test]
fn acts_advance_the_step_and_the_budget() {
    let s = roomy();
    let e = s.start(budget(1.0), Some(7)).unwrap();
    assert_eq!((e.step, e.seed, e.budget, e.ended), (0, 7, 1.0, false));
    let a = s.act(e.episode_id, &[0.0], None, halve).unwrap();
    assert_eq!((a.step, a.budget, a.retry), (0, 1.0, false));
    let b = s.act(e.episode_id, &[0.0], Some(1), halve).unwrap();
    assert_eq!((b.step, b.budget), (1, 0.9));
    let v = s.get(e.episode_id).unwrap();
    assert_eq!(v.step, 2);
    assert!((v.budget - 0.81).abs() < 1e-12);
}

#[test]
fn the_first_decision_names_the_floor_every_later_one_gets() {
    let s = roomy();
    let id = s.start(budget(1.0), Some(3)).unwrap().episode_id;
    let mut seen = Vec::new();
    for _ in 0..3 {
        s.act(id, &[0.0], None, |stepper| {
            seen.push(stepper.variant());
            halve_floored(stepper)
        })
        .unwrap();
    }
    assert_eq!(seen, vec![None, Some(VariantId::new(2)), Some(VariantId::new(2))]);
    assert_eq!(s.get(id).unwrap().floor, Some(2.0));
}

#[test]
fn a_retry_returns_the_same_act_and_changes_nothing() {
    let s = roomy();
    let id = s.start(budget(1.0), Some(5)).unwrap().episode_id;
    let first = s.act(id, &[1.0, 2.0], Some(0), halve_floored).unwrap();
    // A retry of step 0 decides from step 0's stepper: no floor yet.
    let retried = s
        .act(id, &[1.0, 2.0], Some(0), |stepper| {
            assert_eq!((stepper.step(), stepper.budget(), stepper.variant()), (0, 1.0, None));
            halve_floored(stepper)
        })
        .unwrap();
    assert!(retried.retry);
    assert_eq!(
        (retried.step, retried.budget, &retried.decision),
        (0, 1.0, &first.decision)
    );
    s.act(id, &[1.0, 2.0], Some(1), halve_floored).unwrap();
    let before = s.get(id).unwrap();
    let mut asked = Vec::new();
    let again = s
        .act(id, &[1.0, 2.0], Some(1), |stepper| {
            asked.push(*stepper);
            halve_floored(stepper)
        })
        .unwrap();
    // Decided again from step 1's stepper (the budget it had then, the
    // floor step 0 picked, the same draw), as a retry: nothing moves on.
    assert_eq!(asked.len(), 1);
    assert_eq!(
        (asked[0].step(), asked[0].budget(), asked[0].variant(), asked[0].seed()),
        (1, first.decision.next_budget, Some(VariantId::new(2)), 5)
    );
    assert_eq!(
        (again.step, again.budget, again.retry),
        (1, first.decision.next_budget, true)
    );
    let after = s.get(id).unwrap();
    assert_eq!(
        (after.step, after.budget, after.floor),
        (before.step, before.budget, before.floor)
    );
    assert_eq!(after.step, 2);
    // Only the last step can be retried, and only with its state.
    for (step, state) in [(0, [1.0, 2.0]), (1, [9.0, 2.0])] {
        let e = s.act(id, &state, Some(step), halve).unwrap_err();
        assert!(matches!(e, StoreError::StepConflict { expected: 2, .. }), "{e:?}");
    }
}

#[test]
fn gaps_and_stale_steps_conflict() {
    let s = roomy();
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    for _ in 0..3 {
        s.act(id, &[0.0], None, halve).unwrap();
    }
    for bad in [0, 1, 4, 9, u64::MAX] {
        let e = s.act(id, &[0.0], Some(bad), halve).unwrap_err();
        assert!(
            matches!(e, StoreError::StepConflict { expected: 3, found, .. } if found == bad),
            "{e:?}"
        );
    }
    assert_eq!(s.get(id).unwrap().step, 3);
}

#[test]
fn a_failed_decision_does_not_advance() {
    let s = roomy();
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let e = s.act(id, &[0.0], None, |_| Err(PolicyError::Budget(-1.0))).unwrap_err();
    assert_eq!(e, StoreError::Policy(PolicyError::Budget(-1.0)));
    assert_eq!(s.get(id).unwrap().step, 0);
}

#[test]
fn parallel_acts_are_serialized() {
    let s = Arc::new(roomy());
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
    let (s, _) = store(Duration::from_secs(60), 2);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    s.start(budget(1.0), None).unwrap();
    assert_eq!(s.start(budget(1.0), None).unwrap_err(), StoreError::TooManyEpisodes(2));
    s.end(a).unwrap();
    assert!(s.get(a).unwrap().ended);
    assert_eq!(s.act(a, &[0.0], None, halve).unwrap_err(), StoreError::EpisodeEnded(a));
    assert_eq!(s.end(a).unwrap_err(), StoreError::EpisodeEnded(a));
    assert_eq!(s.live(), 1);
    s.start(budget(1.0), None).unwrap();
}

#[test]
fn ended_episodes_beyond_the_cap_are_forgotten() {
    let (s, _) = store(Duration::from_secs(60), 1);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(a).unwrap();
    let b = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(b).unwrap();
    assert!(s.get(a).unwrap().ended);
    assert_eq!(s.get(b).unwrap_err(), StoreError::UnknownEpisode(b));
}

#[test]
fn idle_episodes_expire_lazily_and_by_sweep() {
    let (s, clock) = store(Duration::from_secs(20), 2);
    let a = s.start(budget(1.0), None).unwrap().episode_id;
    let b = s.start(budget(1.0), None).unwrap().episode_id;
    s.end(b).unwrap();
    // At the TTL an episode is still there; just past it, it is gone.
    clock.advance(Duration::from_secs(20));
    assert!(s.get(a).is_ok());
    assert_eq!(s.sweep(), 0);
    clock.advance(Duration::from_millis(1));
    assert_eq!(s.get(a).unwrap_err(), StoreError::UnknownEpisode(a));
    assert_eq!(s.live(), 0);
    assert_eq!(s.sweep(), 1); // the ended one
    assert_eq!(s.get(b).unwrap_err(), StoreError::UnknownEpisode(b));
}

#[test]
fn using_an_episode_keeps_it_alive_and_reading_does_not() {
    let (s, clock) = store(Duration::from_secs(20), 2);
    let id = s.start(budget(1.0), None).unwrap().episode_id;
    let created = s.get(id).unwrap().created_at;
    clock.advance(Duration::from_secs(15));
    s.act(id, &[0.0], None, halve).unwrap();
    clock.advance(Duration::from_secs(15));
    // 30 s after creation, 15 s after the act: alive, and its last use shown.
    let v = s.get(id).unwrap();
    assert_eq!(v.last_used_at.duration_since(created).unwrap(), Duration::from_secs(15));
    clock.advance(Duration::from_secs(6));
    assert_eq!(s.get(id).unwrap_err(), StoreError::UnknownEpisode(id));
}

#[test]
fn a_full_store_sweeps_before_refusing() {
    let (s, clock) = store(Duration::from_secs(20), 1);
    s.start(budget(1.0), None).unwrap();
    assert_eq!(s.start(budget(1.0), None).unwrap_err(), StoreError::TooManyEpisodes(1));
    clock.advance(Duration::from_secs(21));
    s.start(budget(1.0), None).unwrap();
}
