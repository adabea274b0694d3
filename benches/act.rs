//! `cargo bench --bench act`: one decision of the default model
//! (`models/paper-5x5.bftq`), what the server does per act, at 4,096 states
//! spread over the 5x5 world and budgets in [0, 0.5]: the whole `act` in
//! both execution modes, and its largest part (the Q-functions' prediction
//! of one state at every action and grid budget).
//!
//! Figures are ns per call, medians of `BFTQ_BENCH_RUNS` runs (default 7)
//! of 20 passes over the states each: the machine is shared and noisy.
#![allow(clippy::unwrap_used, reason = "a benchmark aborts on any error")]

mod common;

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use bftq::model::Model;
use bftq::policy::Mode;
use bftq::policy::QScratch;
use bftq::rng::Rng;

const STATES: usize = 4096;
const PASSES: usize = 20;

/// Median ns per call of `f` over the inputs, `runs` times.
fn time(runs: usize, inputs: &[([f64; 2], f64)], mut f: impl FnMut(&[f64; 2], f64)) -> f64 {
    let per_run: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..PASSES {
                for (s, b) in inputs {
                    f(s, *b);
                }
            }
            t.elapsed().as_nanos() as f64 / (PASSES * inputs.len()) as f64
        })
        .collect();
    common::median(per_run)
}

fn main() {
    let runs = common::runs(7);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/paper-5x5.bftq");
    let model = Model::load(&path).unwrap();
    let policy = &model.policy;
    let mut rng = Rng::new(7);
    let inputs: Vec<([f64; 2], f64)> = (0..STATES)
        .map(|_| {
            let s = [rng.uniform_in(0.0, 4.0), rng.uniform_in(0.0, 4.0)];
            (s, rng.uniform_in(0.0, 0.5))
        })
        .collect();

    let mut draw = Rng::new(1);
    let fitted = time(runs, &inputs, |s, b| {
        black_box(policy.act(s, b, Mode::Fitted, &mut draw).unwrap());
    });
    let hull = time(runs, &inputs, |s, b| {
        black_box(policy.act(s, b, Mode::Hull, &mut draw).unwrap());
    });
    let (mut out, mut scratch) = (Vec::new(), QScratch::default());
    let q = time(runs, &inputs, |s, _| {
        policy.q().predict(s, 2, policy.grid(), &mut out, &mut scratch);
        black_box(&out);
    });
    println!(
        "act on the default model ({} actions, {} grid budgets), ns per call, median of {runs} runs:",
        policy.n_actions(),
        policy.grid().len()
    );
    println!("  act, fitted mode        {fitted:8.0}");
    println!("  act, hull mode          {hull:8.0}");
    println!("  Q-functions, one state  {q:8.0}   (every action and grid budget)");
}
