//! What each subcommand does.

use std::io::Write;

use anyhow::{Context, Result, bail};

use super::args::{
    ActArgs, Command, EvalArgs, GenerateArgs, HealthArgs, InspectArgs, OptimumArgs, TrainArgs, WorldArgs,
};
use super::load_world;
use super::progress::TrainProgress;
use crate::dataset::{read_csv, write_csv};
use crate::env::{Env, World, default_hole_count, generate};
use crate::eval::{BudgetResult, Series, SvgPlot, evaluate};
use crate::model::Model;
use crate::params::{Algorithm, TrainParams};
use crate::policy::Stepper;

/// Runs one subcommand.
pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Generate(a) => generate_cmd(a),
        Command::Train(a) => train_cmd(a),
        Command::Act(a) => act_cmd(a),
        Command::Inspect(a) => inspect_cmd(a),
        Command::Eval(a) => eval_cmd(a),
        Command::World(a) => world_cmd(a),
        Command::Health(a) => health_cmd(a),
        Command::Optimum(a) => optimum_cmd(a),
        Command::Serve(a) => Ok(crate::server::serve(a)?),
        Command::Experiment(a) => super::experiment::run(a),
        Command::Logs(super::args::LogsCommand::ToBatch(a)) => super::logs::to_batch_cmd(a),
        Command::Ope(a) => super::logs::ope_cmd(a),
        Command::Calibrate(a) => super::logs::calibrate_cmd(a),
        Command::Play(a) => super::play::play_cmd(a),
    }
}
fn generate_cmd(a: GenerateArgs) -> Result<()> {
    let world = load_world(a.world.as_deref())?;
    if a.transitions == 0 {
        bail!("--transitions must be at least 1");
    }
    let batch = generate(&world, a.transitions, a.seed);
    write_csv(&a.out, &batch)?;
    eprintln!("{}: {}", a.out.display(), batch.summary());
    Ok(())
}

/// Defaults, then the config file, then the flags.
fn train_params(a: &TrainArgs) -> Result<TrainParams> {
    let (mut p, config_keys) = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
            let keys: Vec<String> = serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&text)
                .map(|m| m.keys().cloned().collect())
                .unwrap_or_default();
            let p = serde_json::from_str::<TrainParams>(&text).with_context(|| format!("{}", path.display()))?;
            (p, keys)
        }
        None => (TrainParams::default(), Vec::new()),
    };
    macro_rules! set {
        ($($field:ident),+) => { $(if let Some(v) = a.$field.clone() { p.$field = v; })+ };
    }
    set!(
        algo,
        lambda,
        gamma,
        gamma_c,
        budget_max,
        budget_steps,
        iterations,
        tolerance,
        freeze_after,
        budget_mode,
        cross_fit,
        cost_kappa,
        floors,
        lambdas,
        value_min_leaf,
        seed
    );
    // A Lagrangian model's defaults: the price grid, cross-fitted targets
    // (its prices are chosen by their own cost estimates at the first
    // step, which plain targets make optimistic), and those estimates read
    // off the batch rows nearest to the start (the trees' leaves there
    // average rows on one side of it: docs/quality.md).
    let unset = |flag: bool, key: &str| !flag && !config_keys.iter().any(|k| k == key);
    if p.algo == Algorithm::Lagrange {
        if unset(a.lambdas.is_some(), "lambdas") {
            p.lambdas = crate::params::DEFAULT_LAMBDAS.to_vec();
        }
        if unset(a.cross_fit.is_some(), "cross_fit") {
            p.cross_fit = true;
        }
        if unset(a.start_neighbours.is_some(), "start_neighbours") {
            p.start_neighbours = crate::params::StartNeighbours::Auto;
        }
    }
    if let Some(v) = a.regressor {
        p.regressor.kind = v;
    }
    if let Some(v) = a.trees {
        p.regressor.trees = v;
    }
    if let Some(v) = a.min_leaf {
        p.regressor.min_leaf = v;
    }
    if let Some(v) = a.max_depth {
        p.regressor.max_depth = v;
    }
    if let Some(v) = a.max_leaves {
        p.regressor.max_leaves = v;
    }
    if let Some(v) = a.policy_max_leaves {
        p.regressor.policy_max_leaves = Some(v);
    }
    if let Some(v) = a.split_budgets {
        p.regressor.split_budgets = v;
    }
    if let Some(v) = a.growth_rows_per_leaf {
        p.regressor.growth_rows_per_leaf = v;
    }
    if let Some(v) = a.leaf_trends {
        p.regressor.leaf_trends = v;
    }
    if let Some(v) = a.start_neighbours {
        p.start_neighbours = v;
    }
    if a.actions.is_some() {
        p.actions = a.actions;
    }
    if a.action_names.is_some() {
        p.action_names = a.action_names.clone();
    }
    Ok(p)
}

/// Bytes in KiB, MiB or GiB, whichever reads best.
fn human_size(bytes: u64) -> String {
    let b = bytes as f64;
    if bytes < 1024 {
        format!("{bytes} B")
    } else if b < (1u64 << 20) as f64 {
        format!("{:.0} KiB", b / 1024.0)
    } else if b < (1u64 << 30) as f64 {
        format!("{:.0} MiB", b / (1u64 << 20) as f64)
    } else {
        format!("{:.2} GiB", b / (1u64 << 30) as f64)
    }
}

fn train_cmd(a: TrainArgs) -> Result<()> {
    let params = train_params(&a)?;
    // Check the settings before reading a possibly large batch.
    params.clone().check()?;
    let batch = read_csv(&a.data, params.actions)?;
    if !a.quiet {
        eprintln!("{}: {}", a.data.display(), batch.summary());
    }
    let valid = params.clone().check()?;
    let estimate = crate::fitted_q::estimate_memory(&batch, params.actions.unwrap_or(batch.n_actions), &valid);
    if let Some(limit) = a.max_memory.filter(|&l| estimate.bytes > l) {
        bail!(
            "training would need about {} at its peak ({}), above --max-memory {}: \
             train on fewer transitions, fewer trees (--trees), larger leaves (--min-leaf) \
             or fewer of them (--max-leaves, --policy-max-leaves)",
            human_size(estimate.bytes),
            estimate.stage,
            human_size(limit)
        );
    }
    if !a.quiet {
        eprintln!(
            "estimated peak memory: {} ({})",
            human_size(estimate.bytes),
            estimate.stage
        );
    }
    let runs = match params.algo {
        Algorithm::Lagrange => params.lambdas.len(),
        _ => 1 + params.floors.len(),
    };
    let mut progress = TrainProgress::new(a.quiet, runs);
    let model = Model::train(&batch, params, &mut progress)?;
    progress.finish();
    model.save(&a.out)?;
    if !a.quiet {
        let r = &model.info.report;
        let (reg, pred, solve) = r.split();
        let floors_s: f64 =
            r.floored.iter().map(|f| f.total_s).sum::<f64>() + r.prices.iter().map(|f| f.total_s).sum::<f64>();
        let first_price = match model.info.params.lambdas.first() {
            Some(l) => format!(" (its first price, λ = {l})"),
            None => String::new(),
        };
        eprintln!(
            "{}: {} model{first_price}, {} iterations{}, {:.2} s (regression {:.2} s, prediction {:.2} s, hull+SOLVE {:.2} s, π/b fit {:.2} s)",
            a.out.display(),
            model.info.params.algo,
            r.iterations.len(),
            if r.converged { " (converged)" } else { "" },
            r.total_s - floors_s,
            reg,
            pred,
            solve,
            r.policy_fit_s
        );
        // The other runs: price floors' variants, or a Lagrangian model's
        // prices after the first (whose run is the line above).
        let runs = r
            .floored
            .iter()
            .map(|f| {
                (
                    format!("price floor {}", f.floor),
                    f.iterations.len(),
                    f.converged,
                    f.total_s,
                )
            })
            .chain(r.prices.iter().map(|f| {
                (
                    format!("price λ = {}", f.lambda),
                    f.iterations.len(),
                    f.converged,
                    f.total_s,
                )
            }));
        for (name, iterations, converged, total_s) in runs {
            eprintln!(
                "  {name}: {iterations} iterations{}, {total_s:.2} s",
                if converged { " (converged)" } else { "" },
            );
        }
        if !r.floored.is_empty() || !r.prices.is_empty() {
            eprintln!("  {:.2} s in all", r.total_s);
        }
    }
    Ok(())
}

fn act_cmd(a: ActArgs) -> Result<()> {
    let model = Model::load(&a.model)?;
    let floor = a
        .floor
        .map(|f| model.policy.floor_index(f).with_context(|| format!("--floor {f}")))
        .transpose()?;
    // As `POST /v1/act` decides with this seed: step 0 of an episode.
    let d = Stepper::new(a.budget, a.seed)
        .following(floor)
        .decide(&model.policy, &a.state, a.mode)?;
    say!("{}", serde_json::to_string_pretty(&d)?);
    Ok(())
}

fn inspect_cmd(a: InspectArgs) -> Result<()> {
    let model = Model::load(&a.model)?;
    let p = &model.policy;
    let mut info = serde_json::json!({
        "fingerprint": model.fingerprint()?,
        "algorithm": p.algorithm(),
        "state_dim": p.state_dim(),
        "actions": p.action_names(),
        "budget_grid": p.grid(),
        "training": model.info,
    });
    if p.has_floors() {
        info["price_floors"] = serde_json::json!(p.floors());
    }
    if !p.prices().is_empty() {
        info["lambdas"] = serde_json::json!(p.floors());
        info["free_actions"] = serde_json::json!(p.free_actions());
    }
    info["file_bytes"] = serde_json::json!(std::fs::metadata(&a.model)?.len());
    info["parts"] = model_parts(p)?;
    say!("{}", serde_json::to_string_pretty(&info)?);
    Ok(())
}

/// What a model file is made of: every forest (each action's Q-functions,
/// and π and b, per variant) with its trees, nodes, leaves, values per leaf
/// and encoded bytes.
fn model_parts(p: &crate::policy::BudgetedPolicy) -> Result<serde_json::Value> {
    use crate::policy::Kind;
    // A part's variant: its price floor, or a Lagrangian model's price λ.
    let key = if p.prices().is_empty() { "floor" } else { "lambda" };
    let part =
        |name: &str, floor: f64, action: Option<&str>, m: &crate::policy::BudgetModel| -> Result<serde_json::Value> {
            let f = m.forest();
            let mut v = serde_json::json!({
                "part": name,
                key: floor,
                "action": action,
                "trees": f.trees().len(),
                "nodes": f.node_count(),
                "leaves": f.leaf_count(),
                "values_per_leaf": f.n_outputs(),
                "bytes": postcard::to_stdvec(f)?.len(),
            });
            if f.has_trends() {
                v["trend_bytes"] = serde_json::json!(postcard::to_stdvec(&f.trends())?.len());
            }
            Ok(v)
        };
    let mut parts = Vec::new();
    let q_parts = |q: &crate::policy::QFunctions, floor: f64, parts: &mut Vec<serde_json::Value>| -> Result<()> {
        for (a, m) in q.models().iter().enumerate() {
            parts.push(part("q", floor, Some(&p.action_names()[a]), m)?);
        }
        Ok(())
    };
    match p.kind() {
        Kind::Ftq { q, .. } => q_parts(q, 0.0, &mut parts)?,
        Kind::Lagrange { prices } => {
            for price in prices {
                q_parts(&price.q, price.lambda, &mut parts)?;
            }
            if let Some(t) = p.start_table() {
                parts.push(serde_json::json!({
                    "part": "start",
                    "neighbours": t.actions.iter().map(|r| r.neighbours).collect::<Vec<_>>(),
                    "rows": t.actions.iter().map(|r| r.states.len() / p.state_dim()).sum::<usize>(),
                    "bytes": postcard::to_stdvec(t)?.len(),
                }));
            }
        }
        Kind::Bftq { variants } => {
            for v in variants {
                q_parts(&v.q, v.floor, &mut parts)?;
                parts.push(part("pi_b", v.floor, None, &v.pi_b)?);
            }
        }
    }
    Ok(serde_json::Value::Array(parts))
}

fn eval_cmd(a: EvalArgs) -> Result<()> {
    let model = Model::load(&a.model)?;
    let world = load_world(a.world.as_deref())?;
    if model.policy.state_dim() != world.state_dim() || model.policy.n_actions() != world.n_actions() {
        bail!(
            "the model has {} state values and {} actions; the world has {} and {}",
            model.policy.state_dim(),
            model.policy.n_actions(),
            world.state_dim(),
            world.n_actions()
        );
    }
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if let Some(b) = a.budgets.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        bail!("budget {b} is not a finite number >= 0");
    }
    let budgets = match model.policy.algorithm() {
        Algorithm::Ftq => vec![0.0],
        Algorithm::Bftq | Algorithm::Lagrange => a.budgets.clone(),
    };
    let results = evaluate(&model.policy, &world, &budgets, a.episodes, a.mode, a.seed)?;
    say_results(&results, a.json)?;
    if let Some(path) = &a.plot {
        let plot = frontier_plot(&results, &format!("{} ({})", a.model.display(), a.mode));
        std::fs::write(path, plot.render()).with_context(|| format!("{}", path.display()))?;
    }
    Ok(())
}

/// Evaluation results on stdout: JSON, or a table.
pub(super) fn say_results(results: &[BudgetResult], json: bool) -> Result<()> {
    if json {
        say!("{}", serde_json::to_string_pretty(results)?);
    } else {
        let mut table = Vec::new();
        print_table(results, &mut table)?;
        say!("{}", String::from_utf8_lossy(&table).trim_end());
    }
    Ok(())
}

/// A readable table of evaluation results.
pub fn print_table(results: &[BudgetResult], out: &mut dyn Write) -> std::io::Result<()> {
    // The model's own first-step estimates, where it made them.
    let estimates = results.iter().all(|r| r.expected_cost_mean.is_some());
    write!(
        out,
        "{:>8} {:>16} {:>16} {:>8} {:>8} {:>8} {:>8}",
        "budget", "reward (±95%)", "cost (±95%)", "r std", "c std", "length", "over β"
    )?;
    if estimates {
        write!(out, " {:>10} {:>10}", "expected r", "expected c")?;
    }
    writeln!(out)?;
    for r in results {
        write!(
            out,
            "{:>8.3} {:>9.4} ±{:<6.4} {:>9.4} ±{:<6.4} {:>8.4} {:>8.4} {:>8.2} {:>7.1}%",
            r.budget,
            r.reward_mean,
            r.reward_ci95,
            r.cost_mean,
            r.cost_ci95,
            r.reward_std,
            r.cost_std,
            r.length_mean,
            100.0 * r.over_budget_fraction
        )?;
        if let (true, Some(er), Some(ec)) = (estimates, r.expected_reward_mean, r.expected_cost_mean) {
            write!(out, " {er:>10.4} {ec:>10.4}")?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Reward against cost, one labelled point per budget.
pub fn frontier_plot(results: &[BudgetResult], title: &str) -> SvgPlot {
    SvgPlot {
        title: title.to_string(),
        x_label: "cost (mean over episodes)".into(),
        y_label: "reward (mean over episodes)".into(),
        series: vec![Series {
            name: "BFTQ(β)".into(),
            color: "#1f77b4".into(),
            points: results
                .iter()
                .map(|r| {
                    (
                        r.cost_mean,
                        r.reward_mean,
                        r.cost_ci95,
                        r.reward_ci95,
                        format!("β={}", r.budget),
                    )
                })
                .collect(),
            line: true,
            markers: true,
        }],
    }
}

fn world_cmd(a: WorldArgs) -> Result<()> {
    let holes = a.holes.unwrap_or_else(|| default_hole_count(a.size));
    let world = World::random(a.size, holes, a.seed);
    world.validate()?;
    let json = world.to_json_pretty();
    match &a.out {
        Some(p) => std::fs::write(p, json + "\n").with_context(|| format!("{}", p.display()))?,
        None => say!("{json}"),
    }
    Ok(())
}

/// GET /health over a plain TCP connection: the container image has no
/// curl, and the binary needs no HTTP client for one request.
fn health_cmd(a: HealthArgs) -> Result<()> {
    use std::io::Read;
    use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
    use std::time::Duration;
    let mut addr: SocketAddr = a
        .addr
        .to_socket_addrs()
        .with_context(|| format!("address {}", a.addr))?
        .next()
        .with_context(|| format!("address {} resolves to nothing", a.addr))?;
    if addr.ip().is_unspecified() {
        addr.set_ip(if addr.is_ipv4() {
            std::net::Ipv4Addr::LOCALHOST.into()
        } else {
            std::net::Ipv6Addr::LOCALHOST.into()
        });
    }
    let timeout = Duration::from_secs(a.timeout.max(1));
    let mut stream = TcpStream::connect_timeout(&addr, timeout).with_context(|| format!("connect to {addr}"))?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    write!(
        stream,
        "GET /health HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut answer = Vec::new();
    stream
        .read_to_end(&mut answer)
        .with_context(|| format!("read from {addr}"))?;
    let status_line = String::from_utf8_lossy(&answer)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    if status_line.split_whitespace().nth(1) == Some("200") {
        say!("ok: {addr} answered {status_line}");
        Ok(())
    } else {
        bail!("{addr} answered {status_line:?}, not 200")
    }
}

fn optimum_cmd(a: OptimumArgs) -> Result<()> {
    let world = load_world(a.world.as_deref())?;
    let params = crate::optimum::OptimumParams {
        spacing: a.spacing,
        subsamples: a.subsamples,
        episodes: a.episodes,
        seed: a.seed,
    };
    eprintln!(
        "solving {} budgets (the LP takes seconds per budget; finer spacings take longer)",
        a.budgets.len()
    );
    let r = crate::optimum::optimum(&world, &a.budgets, &params)?;
    if a.json {
        say!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    say!(
        "lattice spacing {:.4} ({} x {} points, horizon {}): {} variables, {} non-zeros",
        r.spacing,
        r.points_per_axis,
        r.points_per_axis,
        r.horizon,
        r.lp.variables,
        r.lp.nonzeros
    );
    say!(
        "{:>8} {:>10} {:>10} {:>18} {:>18} {:>16} {:>14}",
        "budget",
        "LP reward",
        "LP cost",
        "simulated reward",
        "simulated cost",
        "budgeted reward",
        "budgeted cost"
    );
    for p in &r.points {
        say!(
            "{:>8.3} {:>10.4} {:>10.4} {:>10.4} ±{:<6.4} {:>10.4} ±{:<6.4} {:>16.4} {:>14.4}",
            p.budget,
            p.lp_reward,
            p.lp_cost,
            p.simulated.reward_mean,
            p.simulated.reward_ci95,
            p.simulated.cost_mean,
            p.simulated.cost_ci95,
            p.budgeted_reward,
            p.budgeted_cost
        );
    }
    say!(
        "budgeted: BFTQ's recursion with the lattice's exact transitions (each action passes one budget on, SOLVE spends it), no estimation error"
    );
    Ok(())
}
