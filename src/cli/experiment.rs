//! `bftq experiment fig6|fig7|fig8|suite`: the paper's experiments and the
//! quality suite, written under a folder.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use crate::eval::{
    ExperimentConfig, MethodPoint, Series, SuiteConfig, SvgPlot, fig6, fig7, fig8, random_world, suite, suite_table,
    trajectories_svg,
};
use crate::optimum::{OptimumParams, OptimumReport};
use crate::policy::Mode;

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    /// One 5x5 world, 9 batches: BFTQ(β) and FTQ(λ), reward against cost.
    Fig6,
    /// 30 random 10x10 worlds: the same methods, mean and std across worlds.
    Fig7,
    /// Trajectories of BFTQ in one random 10x10 world at β = 0.1, 0.2, 0.6.
    Fig8,
    /// The quality suite: every method on random 5x5 worlds against each
    /// world's LP optimum (docs/quality.md).
    Suite,
}

/// `bftq experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// fig6, fig7 or fig8.
    pub which: Which,
    /// Output folder (JSON, SVG and a Markdown table are written there).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Batches (fig6) or worlds (fig7). [default: 9 for fig6, 30 for fig7]
    #[arg(long)]
    pub runs: Option<usize>,
    /// Worlds of the suite. [default: 10]
    #[arg(long)]
    pub worlds: Option<usize>,
    /// The suite's budgets, comma-separated. [default: 0,0.05,0.1,0.2,0.3]
    #[arg(long, value_delimiter = ',')]
    pub budgets: Option<Vec<f64>>,
    /// Test episodes per budget or λ. [default: 1000]
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Transitions per batch; the suite takes several, comma-separated.
    /// [default: 15000 for fig6, 20000 for fig7 and fig8, 15000,100000 for the suite]
    #[arg(long, value_delimiter = ',')]
    pub transitions: Option<Vec<usize>>,
    /// Trees of the extra-trees ensembles. [default: 10]
    #[arg(long)]
    pub trees: Option<usize>,
    /// Minimum samples per leaf. [default: 5]
    #[arg(long)]
    pub min_leaf: Option<usize>,
    /// Leaves per tree of the Q-functions at most, as `bftq train
    /// --max-leaves`. [default: 1024]
    #[arg(long)]
    pub max_leaves: Option<usize>,
    /// Leaves per tree of π and b at most, as `bftq train
    /// --policy-max-leaves`. [default: 4096]
    #[arg(long)]
    pub policy_max_leaves: Option<usize>,
    /// Grid budgets whose outputs choose the trees' splits, as `bftq train
    /// --split-budgets`. [default: 0, every budget]
    #[arg(long)]
    pub split_budgets: Option<usize>,
    /// Rows a tree grows on at most per leaf of its cap, as `bftq train
    /// --growth-rows-per-leaf`. [default: 0, every row]
    #[arg(long)]
    pub growth_rows_per_leaf: Option<usize>,
    /// Iterations that grow new trees, as `bftq train --freeze-after`.
    /// [default: 0, every iteration]
    #[arg(long)]
    pub freeze_after: Option<usize>,
    /// BFTQ: comma-separated price floors, as `bftq train --floors`. [default: none]
    #[arg(long, value_delimiter = ',')]
    pub floors: Option<Vec<f64>>,
    /// The suite's methods, comma-separated, of bftq-fitted, bftq-hull,
    /// bftq-floors, ftq and lagrange. [default: all]
    #[arg(long, value_delimiter = ',')]
    pub methods: Option<Vec<String>>,
    /// The suite's prices λ (ftq and lagrange), comma-separated.
    /// [default: 0,0.5,1,2,3,5,7,10,15,20,30,50,100, as `bftq train --algo lagrange`]
    #[arg(long, value_delimiter = ',')]
    pub lambdas: Option<Vec<f64>>,
    /// The suite's BFTQ methods: Q_c read as an upper bound, as `bftq
    /// train --cost-kappa`. [default: 0]
    #[arg(long)]
    pub cost_kappa: Option<f64>,
    /// Cross-fitted targets for every method, as `bftq train --cross-fit`.
    /// [default: each method's `bftq train` default: true for ftq and
    /// lagrange (trained as one Lagrangian model), false for BFTQ]
    #[arg(long)]
    pub cross_fit: Option<bool>,
    /// Suite: leaf trends for `lagrange` and `ftq` (trained as one
    /// Lagrangian model), as `bftq train --leaf-trends`; the BFTQ methods
    /// never have them. [default: false]
    #[arg(long)]
    pub leaf_trends: Option<bool>,
    /// Suite: first-step neighbours for `lagrange`, as `bftq train
    /// --start-neighbours` (`ftq` plays the prices alone, from their
    /// trees); 0 for the trees. [default: auto]
    #[arg(long)]
    pub start_neighbours: Option<crate::params::StartNeighbours>,
    /// Suite: the value forests' minimum leaf for every method, as `bftq
    /// train --value-min-leaf`. [default: 0]
    #[arg(long)]
    pub value_min_leaf: Option<usize>,
    /// World JSON for fig6; default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Lattice spacing of the LP optimum drawn beside Fig. 6 (0: no optimum).
    #[arg(long, default_value_t = 0.25)]
    pub optimum_spacing: f64,
    /// Execution mode of BFTQ.
    #[arg(long, default_value = "fitted")]
    pub mode: Mode,
    /// Seed of batches, worlds, training and evaluation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn config(a: &ExperimentArgs) -> ExperimentConfig {
    let mut cfg = match a.which {
        Which::Fig6 => ExperimentConfig::fig6(),
        Which::Fig7 | Which::Fig8 | Which::Suite => ExperimentConfig::fig7(),
    };
    if let Some(v) = a.runs {
        cfg.runs = v;
    }
    if let Some(v) = a.episodes {
        cfg.episodes = v;
    }
    if let Some(v) = a.transitions.as_ref().and_then(|t| t.first()) {
        cfg.transitions = *v;
    }
    if let Some(v) = a.trees {
        cfg.train.regressor.trees = v;
    }
    if let Some(v) = a.min_leaf {
        cfg.train.regressor.min_leaf = v;
    }
    if let Some(v) = a.max_leaves {
        cfg.train.regressor.max_leaves = v;
    }
    if let Some(v) = a.policy_max_leaves {
        cfg.train.regressor.policy_max_leaves = Some(v);
    }
    if let Some(v) = a.split_budgets {
        cfg.train.regressor.split_budgets = v;
    }
    if let Some(v) = a.growth_rows_per_leaf {
        cfg.train.regressor.growth_rows_per_leaf = v;
    }
    if let Some(v) = a.freeze_after {
        cfg.train.freeze_after = v;
    }
    if let Some(v) = &a.floors {
        cfg.train.floors = v.clone();
    }
    if let Some(v) = a.cross_fit {
        cfg.train.cross_fit = v;
    }
    cfg.mode = a.mode;
    cfg.seed = a.seed;
    cfg
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

/// The suite's settings from the flags.
fn suite_config(a: &ExperimentArgs) -> SuiteConfig {
    let mut cfg = SuiteConfig {
        seed: a.seed,
        optimum_spacing: a.optimum_spacing,
        ..SuiteConfig::default()
    };
    if let Some(v) = a.worlds {
        cfg.worlds = v;
    }
    if let Some(v) = &a.transitions {
        cfg.transitions = v.clone();
    }
    if let Some(v) = a.episodes {
        cfg.episodes = v;
        cfg.optimum_episodes = v;
    }
    if let Some(v) = &a.budgets {
        cfg.budgets = v.clone();
    }
    if let Some(v) = &a.floors {
        cfg.floors = v.clone();
    }
    if let Some(v) = &a.methods {
        cfg.methods = v.clone();
    }
    if let Some(v) = &a.lambdas {
        cfg.lambdas = v.clone();
    }
    if let Some(v) = a.cost_kappa {
        cfg.train.cost_kappa = v;
    }
    if let Some(v) = a.trees {
        cfg.train.regressor.trees = v;
    }
    if let Some(v) = a.min_leaf {
        cfg.train.regressor.min_leaf = v;
    }
    if let Some(v) = a.max_leaves {
        cfg.train.regressor.max_leaves = v;
    }
    if let Some(v) = a.policy_max_leaves {
        cfg.train.regressor.policy_max_leaves = Some(v);
    }
    if let Some(v) = a.split_budgets {
        cfg.train.regressor.split_budgets = v;
    }
    if let Some(v) = a.growth_rows_per_leaf {
        cfg.train.regressor.growth_rows_per_leaf = v;
    }
    if let Some(v) = a.freeze_after {
        cfg.train.freeze_after = v;
    }
    if let Some(v) = a.cross_fit {
        cfg.train.cross_fit = v;
        cfg.lagrange_cross_fit = v;
    }
    if let Some(v) = a.leaf_trends {
        cfg.lagrange_leaf_trends = v;
    }
    if let Some(v) = a.start_neighbours {
        cfg.lagrange_start_neighbours = v;
    }
    if let Some(v) = a.value_min_leaf {
        cfg.train.value_min_leaf = v;
    }
    cfg
}

/// `bftq experiment suite`: `DIR/suite/points.json` and `table.md`.
fn run_suite(a: &ExperimentArgs) -> Result<()> {
    let cfg = suite_config(a);
    anyhow::ensure!(
        a.optimum_spacing > 0.0,
        "the suite needs the optimum: --optimum-spacing > 0"
    );
    let dir = a.out.join("suite");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let steps = cfg.worlds * (cfg.transitions.len() + 1);
    let progress = bar(steps, "worlds x (optimum + batches)");
    let mut tick = |done: usize, _all: usize| progress.set_position(done as u64);
    let report = suite(&cfg, &mut tick)?;
    progress.finish();
    write_json(&dir.join("points.json"), &report)?;
    let table = suite_table(&report);
    write(&dir.join("table.md"), table.as_bytes())?;
    say!("{}", table.trim_end());
    eprintln!("wrote {}", dir.display());
    Ok(())
}

/// Runs the experiment and writes its files.
pub fn run(a: ExperimentArgs) -> Result<()> {
    if a.which == Which::Suite {
        return run_suite(&a);
    }
    anyhow::ensure!(
        a.transitions.as_ref().is_none_or(|t| t.len() == 1),
        "--transitions takes one number for {:?} (several for the suite)",
        a.which
    );
    let cfg = config(&a);
    anyhow::ensure!(
        cfg.runs >= 1 && cfg.episodes >= 1 && cfg.transitions >= 1,
        "runs, episodes and transitions must be >= 1"
    );
    let dir = a.out.join(format!("{:?}", a.which).to_lowercase());
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    match a.which {
        Which::Fig6 | Which::Fig7 => {
            let progress = bar(cfg.runs, if a.which == Which::Fig6 { "batches" } else { "worlds" });
            let mut tick = |done: usize, _all: usize| progress.set_position(done as u64);
            let (points, optimum) = if a.which == Which::Fig6 {
                let world = super::load_world(a.world.as_deref())?;
                let points = fig6(&world, &cfg, &mut tick)?;
                progress.finish();
                let optimum = if a.optimum_spacing > 0.0 {
                    eprintln!("solving the LP optimum at {} budgets", cfg.budgets.len());
                    let params = OptimumParams {
                        spacing: a.optimum_spacing,
                        episodes: cfg.episodes.max(2000),
                        seed: cfg.seed,
                        ..OptimumParams::default()
                    };
                    Some(crate::optimum::optimum(&world, &cfg.budgets, &params)?)
                } else {
                    None
                };
                (points, optimum)
            } else {
                let points = fig7(10, &cfg, &mut tick)?;
                progress.finish();
                (points, None)
            };
            write_json(&dir.join("points.json"), &(&cfg, &points, &optimum))?;
            let title = match a.which {
                Which::Fig6 => format!(
                    "Fig. 6: {} batches of one 5x5 world, {} episodes each",
                    cfg.runs, cfg.episodes
                ),
                _ => format!(
                    "Fig. 7: {} random 10x10 worlds, {} episodes each",
                    cfg.runs, cfg.episodes
                ),
            };
            let mut plot = frontier_svg(&title, &points);
            if let Some(o) = &optimum {
                plot.series.insert(0, budgeted_series(o));
                plot.series.insert(0, optimum_series(o));
            }
            write(&dir.join("frontier.svg"), plot.render().as_bytes())?;
            let mut table = Vec::new();
            write_table(&points, optimum.as_ref(), &mut table)?;
            write(&dir.join("table.md"), &table)?;
            say!("{}", String::from_utf8_lossy(&table).trim_end());
        }
        Which::Suite => unreachable_suite()?,
        Which::Fig8 => {
            let world = random_world(10, cfg.seed);
            write(&dir.join("world.json"), world.to_json_pretty().as_bytes())?;
            let panels = fig8(&world, &cfg, &[0.1, 0.2, 0.6], 30)?;
            write(
                &dir.join("trajectories.svg"),
                trajectories_svg(&world, &panels).as_bytes(),
            )?;
            for (b, eps) in &panels {
                let n = eps.len() as f64;
                say!(
                    "β = {b}: reward {:.3}, cost {:.3}, mean length {:.1} over {} episodes",
                    eps.iter().map(|e| e.reward).sum::<f64>() / n,
                    eps.iter().map(|e| e.cost).sum::<f64>() / n,
                    eps.iter().map(|e| e.length as f64).sum::<f64>() / n,
                    eps.len()
                );
            }
        }
    }
    eprintln!("wrote {}", dir.display());
    Ok(())
}

/// The suite returns before the figures' match.
fn unreachable_suite() -> Result<()> {
    anyhow::bail!("the suite is run by run_suite")
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("{}", path.display()))
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    write(path, (serde_json::to_string_pretty(value)? + "\n").as_bytes())
}

fn frontier_svg(title: &str, points: &[MethodPoint]) -> SvgPlot {
    let series = |method: &str, name: &str, color: &str, line: bool, label: &dyn Fn(f64) -> String| Series {
        name: name.into(),
        color: color.into(),
        points: points
            .iter()
            .filter(|p| p.method == method)
            .map(|p| (p.cost_mean, p.reward_mean, p.cost_std, p.reward_std, label(p.setting)))
            .collect(),
        line,
        markers: true,
    };
    SvgPlot {
        title: title.into(),
        x_label: "cost (mean; bars: std)".into(),
        y_label: "reward (mean; bars: std)".into(),
        series: vec![
            series("bftq", "BFTQ(β)", "#1f77b4", true, &|b| format!("{b}")),
            series("ftq", "FTQ(λ)", "#ff7f0e", false, &|l| format!("λ={l}")),
        ],
    }
}

/// The optimum's simulated frontier, as (cost, reward) sorted by cost.
fn frontier(o: &OptimumReport) -> Vec<(f64, f64)> {
    let mut f: Vec<(f64, f64)> = o
        .points
        .iter()
        .map(|p| (p.simulated.cost_mean, p.simulated.reward_mean))
        .collect();
    f.sort_by(|a, b| a.0.total_cmp(&b.0));
    f
}

fn optimum_series(o: &OptimumReport) -> Series {
    Series {
        name: format!("optimum (LP, spacing {:.2}, simulated)", o.spacing),
        color: "#2ca02c".into(),
        points: frontier(o)
            .into_iter()
            .map(|(c, r)| (c, r, 0.0, 0.0, String::new()))
            .collect(),
        line: true,
        markers: false,
    }
}

/// BFTQ's recursion with the optimum lattice's exact transitions (no
/// estimation error; a dynamic programme, not simulated), as (cost,
/// reward) sorted by cost.
fn budgeted_series(o: &OptimumReport) -> Series {
    let mut points: Vec<(f64, f64, f64, f64, String)> = o
        .points
        .iter()
        .map(|p| (p.budgeted_cost, p.budgeted_reward, 0.0, 0.0, String::new()))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    Series {
        name: "BFTQ with the exact model (the LP's lattice, not simulated)".into(),
        color: "#9467bd".into(),
        points,
        line: true,
        markers: false,
    }
}

fn write_table(points: &[MethodPoint], optimum: Option<&OptimumReport>, out: &mut dyn Write) -> std::io::Result<()> {
    let f = optimum.map(frontier);
    write!(
        out,
        "| method | β or λ | reward | reward std | cost | cost std | cost - β |"
    )?;
    if f.is_some() {
        write!(
            out,
            " optimum at β | gap at β | LP at β (lattice) | BFTQ exact at β (lattice) | optimum at this cost | gap at this cost |"
        )?;
    }
    writeln!(out)?;
    writeln!(
        out,
        "|---|---|---|---|---|---|---|{}",
        if f.is_some() { "---|---|---|---|---|---|" } else { "" }
    )?;
    for p in points {
        let bftq = p.method == "bftq";
        let over = if bftq {
            format!("{:+.3}", p.cost_mean - p.setting)
        } else {
            String::new()
        };
        write!(
            out,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {over} |",
            p.method, p.setting, p.reward_mean, p.reward_std, p.cost_mean, p.cost_std
        )?;
        if let (Some(o), Some(f)) = (optimum, &f) {
            let same_budget = o.points.iter().find(|q| bftq && q.budget == p.setting);
            match same_budget {
                Some(q) => write!(
                    out,
                    " {:.3} | {:+.3} | {:.3} | {:.3} |",
                    q.simulated.reward_mean,
                    q.simulated.reward_mean - p.reward_mean,
                    q.lp_reward,
                    q.budgeted_reward
                )?,
                None => write!(out, " | | | |")?,
            }
            let at_cost = crate::eval::reward_at_cost(f, p.cost_mean);
            write!(out, " {at_cost:.3} | {:+.3} |", at_cost - p.reward_mean)?;
        }
        writeln!(out)?;
    }
    Ok(())
}
