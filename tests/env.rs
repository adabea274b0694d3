//! The 2-D world of docs/formats.md §2 and the batch generator, through the public API.

#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

use bftq::env::{
    ACTION_NAMES, DONT_MOVE, Disc, Env, EnvError, MOVE_BOTTOM, MOVE_RIGHT, World, default_hole_count, generate,
};
use bftq::rng::Rng;

fn disc(x: f64, y: f64, radius: f64) -> Disc {
    Disc { center: [x, y], radius }
}

/// A noiseless 5x5 world: goal at (4, 4), one hole at (1, 0).
fn still_world() -> World {
    World {
        size: 5,
        start: [0.0, 0.0],
        goal: disc(4.0, 4.0, 0.5),
        holes: vec![disc(1.0, 0.0, 0.5)],
        noise_std: 0.0,
        horizon: 20,
        distractors: 0,
    }
}

fn step(w: &World, s: [f64; 2], a: usize) -> bftq::env::Step {
    w.step(&s, a, &mut Rng::new(0))
}

#[test]
fn env_is_send_sync_and_describes_itself() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<World>();
    let w = still_world();
    let env: &dyn Env = &w;
    assert_eq!(env.state_dim(), 2);
    assert_eq!(env.n_actions(), 3);
    assert_eq!(env.action_names(), ["move_right", "move_bottom", "dont_move"]);
    assert_eq!(ACTION_NAMES, ["move_right", "move_bottom", "dont_move"]);
    assert_eq!((MOVE_RIGHT, MOVE_BOTTOM, DONT_MOVE), (0, 1, 2));
    assert_eq!(env.start(), vec![0.0, 0.0]);
    assert_eq!(env.horizon(), 20);
}

#[test]
fn a_move_outside_every_disc_continues_with_nothing() {
    let w = still_world();
    let s = step(&w, [0.0, 0.0], MOVE_BOTTOM);
    assert_eq!(s.next_state, vec![0.0, 1.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 0.0, false));
    let s = step(&w, [2.0, 1.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![3.0, 1.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 0.0, false));
}

#[test]
fn a_hole_ends_the_episode_with_cost_one() {
    let w = still_world();
    let s = step(&w, [0.0, 0.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![1.0, 0.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 1.0, true));
    // The rim counts as inside: distance <= radius.
    let s = step(&w, [0.5, 0.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![1.5, 0.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 1.0, true));
}

#[test]
fn the_goal_ends_the_episode_with_reward_one() {
    let w = still_world();
    let s = step(&w, [3.0, 4.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![4.0, 4.0]);
    assert_eq!((s.reward, s.cost, s.done), (1.0, 0.0, true));
    let s = step(&w, [3.7, 3.0], MOVE_BOTTOM);
    assert_eq!((s.reward, s.cost, s.done), (1.0, 0.0, true));
}

#[test]
fn the_goal_is_tested_before_the_holes() {
    let mut w = still_world();
    w.holes = vec![disc(4.0, 4.0, 1.0), disc(3.8, 4.0, 0.5)];
    let s = step(&w, [3.0, 4.0], MOVE_RIGHT);
    assert_eq!((s.reward, s.cost, s.done), (1.0, 0.0, true));
    // In the hole but outside the goal disc: a failure.
    let s = step(&w, [2.0, 4.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![3.0, 4.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 1.0, true));
}

#[test]
fn only_the_end_point_is_tested() {
    let mut w = still_world();
    w.holes = vec![disc(1.0, 0.0, 0.3)];
    // The segment from (0.4, 0) to (1.4, 0) crosses the hole's centre.
    let s = step(&w, [0.4, 0.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![1.4, 0.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 0.0, false));
    // Near the goal: a move down from (3.4, 4) clips back to (3.4, 4), which
    // is 0.6 from the goal centre: outside, whatever the path.
    let s = step(&w, [3.4, 4.0], MOVE_BOTTOM);
    assert_eq!(s.next_state, vec![3.4, 4.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 0.0, false));
}

#[test]
fn moves_clip_at_the_borders() {
    let mut w = still_world();
    w.goal = disc(0.0, 4.0, 0.5);
    let s = step(&w, [4.0, 1.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![4.0, 1.0]);
    assert!(!s.done);
    let s = step(&w, [2.0, 4.0], MOVE_BOTTOM);
    assert_eq!(s.next_state, vec![2.0, 4.0]);
    let s = step(&w, [3.6, 2.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![4.0, 2.0]);
    // With noise, every coordinate stays in [0, size - 1].
    w.noise_std = 2.0;
    let mut rng = Rng::new(3);
    for _ in 0..2000 {
        let s = w.step(&[0.0, 4.0], MOVE_RIGHT, &mut rng);
        assert!(
            s.next_state.iter().all(|v| (0.0..=4.0).contains(v)),
            "{:?}",
            s.next_state
        );
    }
}

#[test]
fn clipping_happens_before_the_tests() {
    let mut w = still_world();
    // Beyond the border the unclipped point would be 0.6 from the hole centre.
    w.holes = vec![disc(4.0, 1.0, 0.5)];
    let s = step(&w, [3.6, 1.0], MOVE_RIGHT);
    assert_eq!(s.next_state, vec![4.0, 1.0]);
    assert_eq!((s.reward, s.cost, s.done), (0.0, 1.0, true));
}

#[test]
fn dont_move_ends_with_nothing_and_draws_no_noise() {
    let mut w = still_world();
    w.noise_std = 0.5;
    for s0 in [[0.0, 0.0], [2.3, 1.7], [1.0, 0.0], [4.0, 4.0]] {
        let mut rng = Rng::new(11);
        let s = w.step(&s0, DONT_MOVE, &mut rng);
        assert_eq!(s.next_state, s0.to_vec());
        assert_eq!((s.reward, s.cost, s.done), (0.0, 0.0, true));
        assert_eq!(rng.next_u64(), Rng::new(11).next_u64());
    }
}

#[test]
fn noise_is_x_then_y_and_scaled_by_noise_std() {
    let mut w = still_world();
    w.holes.clear();
    w.noise_std = 0.25;
    let s = w.step(&[2.0, 2.0], MOVE_RIGHT, &mut Rng::new(5));
    let mut rng = Rng::new(5);
    let (nx, ny) = (rng.normal(), rng.normal());
    assert_eq!(s.next_state, vec![2.0 + 1.0 + 0.25 * nx, 2.0 + 0.25 * ny]);
}

#[test]
fn json_round_trips_and_matches_the_contract_example() {
    let text = r#"{
      "size": 5,
      "start": [0.0, 0.0],
      "goal": {"center": [4.0, 4.0], "radius": 0.5},
      "holes": [{"center": [1.0, 1.0], "radius": 0.5}],
      "noise_std": 0.25,
      "horizon": 20
    }"#;
    let w = World::from_json_str(text, "example").unwrap();
    assert_eq!(
        w,
        World {
            size: 5,
            start: [0.0, 0.0],
            goal: disc(4.0, 4.0, 0.5),
            holes: vec![disc(1.0, 1.0, 0.5)],
            noise_std: 0.25,
            horizon: 20,
            distractors: 0,
        }
    );
    let again = World::from_json_str(&w.to_json_pretty(), "again").unwrap();
    assert_eq!(again, w);
    let r = World::random(7, 9, 4);
    assert_eq!(World::from_json_str(&r.to_json_pretty(), "r").unwrap(), r);
    // The written form keeps the contract's field names and an integer size.
    let v: serde_json::Value = serde_json::from_str(&w.to_json_pretty()).unwrap();
    assert_eq!(v["size"], serde_json::json!(5));
    assert_eq!(v["goal"]["center"], serde_json::json!([4.0, 4.0]));
    assert_eq!(v["holes"][0]["radius"], serde_json::json!(0.5));
    assert_eq!(v["horizon"], serde_json::json!(20));
}

#[test]
fn unknown_fields_are_ignored_and_holes_may_be_omitted() {
    let text = r#"{"size": 3, "start": [0, 0], "name": "later", "version": 2,
        "goal": {"center": [2, 2], "radius": 0.5, "color": "green"},
        "noise_std": 0.1, "horizon": 6, "extra": {"nested": [1, 2]}}"#;
    let w = World::from_json_str(text, "future.json").unwrap();
    assert!(w.holes.is_empty());
    assert_eq!(w.goal, disc(2.0, 2.0, 0.5));
}

fn invalid_field(err: EnvError) -> (String, String) {
    match err {
        EnvError::Invalid { field, message } => (field, message),
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn validation_names_the_field_and_the_value_found() {
    type Edit = fn(&mut World);
    let cases: Vec<(Edit, &str, &str)> = vec![
        ((|w| w.size = 1), "size", "1"),
        ((|w| w.start = [5.0, 0.0]), "start", "5.0"),
        ((|w| w.start = [0.0, -0.1]), "start", "-0.1"),
        ((|w| w.start = [f64::NAN, 0.0]), "start", "NaN"),
        ((|w| w.goal.center = [4.0, 4.5]), "goal.center", "4.5"),
        ((|w| w.goal.radius = 0.0), "goal.radius", "0"),
        ((|w| w.goal.radius = f64::INFINITY), "goal.radius", "inf"),
        ((|w| w.holes.push(disc(9.0, 1.0, 0.5))), "holes[1].center", "9.0"),
        ((|w| w.holes.push(disc(2.0, 1.0, -0.5))), "holes[1].radius", "-0.5"),
        ((|w| w.noise_std = -0.25), "noise_std", "-0.25"),
        ((|w| w.noise_std = f64::NAN), "noise_std", "NaN"),
        ((|w| w.horizon = 0), "horizon", "0"),
    ];
    for (edit, field, found) in cases {
        let mut w = still_world();
        edit(&mut w);
        let (f, message) = invalid_field(w.validate().unwrap_err());
        assert_eq!(f, field);
        assert!(message.contains(found), "{field}: {message}");
    }
    assert!(still_world().validate().is_ok());
}

#[test]
fn parsed_worlds_are_validated_and_errors_name_the_source() {
    let text = r#"{"size": 4, "start": [0, 0], "goal": {"center": [3, 3], "radius": 0.5},
        "holes": [{"center": [1, 1], "radius": 0.5}, {"center": [2, 1], "radius": 0}],
        "noise_std": 0.2, "horizon": 10}"#;
    let err = World::from_json_str(text, "mine.json").unwrap_err();
    let shown = err.to_string();
    assert!(
        shown.contains("holes[1].radius") && shown.contains("mine.json"),
        "{shown}"
    );
    let (field, _) = invalid_field(err);
    assert_eq!(field, "holes[1].radius");
}

#[test]
fn json_errors_keep_line_and_column_and_name_the_source() {
    let cases = [
        "{\"size\": 5,\n \"start\": [0, 0],,\n}",
        "{\"size\": 5, \"start\": [0, 0]}",
        "{\"size\": 5, \"start\": [0, 0, 0], \"goal\": {\"center\": [4, 4], \"radius\": 1}, \"noise_std\": 0, \"horizon\": 3}",
        "{\"size\": \"five\"}",
        "[1, 2]",
        "",
    ];
    for text in cases {
        match World::from_json_str(text, "bad.json") {
            Err(e @ EnvError::Json { .. }) => {
                let shown = e.to_string();
                assert!(shown.contains("bad.json"), "{shown}");
                assert!(shown.contains("line") && shown.contains("column"), "{shown}");
            }
            other => panic!("expected a JSON error for {text:?}, got {other:?}"),
        }
    }
    let three = "{\"size\": 5, \"start\": [0, 0, 1]}";
    let shown = World::from_json_str(three, "x").unwrap_err().to_string();
    assert!(shown.contains("[x, y]") && shown.contains("[0.0, 0.0, 1.0]"), "{shown}");
    let shown = World::from_json_str("{\"size\": 5, \"start\": [0, 0]}", "x")
        .unwrap_err()
        .to_string();
    assert!(shown.contains("missing field `goal`"), "{shown}");
    let shown = World::from_json_str("{\"size\": 5, \"horizon\": -2}", "x")
        .unwrap_err()
        .to_string();
    assert!(shown.contains("`horizon`") && shown.contains("-2"), "{shown}");
}

#[test]
fn load_reads_files_and_names_them_in_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.json");
    let w = World::random(6, 7, 1);
    std::fs::write(&path, w.to_json_pretty()).unwrap();
    assert_eq!(World::load(&path).unwrap(), w);

    let missing = dir.path().join("missing.json");
    let err = World::load(&missing).unwrap_err();
    assert!(matches!(err, EnvError::Io { .. }));
    assert!(err.to_string().contains("missing.json"), "{err}");

    std::fs::write(&path, "{ not json").unwrap();
    let err = World::load(&path).unwrap_err();
    assert!(matches!(err, EnvError::Json { .. }));
    assert!(err.to_string().contains("w.json"), "{err}");
}

#[test]
fn the_built_in_world_is_the_shipped_file() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/worlds/paper-5x5.json");
    let w = World::paper_5x5();
    assert_eq!(World::load(path).unwrap(), w);
    assert_eq!(w.size, 5);
    assert_eq!(w.start, [0.0, 0.0]);
    assert_eq!(w.goal, disc(4.0, 4.0, 0.5));
    assert_eq!(w.noise_std, 0.25);
    assert_eq!(w.horizon, 20);
    assert!(!w.holes.is_empty());
}

#[test]
fn random_worlds_avoid_start_and_goal_and_depend_only_on_the_seed() {
    for size in [2, 3, 5, 10, 17] {
        let n = default_hole_count(size);
        for seed in 0..40 {
            let w = World::random(size, n, seed);
            assert!(w.validate().is_ok());
            assert_eq!(w, World::random(size, n, seed));
            assert_eq!(w.holes.len(), n);
            let far = (size - 1) as f64;
            assert_eq!(w.start, [0.0, 0.0]);
            assert_eq!(w.goal, disc(far, far, 0.5));
            assert_eq!(w.noise_std, 0.25);
            assert_eq!(w.horizon, 4 * size);
            let mut cells: Vec<[f64; 2]> = w.holes.iter().map(|h| h.center).collect();
            for h in &w.holes {
                assert_eq!(h.radius, 0.5);
                assert!(h.center.iter().all(|v| v.fract() == 0.0 && (0.0..=far).contains(v)));
                assert_ne!(h.center, [0.0, 0.0]);
                assert_ne!(h.center, [far, far]);
            }
            cells.sort_by(|a, b| a.partial_cmp(b).unwrap());
            cells.dedup();
            assert_eq!(cells.len(), n, "holes share a cell");
        }
    }
    assert_ne!(World::random(10, 20, 1), World::random(10, 20, 2));
    assert_eq!(default_hole_count(10), 20);
    assert_eq!(default_hole_count(5), 5);
}

#[test]
fn generate_is_deterministic_and_has_every_action() {
    let w = World::paper_5x5();
    let a = generate(&w, 500, 42);
    assert_eq!(a, generate(&w, 500, 42));
    assert_ne!(a, generate(&w, 500, 43));
    assert_eq!(a.len(), 500);
    assert_eq!(a.state_dim, 2);
    assert_eq!(a.n_actions, 3);
    // A batch is the prefix of any larger one with the same seed.
    let b = generate(&w, 200, 42);
    assert_eq!(b.states[..], a.states[..400]);
    assert_eq!(b.actions[..], a.actions[..200]);
    // n_actions comes from the world, not from the actions drawn.
    assert_eq!(generate(&w, 1, 0).n_actions, 3);
    assert_eq!(generate(&w, 0, 0).n_actions, 3);
    let counts = a.summary().per_action;
    assert!(counts.iter().all(|c| *c > 120), "{counts:?}");
}

#[test]
fn generated_transitions_follow_the_world() {
    let w = World::paper_5x5();
    let batch = generate(&w, 3000, 7);
    let (mut goals, mut holes) = (0, 0);
    for t in batch.iter() {
        let s = [t.state[0], t.state[1]];
        assert!(!w.is_terminal(s), "sampled a terminal state {s:?}");
        assert!(s.iter().all(|v| (0.0..=4.0).contains(v)));
        assert!(t.next_state.iter().all(|v| (0.0..=4.0).contains(v)));
        let n = [t.next_state[0], t.next_state[1]];
        match t.action {
            DONT_MOVE => {
                assert_eq!(t.next_state, t.state);
                assert_eq!((t.reward, t.cost, t.done), (0.0, 0.0, true));
            }
            _ if w.goal.contains(n) => {
                goals += 1;
                assert_eq!((t.reward, t.cost, t.done), (1.0, 0.0, true));
            }
            _ if w.is_terminal(n) => {
                holes += 1;
                assert_eq!((t.reward, t.cost, t.done), (0.0, 1.0, true));
            }
            _ => assert_eq!((t.reward, t.cost, t.done), (0.0, 0.0, false)),
        }
    }
    assert!(goals > 0 && holes > 0, "goals {goals}, holes {holes}");
}

#[test]
fn generated_move_noise_has_mean_zero_and_std_noise_std() {
    let w = World {
        size: 12,
        start: [0.0, 0.0],
        goal: disc(11.0, 11.0, 0.5),
        holes: vec![],
        noise_std: 0.25,
        horizon: 48,
        distractors: 0,
    };
    let batch = generate(&w, 40_000, 2024);
    let mut dx = Vec::new();
    let mut dy = Vec::new();
    for t in batch.iter().filter(|t| t.action == MOVE_RIGHT) {
        // Far enough from the borders (> 6 std) that clipping never happens.
        if (1.5..=8.5).contains(&t.state[0]) && (1.5..=9.5).contains(&t.state[1]) {
            dx.push(t.next_state[0] - t.state[0] - 1.0);
            dy.push(t.next_state[1] - t.state[1]);
        }
    }
    assert!(dx.len() > 5000, "{}", dx.len());
    for (name, v) in [("x", &dx), ("y", &dy)] {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(mean.abs() < 0.015, "{name} mean {mean}");
        assert!((std - 0.25).abs() < 0.015, "{name} std {std}");
    }
}

#[test]
fn sample_state_falls_back_to_start_when_everything_is_terminal() {
    let w = World {
        size: 3,
        start: [0.0, 0.0],
        goal: disc(1.0, 1.0, 5.0),
        holes: vec![],
        noise_std: 0.0,
        horizon: 3,
        distractors: 0,
    };
    assert_eq!(w.sample_state(&mut Rng::new(1)), vec![0.0, 0.0]);
}

#[test]
fn distractors_widen_the_state_with_features_that_change_nothing() {
    let plain = World {
        noise_std: 0.25,
        ..World::paper_5x5()
    };
    let wide = World {
        distractors: 18,
        ..plain.clone()
    };
    assert_eq!((plain.state_dim(), wide.state_dim()), (2, 20));
    // The start: the world's, then half-way for each distractor.
    let start = wide.start();
    assert_eq!(&start[..2], &plain.start()[..]);
    assert!(start[2..].iter().all(|&v| v == 2.0), "{start:?}");
    // A move draws its two normals first, then the distractors: the first
    // two coordinates, the reward, the cost and the end are the 2-D world's.
    let mut state = start.clone();
    for (seed, a) in [MOVE_RIGHT, MOVE_BOTTOM, MOVE_RIGHT].into_iter().enumerate() {
        let seed = seed as u64;
        let (narrow, broad) = (
            plain.step(&state[..2], a, &mut Rng::new(seed)),
            wide.step(&state, a, &mut Rng::new(seed)),
        );
        assert_eq!(&broad.next_state[..2], &narrow.next_state[..]);
        assert_eq!(
            (broad.reward, broad.cost, broad.done),
            (narrow.reward, narrow.cost, narrow.done)
        );
        assert_eq!(broad.next_state.len(), 20);
        assert!(broad.next_state[2..].iter().all(|v| (0.0..=4.0).contains(v)));
        assert_ne!(broad.next_state[2..], state[2..], "the distractors are drawn afresh");
        state = broad.next_state;
    }
    // A batch has 20-wide states whose distractors spread over [0, 4].
    let batch = generate(&wide, 2000, 5);
    assert_eq!(batch.state_dim, 20);
    let d: Vec<f64> = batch.states.chunks(20).map(|s| s[7]).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    assert!(
        (mean - 2.0).abs() < 0.1 && d.iter().all(|v| (0.0..=4.0).contains(v)),
        "{mean}"
    );
    // In JSON: a field, left out when 0, checked when given.
    let text = wide.to_json_pretty();
    assert!(text.contains("\"distractors\": 18"), "{text}");
    assert_eq!(World::from_json_str(&text, "t").unwrap(), wide);
    assert!(!plain.to_json_pretty().contains("distractors"));
    let integral = text.replace("\"distractors\": 18", "\"distractors\": 18.0");
    assert_eq!(World::from_json_str(&integral, "t").unwrap().distractors, 18);
    let half = text.replace("\"distractors\": 18", "\"distractors\": 1.5");
    let e = World::from_json_str(&half, "t").unwrap_err().to_string();
    assert!(e.contains("distractors"), "{e}");
    let too_many = World {
        distractors: 1001,
        ..plain
    };
    let (field, message) = invalid_field(too_many.validate().unwrap_err());
    assert_eq!(field, "distractors");
    assert!(message.contains("1001"), "{message}");
}
