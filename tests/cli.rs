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
