//! The `bftq` binary as a user runs it: real files, real processes.
#![allow(clippy::unwrap_used, reason = "tests fail loudly on unexpected errors")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn bftq(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bftq")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = bftq(args);
    assert!(
        out.status.success(),
        "bftq {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs a failing command; returns its stderr after checking it is one line
/// without a panic or backtrace.
fn fails(args: &[&str]) -> String {
    let out = bftq(args);
    assert!(!out.status.success(), "bftq {args:?} should fail");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!err.contains("panicked") && !err.contains("backtrace"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    err
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const FIG1: &str = "state_0,action,reward,cost,next_state_0,done\n1,0,0,0,1,1\n1,1,10,1,1,1\n";
const FIG3: &str = "state_0,state_1,state_2,action,reward,cost,next_state_0,next_state_1,next_state_2,done\n\
1,0,0,0,0,0,0,1,0,0\n1,0,0,1,2,1,0,0,1,0\n0,1,0,0,10,2,0,0,0,1\n0,1,0,1,5,5,0,0,0,1\n\
0,0,1,0,9,2,0,0,0,1\n0,0,1,1,0,0,0,0,0,1\n";

fn train_exact(dir: &Path, csv: &str, budget_max: &str, extra: &[&str]) -> String {
    let data = write(dir, "batch.csv", csv);
    let model = dir.join("model.bftq");
    let (data, model_s) = (data.to_str().unwrap(), model.to_str().unwrap());
    let mut args = vec![
        "train",
        "--data",
        data,
        "--out",
        model_s,
        "--regressor",
        "tree",
        "--min-leaf",
        "1",
        "--gamma",
        "1",
        "--gamma-c",
        "1",
        "--budget-max",
        budget_max,
        "--quiet",
    ];
    args.extend_from_slice(extra);
    ok(&args);
    model_s.to_string()
}

fn act(model: &str, state: &str, budget: f64, mode: &str) -> Value {
    let b = budget.to_string();
    serde_json::from_str(&ok(&[
        "act", "--model", model, "--state", state, "--budget", &b, "--mode", mode,
    ]))
    .unwrap()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn fig1_through_train_and_act() {
    let dir = tempfile::tempdir().unwrap();
    for budget_mode in ["axis", "feature"] {
        let model = train_exact(dir.path(), FIG1, "1", &["--budget-mode", budget_mode]);
        for mode in ["fitted", "hull"] {
            let d = act(&model, "1", 0.5, mode);
            assert!((num(&d, "expected_reward") - 5.0).abs() < 1e-6, "{d}");
            assert!((d["probabilities"][1].as_f64().unwrap() - 0.5).abs() < 1e-6, "{d}");
            let d = act(&model, "1", 0.25, mode);
            assert!((num(&d, "expected_reward") - 2.5).abs() < 1e-6, "{d}");
            // The contract's decision fields.
            for key in [
                "action",
                "probabilities",
                "next_budgets",
                "next_budget",
                "expected_reward",
                "expected_cost",
            ] {
                assert!(d.get(key).is_some(), "{key} missing in {d}");
            }
        }
    }
}

#[test]
fn fig3_through_train_and_act() {
    let dir = tempfile::tempdir().unwrap();
    let model = train_exact(dir.path(), FIG3, "5", &[]);
    for mode in ["fitted", "hull"] {
        let d = act(&model, "1,0,0", 1.5, mode);
        assert!((num(&d, "expected_reward") - 6.0).abs() < 1e-6, "{d}");
        assert!((d["probabilities"][0].as_f64().unwrap() - 0.5).abs() < 1e-6, "{d}");
        // The budget passed to s2 with a1 makes s2 play a1.
        let to_s2 = d["next_budgets"][1].as_f64().unwrap();
        let at_s2 = act(&model, "0,0,1", to_s2, mode);
        assert_eq!(at_s2["action"], 1, "{at_s2}");
        assert!((num(&act(&model, "1,0,0", 2.5, mode), "expected_reward") - 10.5).abs() < 1e-6);
        for beta in [3.0, 4.5] {
            assert!((num(&act(&model, "1,0,0", beta, mode), "expected_reward") - 11.0).abs() < 1e-6);
        }
        let d = act(&model, "1,0,0", 0.5, mode);
        assert_eq!(d["infeasible"], true, "{d}");
    }
}

/// From s0, a1 leads to s1 or s2 (1/2 each); there a1 buys reward 1 for
/// cost 0.1 (s1) or 0.1 for 0.1 (s2); a0 stops.
const GAMBLE: &str = "state_0,state_1,state_2,action,reward,cost,next_state_0,next_state_1,next_state_2,done\n\
1,0,0,0,0,0,1,0,0,1\n1,0,0,1,0,0,0,1,0,0\n1,0,0,1,0,0,0,0,1,0\n0,1,0,0,0,0,1,0,0,1\n\
0,1,0,1,1,0.1,1,0,0,1\n0,0,1,0,0,0,1,0,0,1\n0,0,1,1,0.1,0.1,1,0,0,1\n";

#[test]
fn price_floors_through_train_act_and_inspect() {
    let dir = tempfile::tempdir().unwrap();
    let model = train_exact(dir.path(), GAMBLE, "0.2", &["--floors", "2,20"]);
    let info: Value = serde_json::from_str(&ok(&["inspect", "--model", &model])).unwrap();
    assert_eq!(info["price_floors"], serde_json::json!([0.0, 2.0, 20.0]), "{info}");
    let plain: Value = serde_json::from_str(&ok(&[
        "inspect",
        "--model",
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper-5x5.bftq"),
    ]))
    .unwrap();
    assert!(plain.get("price_floors").is_none(), "{plain}");
    // Floor 0 is a model's plain policy, floors or not.
    let d: Value = serde_json::from_str(&ok(&[
        "act",
        "--model",
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper-5x5.bftq"),
        "--state",
        "0,0",
        "--budget",
        "0.1",
        "--floor",
        "0",
    ]))
    .unwrap();
    assert!(d.get("floor").is_none(), "{d}");
    // The first step picks floor 2: s2's purchase is off its hull, so the
    // budget goes where it buys 10 per unit (hand-worked in the library's
    // tests: 0.5 for 0.05, where the plain policy gets 0.275).
    let d = act(&model, "1,0,0", 0.05, "fitted");
    assert_eq!((num(&d, "floor"), d["mode"].as_str()), (2.0, Some("hull")), "{d}");
    assert!((num(&d, "expected_reward") - 0.5).abs() < 1e-6, "{d}");
    let follow = |state: &str, floor: &str| -> Value {
        serde_json::from_str(&ok(&[
            "act", "--model", &model, "--state", state, "--budget", "0.1", "--floor", floor,
        ]))
        .unwrap()
    };
    assert_eq!(follow("0,0,1", "2")["action"], 0); // floor 2: s2 stops
    assert_eq!(follow("0,0,1", "0")["action"], 1); // the plain policy buys
    let err = fails(&[
        "act", "--model", &model, "--state", "0,0,1", "--budget", "0.1", "--floor", "3",
    ]);
    assert!(err.contains("--floor 3") && err.contains("[0.0, 2.0, 20.0]"), "{err}");
    let data = dir.path().join("batch.csv");
    let out = dir.path().join("bad.bftq");
    let err = fails(&[
        "train",
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--floors",
        "2,1",
    ]);
    assert!(err.contains("floors"), "{err}");
}

#[test]
fn the_same_seed_gives_the_same_model_file() {
    let dir = tempfile::tempdir().unwrap();
    let batch = dir.path().join("b.csv");
    let b = batch.to_str().unwrap();
    ok(&["generate", "--transitions", "600", "--seed", "4", "--out", b]);
    let mut models = Vec::new();
    for name in ["m1", "m2"] {
        let m = dir.path().join(name);
        ok(&[
            "train",
            "--data",
            b,
            "--out",
            m.to_str().unwrap(),
            "--trees",
            "3",
            "--iterations",
            "3",
            "--quiet",
        ]);
        models.push(bftq::model::Model::load(&m).unwrap());
    }
    // Everything but the measured timings is identical.
    assert!(models[0].policy == models[1].policy, "policies differ");
    assert_eq!(models[0].fingerprint().unwrap(), models[1].fingerprint().unwrap());
    assert_eq!(models[0].info.params, models[1].info.params);
}

#[test]
fn bad_input_gives_one_line_with_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let bad = write(
        dir.path(),
        "bad.csv",
        "state_0,action,reward,cost,next_state_0,done\n1,0,0,0,1,1\n1,x,0,0,1,1\n",
    );
    let model = dir.path().join("m.bftq");
    let m = model.to_str().unwrap();
    let err = fails(&["train", "--data", bad.to_str().unwrap(), "--out", m]);
    assert!(err.contains("line 3") && err.contains("column 2"), "{err}");
    assert!(!model.exists(), "no model is written from bad data");
    // The cause is said once, not once per layer that carries it.
    let said_once = |err: &str| {
        let cause = err.rsplit(": ").next().unwrap().trim_end();
        assert_eq!(err.matches(cause).count(), 1, "{err}");
    };
    let err = fails(&["train", "--data", "/nonexistent.csv", "--out", m]);
    assert!(err.contains("/nonexistent.csv"), "{err}");
    said_once(&err);
    for args in [
        &["inspect", "--model", "/nonexistent.bftq"][..],
        &[
            "eval",
            "--model",
            concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper-5x5.bftq"),
            "--world",
            "/nonexistent.json",
            "--budgets",
            "0.1",
        ],
        &["serve", "--addr", "192.0.2.1:9"],
    ] {
        said_once(&fails(args));
    }
    let good = write(dir.path(), "good.csv", FIG1);
    let err = fails(&["train", "--data", good.to_str().unwrap(), "--out", m, "--gamma", "2"]);
    assert!(err.contains("gamma"), "{err}");
    let junk = write(dir.path(), "junk.bftq", "not a model");
    let err = fails(&[
        "act",
        "--model",
        junk.to_str().unwrap(),
        "--state",
        "1",
        "--budget",
        "0.5",
    ]);
    assert!(err.contains("not a bftq model"), "{err}");
    let model = train_exact(dir.path(), FIG1, "1", &[]);
    let err = fails(&["act", "--model", &model, "--state", "1,2", "--budget", "0.5"]);
    assert!(err.contains("expects 1"), "{err}");
    let err = fails(&["act", "--model", &model, "--state", "1", "--budget", "-1"]);
    assert!(err.contains("budget"), "{err}");
    let mut bytes = std::fs::read(&model).unwrap();
    bytes.truncate(bytes.len() / 2);
    let cut = dir.path().join("cut.bftq");
    std::fs::write(&cut, bytes).unwrap();
    let err = fails(&[
        "act",
        "--model",
        cut.to_str().unwrap(),
        "--state",
        "1",
        "--budget",
        "0.5",
    ]);
    assert!(err.contains("truncated"), "{err}");
    // The suite refuses what it cannot run before running anything.
    let out = dir.path().to_str().unwrap();
    for (flag, value) in [("--worlds", "0"), ("--transitions", "0"), ("--optimum-spacing", "0")] {
        let err = fails(&["experiment", "suite", flag, value, "--out", out]);
        let field = flag.trim_start_matches("--").replace("optimum-spacing", "optimum");
        assert!(err.contains(&field), "{flag} {value}: {err}");
    }
    let err = fails(&["experiment", "fig6", "--transitions", "100,200", "--out", out]);
    assert!(err.contains("--transitions takes one number"), "{err}");
}

#[test]
fn every_command_explains_itself() {
    for cmd in ["generate", "train", "act", "eval", "world"] {
        let out = ok(&[cmd, "--help"]);
        assert!(out.contains("Usage: bftq"), "{cmd}: {out}");
    }
    assert!(ok(&["train", "--help"]).contains("--budget-steps"));
}

#[test]
fn generate_train_eval_on_the_built_in_world() {
    let dir = tempfile::tempdir().unwrap();
    let (b, m, svg) = (dir.path().join("b.csv"), dir.path().join("m"), dir.path().join("p.svg"));
    ok(&[
        "generate",
        "--transitions",
        "3000",
        "--seed",
        "1",
        "--out",
        b.to_str().unwrap(),
    ]);
    ok(&[
        "train",
        "--data",
        b.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
        "--trees",
        "5",
        "--quiet",
    ]);
    let out = ok(&[
        "eval",
        "--model",
        m.to_str().unwrap(),
        "--budgets",
        "0,0.2",
        "--episodes",
        "200",
        "--seed",
        "3",
        "--json",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let rows: Value = serde_json::from_str(&out).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for key in [
        "budget",
        "reward_mean",
        "cost_mean",
        "reward_std",
        "cost_std",
        "episodes",
    ] {
        assert!(rows[0].get(key).is_some(), "{key}");
    }
    // Budget 0 is met exactly by stopping at once.
    assert_eq!(num(&rows[0], "cost_mean"), 0.0);
    assert_eq!(rows[1]["episodes"], 200);
    assert!(std::fs::read_to_string(svg).unwrap().contains("<svg"));
}

#[test]
fn config_file_then_flags() {
    let dir = tempfile::tempdir().unwrap();
    let data = write(dir.path(), "b.csv", FIG1);
    let config = write(
        dir.path(),
        "c.json",
        r#"{"algo": "ftq", "lambda": 20, "regressor": {"kind": "tree", "min_leaf": 1}, "gamma": 1}"#,
    );
    let m = dir.path().join("m.bftq");
    let (d, c, m) = (data.to_str().unwrap(), config.to_str().unwrap(), m.to_str().unwrap());
    ok(&["train", "--data", d, "--out", m, "--config", c, "--quiet"]);
    // λ = 20 makes the risky action (10 - 20 * 1 < 0) worse than the safe one.
    assert_eq!(act(m, "1", 0.5, "fitted")["action"], 0);
    ok(&[
        "train", "--data", d, "--out", m, "--config", c, "--lambda", "5", "--quiet",
    ]);
    assert_eq!(act(m, "1", 0.5, "fitted")["action"], 1);
    let info: Value = serde_json::from_str(&ok(&["inspect", "--model", m])).unwrap();
    assert_eq!(info["algorithm"], "ftq");
    assert_eq!(info["training"]["params"]["lambda"], 5.0);
    let bad = write(dir.path(), "bad.json", r#"{"lamda": 5}"#);
    let err = fails(&["train", "--data", d, "--out", m, "--config", bad.to_str().unwrap()]);
    assert!(err.contains("lamda"), "{err}");
}

#[test]
fn random_worlds_feed_the_generator() {
    let dir = tempfile::tempdir().unwrap();
    let (w, b) = (dir.path().join("w.json"), dir.path().join("b.csv"));
    ok(&["world", "--size", "6", "--seed", "3", "--out", w.to_str().unwrap()]);
    let world: Value = serde_json::from_str(&std::fs::read_to_string(&w).unwrap()).unwrap();
    assert_eq!(world["size"], 6);
    assert_eq!(world["holes"].as_array().unwrap().len(), 7); // 20% of 36 cells
    ok(&[
        "generate",
        "--world",
        w.to_str().unwrap(),
        "--transitions",
        "50",
        "--seed",
        "1",
        "--out",
        b.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&b).unwrap();
    assert_eq!(text.lines().count(), 51);
    assert!(text.starts_with("state_0,state_1,action,reward,cost,next_state_0,next_state_1,done"));
}

#[test]
fn act_prints_the_pinned_bytes() {
    // `bftq act` on the shipped model, pinned (tests/golden/cli-act.json):
    // `--seed S` draws as `POST /v1/act` with seed S does, from stream 0 of
    // S (with seed 1 at (0, 0) and budget 0.1 that draw is `move_right`).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cases: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("tests/golden/cli-act.json")).unwrap()).unwrap();
    let model = root.join("models/paper-5x5.bftq");
    for case in cases.as_array().unwrap() {
        let args: Vec<&str> = case["args"].as_str().unwrap().split(' ').collect();
        let mut all = vec!["act", "--model", model.to_str().unwrap()];
        all.extend(&args);
        assert_eq!(ok(&all), case["stdout"].as_str().unwrap(), "{args:?}");
    }
}

// ---- bftq logs to-batch, bftq play, bftq ope ----

use std::collections::HashSet;
use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Stdio};
use std::time::{Duration, Instant};

/// The shipped model (the one `bftq serve` embeds).
const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/paper-5x5.bftq");

/// The name of a hand-written decision-log file (as the server names them).
const LOG_FILE: &str = "decisions-20261217T000000Z-00000001-000001.jsonl";

/// The model of the hand-written log lines.
const LOGGED_MODEL: &str = "0123456789abcdef";

/// The two episodes of the hand-written log.
const EP_A: &str = "000000000000000000000000000000aa";
const EP_B: &str = "000000000000000000000000000000bb";

/// A decision line (`DecisionLine` of src/server/decision_log.rs); no
/// episode: a stateless act.
fn decision(
    episode: Option<&str>,
    step: u64,
    state: &[f64],
    budget: f64,
    action: usize,
    probabilities: &[f64],
) -> String {
    let mut line = serde_json::json!({
        "kind": "decision",
        "time": "2026-12-17T00:00:00.000Z",
        "step": step,
        "model_version": LOGGED_MODEL,
        "state": state,
        "budget": budget,
        "action": action,
        "action_name": format!("a{action}"),
        "probabilities": probabilities,
        "next_budgets": vec![budget; probabilities.len()],
        "next_budget": budget,
        "propensity": probabilities[action],
        // An episode's seed from its id: episodes split by seed.
        "seed": episode.map_or(7, |id| u64::from_str_radix(&id[id.len().saturating_sub(8)..], 16).unwrap_or(7)),
        "mode": "fitted",
        "expected_reward": 0.0,
        "expected_cost": 0.0,
        "infeasible": false,
        "budget_clamped": false,
    });
    if let Some(id) = episode {
        line["episode_id"] = Value::from(id);
    }
    line.to_string()
}

/// A feedback line (`FeedbackLine` of src/server/decision_log.rs).
fn feedback(episode: &str, step: u64, reward: f64, cost: f64, next_state: Option<&[f64]>, done: bool) -> String {
    let mut line = serde_json::json!({
        "kind": "feedback",
        "time": "2026-12-17T00:00:01.000Z",
        "episode_id": episode,
        "step": step,
        "model_version": LOGGED_MODEL,
        "reward": reward,
        "cost": cost,
        "done": done,
    });
    if let Some(next) = next_state {
        line["next_state"] = serde_json::json!(next);
    }
    line.to_string()
}

/// A decision-log directory `root/name` with one file of `lines` (each
/// ended by a newline) and then `tail` (no newline).
fn log_dir(root: &Path, name: &str, lines: &[String], tail: &str) -> PathBuf {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let mut text: String = lines.iter().map(|l| format!("{l}\n")).collect();
    text.push_str(tail);
    write(&dir, LOG_FILE, &text);
    dir
}

/// Episode A: steps 0 and 1, fed back with a next state, then done.
/// Episode B: steps 0 and 1, only step 0 fed back, without a next state.
/// And a stateless decision.
fn two_episodes() -> Vec<String> {
    vec![
        decision(Some(EP_A), 0, &[0.1, 0.2], 0.5, 0, &[0.5, 0.25, 0.25]),
        decision(Some(EP_B), 0, &[0.5, 0.6], 0.2, 2, &[0.0, 0.0, 1.0]),
        decision(None, 0, &[0.9, 0.9], 0.3, 1, &[0.0, 1.0, 0.0]),
        feedback(EP_A, 0, 0.0, 0.25, Some(&[0.35, 0.45]), false),
        decision(Some(EP_A), 1, &[0.3, 0.4], 0.4, 1, &[0.25, 0.5, 0.25]),
        feedback(EP_B, 0, 0.5, 0.0, None, false),
        decision(Some(EP_B), 1, &[0.7, 0.8], 0.2, 0, &[1.0, 0.0, 0.0]),
        feedback(EP_A, 1, 1.0, 0.0, None, true),
    ]
}

/// Runs a command that must succeed; returns its stderr.
fn ok_stderr(args: &[&str]) -> String {
    let out = bftq(args);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(out.status.success(), "bftq {args:?} failed: {err}");
    err
}

/// A CSV file's header and rows.
fn csv_rows(path: &Path) -> (String, Vec<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().map(str::to_string);
    let header = lines.next().unwrap_or_else(|| panic!("{} is empty", path.display()));
    (header, lines.collect())
}

const LOGGED_HEADER: &str = "state_0,state_1,action,reward,cost,next_state_0,next_state_1,done,budget,propensity,\
model_version,episode_id,step,probability_0,probability_1,probability_2";

#[test]
fn logs_to_batch_joins_decisions_and_feedback_and_trains() {
    let dir = tempfile::tempdir().unwrap();
    let logs = log_dir(dir.path(), "logs", &two_episodes(), "");
    let out = dir.path().join("batch.csv");
    let (logs_s, out_s) = (logs.to_str().unwrap(), out.to_str().unwrap());
    let err = ok_stderr(&["logs", "to-batch", "--logs", logs_s, "--out", out_s]);
    assert!(err.contains("wrote 3 transitions of 2 episodes"), "{err}");
    assert!(err.contains("1 stateless decisions"), "{err}");
    assert!(err.contains("1 decisions without feedback"), "{err}");
    assert!(err.contains("0 lines being written"), "{err}");
    let (header, rows) = csv_rows(&out);
    assert_eq!(header, LOGGED_HEADER);
    let m = LOGGED_MODEL;
    assert_eq!(
        rows,
        [
            // The next state of the feedback.
            format!("0.1,0.2,0,0,0.25,0.35,0.45,0,0.5,0.5,{m},{EP_A},0,0.5,0.25,0.25"),
            // Done without a next state: its own state.
            format!("0.3,0.4,1,1,0,0.3,0.4,1,0.4,0.5,{m},{EP_A},1,0.25,0.5,0.25"),
            // No next state in the feedback: the next decision's state.
            format!("0.5,0.6,2,0.5,0,0.7,0.8,0,0.2,1,{m},{EP_B},0,0,0,1"),
        ]
    );
    // The three actions are all there: bftq train reads the batch.
    let model = dir.path().join("m.bftq");
    ok(&[
        "train",
        "--data",
        out_s,
        "--out",
        model.to_str().unwrap(),
        "--trees",
        "1",
        "--iterations",
        "2",
        "--quiet",
    ]);
    assert!(model.exists());
}

#[test]
fn logs_that_contradict_themselves_are_refused_with_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let first = decision(Some(EP_A), 0, &[0.1, 0.2], 0.5, 0, &[0.5, 0.25, 0.25]);
    let cases = [
        (
            "not-json",
            "{\"kind\": \"decision\", oops".to_string(),
            "not a decision-log line",
        ),
        (
            "undecided",
            feedback(EP_A, 3, 1.0, 0.0, None, true),
            "which no decision in the log made",
        ),
        (
            "decided-twice",
            decision(Some(EP_A), 0, &[0.1, 0.2], 0.5, 1, &[0.5, 0.25, 0.25]),
            "decided again",
        ),
        (
            "state-length",
            decision(Some(EP_B), 0, &[0.1, 0.2, 0.3], 0.5, 0, &[0.5, 0.25, 0.25]),
            "a state of 3 numbers",
        ),
    ];
    let out = dir.path().join("batch.csv");
    for (name, second, why) in cases {
        let logs = log_dir(dir.path(), name, &[first.clone(), second], "");
        let err = fails(&[
            "logs",
            "to-batch",
            "--logs",
            logs.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(err.contains(&format!("{LOG_FILE}:2:")), "{name}: {err}");
        assert!(err.contains(why), "{name}: {err}");
        assert!(!out.exists(), "{name}: a batch written from a refused log");
    }
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let err = fails(&[
        "logs",
        "to-batch",
        "--logs",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("no decision-log file"), "{err}");
}

#[test]
fn a_last_line_being_written_is_left_out() {
    let dir = tempfile::tempdir().unwrap();
    let whole = log_dir(dir.path(), "whole", &two_episodes(), "");
    // A decision the writer has not finished: not JSON yet, and no error.
    let next = decision(Some(EP_B), 2, &[0.7, 0.9], 0.2, 0, &[1.0, 0.0, 0.0]);
    let cut = log_dir(dir.path(), "cut", &two_episodes(), &next[..next.len() / 2]);
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    ok_stderr(&[
        "logs",
        "to-batch",
        "--logs",
        whole.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ]);
    let err = ok_stderr(&[
        "logs",
        "to-batch",
        "--logs",
        cut.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert!(err.contains("1 lines being written"), "{err}");
    assert!(err.contains("wrote 3 transitions"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap()
    );
}

#[test]
fn logs_to_batch_holds_out_whole_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let p = [0.25, 0.25, 0.5];
    let mut lines = Vec::new();
    for k in 0..20_u64 {
        let id = format!("{:032x}", k + 1);
        let x = k as f64;
        lines.push(decision(Some(&id), 0, &[x, 0.5], 0.1, (k % 3) as usize, &p));
        lines.push(decision(Some(&id), 1, &[x, 1.5], 0.1, 2, &p));
        lines.push(feedback(&id, 0, 0.0, 0.0, None, false));
        lines.push(feedback(&id, 1, 1.0, 0.25, None, true));
    }
    let logs = log_dir(dir.path(), "logs", &lines, "");
    let (all, kept, held) = (
        dir.path().join("all.csv"),
        dir.path().join("kept.csv"),
        dir.path().join("held.csv"),
    );
    let logs_s = logs.to_str().unwrap();
    ok(&["logs", "to-batch", "--logs", logs_s, "--out", all.to_str().unwrap()]);
    ok(&[
        "logs",
        "to-batch",
        "--logs",
        logs_s,
        "--out",
        kept.to_str().unwrap(),
        "--holdout",
        "0.5",
        "--holdout-out",
        held.to_str().unwrap(),
    ]);
    let (header, mut every) = csv_rows(&all);
    let (kept_header, kept_rows) = csv_rows(&kept);
    let (held_header, held_rows) = csv_rows(&held);
    assert_eq!((&kept_header, &held_header), (&header, &header));
    assert_eq!(every.len(), 40);
    assert!(!kept_rows.is_empty() && !held_rows.is_empty());
    // Every row once, in one of the two.
    let mut together = [kept_rows.clone(), held_rows.clone()].concat();
    together.sort();
    every.sort();
    assert_eq!(together, every);
    // No episode in both.
    let column = header.split(',').position(|c| c == "episode_id").unwrap();
    let episodes = |rows: &[String]| -> HashSet<String> {
        rows.iter()
            .map(|r| r.split(',').nth(column).unwrap().to_string())
            .collect()
    };
    let (kept_ids, held_ids) = (episodes(&kept_rows), episodes(&held_rows));
    assert_eq!(kept_ids.len() + held_ids.len(), 20);
    assert!(kept_ids.is_disjoint(&held_ids), "{kept_ids:?} {held_ids:?}");
    let err = fails(&[
        "logs",
        "to-batch",
        "--logs",
        logs_s,
        "--out",
        kept.to_str().unwrap(),
        "--holdout",
        "1.5",
        "--holdout-out",
        held.to_str().unwrap(),
    ]);
    assert!(err.contains("--holdout 1.5"), "{err}");
}

/// A `bftq serve` process on a free loopback port; killed if the test
/// ends without stopping it.
struct Server {
    child: Child,
    /// `HOST:PORT`.
    addr: String,
    /// Kept open: the server's stdout is not closed under it.
    _stdout: BufReader<ChildStdout>,
}

impl Server {
    /// Starts `bftq serve --addr 127.0.0.1:0 ARGS` and reads its first line,
    /// `listening on http://ADDR (model FP, mode M)`.
    fn start(args: &[&str]) -> Server {
        let mut command = Command::new(env!("CARGO_BIN_EXE_bftq"));
        for var in [
            "BFTQ_MODEL",
            "BFTQ_MODELS",
            "BFTQ_ACTIVE",
            "BFTQ_ADDR",
            "BFTQ_MODE",
            "BFTQ_WORKERS",
            "BFTQ_LOG",
            "BFTQ_STORE",
            "BFTQ_STORE_PREFIX",
            "BFTQ_ADMIN_TOKEN",
            "BFTQ_DECISION_LOG",
            "BFTQ_EXPLORE",
            "BFTQ_MAX_EPISODES",
            "BFTQ_EPISODE_TTL",
        ] {
            command.env_remove(var);
        }
        let mut child = command
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let addr = line
            .strip_prefix("listening on http://")
            .and_then(|rest| rest.split_whitespace().next())
            .map(str::to_string);
        let Some(addr) = addr else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("bftq serve's first line is {line:?}");
        };
        Server {
            child,
            addr,
            _stdout: stdout,
        }
    }

    /// SIGTERM, and its exit within 20 s.
    fn stop(&mut self) -> std::process::ExitStatus {
        let sent = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(Instant::now() < deadline, "bftq serve did not exit 20 s after SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The decision lines of the decision log in `dir`.
fn decision_lines(dir: &Path) -> usize {
    let mut count = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        if !(name.starts_with("decisions-") && name.ends_with(".jsonl")) {
            continue;
        }
        for line in std::fs::read_to_string(&path).unwrap().lines() {
            let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{name}: {e}: {line}"));
            count += usize::from(v["kind"] == "decision");
        }
    }
    count
}

#[test]
fn play_over_http_plays_evals_episodes_and_its_log_feeds_ope() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    let mut server = Server::start(&["--workers", "1", "--decision-log", log.to_str().unwrap()]);
    let url = format!("http://{}", server.addr);
    let common = ["--episodes", "30", "--budgets", "0,0.2", "--seed", "4", "--json"];
    let mut play_args = vec!["play", "--server", url.as_str()];
    play_args.extend(common);
    let played: Value = serde_json::from_str(&ok(&play_args)).unwrap();
    let status = server.stop();
    assert!(status.success(), "{status:?}");
    // The reference controller over HTTP plays exactly eval's episodes.
    let mut eval_args = vec!["eval", "--model", PAPER];
    eval_args.extend(common);
    let evaluated: Value = serde_json::from_str(&ok(&eval_args)).unwrap();
    assert_eq!(played, evaluated);
    // One decision line per step played, all written out at SIGTERM.
    let rows = played.as_array().unwrap();
    assert_eq!(rows.len(), 2, "{played}");
    let steps: usize = rows
        .iter()
        .map(|r| (num(r, "length_mean") * num(r, "episodes")).round() as usize)
        .sum();
    assert!(steps >= 60, "{played}");
    assert_eq!(decision_lines(&log), steps);
    // Every step had its feedback (with its next state): one row each.
    let batch = dir.path().join("batch.csv");
    let err = ok_stderr(&[
        "logs",
        "to-batch",
        "--logs",
        log.to_str().unwrap(),
        "--out",
        batch.to_str().unwrap(),
    ]);
    assert!(err.contains("0 decisions without feedback"), "{err}");
    let (header, batch_rows) = csv_rows(&batch);
    assert!(header.contains("episode_id"), "{header}");
    assert_eq!(batch_rows.len(), steps);
    // Off-policy evaluation of the served model on what it played.
    let out = ok(&[
        "ope",
        "--model",
        PAPER,
        "--data",
        batch.to_str().unwrap(),
        "--budgets",
        "0,0.2",
        "--bootstrap",
        "2",
        "--json",
    ]);
    let estimates: Value = serde_json::from_str(&out).unwrap();
    let estimates = estimates.as_array().unwrap();
    for row in estimates {
        for key in [
            "budget",
            "method",
            "reward",
            "reward_low",
            "reward_high",
            "cost",
            "cost_low",
            "cost_high",
            "ess",
        ] {
            assert!(row.get(key).is_some(), "{key} missing in {row}");
        }
    }
    for budget in [0.0, 0.2] {
        for method in ["fqe", "pdwis"] {
            let found = estimates
                .iter()
                .filter(|r| num(r, "budget") == budget && r["method"] == method)
                .count();
            assert_eq!(found, 1, "{method} at {budget}: {out}");
        }
    }
    // At budget 0 the model takes no risk: no cost, by either method.
    for row in estimates.iter().filter(|r| num(r, "budget") == 0.0) {
        assert!(num(row, "cost").abs() < 1e-9, "{row}");
    }
}

#[test]
fn ope_needs_logged_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let batch = dir.path().join("b.csv");
    let b = batch.to_str().unwrap();
    ok(&["generate", "--transitions", "50", "--seed", "1", "--out", b]);
    let err = fails(&[
        "ope",
        "--model",
        PAPER,
        "--data",
        b,
        "--budgets",
        "0",
        "--bootstrap",
        "1",
    ]);
    assert!(err.contains("episode_id"), "{err}");
}

#[test]
fn calibrate_compares_a_models_costs_with_an_evaluation_on_held_out_transitions() {
    let dir = tempfile::tempdir().unwrap();
    let held = dir.path().join("held.csv");
    let h = held.to_str().unwrap();
    // The default model was trained on --seed 1: seed 2 is held out.
    ok(&["generate", "--transitions", "3000", "--seed", "2", "--out", h]);
    let out = ok(&[
        "calibrate",
        "--model",
        PAPER,
        "--data",
        h,
        "--budgets",
        "0,0.1",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        assert_eq!(r["states"], 3000);
        let (p, e) = (
            r["predicted_cost"].as_f64().unwrap(),
            r["evaluated_cost"].as_f64().unwrap(),
        );
        assert!((r["cost_optimism"].as_f64().unwrap() - (e - p)).abs() < 1e-12, "{r}");
        assert!((0.0..=1.0).contains(&e), "{r}");
        let bins = r["bins"].as_array().unwrap();
        assert_eq!(bins.len(), 5);
        assert_eq!(bins.iter().map(|b| b["states"].as_u64().unwrap()).sum::<u64>(), 3000);
    }
    // At β = 0 the model expects no cost.
    assert!(rows[0]["predicted_cost"].as_f64().unwrap().abs() < 1e-9, "{}", rows[0]);
    let err = fails(&["calibrate", "--model", PAPER, "--data", h, "--budgets=-1"]);
    assert!(err.contains("budget -1"), "{err}");
}

#[test]
fn train_estimates_its_memory_and_refuses_above_max_memory() {
    let dir = tempfile::tempdir().unwrap();
    let (b, m) = (dir.path().join("b.csv"), dir.path().join("m.bftq"));
    let (b, m) = (b.to_str().unwrap(), m.to_str().unwrap());
    ok(&["generate", "--transitions", "2000", "--seed", "1", "--out", b]);
    // Refused before training, with the estimate, and nothing written.
    let err = fails(&["train", "--data", b, "--out", m, "--max-memory", "1M", "--quiet"]);
    assert!(
        err.contains("would need about") && err.contains("above --max-memory 1 MiB"),
        "{err}"
    );
    assert!(!Path::new(m).exists());
    let out = bftq(&["train", "--data", b, "--out", m, "--max-memory", "lots"]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success() && err.contains("\"lots\" is not a size"), "{err}");
    // Within the limit: the estimate is printed before the training's bar.
    let err = ok_stderr(&["train", "--data", b, "--out", m, "--trees", "3", "--max-memory", "4G"]);
    let line = err.lines().find(|l| l.starts_with("estimated peak memory: ")).unwrap();
    let mib: f64 = line["estimated peak memory: ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(mib > 16.0 && mib < 200.0, "{line}");
    // What the file is made of: each action's Q-functions and π/b.
    let info: Value = serde_json::from_str(&ok(&["inspect", "--model", m])).unwrap();
    let parts = info["parts"].as_array().unwrap();
    let kinds: Vec<&str> = parts.iter().map(|p| p["part"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["q", "q", "q", "pi_b"]);
    assert_eq!(parts[3]["values_per_leaf"], 2 * 3 * 21);
    assert_eq!(parts[0]["values_per_leaf"], 2 * 21);
    let bytes: u64 = parts.iter().map(|p| p["bytes"].as_u64().unwrap()).sum();
    let file = info["file_bytes"].as_u64().unwrap();
    assert_eq!(file, std::fs::metadata(m).unwrap().len());
    assert!(bytes < file && bytes > file * 9 / 10, "{bytes} of {file}");
    for p in parts {
        assert_eq!(p["trees"], 3);
        assert!(p["leaves"].as_u64().unwrap() >= 3 && p["nodes"].as_u64().unwrap() >= p["leaves"].as_u64().unwrap());
    }
}

/// One state, four terminal actions twice each (both cross-fitting folds
/// see every action): a0 (0, 0), a1 (0.6, 0.25), a2 (0.9, 0.5), a3 (0.1, 0.125).
const BANDIT: &str = "state_0,action,reward,cost,next_state_0,done\n\
1,0,0,0,1,1\n1,0,0,0,1,1\n1,1,0.6,0.25,1,1\n1,1,0.6,0.25,1,1\n\
1,2,0.9,0.5,1,1\n1,2,0.9,0.5,1,1\n1,3,0.1,0.125,1,1\n1,3,0.1,0.125,1,1\n";

#[test]
fn a_lagrangian_model_through_train_inspect_and_act() {
    let dir = tempfile::tempdir().unwrap();
    let model = train_exact(dir.path(), BANDIT, "1", &["--algo", "lagrange"]);
    let info: Value = serde_json::from_str(&ok(&["inspect", "--model", &model])).unwrap();
    assert_eq!(info["algorithm"], "lagrange", "{info}");
    let defaults = serde_json::json!([0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0, 100.0]);
    assert_eq!(info["lambdas"], defaults, "{info}");
    assert_eq!(info["training"]["params"]["cross_fit"], true, "the default: {info}");
    assert_eq!(
        info["training"]["params"]["start_neighbours"], "auto",
        "the default: {info}"
    );
    let start = |info: &Value| {
        info["parts"]
            .as_array()
            .expect("parts")
            .iter()
            .find(|p| p["part"] == "start")
            .cloned()
    };
    // Two rows of each action: one neighbour each (`auto`'s 2/3 power of
    // the rows, at least 1).
    let table = start(&info).expect("a start part");
    assert_eq!(
        (table["neighbours"].clone(), table["rows"].as_u64()),
        (serde_json::json!([1, 1, 1, 1]), Some(8))
    );
    assert_eq!(info["free_actions"], serde_json::json!([true, false, false, false]));
    // Greedy: a2 up to λ = 1, a1 at λ = 2 (0.1 against a2's −0.1), a0 from
    // 3 on. β = 0.125 mixes a0 and a1 half and half: reward 0.3.
    let d = act(&model, "1", 0.125, "fitted");
    assert_eq!(d["mode"], "lagrange", "{d}");
    let p: Vec<f64> = serde_json::from_value(d["probabilities"].clone()).unwrap();
    assert!((p[0] - 0.5).abs() < 1e-6 && (p[1] - 0.5).abs() < 1e-6, "{d}");
    assert!((num(&d, "expected_reward") - 0.3).abs() < 1e-6, "{d}");
    assert_eq!(num(&d, "next_budget"), 0.125, "{d}");
    let follow: Value = serde_json::from_str(&ok(&[
        "act", "--model", &model, "--state", "1", "--budget", "0.125", "--floor", "2",
    ]))
    .unwrap();
    assert_eq!(
        (follow["action"].as_u64(), num(&follow, "floor")),
        (Some(1), 2.0),
        "{follow}"
    );
    let d = act(&model, "1", 0.0, "hull");
    assert_eq!(d["probabilities"], serde_json::json!([1.0, 0.0, 0.0, 0.0]), "{d}");
    // Off-policy evaluation cannot value it yet: refused, with the reason.
    let data = dir.path().join("batch.csv");
    let err = fails(&["calibrate", "--model", &model, "--data", data.to_str().unwrap()]);
    assert!(err.contains("Lagrangian"), "{err}");
    let err = fails(&[
        "ope",
        "--model",
        &model,
        "--data",
        data.to_str().unwrap(),
        "--budgets",
        "0.1",
    ]);
    assert!(err.contains("Lagrangian"), "{err}");
    let out = dir.path().join("bad.bftq");
    let (data, out) = (data.to_str().unwrap(), out.to_str().unwrap());
    for (extra, field) in [
        (&["--algo", "lagrange", "--lambdas", "2,1"][..], "lambdas"),
        (&["--algo", "lagrange", "--lambda", "3"][..], "lambda"),
        (&["--lambdas", "1,2"][..], "lambdas"),
    ] {
        let mut args = vec!["train", "--data", data, "--out", out];
        args.extend_from_slice(extra);
        let err = fails(&args);
        assert!(err.contains(field), "{extra:?}: {err}");
    }
    // `--start-neighbours 0`: the trees' estimates, no table, the same
    // decision (this batch's leaves hold single actions' exact values).
    let trees = train_exact(
        dir.path(),
        BANDIT,
        "1",
        &["--algo", "lagrange", "--start-neighbours", "0"],
    );
    let info: Value = serde_json::from_str(&ok(&["inspect", "--model", &trees])).unwrap();
    assert!(
        start(&info).is_none() && info["training"]["params"].get("start_neighbours").is_none(),
        "{info}"
    );
    let d = act(&trees, "1", 0.125, "fitted");
    assert!((num(&d, "expected_reward") - 0.3).abs() < 1e-6, "{d}");
    // A config that says 0 keeps the trees too; one that is silent on it
    // gets the default.
    for (config, table) in [
        (r#"{"start_neighbours": 0}"#, false),
        (r#"{"regressor": {"trees": 3}}"#, true),
    ] {
        let c = write(dir.path(), "config.json", config);
        let m = dir.path().join("config.bftq");
        let m = m.to_str().unwrap();
        ok(&[
            "train",
            "--data",
            data,
            "--out",
            m,
            "--algo",
            "lagrange",
            "--config",
            c.to_str().unwrap(),
            "--quiet",
        ]);
        let info: Value = serde_json::from_str(&ok(&["inspect", "--model", m])).unwrap();
        assert_eq!(start(&info).is_some(), table, "{config}: {info}");
    }
}
