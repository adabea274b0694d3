//! `cargo bench --bench train`: BFTQ on a 15,000-transition batch of the
//! built-in 5x5 world (21 budgets, 15 iterations, extra-trees with 30 trees),
//! in both budget modes: wall time split into regression, prediction and
//! hull+SOLVE, and peak memory; beside it, smartcore's single-output
//! `ExtraTreesRegressor` fitting the same rows, one model per output.
//!
//! Then the scale table: for each size in `BFTQ_BENCH_TRANSITIONS`
//! (comma-separated, default `15000,100000`), a batch of the built-in world
//! written as CSV and `bftq train`'s path with its defaults (read the CSV,
//! train, save), then a fresh process that loads the file and decides once,
//! as a replica does: train time, peak memory, file size, load time and the
//! serving process's memory. `BFTQ_BENCH_DISTRACTORS=K` gives those
//! batches' world K distractor features (states `2 + K` wide);
//! `BFTQ_BENCH_GROWTH_ROWS_PER_LEAF=N` trains them as `bftq train
//! --growth-rows-per-leaf N`.
//!
//! Each run is a child process of its own so that its peak resident memory
//! (VmHWM) is its own. Figures are medians of `BFTQ_BENCH_RUNS` runs
//! (default 3): the machine is shared and noisy.
#![allow(clippy::unwrap_used, reason = "a benchmark aborts on any error")]

mod common;

use std::process::Command;
use std::time::Instant;

use bftq::dataset::Batch;
use bftq::env::{World, generate};
use bftq::hull::Hull;
use bftq::model::Model;
use bftq::params::{BudgetMode, TrainParams};
use bftq::policy::{QScratch, hull_points};
use bftq::regressor::{ForestParams, Rows};
use smartcore::ensemble::extra_trees_regressor::{ExtraTreesRegressor, ExtraTreesRegressorParameters};
use smartcore::linalg::basic::matrix::DenseMatrix;

const TRANSITIONS: usize = 15_000;

fn params(mode: BudgetMode) -> TrainParams {
    TrainParams {
        budget_mode: mode,
        budget_steps: 21,
        iterations: 15,
        tolerance: 0.0, // always the full 15 iterations
        regressor: ForestParams {
            trees: 30,
            ..ForestParams::default()
        },
        ..TrainParams::default()
    }
}

fn peak_rss_mib() -> f64 {
    status_mib("VmHWM:")
}

/// A memory line of `/proc/self/status` in MiB.
fn status_mib(key: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn batch() -> Batch {
    generate(&World::paper_5x5(), TRANSITIONS, 1)
}

/// Child: train `runs` times in one budget mode, print one line of medians.
fn child(mode: BudgetMode, runs: usize) {
    let batch = batch();
    let (mut total, mut reg, mut pred, mut solve, mut pib) = (vec![], vec![], vec![], vec![], vec![]);
    let mut model = None;
    for _ in 0..runs {
        let t = Instant::now();
        let m = Model::train(&batch, params(mode), &mut ()).unwrap();
        total.push(t.elapsed().as_secs_f64());
        let (r, p, s) = m.info.report.split();
        reg.push(r);
        pred.push(p);
        solve.push(s);
        pib.push(m.info.report.policy_fit_s);
        model = Some(m);
    }
    let size = model.unwrap().to_bytes().unwrap().len() as f64 / (1 << 20) as f64;
    let (t, s) = (common::median(total), common::median(solve));
    println!(
        "| {mode} | {t:.2} s | {:.2} s | {:.2} s | {s:.2} s ({:.1}%) | {:.2} s | {:.0} MiB | {size:.1} MiB |",
        common::median(reg),
        common::median(pred),
        100.0 * s / t,
        common::median(pib),
        peak_rss_mib()
    );
}

/// One regression problem of the last iteration, for action 0: states and
/// the Bellman targets at every grid budget, `(x, y, n_outputs)`.
fn regression_rows(batch: &Batch) -> (Vec<f64>, Vec<f64>, usize) {
    let model = Model::train(batch, params(BudgetMode::Axis), &mut ()).unwrap();
    let grid: Vec<f64> = model.policy.grid().to_vec();
    let k = grid.len();
    let q = model.policy.q();
    let rows: Vec<usize> = (0..batch.len()).filter(|&i| batch.actions[i] == 0).collect();
    let next: Vec<f64> = rows.iter().flat_map(|&i| batch.next_state(i).to_vec()).collect();
    let mut qn = Vec::new();
    q.predict(&next, 2, &grid, &mut qn, &mut QScratch::default());
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let mut points = Vec::new();
    for (j, &i) in rows.iter().enumerate() {
        x.extend_from_slice(batch.state(i));
        hull_points(&qn[j * q.block_len(k)..(j + 1) * q.block_len(k)], &grid, &mut points);
        let hull = Hull::build(&mut points);
        for &b in &grid {
            let (vr, vc) = if batch.dones[i] { (0.0, 0.0) } else { hull.value_at(b) };
            y.extend([batch.rewards[i] + vr, batch.costs[i] + vc]);
        }
    }
    (x, y, 2 * k)
}

fn compare_with_smartcore(runs: usize) {
    let batch = batch();
    let (x, y, m) = regression_rows(&batch);
    let n = x.len() / 2;
    let forest = ForestParams {
        trees: 30,
        ..ForestParams::default()
    }
    .check()
    .unwrap();
    let ours: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(forest.fit(Rows::new(&x, 2), Rows::new(&y, m), 7));
            t.elapsed().as_secs_f64()
        })
        .collect();
    let xs: Vec<Vec<f64>> = x.chunks(2).map(|r| r.to_vec()).collect();
    let xm = DenseMatrix::from_2d_vec(&xs).unwrap();
    let sc_params = ExtraTreesRegressorParameters {
        n_trees: 30,
        min_samples_leaf: 5,
        min_samples_split: 10,
        ..Default::default()
    };
    let theirs: Vec<f64> = (0..runs.min(2))
        .map(|_| {
            let t = Instant::now();
            for j in 0..m {
                let yj: Vec<f64> = (0..n).map(|i| y[i * m + j]).collect();
                let model = ExtraTreesRegressor::fit(&xm, &yj, sc_params.clone()).unwrap();
                std::hint::black_box(model);
            }
            t.elapsed().as_secs_f64()
        })
        .collect();
    let (a, b) = (common::median(ours), common::median(theirs));
    println!(
        "\nOne Q-fit of the axis mode ({n} rows of action 0, {m} outputs: Q_r and Q_c at 21 budgets), 30 trees, min leaf 5:"
    );
    println!("| regressor | fit time |\n|---|---|");
    println!("| bftq extra-trees, one multi-output model, 2 threads | {a:.3} s |");
    println!("| smartcore 0.7 ExtraTreesRegressor, {m} single-output models, 1 thread | {b:.3} s |");
    println!("| ratio | {:.1}x |", b / a);
}

/// Child: `bftq train`'s path on the CSV at `data` with the defaults, the
/// model saved to `out`; prints seconds (total, regression, prediction,
/// hull+SOLVE, π/b fit) and the peak resident MiB.
fn train_child(data: &str, out: &str) {
    let batch = bftq::dataset::read_csv(std::path::Path::new(data), None).unwrap();
    let t = Instant::now();
    let mut params = TrainParams::default();
    if let Ok(v) = std::env::var("BFTQ_BENCH_GROWTH_ROWS_PER_LEAF") {
        params.regressor.growth_rows_per_leaf = v.trim().parse().unwrap();
    }
    let model = Model::train(&batch, params, &mut ()).unwrap();
    let total = t.elapsed().as_secs_f64();
    model.save(std::path::Path::new(out)).unwrap();
    let (r, p, s) = model.info.report.split();
    let pib = model.info.report.policy_fit_s;
    println!("{total} {r} {p} {s} {pib} {}", peak_rss_mib());
}

/// Child: loads the model at `path` and decides once, as a replica starts;
/// prints the load's seconds, the peak resident MiB (the load's) and the
/// resident MiB after the decision (what a serving replica holds).
fn serve_child(path: &str) {
    let t = Instant::now();
    let model = Model::load(std::path::Path::new(path)).unwrap();
    let load = t.elapsed().as_secs_f64();
    let mut rng = bftq::rng::Rng::stream(0, 0);
    let state = vec![0.0; model.policy.state_dim()];
    let d = model
        .policy
        .act(&state, 0.1, bftq::policy::Mode::Fitted, &mut rng)
        .unwrap();
    std::hint::black_box(d);
    println!("{load} {} {}", peak_rss_mib(), status_mib("VmRSS:"));
}

/// Runs this benchmark's executable with `args`; its stdout's numbers.
fn numbers(args: &[&str]) -> Vec<f64> {
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect()
}

/// The scale table: one row per batch size.
fn scale(runs: usize) {
    let sizes: Vec<usize> = std::env::var("BFTQ_BENCH_TRANSITIONS")
        .unwrap_or_else(|_| "15000,100000".into())
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    let world = World {
        distractors: std::env::var("BFTQ_BENCH_DISTRACTORS").map_or(0, |v| v.trim().parse().unwrap()),
        ..World::paper_5x5()
    };
    let wide = match world.distractors {
        0 => String::new(),
        k => format!(" with {k} distractor features (states {} wide)", k + 2),
    };
    println!(
        "\n`bftq train` with its defaults (10 trees, min leaf 5, 21 budgets, 15 iterations) on batches of the built-in world{wide}, then a process that loads the model and decides once; median of {runs} runs:\n"
    );
    println!(
        "| transitions | train | regression | prediction | hull+SOLVE | π/b fit | peak RSS | model file | load | load peak RSS | serving RSS |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let dir = tempfile::tempdir().unwrap();
    for n in sizes {
        let data = dir.path().join(format!("batch-{n}.csv"));
        let out = dir.path().join(format!("model-{n}.bftq"));
        bftq::dataset::write_csv(&data, &generate(&world, n, 1)).unwrap();
        let (data, out) = (data.to_str().unwrap(), out.to_str().unwrap());
        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 9];
        for _ in 0..runs {
            let t = numbers(&["--train", data, out]);
            let s = numbers(&["--serve", out]);
            for (c, v) in cols.iter_mut().zip(t.into_iter().chain(s)) {
                c.push(v);
            }
        }
        let m: Vec<f64> = cols.into_iter().map(common::median).collect();
        let size = std::fs::metadata(out).unwrap().len() as f64 / (1 << 20) as f64;
        println!(
            "| {n} | {:.1} s | {:.1} s | {:.1} s | {:.1} s | {:.1} s | {:.0} MiB | {size:.1} MiB | {:.3} s | {:.0} MiB | {:.0} MiB |",
            m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs = common::runs(3);
    if let Some(i) = args.iter().position(|a| a == "--train") {
        train_child(&args[i + 1], &args[i + 2]);
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--serve") {
        serve_child(&args[i + 1]);
        return;
    }
    if args.iter().any(|a| a == "--scale-only") {
        scale(runs);
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--child") {
        let mode = match args.get(i + 1).map(String::as_str) {
            Some("feature") => BudgetMode::Feature,
            _ => BudgetMode::Axis,
        };
        child(mode, runs);
        return;
    }
    println!(
        "BFTQ, {TRANSITIONS} transitions of the built-in 5x5 world, 21 budgets, 15 iterations, extra-trees 30 trees, min leaf 5; median of {runs} runs, {} threads:\n",
        rayon::current_num_threads()
    );
    println!("| budget mode | total | regression | prediction | hull+SOLVE | π/b fit | peak RSS | model file |");
    println!("|---|---|---|---|---|---|---|---|");
    let exe = std::env::current_exe().unwrap();
    for mode in ["axis", "feature"] {
        let status = Command::new(&exe).args(["--child", mode]).status().unwrap();
        assert!(status.success(), "{mode} run failed");
    }
    compare_with_smartcore(runs);
    scale(runs);
}
