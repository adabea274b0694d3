//! How much less than β a policy may spend and still come within `gap` of
//! the optimum at β, per world of a quality-suite run: the budget left
//! unspent that the optimum's frontier allows, beside what each method left
//! unspent (docs/quality.md).
//!
//! ```text
//! cargo run --release --example slack -- results/suite/points.json [--gap 0.03]
//! ```
//!
//! A world's slack at β is β minus the least cost at which its optimum's
//! frontier earns its own reward at β minus `gap` (the frontier of the
//! optimum's simulated points, so that both readings carry the same Monte
//! Carlo error): a policy that spends less than that is further than `gap`
//! from the optimum at β unless it earns above the frontier.

use std::process::ExitCode;

use bftq::eval::{SuiteReport, reward_at_cost};

/// The least cost in `0..=hi` at which `frontier` (read as
/// [`reward_at_cost`] reads it: linear between its points) earns `target`,
/// `hi` if none does: the first crossing, segment by segment.
fn least_cost(frontier: &[(f64, f64)], target: f64, hi: f64) -> f64 {
    let mut xs: Vec<f64> = std::iter::once(0.0)
        .chain(frontier.iter().map(|p| p.0).filter(|&c| c > 0.0 && c < hi))
        .chain(std::iter::once(hi))
        .collect();
    xs.dedup();
    for w in xs.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        let (r0, r1) = (reward_at_cost(frontier, x0), reward_at_cost(frontier, x1));
        if r0 >= target {
            return x0;
        }
        if r1 >= target {
            return x0 + (target - r0) / (r1 - r0) * (x1 - x0);
        }
    }
    hi
}

fn run() -> Result<(), String> {
    let mut path = None;
    let mut gap = 0.03;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--gap" => {
                let value = args.next().ok_or("--gap needs a value")?;
                gap = value.parse().map_err(|e| format!("--gap {value:?}: {e}"))?;
                if !(gap >= 0.0 && f64::is_finite(gap)) {
                    return Err(format!("--gap must be a number >= 0, found {value}"));
                }
            }
            flag if flag.starts_with("--") => return Err(format!("unknown flag {flag}")),
            _ if path.is_some() => return Err(format!("one suite file only, found a second: {arg}")),
            _ => path = Some(arg),
        }
    }
    let path = path.ok_or("usage: slack POINTS.json [--gap 0.03]")?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    let report: SuiteReport = serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    println!(
        "| β | slack (mean) | slack (least) | method | transitions | β − cost (mean) | worlds with β − cost above their slack |"
    );
    println!("|---:|---:|---:|---|---:|---:|---:|");
    for &beta in &report.config.budgets {
        if beta <= 0.0 {
            continue;
        }
        let slack: Vec<f64> = report
            .optimum
            .iter()
            .map(|o| {
                let target = reward_at_cost(&o.frontier, beta) - gap;
                beta - least_cost(&o.frontier, target, beta)
            })
            .collect();
        let n = slack.len().max(1) as f64;
        let mean = slack.iter().sum::<f64>() / n;
        let least = slack.iter().copied().fold(f64::INFINITY, f64::min);
        for row in report.rows.iter().filter(|r| r.budget == beta) {
            let unspent: Vec<f64> = row.per_world.iter().map(|w| beta - w.cost_mean).collect();
            let over = unspent.iter().zip(&slack).filter(|(u, s)| u > s).count();
            println!(
                "| {beta} | {mean:.3} | {least:.3} | {} | {} | {:+.3} | {over} of {} |",
                row.method,
                row.transitions,
                unspent.iter().sum::<f64>() / unspent.len().max(1) as f64,
                unspent.len()
            );
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("slack: {e}");
            ExitCode::FAILURE
        }
    }
}
