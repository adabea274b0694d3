//! `bftq experiment fig6|fig7|fig8`: the paper's experiments, written under a folder.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use crate::eval::{ExperimentConfig, MethodPoint, Series, SvgPlot, fig6, fig7, fig8, random_world, trajectories_svg};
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
    /// Test episodes per budget or λ. [default: 1000]
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Transitions per batch. [default: 15000 for fig6, 30000 for fig7 and fig8]
    #[arg(long)]
    pub transitions: Option<usize>,
    /// Trees of the extra-trees ensembles. [default: 10]
    #[arg(long)]
    pub trees: Option<usize>,
    /// World JSON for fig6; default: the built-in 5x5 world.
    #[arg(long)]
    pub world: Option<PathBuf>,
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
        Which::Fig7 | Which::Fig8 => ExperimentConfig::fig7(),
    };
    if let Some(v) = a.runs {
        cfg.runs = v;
    }
    if let Some(v) = a.episodes {
        cfg.episodes = v;
    }
    if let Some(v) = a.transitions {
        cfg.transitions = v;
    }
    if let Some(v) = a.trees {
        cfg.train.regressor.trees = v;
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

/// Runs the experiment and writes its files.
pub fn run(a: ExperimentArgs) -> Result<()> {
    let cfg = config(&a);
    anyhow::ensure!(cfg.runs >= 1 && cfg.episodes >= 1 && cfg.transitions >= 1, "runs, episodes and transitions must be >= 1");
    let dir = a.out.join(format!("{:?}", a.which).to_lowercase());
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    match a.which {
        Which::Fig6 | Which::Fig7 => {
            let progress = bar(cfg.runs, if a.which == Which::Fig6 { "batches" } else { "worlds" });
            let mut tick = |done: usize, _all: usize| progress.set_position(done as u64);
            let points = if a.which == Which::Fig6 {
                let world = super::commands::load_world(a.world.as_deref())?;
                fig6(&world, &cfg, &mut tick)?
            } else {
                fig7(10, &cfg, &mut tick)?
            };
            progress.finish();
            write_json(&dir.join("points.json"), &(&cfg, &points))?;
            let title = match a.which {
                Which::Fig6 => format!("Fig. 6: {} batches of one 5x5 world, {} episodes each", cfg.runs, cfg.episodes),
                _ => format!("Fig. 7: {} random 10x10 worlds, {} episodes each", cfg.runs, cfg.episodes),
            };
            let svg = frontier_svg(&title, &points).render();
            write(&dir.join("frontier.svg"), svg.as_bytes())?;
            let mut table = Vec::new();
            write_table(&points, &mut table)?;
            write(&dir.join("table.md"), &table)?;
            say!("{}", String::from_utf8_lossy(&table).trim_end());
        }
        Which::Fig8 => {
            let world = random_world(10, cfg.seed);
            write(&dir.join("world.json"), world.to_json_pretty().as_bytes())?;
            let panels = fig8(&world, &cfg, &[0.1, 0.2, 0.6], 30)?;
            write(&dir.join("trajectories.svg"), trajectories_svg(&world, &panels).as_bytes())?;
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

fn write_table(points: &[MethodPoint], out: &mut dyn Write) -> std::io::Result<()> {
    writeln!(out, "| method | β or λ | reward | reward std | cost | cost std | cost - β |")?;
    writeln!(out, "|---|---|---|---|---|---|---|")?;
    for p in points {
        let over = if p.method == "bftq" { format!("{:+.3}", p.cost_mean - p.setting) } else { String::new() };
        writeln!(
            out,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {over} |",
            p.method, p.setting, p.reward_mean, p.reward_std, p.cost_mean, p.cost_std
        )?;
    }
    Ok(())
}

