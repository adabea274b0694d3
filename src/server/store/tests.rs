//! The memory store's own: expiry by its clock. What both stores do
//! (the budget chain, retries, conflicts, limits) is one suite,
//! `tests/store.rs`, run against each.
#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

use std::sync::Arc;
use std::time::Duration;

use super::*;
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
    (EpisodeStore::with_clock(config, clock.clone()), clock)
}

/// A decision passing on 90% of the budget; its action is the step mod 3.
fn halve(_model: &str, stepper: &Stepper) -> Result<crate::policy::Decision, StoreError> {
    let budget = stepper.budget();
    Ok(crate::policy::Decision {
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

fn budget(b: f64) -> Budget {
    Budget::new(b).unwrap()
}

#[test]
fn idle_episodes_expire_lazily_and_by_sweep() {
    let (s, clock) = store(Duration::from_secs(20), 2);
    let m = ModelKey::new("v1");
    let a = s.start(budget(1.0), None, &m).unwrap().episode_id;
    let b = s.start(budget(1.0), None, &m).unwrap().episode_id;
    assert_eq!(m.live(), 2);
    s.end(b).unwrap();
    assert_eq!(m.live(), 1, "an ended episode no longer counts on its model");
    // At the TTL an episode is still there; just past it, it is gone.
    clock.advance(Duration::from_secs(20));
    assert!(s.get(a).is_ok());
    assert_eq!(s.sweep(), 0);
    clock.advance(Duration::from_millis(1));
    assert_eq!(s.get(a).unwrap_err(), StoreError::UnknownEpisode(a));
    assert_eq!((s.live(), m.live()), (0, 0));
    assert_eq!(s.sweep(), 1); // the ended one
    assert_eq!(s.get(b).unwrap_err(), StoreError::UnknownEpisode(b));
}

#[test]
fn using_an_episode_keeps_it_alive_and_reading_does_not() {
    let (s, clock) = store(Duration::from_secs(20), 2);
    let id = s.start(budget(1.0), None, &ModelKey::new("v1")).unwrap().episode_id;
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
    s.start(budget(1.0), None, &ModelKey::new("v1")).unwrap();
    assert_eq!(
        s.start(budget(1.0), None, &ModelKey::new("v1")).unwrap_err(),
        StoreError::TooManyEpisodes(1)
    );
    clock.advance(Duration::from_secs(21));
    s.start(budget(1.0), None, &ModelKey::new("v1")).unwrap();
}
