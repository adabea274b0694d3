//! BFTQ's Bellman recursion with a world's exact transitions, against the
//! constrained-MDP optimum, on the same lattice MDP
//! (`bftq::optimum::Lattice`), so that no estimation error enters.
//!
//! A BFTQ policy (the paper's, and what the HTTP API serves) passes a
//! budget on with each action *before* the next state is known: every
//! outcome of a move continues with the same budget, and SOLVE spends it.
//! The constrained optimum may give each outcome its own. Printed per
//! budget:
//!
//! - the constrained optimum, by the Lagrangian dual (`min over λ` of the
//!   dual bound, which equals the LP value by strong duality);
//! - BFTQ's recursion (`Lattice::budgeted_values`: backward induction over
//!   step, state and grid budget, SOLVE on each state's upper concave hull)
//!   for each grid of continuation budgets `STEP:MAX`;
//! - the same on the last grid with each price floor of `--floors`: past the
//!   start a state never buys reward at less than that per unit of cost, and
//!   leaves the rest of its budget unspent.
//!
//! ```text
//! cargo run --release --example bmdp -- [--world W.json] [--spacing 0.25]
//!     [--grids 0.05:1,0.01:1,0.005:1] [--floors 1,2,3,4]
//!     [--budgets 0.05,0.1,0.15,0.2,0.3]
//! ```

use std::process::ExitCode;

use bftq::env::World;
use bftq::optimum::Lattice;

fn list(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{v:?}: {e}")))
        .collect()
}

/// The constrained optimum at `budget`: the smallest Lagrangian dual bound
/// over a fine λ grid (golden-section refinement around the best point).
fn constrained(lattice: &Lattice, budget: f64) -> f64 {
    let f = |l: f64| lattice.lagrangian_bound(l, budget);
    let lambdas: Vec<f64> = (0..=400).map(|i| 50.0 * (i as f64 / 400.0).powi(2)).collect();
    let (mut best, mut at) = (f64::INFINITY, 0usize);
    for (i, &l) in lambdas.iter().enumerate() {
        let v = f(l);
        if v < best {
            best = v;
            at = i;
        }
    }
    let (mut lo, mut hi) = (lambdas[at.saturating_sub(1)], lambdas[(at + 1).min(lambdas.len() - 1)]);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(a) < f(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    best.min(f((lo + hi) / 2.0))
}

fn run() -> Result<(), String> {
    let mut world = World::paper_5x5();
    let mut spacing = 0.25;
    let mut grids: Vec<(f64, f64)> = vec![(0.05, 1.0), (0.01, 1.0), (0.005, 1.0)];
    let mut budgets = vec![0.05, 0.1, 0.15, 0.2, 0.3];
    let mut floors = vec![1.0, 2.0, 3.0, 4.0];
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--world" => world = World::load(&value).map_err(|e| e.to_string())?,
            "--spacing" => spacing = value.parse().map_err(|e| format!("{flag}: {e}"))?,
            "--budgets" => budgets = list(&value)?,
            "--floors" => floors = list(&value)?,
            "--grids" => {
                grids = value
                    .split(',')
                    .map(|g| {
                        let (d, m) = g.split_once(':').ok_or(format!("grid {g:?}: expected STEP:MAX"))?;
                        Ok((
                            d.parse().map_err(|e| format!("{g}: {e}"))?,
                            m.parse().map_err(|e| format!("{g}: {e}"))?,
                        ))
                    })
                    .collect::<Result<_, String>>()?
            }
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    let lattice = Lattice::new(&world, spacing, 5).map_err(|e| e.to_string())?;
    println!(
        "lattice: {0} x {0} points, spacing {1:.4}, horizon {2}",
        lattice.points_per_axis(),
        lattice.spacing(),
        lattice.horizon()
    );
    let grid_of = |(step, max): (f64, f64)| -> Vec<f64> {
        let k = (max / step).round() as usize + 1;
        (0..k).map(|i| i as f64 * step).collect()
    };
    let mut frontiers: Vec<(String, Vec<(f64, f64)>)> = grids
        .iter()
        .map(|&(step, max)| {
            let values = lattice.budgeted_values(&grid_of((step, max)), 0.0, &budgets);
            (format!("BFTQ exact, grid {step}:{max}"), values)
        })
        .collect();
    let &last = grids.last().ok_or("--grids needs at least one grid")?;
    for &floor in &floors {
        let values = lattice.budgeted_values(&grid_of(last), floor, &budgets);
        frontiers.push((format!("floor {floor}"), values));
    }
    print!("| budget | constrained optimum |");
    frontiers.iter().for_each(|f| print!(" {} |", f.0));
    println!();
    for (i, &b) in budgets.iter().enumerate() {
        print!("| {b} | {:.4} |", constrained(&lattice, b));
        for (_, v) in &frontiers {
            print!(" {:.4} (cost {:.4}) |", v[i].0, v[i].1);
        }
        println!();
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bmdp: {e}");
            ExitCode::FAILURE
        }
    }
}
