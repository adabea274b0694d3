//! Measures the reference frontier of the built-in 5x5 world (or a world
//! file) for several lattice spacings: LP value against the simulated value
//! of its policy, LP sizes and solve times.
//!
//! ```text
//! cargo run --release --example optimum -- [--world W.json] [--spacings 0.5,0.25]
//!     [--subsamples 5] [--budgets 0,0.05,0.1,0.2,0.3,0.5,1] [--episodes 20000] [--seed 0]
//! ```

use std::process::ExitCode;

use bftq::env::World;
use bftq::optimum::{OptimumParams, optimum};

fn list(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{v:?}: {e}")))
        .collect()
}

fn run() -> Result<(), String> {
    let mut world = World::paper_5x5();
    let mut spacings = vec![0.5, 0.25];
    let mut budgets = vec![0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0];
    let mut params = OptimumParams {
        episodes: 20_000,
        ..OptimumParams::default()
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or(format!("{flag} needs a value"))?;
        let int = |v: &str| v.parse::<u64>().map_err(|e| format!("{flag}: {e}"));
        match flag.as_str() {
            "--world" => world = World::load(&value).map_err(|e| e.to_string())?,
            "--spacings" => spacings = list(&value)?,
            "--budgets" => budgets = list(&value)?,
            "--subsamples" => params.subsamples = int(&value)? as usize,
            "--episodes" => params.episodes = int(&value)? as usize,
            "--seed" => params.seed = int(&value)?,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    for spacing in spacings {
        let p = OptimumParams {
            spacing,
            ..params.clone()
        };
        let r = optimum(&world, &budgets, &p).map_err(|e| e.to_string())?;
        println!(
            "spacing {:.4} ({} x {} points, subsamples {}): {} variables, {} constraints, {} non-zeros, built in {:.2} s",
            r.spacing,
            r.points_per_axis,
            r.points_per_axis,
            r.subsamples,
            r.lp.variables,
            r.lp.constraints,
            r.lp.nonzeros,
            r.build_seconds
        );
        println!(
            "| budget | LP reward | LP cost | sim reward (±95%) | sim cost (±95%) | over budget | fallback | solve s |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for q in &r.points {
            let s = &q.simulated;
            println!(
                "| {:.2} | {:.4} | {:.4} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.3} | {:.4} | {} |",
                q.budget,
                q.lp_reward,
                q.lp_cost,
                s.reward_mean,
                s.reward_ci95,
                s.cost_mean,
                s.cost_ci95,
                s.over_budget_fraction,
                q.fallback_rate,
                if q.reused {
                    "reused".to_string()
                } else {
                    format!("{:.2}", q.solve_seconds)
                }
            );
        }
        println!();
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
