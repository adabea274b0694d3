//! The episode stores' behaviour: one suite, run against the memory store
//! and against a real Redis (Debian's `redis-server` on a free port), and
//! what only Redis does (expiry by Redis, key prefixes, other models'
//! episodes, Redis going away and coming back).
#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

#[path = "common/redis.rs"]
mod redis_server;

use std::sync::Arc;
use std::time::Duration;

use bftq::policy::{Decision, Floor, PolicyError, Stepper, VariantId};
use bftq::server::{Budget, EpisodeId, Episodes, ModelKey, StoreConfig, StoreError, StoreSpec, SystemClock};
use redis_server::Redis;

fn config(max_episodes: usize) -> StoreConfig {
    StoreConfig {
        ttl: Duration::from_secs(60),
        max_episodes,
        sweep_every: Duration::from_secs(1),
    }
}

/// A decision passing on 90% of the budget; its action is the step mod 3.
fn halve(_model: &str, stepper: &Stepper) -> Result<Decision, StoreError> {
    let budget = stepper.budget();
    Ok(Decision {
        action: (stepper.step() % 3) as usize,
        action_name: "a".into(),
        probabilities: vec![1.0],
        next_budgets: vec![budget * 0.9],
        next_budget: budget * 0.9,
        expected_reward: stepper.seed() as f64,
        expected_cost: 0.0,
        infeasible: false,
        budget_clamped: false,
        budget_used: budget,
        mode: "fitted",
        floor: None,
    })
}

/// `halve` on a model with floors, whose first step picks variant 2.
fn halve_floored(model: &str, stepper: &Stepper) -> Result<Decision, StoreError> {
    let variant = stepper.variant().unwrap_or(VariantId::new(2));
    Ok(Decision {
        floor: Some(Floor {
            variant,
            price: variant.index() as f64,
        }),
        ..halve(model, stepper)?
    })
}

fn budget(b: f64) -> Budget {
    Budget::new(b).unwrap()
}

/// The model `m1` of the suite's episodes.
fn m1() -> ModelKey {
    ModelKey::new("m1")
}

/// The stores of the suite: memory, and Redis when redis-server is here.
async fn stores(max_episodes: usize) -> Vec<(Episodes, Option<Redis>)> {
    let mut out = Vec::new();
    let memory = Episodes::open(&StoreSpec::Memory, config(max_episodes), Arc::new(SystemClock));
    out.push((memory.await.unwrap(), None));
    if let Some(redis) = Redis::start() {
        let spec = StoreSpec::Redis {
            url: redis.url(),
            prefix: "suite".into(),
        };
        let store = Episodes::open(&spec, config(max_episodes), Arc::new(SystemClock));
        out.push((store.await.unwrap(), Some(redis)));
    }
    out
}

#[tokio::test]
async fn acts_advance_the_step_and_the_budget_chain() {
    for (s, _redis) in stores(10).await {
        let e = s.start(budget(1.0), Some(7), &m1()).await.unwrap();
        assert_eq!((e.step, e.seed, e.budget, e.ended), (0, 7, 1.0, false), "{}", s.kind());
        assert_eq!(&*e.model_version, "m1");
        let a = s.act(e.episode_id, &[0.0], None, halve).await.unwrap();
        assert_eq!((a.step, a.budget, a.retry), (0, 1.0, false));
        let b = s.act(e.episode_id, &[0.5], Some(1), halve).await.unwrap();
        assert_eq!((b.step, b.budget), (1, 0.9));
        let v = s.get(e.episode_id).await.unwrap();
        // Floats keep their bits through the store.
        assert_eq!((v.step, v.budget), (2, 1.0 * 0.9 * 0.9), "{}", s.kind());
    }
}

#[tokio::test]
async fn a_retry_decides_the_same_step_again_and_changes_nothing() {
    for (s, _redis) in stores(10).await {
        let id = s.start(budget(1.0), Some(5), &m1()).await.unwrap().episode_id;
        let first = s.act(id, &[1.0, 2.0], Some(0), halve_floored).await.unwrap();
        let retried = s
            .act(id, &[1.0, 2.0], Some(0), |m: &str, st: &Stepper| {
                // Step 0 is decided without a floor, as it was.
                assert_eq!((st.step(), st.budget(), st.variant()), (0, 1.0, None));
                halve_floored(m, st)
            })
            .await
            .unwrap();
        assert!(retried.retry, "{}", s.kind());
        assert_eq!(retried.decision, first.decision);
        s.act(id, &[1.0, 2.0], Some(1), halve_floored).await.unwrap();
        let before = s.get(id).await.unwrap();
        let again = s
            .act(id, &[1.0, 2.0], Some(1), |m: &str, st: &Stepper| {
                assert_eq!((st.step(), st.variant(), st.seed()), (1, Some(VariantId::new(2)), 5));
                halve_floored(m, st)
            })
            .await
            .unwrap();
        assert_eq!(
            (again.step, again.budget, again.retry),
            (1, first.decision.next_budget, true)
        );
        let after = s.get(id).await.unwrap();
        assert_eq!(
            (after.step, after.budget, after.floor),
            (before.step, before.budget, before.floor)
        );
        assert_eq!(after.floor, Some(2.0), "{}", s.kind());
        for (step, state) in [(0, [1.0, 2.0]), (1, [9.0, 2.0]), (5, [1.0, 2.0])] {
            let e = s.act(id, &state, Some(step), halve).await.unwrap_err();
            assert!(
                matches!(e, StoreError::StepConflict { expected: 2, .. }),
                "{} {e:?}",
                s.kind()
            );
        }
    }
}

#[tokio::test]
async fn gaps_and_stale_steps_conflict() {
    for (s, _redis) in stores(10).await {
        let id = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        for _ in 0..3 {
            s.act(id, &[0.0], None, halve).await.unwrap();
        }
        for bad in [0, 1, 4, 9, u64::MAX] {
            let e = s.act(id, &[0.0], Some(bad), halve).await.unwrap_err();
            assert!(
                matches!(e, StoreError::StepConflict { expected: 3, found, .. } if found == bad),
                "{} {e:?}",
                s.kind()
            );
        }
        assert_eq!(s.get(id).await.unwrap().step, 3);
    }
}

#[tokio::test]
async fn a_failed_decision_changes_nothing() {
    for (s, _redis) in stores(10).await {
        let id = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        let e = s
            .act(id, &[0.0], None, |_: &str, _: &Stepper| {
                Err(PolicyError::Budget(-1.0).into())
            })
            .await;
        assert_eq!(e.unwrap_err(), StoreError::Policy(PolicyError::Budget(-1.0)));
        assert_eq!(s.get(id).await.unwrap().step, 0);
    }
}

#[tokio::test]
async fn ended_and_unknown_episodes() {
    for (s, _redis) in stores(2).await {
        let a = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        s.start(budget(1.0), None, &m1()).await.unwrap();
        assert_eq!(s.live().await.unwrap(), 2, "{}", s.kind());
        let full = s.start(budget(1.0), None, &m1()).await.unwrap_err();
        assert_eq!(full, StoreError::TooManyEpisodes(2));
        s.end(a).await.unwrap();
        assert!(s.get(a).await.unwrap().ended);
        assert_eq!(
            s.act(a, &[0.0], None, halve).await.unwrap_err(),
            StoreError::EpisodeEnded(a)
        );
        assert_eq!(s.end(a).await.unwrap_err(), StoreError::EpisodeEnded(a));
        assert_eq!(s.live().await.unwrap(), 1);
        s.start(budget(1.0), None, &m1()).await.unwrap();
        let unknown: EpisodeId = "00000000000000000000000000000001".parse().unwrap();
        assert_eq!(s.get(unknown).await.unwrap_err(), StoreError::UnknownEpisode(unknown));
        assert_eq!(
            s.act(unknown, &[0.0], None, halve).await.unwrap_err(),
            StoreError::UnknownEpisode(unknown)
        );
        assert_eq!(s.end(unknown).await.unwrap_err(), StoreError::UnknownEpisode(unknown));
    }
}

#[tokio::test]
async fn live_episodes_are_counted_by_model_and_decided_by_theirs() {
    for (s, _redis) in stores(10).await {
        let (one, two) = (m1(), ModelKey::new("m2"));
        let a = s.start(budget(1.0), None, &one).await.unwrap().episode_id;
        s.start(budget(1.0), None, &one).await.unwrap();
        let c = s.start(budget(1.0), None, &two).await.unwrap();
        assert_eq!(&*c.model_version, "m2");
        let counts = (s.live_on(&one).await.unwrap(), s.live_on(&two).await.unwrap());
        assert_eq!(counts, (2, 1), "{}", s.kind());
        let seen = std::sync::Mutex::new(Vec::new());
        let acted = s
            .act(c.episode_id, &[0.0], None, |model: &str, st: &Stepper| {
                seen.lock().unwrap().push(model.to_string());
                halve(model, st)
            })
            .await
            .unwrap();
        assert_eq!(&*acted.model_version, "m2");
        assert_eq!(*seen.lock().unwrap(), ["m2"], "{}", s.kind());
        s.end(a).await.unwrap();
        s.end(c.episode_id).await.unwrap();
        let counts = (s.live_on(&one).await.unwrap(), s.live_on(&two).await.unwrap());
        assert_eq!(counts, (1, 0), "{}", s.kind());
        assert_eq!(s.live().await.unwrap(), 1);
    }
}

#[tokio::test]
async fn ended_episodes_beyond_the_cap_are_forgotten() {
    for (s, _redis) in stores(1).await {
        let a = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        s.end(a).await.unwrap();
        let b = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        s.end(b).await.unwrap();
        assert!(s.get(a).await.unwrap().ended, "{}", s.kind());
        assert_eq!(
            s.get(b).await.unwrap_err(),
            StoreError::UnknownEpisode(b),
            "{}",
            s.kind()
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn parallel_acts_on_one_episode_are_serialized() {
    for (s, _redis) in stores(10).await {
        let s = Arc::new(s);
        let id = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
        let tasks: Vec<_> = (0..40)
            .map(|_| {
                let s = s.clone();
                tokio::spawn(async move { s.act(id, &[0.0], None, halve).await.unwrap() })
            })
            .collect();
        let mut acts = Vec::new();
        for t in tasks {
            acts.push(t.await.unwrap());
        }
        acts.sort_by_key(|a| a.step);
        assert_eq!(
            acts.iter().map(|a| a.step).collect::<Vec<_>>(),
            (0..40).collect::<Vec<_>>(),
            "{}",
            s.kind()
        );
        for w in acts.windows(2) {
            assert_eq!(w[1].budget, w[0].decision.next_budget);
        }
        assert_eq!(s.get(id).await.unwrap().step, 40);
    }
}

/// Two Redis stores on one Redis and prefix: two replicas.
async fn replicas(redis: &Redis, prefix: &str) -> (Episodes, Episodes) {
    let spec = StoreSpec::Redis {
        url: redis.url(),
        prefix: prefix.into(),
    };
    let open = || Episodes::open(&spec, config(100), Arc::new(SystemClock));
    (open().await.unwrap(), open().await.unwrap())
}

#[tokio::test]
async fn replicas_share_episodes_and_decide_them_on_their_model() {
    let Some(redis) = Redis::start() else { return };
    let (a, b) = replicas(&redis, "bftq").await;
    let id = a.start(budget(1.0), Some(3), &m1()).await.unwrap().episode_id;
    let first = a.act(id, &[0.0], None, halve).await.unwrap();
    // A retry of step 0 sent to the other replica: the same decision, no spending.
    let retried = b.act(id, &[0.0], Some(0), halve).await.unwrap();
    assert!(retried.retry);
    assert_eq!(retried.decision, first.decision);
    for step in 1..6 {
        let s = if step % 2 == 0 { &a } else { &b };
        let acted = s.act(id, &[0.0], Some(step), halve).await.unwrap();
        assert_eq!(acted.step, step);
    }
    assert_eq!(b.get(id).await.unwrap().step, 6);
    // What one replica kept of the episode is behind once the other moved
    // it on: a retry of a step the other has passed is a conflict, and an
    // episode the other ended is ended.
    let e = a.act(id, &[0.0], Some(4), halve).await.unwrap_err();
    assert!(
        matches!(
            e,
            StoreError::StepConflict {
                expected: 6,
                found: 4,
                ..
            }
        ),
        "{e:?}"
    );
    b.act(id, &[0.0], Some(6), halve).await.unwrap();
    assert_eq!(a.act(id, &[0.0], None, halve).await.unwrap().step, 7);
    assert_eq!(a.live().await.unwrap(), 1);
    b.act(id, &[0.0], Some(7), halve).await.unwrap();
    assert_eq!(b.live().await.unwrap(), 1, "a retry keeps the episode counted once");
    b.end(id).await.unwrap();
    assert_eq!(
        a.act(id, &[0.0], None, halve).await.unwrap_err(),
        StoreError::EpisodeEnded(id)
    );
    assert_eq!(
        a.act(id, &[0.0], Some(7), halve).await.unwrap_err(),
        StoreError::EpisodeEnded(id)
    );
    assert_eq!(a.live().await.unwrap(), 0);
    let id = a.start(budget(1.0), Some(4), &m1()).await.unwrap().episode_id;
    a.act(id, &[0.0], None, halve).await.unwrap();
    // Another replica is told the episode's model; one that has not
    // loaded it refuses, and the episode is unchanged.
    let (_, other) = replicas(&redis, "bftq").await;
    let only_m2 = |model: &str, st: &Stepper| {
        if model == "m2" {
            halve(model, st)
        } else {
            Err(StoreError::ModelMismatch {
                episode: model.into(),
                served: "m2".into(),
                loaded: vec!["m2".into()],
            })
        }
    };
    let e = other.act(id, &[0.0], None, only_m2).await.unwrap_err();
    assert_eq!(
        e,
        StoreError::ModelMismatch {
            episode: "m1".into(),
            served: "m2".into(),
            loaded: vec!["m2".into()],
        }
    );
    assert_eq!(other.get(id).await.unwrap().step, 1);
    // Another prefix is another service: it knows nothing of the episode.
    let (elsewhere, _) = replicas(&redis, "other").await;
    assert_eq!(elsewhere.get(id).await.unwrap_err(), StoreError::UnknownEpisode(id));
    let keys = redis.cli(&["--scan", "--pattern", "bftq:*"]);
    let mut keys: Vec<&str> = keys.lines().collect();
    keys.sort_unstable();
    let first = "bftq:ep:".to_string();
    assert_eq!(keys.len(), 5, "{keys:?}");
    assert!(keys.iter().filter(|k| k.starts_with(&first)).count() == 2, "{keys:?}");
    for key in ["bftq:live", "bftq:ended", "bftq:models:m1:live"] {
        assert!(keys.contains(&key), "{key} not in {keys:?}");
    }
}

#[tokio::test]
async fn redis_expires_episodes_and_every_use_refreshes_the_ttl() {
    let Some(redis) = Redis::start() else { return };
    let spec = StoreSpec::Redis {
        url: redis.url(),
        prefix: "ttl".into(),
    };
    let cfg = StoreConfig {
        ttl: Duration::from_secs(100),
        ..config(10)
    };
    let s = Episodes::open(&spec, cfg, Arc::new(SystemClock)).await.unwrap();
    let id = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
    let key = format!("ttl:ep:{id}");
    let pttl = || redis.cli(&["PTTL", &key]).parse::<i64>().unwrap();
    assert!((90_000..=100_000).contains(&pttl()), "{}", pttl());
    redis.cli(&["PEXPIRE", &key, "50000"]);
    s.get(id).await.unwrap();
    assert!(pttl() <= 50_000, "reading is not a use");
    s.act(id, &[0.0], None, halve).await.unwrap();
    assert!(pttl() > 90_000, "an act is a use");
    redis.cli(&["PEXPIRE", &key, "50000"]);
    s.act(id, &[0.0], Some(0), halve).await.unwrap();
    assert!(pttl() > 90_000, "a retry is a use");
    s.end(id).await.unwrap();
    assert!(pttl() > 90_000, "an ended episode is kept until its TTL");
    // Expired by Redis: gone, and no longer counted.
    let other = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
    redis.cli(&["PEXPIRE", &format!("ttl:ep:{other}"), "1"]);
    redis.cli(&["ZADD", "ttl:live", "1", &other.to_string()]);
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(s.get(other).await.unwrap_err(), StoreError::UnknownEpisode(other));
    assert_eq!(s.live().await.unwrap(), 0);
}

#[tokio::test]
async fn redis_away_is_unavailable_and_its_return_is_noticed() {
    let Some(mut redis) = Redis::start() else { return };
    let spec = StoreSpec::Redis {
        url: redis.url(),
        prefix: "away".into(),
    };
    let s = Episodes::open(&spec, config(10), Arc::new(SystemClock)).await.unwrap();
    s.ready().await.unwrap();
    redis.stop();
    assert!(matches!(s.ready().await, Err(StoreError::Unavailable(_))));
    assert!(matches!(
        s.start(budget(1.0), None, &m1()).await,
        Err(StoreError::Unavailable(_))
    ));
    redis.restart();
    // The connection is re-made by itself: no new store.
    let mut back = false;
    for _ in 0..100 {
        if s.ready().await.is_ok() {
            back = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(back, "the store did not reconnect");
    let id = s.start(budget(1.0), None, &m1()).await.unwrap().episode_id;
    s.act(id, &[0.0], None, halve).await.unwrap();
    // Redis unreachable at start: a clear error.
    let port = redis.port;
    drop(redis);
    let spec = StoreSpec::Redis {
        url: format!("redis://127.0.0.1:{port}"),
        prefix: "away".into(),
    };
    let e = Episodes::open(&spec, config(10), Arc::new(SystemClock))
        .await
        .unwrap_err();
    assert!(
        matches!(&e, StoreError::Unavailable(why) if why.contains(&port.to_string())),
        "{e}"
    );
}

use bftq::server::{FedBack, Feedback, Outcome};

/// The feedback of `step`: its reward and cost, a next state, not done.
fn fed(step: u64, reward: f64, cost: f64) -> Feedback {
    Feedback {
        step,
        reward,
        cost,
        next_state: Some(vec![step as f64, 1.0]),
        done: false,
    }
}

/// Whether two outcomes agree (Redis sums with HINCRBYFLOAT: within 1e-9).
fn same_outcome(a: &Outcome, b: &Outcome) -> bool {
    a.budget == b.budget && (a.reward - b.reward).abs() < 1e-9 && (a.cost - b.cost).abs() < 1e-9
}

#[tokio::test]
async fn feedback_is_taken_once_per_acted_step_and_done_ends_the_episode() {
    for (s, _redis) in stores(10).await {
        let kind = s.kind();
        let model = m1();
        let id = s.start(budget(0.5), Some(3), &model).await.unwrap().episode_id;
        let (live, live_on) = (s.live().await.unwrap(), s.live_on(&model).await.unwrap());
        assert_eq!((live, live_on), (1, 1), "{kind}");
        // Nothing acted yet: no step to take feedback for.
        let step0 = fed(0, 0.5, 0.25);
        assert_eq!(
            s.feedback(id, &step0).await.unwrap_err(),
            StoreError::NotActed { step: 0, next: 0 },
            "{kind}"
        );
        s.act(id, &[0.0, 0.0], None, halve).await.unwrap();
        let first = s.feedback(id, &step0).await.unwrap();
        assert_eq!(
            first,
            FedBack {
                repeat: false,
                model_version: "m1".into(),
                ended: None,
            },
            "{kind}"
        );
        // The same again is a repeat; other values are a conflict.
        let again = s.feedback(id, &step0).await.unwrap();
        assert!(again.repeat, "{kind}");
        assert_eq!((&*again.model_version, again.ended), ("m1", None), "{kind}");
        let others = [
            Feedback {
                reward: 1.0,
                ..step0.clone()
            },
            Feedback {
                cost: 0.5,
                ..step0.clone()
            },
            Feedback {
                next_state: Some(vec![9.0, 9.0]),
                ..step0.clone()
            },
            Feedback {
                next_state: None,
                ..step0.clone()
            },
            Feedback {
                done: true,
                ..step0.clone()
            },
        ];
        for other in &others {
            assert_eq!(
                s.feedback(id, other).await.unwrap_err(),
                StoreError::FeedbackConflict { step: 0 },
                "{kind} {other:?}"
            );
        }
        assert!(!s.get(id).await.unwrap().ended, "{kind}: a conflict ends nothing");
        assert_eq!(
            s.feedback(id, &fed(1, 1.0, 0.5)).await.unwrap_err(),
            StoreError::NotActed { step: 1, next: 1 },
            "{kind}"
        );
        // Steps 1, 2 and 3 acted; feedback out of order is taken.
        for _ in 0..3 {
            s.act(id, &[0.0, 0.0], None, halve).await.unwrap();
        }
        for step in [fed(2, 0.25, 0.0), fed(1, 1.0, 0.5)] {
            let taken = s.feedback(id, &step).await.unwrap();
            assert_eq!((taken.repeat, taken.ended), (false, None), "{kind} {step:?}");
        }
        assert!(!s.get(id).await.unwrap().ended, "{kind}");
        // `done` ends the episode with the totals reported.
        let last = Feedback {
            done: true,
            next_state: None,
            ..fed(3, 0.25, 0.25)
        };
        let done = s.feedback(id, &last).await.unwrap();
        assert!(!done.repeat, "{kind}");
        assert_eq!(&*done.model_version, "m1", "{kind}");
        let outcome = done
            .ended
            .unwrap_or_else(|| panic!("{kind}: the done feedback did not end the episode"));
        let expected = Outcome {
            budget: Some(0.5),
            reward: 0.5 + 0.25 + 1.0 + 0.25,
            cost: 0.25 + 0.0 + 0.5 + 0.25,
        };
        assert!(
            same_outcome(&outcome, &expected),
            "{kind}: {outcome:?}, not {expected:?}"
        );
        assert!(s.get(id).await.unwrap().ended, "{kind}");
        assert_eq!(
            s.act(id, &[0.0, 0.0], None, halve).await.unwrap_err(),
            StoreError::EpisodeEnded(id),
            "{kind}"
        );
        assert_eq!(s.end(id).await.unwrap_err(), StoreError::EpisodeEnded(id), "{kind}");
        assert_eq!(s.live().await.unwrap(), live - 1, "{kind}");
        assert_eq!(s.live_on(&model).await.unwrap(), live_on - 1, "{kind}");
        // The done feedback again is a repeat, even now; new feedback is not taken.
        let repeated = s.feedback(id, &last).await.unwrap();
        assert_eq!(
            repeated,
            FedBack {
                repeat: true,
                model_version: "m1".into(),
                ended: None,
            },
            "{kind}"
        );
        assert_eq!(
            s.feedback(id, &fed(4, 0.0, 0.0)).await.unwrap_err(),
            StoreError::EpisodeEnded(id),
            "{kind}"
        );
        assert_eq!(
            s.live().await.unwrap(),
            live - 1,
            "{kind}: a repeat frees no other slot"
        );
        // An episode never created.
        let unknown: EpisodeId = "00000000000000000000000000000001".parse().unwrap();
        assert_eq!(
            s.feedback(unknown, &fed(0, 0.0, 0.0)).await.unwrap_err(),
            StoreError::UnknownEpisode(unknown),
            "{kind}"
        );
    }
}
