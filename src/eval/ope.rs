//! Off-policy evaluation (`bftq ope`): a candidate model's expected reward
//! and expected cost at each budget, estimated from episodes another policy
//! played (its decision log, through `bftq logs to-batch`), before the
//! candidate serves one episode.
//!
//! Three estimators, each with a 95% interval from a bootstrap over episodes:
//!
//! - **Fitted-Q evaluation** (`fqe`): Q_r and Q_c of the candidate's own
//!   budgeted policy, fitted by the same fitted-Q loop and trees as its
//!   training (the model's regressor and budget grid), with the Bellman
//!   target of *evaluation*: at a next state s' and grid budget β the
//!   candidate's decision (its probabilities π(·|s', β) and next budgets
//!   b(s', β, ·)) weighs Q(s', a, b(s', β, a)), read between grid budgets by
//!   linear interpolation. Its value at an episode's first state and a
//!   budget is the decision's mixture of Q there; the estimate is their
//!   mean over the logged episodes. The interval is ±1.96 bootstrap
//!   standard errors (each resample refits).
//! - **Per-decision weighted importance sampling** (`pdwis`): along each
//!   logged episode the candidate replays its own budget chain from the
//!   budget asked (the budget its decision passes on with the *logged*
//!   action), and each step's reward and cost is weighed by the product of
//!   π_candidate(a_t) / propensity_t so far, self-normalised per step over
//!   the episodes. The interval is the bootstrap's 2.5% and 97.5%
//!   quantiles; the effective sample size is that of the episodes' final
//!   weights, (Σw)² / Σw².
//! - **Weighted doubly robust** (`dr`, Thomas and Brunskill 2016): the
//!   fitted-Q value at the first states, corrected along the episodes by
//!   the importance-weighted differences between what happened and what
//!   the fitted Q predicted (r_t − Q(s_t, a_t) + V(s_t)). Where the logs
//!   cover the candidate, the correction removes the regression's error;
//!   its interval is the bootstrap's quantiles with the fitted Q kept.
//!
//! Coverage: when the batch has the logging policy's probabilities of
//! every action (`probability_k` columns), the share of the candidate's
//! probability, over the logged steps, that falls on actions the logging
//! policy could not play there is reported (`uncovered`): importance
//! sampling cannot see that part of the candidate, and fitted-Q evaluation
//! extrapolates there.

use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Batch;
use crate::fitted_q::ByAction;
use crate::fitted_q::iterate::iterate;
use crate::params::{ParamsError, TrainParams, ValidTrainParams};
use crate::policy::{BudgetedPolicy, Mode, PolicyError, QFunctions, QScratch, Stepper, VariantId};
use crate::rng::Rng;

/// Logged episodes over a batch's rows.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedEpisodes {
    /// Each episode's rows, by step from step 0 without a gap.
    pub episodes: Vec<Vec<usize>>,
    /// The logging policy's probability of each row's action, if logged.
    pub propensities: Option<Vec<f64>>,
    /// The logging policy's probability of every action at each row
    /// (`n x A`), if logged.
    pub probabilities: Option<Vec<f64>>,
}

/// How `bftq ope` estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct OpeConfig {
    pub budgets: Vec<f64>,
    /// The candidate's execution mode.
    pub mode: Mode,
    /// Discounts of the estimated sums of rewards and costs (1: the sums
    /// `bftq eval` measures).
    pub gamma: f64,
    pub gamma_c: f64,
    /// Fitted-Q evaluation iterations (none: the longest logged episode).
    pub iterations: Option<usize>,
    /// Refits of the fitted-Q evaluation on resampled episodes.
    pub fqe_resamples: usize,
    /// Resamples of the importance-sampling estimate.
    pub is_resamples: usize,
    pub seed: u64,
}

/// One estimate (docs/formats.md §8, `bftq ope --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OpeRow {
    pub budget: f64,
    /// `fqe`, `dr` or `pdwis`.
    pub method: &'static str,
    pub reward: f64,
    pub reward_low: f64,
    pub reward_high: f64,
    pub cost: f64,
    pub cost_low: f64,
    pub cost_high: f64,
    /// The effective sample size: the episodes for `fqe` (each counts
    /// fully), (Σw)²/Σw² of the final weights for `dr` and `pdwis`.
    pub ess: f64,
    pub episodes: usize,
    /// The candidate's probability on actions the logging policy could not
    /// play, averaged over the logged steps (none: not logged).
    pub uncovered: Option<f64>,
}

/// The estimates and what to be wary of.
#[derive(Debug, Clone, PartialEq)]
pub struct OpeReport {
    pub rows: Vec<OpeRow>,
    pub warnings: Vec<String>,
}

/// Why an evaluation cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum OpeError {
    #[error("no logged episode starts at step 0: nothing to evaluate from")]
    NoEpisodes,
    #[error("the batch's states have {batch} numbers, the model's {model}")]
    StateDim { batch: usize, model: usize },
    #[error("the batch uses action {action}, the model has {n_actions} actions")]
    Action { action: usize, n_actions: usize },
    #[error(
        "action {action} never appears in the logs: fitted-Q evaluation cannot value it (log episodes that play it)"
    )]
    UnseenAction { action: usize },
    #[error("row {row}: a propensity must be in (0, 1], not {value}")]
    Propensity { row: usize, value: f64 },
    #[error(
        "a Lagrangian model cannot be evaluated off-policy yet: its first step draws the price its whole episode follows, which fitted-Q evaluation of one policy does not value; evaluate it with `bftq eval` on a world, or online"
    )]
    Lagrange,
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

/// Estimates `policy`'s expected reward and cost at each of `config.budgets`
/// from `batch` and its `logged` episodes; `params` are the candidate's
/// training settings (its regressor). `progress` is told each stage.
pub fn off_policy_evaluation(
    policy: &BudgetedPolicy,
    params: &TrainParams,
    batch: &Batch,
    logged: &LoggedEpisodes,
    config: &OpeConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<OpeReport, OpeError> {
    let n_actions = policy.n_actions();
    check_batch(policy, batch)?;
    if logged.episodes.is_empty() {
        return Err(OpeError::NoEpisodes);
    }
    if let Some(props) = &logged.propensities
        && let Some((row, &value)) = props.iter().enumerate().find(|(_, p)| !(**p > 0.0 && **p <= 1.0))
    {
        return Err(OpeError::Propensity { row, value });
    }
    let longest = logged.episodes.iter().map(Vec::len).max().unwrap_or(1);
    let fqe = Fqe::new(
        policy,
        params,
        batch,
        config,
        config.iterations.unwrap_or(longest).max(1),
    )?;
    let mut rows = Vec::new();
    let mut warnings = Vec::new();

    progress("fitted-Q evaluation: the candidate's decisions at the next states");
    let mixtures = fqe.mixtures()?;
    progress("fitted-Q evaluation: fit on every episode");
    let all: Vec<usize> = (0..logged.episodes.len()).collect();
    let qs = fqe.fit(&mixtures, logged, &all);
    let point = fqe.at_starts(&qs, logged, &all)?;
    let mut resampled = Vec::with_capacity(config.fqe_resamples);
    let mut rng = Rng::stream(config.seed, 1);
    for b in 0..config.fqe_resamples {
        progress(&format!(
            "fitted-Q evaluation: bootstrap fit {}/{}",
            b + 1,
            config.fqe_resamples
        ));
        // A resample in which an action is never played cannot fit its Q:
        // drawn again (a batch that plays an action only once or twice
        // gives up after a few tries, with fewer resamples).
        let covering = (0..100).find_map(|_| {
            let draw: Vec<usize> = (0..all.len()).map(|_| rng.below(all.len())).collect();
            let mut seen = vec![false; n_actions];
            for &e in &draw {
                logged.episodes[e].iter().for_each(|&i| seen[batch.actions[i]] = true);
            }
            seen.iter().all(|s| *s).then_some(draw)
        });
        match covering {
            Some(draw) => resampled.push(fqe.values(&mixtures, logged, &draw)?),
            None => {
                warnings.push(format!(
                    "fitted-Q evaluation: {} of {} bootstrap fits, an action is too rare in the logs for more",
                    b, config.fqe_resamples
                ));
                break;
            }
        }
    }

    progress("importance sampling");
    let is = match &logged.propensities {
        Some(props) => Some(
            config
                .budgets
                .iter()
                .map(|&beta| replay(&fqe, &qs, logged, props, beta))
                .collect::<Result<Vec<_>, _>>()?,
        ),
        None => {
            warnings.push("the batch has no propensity column: importance sampling is not available".into());
            None
        }
    };

    for (j, &beta) in config.budgets.iter().enumerate() {
        let (reward, cost) = point[j];
        let spread = |pick: fn(&(f64, f64)) -> f64| {
            let v: Vec<f64> = resampled.iter().map(|r| pick(&r[j])).collect();
            1.96 * std_dev(&v)
        };
        let (sr, sc) = (spread(|p| p.0), spread(|p| p.1));
        let uncovered = is.as_ref().and_then(|is| is[j].uncovered);
        rows.push(OpeRow {
            budget: beta,
            method: "fqe",
            reward,
            reward_low: reward - sr,
            reward_high: reward + sr,
            cost,
            cost_low: cost - sc,
            cost_high: cost + sc,
            ess: logged.episodes.len() as f64,
            episodes: logged.episodes.len(),
            uncovered,
        });
        if let Some(is) = &is {
            let replayed = &is[j];
            let ess = replayed.ess();
            for method in ["dr", "pdwis"] {
                let estimate = |draw: &[usize]| match method {
                    "dr" => replayed.doubly_robust(draw, config.gamma, config.gamma_c),
                    _ => replayed.estimate(draw, config.gamma, config.gamma_c),
                };
                let (reward, cost) = estimate(&all);
                // The same resamples for both (a stream per budget).
                let mut rng = Rng::stream(config.seed, 2 + j as u64);
                let (mut rs, mut cs) = (Vec::new(), Vec::new());
                for _ in 0..config.is_resamples {
                    let draw: Vec<usize> = (0..all.len()).map(|_| rng.below(all.len())).collect();
                    let (r, c) = estimate(&draw);
                    rs.push(r);
                    cs.push(c);
                }
                rows.push(OpeRow {
                    budget: beta,
                    method,
                    reward,
                    reward_low: quantile(&mut rs, 0.025),
                    reward_high: quantile(&mut rs, 0.975),
                    cost,
                    cost_low: quantile(&mut cs, 0.025),
                    cost_high: quantile(&mut cs, 0.975),
                    ess,
                    episodes: logged.episodes.len(),
                    uncovered,
                });
            }
            if ess < 0.1 * logged.episodes.len() as f64 {
                warnings.push(format!(
                    "budget {beta}: importance sampling rests on {ess:.1} effective episodes of {}: the logging policy rarely plays what the candidate plays",
                    logged.episodes.len()
                ));
            }
        }
        if let Some(u) = uncovered
            && u > 0.01
        {
            warnings.push(format!(
                "budget {beta}: {:.1}% of the candidate's probability at the logged steps is on actions the logging policy could not play there: the logs do not cover the candidate (importance sampling misses it, fitted-Q evaluation extrapolates)",
                100.0 * u
            ));
        }
    }
    Ok(OpeReport { rows, warnings })
}

/// One budget of `bftq calibrate`: what a model expects of its own policy
/// at held-out states, against a fitted-Q evaluation of that policy on the
/// held-out transitions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationRow {
    pub budget: f64,
    /// The held-out states the means are over.
    pub states: usize,
    /// The model's own estimates (`expected_reward`, `expected_cost` of its
    /// decisions), averaged over the states.
    pub predicted_reward: f64,
    pub predicted_cost: f64,
    /// Fitted-Q evaluation of its policy on the held-out transitions, at
    /// the same states and budget.
    pub evaluated_reward: f64,
    pub evaluated_cost: f64,
    /// evaluated − predicted cost: above 0, the model expects to spend less
    /// than its policy does.
    pub cost_optimism: f64,
    /// predicted − evaluated reward: above 0, it expects to earn more.
    pub reward_optimism: f64,
    /// The states in five bins by predicted cost (fifths): per bin, the
    /// mean predicted and the mean evaluated cost.
    pub bins: Vec<CalibrationBin>,
}

/// A bin of [`CalibrationRow::bins`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationBin {
    pub states: usize,
    pub predicted_cost: f64,
    pub evaluated_cost: f64,
}

/// `bftq calibrate`: `policy`'s own estimates at the states of `batch`
/// (transitions it was not trained on) against a fitted-Q evaluation of
/// its policy on them (with `params`' regressor, discounts and
/// iterations), per budget.
pub fn calibrate(
    policy: &BudgetedPolicy,
    params: &TrainParams,
    batch: &Batch,
    budgets: &[f64],
    mode: Mode,
) -> Result<Vec<CalibrationRow>, OpeError> {
    check_batch(policy, batch)?;
    let config = OpeConfig {
        budgets: budgets.to_vec(),
        mode,
        gamma: params.gamma,
        gamma_c: params.gamma_c,
        iterations: Some(params.iterations),
        fqe_resamples: 0,
        is_resamples: 0,
        seed: 0,
    };
    let fqe = Fqe::new(policy, params, batch, &config, params.iterations.max(1))?;
    let mixtures = fqe.mixtures()?;
    // Each transition on its own: no episodes are needed to fit.
    let single = LoggedEpisodes {
        episodes: (0..batch.len()).map(|i| vec![i]).collect(),
        propensities: None,
        probabilities: None,
    };
    let all: Vec<usize> = (0..batch.len()).collect();
    let qs = fqe.fit(&mixtures, &single, &all);
    let grid = policy.grid();
    budgets
        .iter()
        .map(|&beta| {
            let mut per_state = (0..batch.len())
                .into_par_iter()
                .map(|i| {
                    let s = batch.state(i);
                    let d = Stepper::new(beta, 0).decide(policy, s, mode)?;
                    let v = d.floor.map_or(0, |f| f.variant.index());
                    let (mut out, mut scratch, mut cells) = (Vec::new(), QScratch::default(), Vec::new());
                    qs[v].predict(s, batch.state_dim, grid, &mut out, &mut scratch);
                    let (r, c) = mixture_value(&out, &d.probabilities, &d.next_budgets, grid, &mut cells);
                    Ok((d.expected_reward, d.expected_cost, r, c))
                })
                .collect::<Result<Vec<_>, PolicyError>>()?;
            let n = per_state.len().max(1) as f64;
            let mean = |pick: fn(&(f64, f64, f64, f64)) -> f64| per_state.iter().map(pick).sum::<f64>() / n;
            let (pr, pc, er, ec) = (mean(|x| x.0), mean(|x| x.1), mean(|x| x.2), mean(|x| x.3));
            per_state.sort_by(|a, b| a.1.total_cmp(&b.1));
            let fifth = per_state.len().div_ceil(5).max(1);
            let bins = per_state
                .chunks(fifth)
                .map(|bin| {
                    let m = bin.len() as f64;
                    CalibrationBin {
                        states: bin.len(),
                        predicted_cost: bin.iter().map(|x| x.1).sum::<f64>() / m,
                        evaluated_cost: bin.iter().map(|x| x.3).sum::<f64>() / m,
                    }
                })
                .collect();
            Ok(CalibrationRow {
                budget: beta,
                states: per_state.len(),
                predicted_reward: pr,
                predicted_cost: pc,
                evaluated_reward: er,
                evaluated_cost: ec,
                cost_optimism: ec - pc,
                reward_optimism: pr - er,
                bins,
            })
        })
        .collect()
}

/// The batch's states and actions fit the model, and every action is in it.
fn check_batch(policy: &BudgetedPolicy, batch: &Batch) -> Result<(), OpeError> {
    if !policy.prices().is_empty() {
        return Err(OpeError::Lagrange);
    }
    let n_actions = policy.n_actions();
    if batch.state_dim != policy.state_dim() {
        return Err(OpeError::StateDim {
            batch: batch.state_dim,
            model: policy.state_dim(),
        });
    }
    if let Some(&action) = batch.actions.iter().find(|&&a| a >= n_actions) {
        return Err(OpeError::Action { action, n_actions });
    }
    let mut seen = vec![false; n_actions];
    batch.actions.iter().for_each(|&a| seen[a] = true);
    if let Some(action) = seen.iter().position(|s| !s) {
        return Err(OpeError::UnseenAction { action });
    }
    Ok(())
}

/// Fitted-Q evaluation of one candidate on one batch.
struct Fqe<'a> {
    policy: &'a BudgetedPolicy,
    batch: &'a Batch,
    params: ValidTrainParams,
    grid: Vec<f64>,
    budgets: Vec<f64>,
    mode: Mode,
    gamma: f64,
    gamma_c: f64,
    /// `None` for a model without floors; else one per variant.
    variants: Vec<Option<VariantId>>,
}

/// The candidate's mixture at each row's next state and grid budget, as
/// weights on the cells (action x grid budget) of Q there.
struct Mixtures {
    k: usize,
    offsets: Vec<usize>,
    cells: Vec<(usize, f64)>,
}

impl Mixtures {
    fn at(&self, row: usize, g: usize) -> &[(usize, f64)] {
        let i = row * self.k + g;
        &self.cells[self.offsets[i]..self.offsets[i + 1]]
    }
}

/// Pushes the cells of Q(·, action, budget) with `weight`: the two grid
/// budgets around `budget` (clamped to the grid), linearly.
fn push_cells(action: usize, budget: f64, weight: f64, grid: &[f64], out: &mut Vec<(usize, f64)>) {
    let k = grid.len();
    let at = grid.partition_point(|g| *g < budget);
    if at == 0 || k == 1 {
        out.push((action * k, weight));
    } else if at >= k {
        out.push((action * k + k - 1, weight));
    } else if grid[at] == budget {
        out.push((action * k + at, weight));
    } else {
        let (lo, hi) = (grid[at - 1], grid[at]);
        let t = (budget - lo) / (hi - lo);
        out.push((action * k + at - 1, weight * (1.0 - t)));
        out.push((action * k + at, weight * t));
    }
}

impl<'a> Fqe<'a> {
    fn new(
        policy: &'a BudgetedPolicy,
        params: &TrainParams,
        batch: &'a Batch,
        config: &OpeConfig,
        iterations: usize,
    ) -> Result<Self, OpeError> {
        let params = TrainParams {
            iterations,
            cross_fit: false,
            cost_kappa: 0.0,
            floors: Vec::new(),
            ..params.clone()
        }
        .check()?;
        let variants = if policy.has_floors() {
            (0..policy.variants().len()).map(|v| Some(VariantId::new(v))).collect()
        } else {
            vec![None]
        };
        Ok(Fqe {
            policy,
            batch,
            params,
            grid: policy.grid().to_vec(),
            budgets: config.budgets.clone(),
            mode: config.mode,
            gamma: config.gamma,
            gamma_c: config.gamma_c,
            variants,
        })
    }

    /// The candidate's decisions at every row's next state and grid
    /// budget, one set per variant.
    fn mixtures(&self) -> Result<Vec<Mixtures>, OpeError> {
        let (grid, k) = (&self.grid, self.grid.len());
        self.variants
            .iter()
            .map(|&variant| {
                let per_row = (0..self.batch.len())
                    .into_par_iter()
                    .map(|i| {
                        let mut cells = Vec::new();
                        let mut ends = Vec::with_capacity(k + 1);
                        ends.push(0);
                        for &beta in grid {
                            if !self.batch.dones[i] {
                                let d = Stepper::new(beta, 0).following(variant).decide(
                                    self.policy,
                                    self.batch.next_state(i),
                                    self.mode,
                                )?;
                                for (a, &p) in d.probabilities.iter().enumerate() {
                                    if p > 0.0 {
                                        push_cells(a, d.next_budgets[a], p, grid, &mut cells);
                                    }
                                }
                            }
                            ends.push(cells.len());
                        }
                        Ok((cells, ends))
                    })
                    .collect::<Result<Vec<_>, PolicyError>>()?;
                let mut m = Mixtures {
                    k,
                    offsets: vec![0],
                    cells: Vec::new(),
                };
                for (cells, ends) in per_row {
                    let base = m.cells.len();
                    m.offsets.extend(ends[1..].iter().map(|e| base + e));
                    m.cells.extend(cells);
                }
                Ok(m)
            })
            .collect()
    }

    /// Fits Q_r and Q_c of the candidate (one per variant) on the rows of
    /// the episodes `draw` (indices into `logged.episodes`, repeats
    /// counted) and returns the mean value at their first states, per
    /// budget: (reward, cost).
    fn values(
        &self,
        mixtures: &[Mixtures],
        logged: &LoggedEpisodes,
        draw: &[usize],
    ) -> Result<Vec<(f64, f64)>, OpeError> {
        let qs = self.fit(mixtures, logged, draw);
        self.at_starts(&qs, logged, draw)
    }

    /// Q_r and Q_c of the candidate, one per variant, fitted on the rows of
    /// the episodes `draw`.
    fn fit(&self, mixtures: &[Mixtures], logged: &LoggedEpisodes, draw: &[usize]) -> Vec<QFunctions> {
        let n_actions = self.policy.n_actions();
        let orig: Vec<usize> = draw.iter().flat_map(|&e| logged.episodes[e].iter().copied()).collect();
        let mut sub = Batch::new(self.batch.state_dim, n_actions);
        for &i in &orig {
            sub.push(self.batch.get(i));
        }
        let by_action = ByAction::new(&sub, n_actions);
        let k = self.grid.len();
        let block = n_actions * k * 2;
        mixtures
            .iter()
            .map(|mix| {
                let bootstrap = |live: &[usize], _select: &[f64], value: &[f64], targets: &mut [f64]| {
                    for (j, &i) in live.iter().enumerate() {
                        let q = &value[j * block..(j + 1) * block];
                        for g in 0..k {
                            let (mut vr, mut vc) = (0.0, 0.0);
                            for &(cell, w) in mix.at(orig[i], g) {
                                vr += w * q[cell * 2];
                                vc += w * q[cell * 2 + 1];
                            }
                            targets[(i * k + g) * 2] += self.gamma * vr;
                            targets[(i * k + g) * 2 + 1] += self.gamma_c * vc;
                        }
                    }
                };
                iterate(
                    &sub,
                    n_actions,
                    &by_action,
                    &self.grid,
                    &self.params,
                    &mut (),
                    &bootstrap,
                    false,
                )
                .q
            })
            .collect()
    }

    /// The mean value of `qs` at the first states of the episodes `draw`,
    /// per budget: (reward, cost).
    fn at_starts(
        &self,
        qs: &[QFunctions],
        logged: &LoggedEpisodes,
        draw: &[usize],
    ) -> Result<Vec<(f64, f64)>, OpeError> {
        let starts: Vec<&[f64]> = draw.iter().map(|&e| self.batch.state(logged.episodes[e][0])).collect();
        self.budgets
            .iter()
            .map(|&beta| {
                let (mut r, mut c) = (0.0, 0.0);
                let (mut out, mut scratch, mut cells) = (Vec::new(), QScratch::default(), Vec::new());
                for s0 in &starts {
                    let d = Stepper::new(beta, 0).decide(self.policy, s0, self.mode)?;
                    let v = d.floor.map_or(0, |f| f.variant.index());
                    qs[v].predict(s0, self.batch.state_dim, &self.grid, &mut out, &mut scratch);
                    let (vr, vc) = mixture_value(&out, &d.probabilities, &d.next_budgets, &self.grid, &mut cells);
                    r += vr;
                    c += vc;
                }
                let n = starts.len() as f64;
                Ok((r / n, c / n))
            })
            .collect()
    }
}

/// The value of a mixture (probabilities, next budgets) of the actions in
/// `q` (one state's `A x k x [r, c]` block): Σ_a p_a Q(a, β_a).
fn mixture_value(
    q: &[f64],
    probabilities: &[f64],
    next_budgets: &[f64],
    grid: &[f64],
    cells: &mut Vec<(usize, f64)>,
) -> (f64, f64) {
    cells.clear();
    for (a, &p) in probabilities.iter().enumerate() {
        if p > 0.0 {
            push_cells(a, next_budgets[a], p, grid, cells);
        }
    }
    cells.iter().fold((0.0, 0.0), |(r, c), &(cell, w)| {
        (r + w * q[cell * 2], c + w * q[cell * 2 + 1])
    })
}

/// One logged step as the candidate sees it.
#[derive(Debug, Clone, Copy)]
struct Weighed {
    /// The cumulative importance weight, this step's action included.
    w: f64,
    /// The fitted (Q_r, Q_c) of the action played.
    q: (f64, f64),
    /// The fitted (V_r, V_c) of the candidate's mixture.
    v: (f64, f64),
}

/// The candidate replayed along the logged episodes at one budget: its
/// cumulative importance weight at each step.
struct Replayed<'a> {
    batch: &'a Batch,
    logged: &'a LoggedEpisodes,
    /// Per episode, per step.
    weights: Vec<Vec<Weighed>>,
    uncovered: Option<f64>,
}

fn replay<'a>(
    fqe: &Fqe<'a>,
    qs: &[QFunctions],
    logged: &'a LoggedEpisodes,
    props: &[f64],
    beta: f64,
) -> Result<Replayed<'a>, OpeError> {
    let (policy, batch, mode, grid) = (fqe.policy, fqe.batch, fqe.mode, &fqe.grid);
    let n_actions = policy.n_actions();
    let per_episode = logged
        .episodes
        .par_iter()
        .map(|rows| {
            let mut stepper = Stepper::new(beta, 0);
            let (mut rho, mut weights, mut uncovered) = (1.0, Vec::with_capacity(rows.len()), 0.0);
            let (mut out, mut scratch, mut cells) = (Vec::new(), QScratch::default(), Vec::new());
            for &i in rows {
                let mut d = stepper.decide(policy, batch.state(i), mode)?;
                let a = batch.actions[i];
                rho *= d.probabilities[a] / props[i];
                // The fitted Q of the candidate there: of the action played
                // (with the budget the candidate passes on with it), and of
                // the candidate's own mixture.
                let v = d.floor.map_or(0, |f| f.variant.index());
                qs[v].predict(batch.state(i), batch.state_dim, grid, &mut out, &mut scratch);
                let value = mixture_value(&out, &d.probabilities, &d.next_budgets, grid, &mut cells);
                let mut played = vec![0.0; n_actions];
                played[a] = 1.0;
                let q = mixture_value(&out, &played, &d.next_budgets, grid, &mut cells);
                weights.push(Weighed { w: rho, q, v: value });
                if let Some(logged_p) = &logged.probabilities {
                    let here = &logged_p[i * n_actions..(i + 1) * n_actions];
                    uncovered += d
                        .probabilities
                        .iter()
                        .zip(here)
                        .filter(|(_, mu)| **mu <= 0.0)
                        .map(|(p, _)| p)
                        .sum::<f64>();
                }
                // The candidate's chain follows the action that was played.
                d.action = a;
                d.next_budget = d.next_budgets[a];
                stepper.advance(&d);
            }
            Ok((weights, uncovered))
        })
        .collect::<Result<Vec<_>, PolicyError>>()?;
    let steps: usize = logged.episodes.iter().map(Vec::len).sum();
    let uncovered_total: f64 = per_episode.iter().map(|(_, u)| u).sum();
    Ok(Replayed {
        batch,
        logged,
        weights: per_episode.into_iter().map(|(w, _)| w).collect(),
        uncovered: logged
            .probabilities
            .as_ref()
            .map(|_| uncovered_total / steps.max(1) as f64),
    })
}

impl Replayed<'_> {
    /// The per-decision weighted estimate over the episodes `draw`: at each
    /// step t, Σ w_t r_t / Σ w_t over every episode (one that ended keeps
    /// its last weight and adds nothing).
    fn estimate(&self, draw: &[usize], gamma: f64, gamma_c: f64) -> (f64, f64) {
        let longest = draw.iter().map(|&e| self.weights[e].len()).max().unwrap_or(0);
        let (mut r, mut c) = (0.0, 0.0);
        let (mut dr, mut dc) = (1.0, 1.0);
        for t in 0..longest {
            let (mut num_r, mut num_c, mut den) = (0.0, 0.0, 0.0);
            for &e in draw {
                let w = &self.weights[e];
                let Some(last) = w.last() else { continue };
                match w.get(t) {
                    Some(step) => {
                        let i = self.logged.episodes[e][t];
                        num_r += step.w * self.batch.rewards[i];
                        num_c += step.w * self.batch.costs[i];
                        den += step.w;
                    }
                    None => den += last.w,
                }
            }
            if den > 0.0 {
                r += dr * num_r / den;
                c += dc * num_c / den;
            }
            dr *= gamma;
            dc *= gamma_c;
        }
        (r, c)
    }

    /// The weighted doubly robust estimate (Thomas and Brunskill, 2016) over
    /// the episodes `draw`: the fitted value at the first states, corrected
    /// at each step t by Σ ŵ_t (r_t − Q(s_t, a_t)) + Σ ŵ_{t−1} V(s_t), ŵ the
    /// weights normalised over the episodes (an episode that ended adds
    /// nothing and keeps its last weight). Where the logs cover the
    /// candidate, the correction removes what the regression got wrong.
    fn doubly_robust(&self, draw: &[usize], gamma: f64, gamma_c: f64) -> (f64, f64) {
        let longest = draw.iter().map(|&e| self.weights[e].len()).max().unwrap_or(0);
        let (mut r, mut c) = (0.0, 0.0);
        let (mut dr, mut dc) = (1.0, 1.0);
        for t in 0..longest {
            let (mut num_r, mut num_c, mut den) = (0.0, 0.0, 0.0);
            let (mut v_r, mut v_c, mut den_before) = (0.0, 0.0, 0.0);
            for &e in draw {
                let w = &self.weights[e];
                let Some(last) = w.last() else { continue };
                let before = match t {
                    0 => 1.0,
                    _ => w.get(t - 1).map_or(last.w, |s| s.w),
                };
                den_before += before;
                match w.get(t) {
                    Some(step) => {
                        let i = self.logged.episodes[e][t];
                        num_r += step.w * (self.batch.rewards[i] - step.q.0);
                        num_c += step.w * (self.batch.costs[i] - step.q.1);
                        den += step.w;
                        v_r += before * step.v.0;
                        v_c += before * step.v.1;
                    }
                    None => den += last.w,
                }
            }
            let ratio = |num: f64, den: f64| if den > 0.0 { num / den } else { 0.0 };
            r += dr * (ratio(num_r, den) + ratio(v_r, den_before));
            c += dc * (ratio(num_c, den) + ratio(v_c, den_before));
            dr *= gamma;
            dc *= gamma_c;
        }
        (r, c)
    }

    /// (Σw)² / Σw² of the episodes' final weights.
    fn ess(&self) -> f64 {
        let last: Vec<f64> = self.weights.iter().filter_map(|w| w.last().map(|s| s.w)).collect();
        let (s, s2) = last.iter().fold((0.0, 0.0), |(s, s2), w| (s + w, s2 + w * w));
        if s2 > 0.0 { s * s / s2 } else { 0.0 }
    }
}

fn std_dev(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// The `q` quantile of `v` (sorted in place; linear between order statistics).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let at = q * (v.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (at - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_interpolate_between_grid_budgets_and_clamp_outside() {
        let grid = [0.0, 0.5, 1.0];
        let mut out = Vec::new();
        push_cells(1, 0.25, 0.8, &grid, &mut out);
        assert_eq!(out, vec![(3, 0.4), (4, 0.4)]);
        out.clear();
        push_cells(0, 0.5, 1.0, &grid, &mut out);
        assert_eq!(out, vec![(1, 1.0)]);
        out.clear();
        push_cells(2, 7.0, 0.5, &grid, &mut out);
        assert_eq!(out, vec![(8, 0.5)]);
        out.clear();
        push_cells(2, -1.0, 0.5, &grid, &mut out);
        assert_eq!(out, vec![(6, 0.5)]);
    }

    use crate::fitted_q::tests::{exact_params, one_hot, policy_of};
    use crate::params::BudgetMode;

    /// The gamble (`gamble_batch`): from s0, `go` (1) reaches s1 or s2 with
    /// probability 1/2; there `go` earns 1 (s1) or 0.1 (s2) for cost 0.1
    /// and ends; `stop` (0) ends for nothing. Episodes logged by the
    /// uniform policy (propensity 1/2 at every step): s0 go s1 go, s0 go
    /// s2 go, s0 stop, s0 go s1 stop, s0 go s2 stop.
    fn uniform_logs() -> (Batch, LoggedEpisodes) {
        let s = |i| one_hot(i, 3);
        let mut b = Batch::new(3, 2);
        let mut episodes = Vec::new();
        // (state, action, reward, cost, next state, done)
        type Step = (usize, usize, f64, f64, usize, bool);
        let steps: [&[Step]; 5] = [
            &[(0, 1, 0.0, 0.0, 1, false), (1, 1, 1.0, 0.1, 0, true)],
            &[(0, 1, 0.0, 0.0, 2, false), (2, 1, 0.1, 0.1, 0, true)],
            &[(0, 0, 0.0, 0.0, 0, true)],
            &[(0, 1, 0.0, 0.0, 1, false), (1, 0, 0.0, 0.0, 0, true)],
            &[(0, 1, 0.0, 0.0, 2, false), (2, 0, 0.0, 0.0, 0, true)],
        ];
        for episode in steps {
            let mut rows = Vec::new();
            for &(from, action, reward, cost, to, done) in episode {
                rows.push(b.len());
                b.push(crate::dataset::Transition {
                    state: &s(from),
                    action,
                    reward,
                    cost,
                    next_state: &s(to),
                    done,
                });
            }
            episodes.push(rows);
        }
        let n = b.len();
        let logged = LoggedEpisodes {
            episodes,
            propensities: Some(vec![0.5; n]),
            probabilities: Some(vec![0.5; 2 * n]),
        };
        (b, logged)
    }

    fn config(budgets: &[f64]) -> OpeConfig {
        OpeConfig {
            budgets: budgets.to_vec(),
            mode: Mode::Hull,
            gamma: 1.0,
            gamma_c: 1.0,
            iterations: None,
            fqe_resamples: 4,
            is_resamples: 50,
            seed: 1,
        }
    }

    /// By hand: with a budget of 0.2 the candidate plays go, go: reward
    /// 0.5 x 1 + 0.5 x 0.1 = 0.55 for cost 0.1; at 0.05 it mixes to half
    /// of that; at 0 it takes no risk. Exact trees on one-hot states
    /// average the logged outcomes, which are balanced, so fitted-Q
    /// evaluation finds these values exactly. Importance sampling at 0.2:
    /// the two go-go episodes weigh 2 x 2 = 4 at their last step, the
    /// others 0 once they stop: (4 x 1 + 4 x 0.1) / 8 = 0.55, cost
    /// 0.8 / 8 = 0.1, and an effective sample size of 8² / 32 = 2.
    #[test]
    fn both_estimators_find_the_gamble_values_by_hand() {
        let (batch, logged) = uniform_logs();
        let params = exact_params(0.2, BudgetMode::Feature);
        let candidate = policy_of(&crate::fitted_q::tests::gamble_batch(), params.clone());
        let report = off_policy_evaluation(
            &candidate,
            &params,
            &batch,
            &logged,
            &config(&[0.0, 0.05, 0.2]),
            &mut |_| {},
        )
        .expect("evaluates");
        let row = |beta: f64, method: &str| {
            report
                .rows
                .iter()
                .find(|r| r.budget == beta && r.method == method)
                .cloned()
                .expect("a row")
        };
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
        for (beta, reward, cost) in [(0.0, 0.0, 0.0), (0.05, 0.275, 0.05), (0.2, 0.55, 0.1)] {
            let fqe = row(beta, "fqe");
            assert!(close(fqe.reward, reward) && close(fqe.cost, cost), "{fqe:?}");
            assert!(fqe.reward_low <= fqe.reward && fqe.reward <= fqe.reward_high, "{fqe:?}");
        }
        let is = row(0.2, "pdwis");
        assert!(close(is.reward, 0.55) && close(is.cost, 0.1), "{is:?}");
        // Exact Q: the doubly robust corrections cancel (at t = 0 the go
        // episodes' ŵ Q is 0.55, at t = 1 their ŵ V is 0.55 again, and r =
        // Q at the last step).
        let dr = row(0.2, "dr");
        assert!(close(dr.reward, 0.55) && close(dr.cost, 0.1), "{dr:?}");
        assert!(close(is.ess, 2.0), "{is:?}");
        assert_eq!(is.uncovered, Some(0.0));
        let zero = row(0.0, "pdwis");
        assert!(close(zero.reward, 0.0) && close(zero.cost, 0.0), "{zero:?}");
    }

    /// A model with price floors is evaluated variant by variant (the
    /// first step picks one, later steps follow it): here no floor cuts
    /// the gamble's hull (its slope is 5.5), so the values are the plain
    /// policy's.
    #[test]
    fn a_model_with_price_floors_is_evaluated_by_its_variants() {
        let (batch, logged) = uniform_logs();
        let params = TrainParams {
            floors: vec![1.0, 2.0],
            ..exact_params(0.2, BudgetMode::Feature)
        };
        let candidate = policy_of(&crate::fitted_q::tests::gamble_batch(), params.clone());
        assert!(candidate.has_floors());
        let report = off_policy_evaluation(&candidate, &params, &batch, &logged, &config(&[0.2]), &mut |_| {})
            .expect("evaluates");
        for row in &report.rows {
            assert!(
                (row.reward - 0.55).abs() < 1e-6 && (row.cost - 0.1).abs() < 1e-6,
                "{row:?}"
            );
        }
    }

    #[test]
    fn a_logging_policy_that_never_plays_an_action_leaves_it_uncovered() {
        let (batch, mut logged) = uniform_logs();
        // Say the logging policy could only stop at s1 and s2: the
        // candidate's go there (probability 1 at 0.2) is not covered, on 4
        // of the 9 logged steps.
        let mut probabilities = vec![0.5; 2 * batch.len()];
        for i in 0..batch.len() {
            if batch.state(i)[0] == 0.0 {
                probabilities[2 * i] = 1.0;
                probabilities[2 * i + 1] = 0.0;
            }
        }
        logged.probabilities = Some(probabilities);
        let params = exact_params(0.2, BudgetMode::Feature);
        let candidate = policy_of(&crate::fitted_q::tests::gamble_batch(), params.clone());
        let report = off_policy_evaluation(&candidate, &params, &batch, &logged, &config(&[0.2]), &mut |_| {})
            .expect("evaluates");
        let u = report.rows[0].uncovered.expect("logged");
        assert!((u - 4.0 / 9.0).abs() < 1e-6, "{u}");
        assert!(
            report.warnings.iter().any(|w| w.contains("do not cover")),
            "{:?}",
            report.warnings
        );
    }

    /// By hand: a model trained where going at s2 cost nothing (a lucky
    /// batch) expects go, go from s0 to cost 0.5 x 0.1 = 0.05 at β = 0.2;
    /// on the held-out gamble (going at s2 costs 0.1) its policy costs 0.1
    /// from s0, s1 and s2 alike. Over the 9 held-out states (5 at s0, 2 at
    /// s1, 2 at s2) it predicts (5 x 0.05 + 2 x 0.1 + 0) / 9 = 0.05 and
    /// spends 0.1: an optimism of 0.05. The model of the held-out gamble
    /// itself predicts what it spends.
    #[test]
    fn calibration_finds_a_lucky_models_optimism_by_hand() {
        let (held_out, _) = uniform_logs();
        let params = exact_params(0.2, BudgetMode::Feature);
        let mut lucky = crate::fitted_q::tests::gamble_batch();
        let s2_go = (0..lucky.len())
            .find(|&i| lucky.state(i)[2] == 1.0 && lucky.actions[i] == 1)
            .expect("the gamble goes at s2");
        lucky.costs[s2_go] = 0.0;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
        let optimist = policy_of(&lucky, params.clone());
        let rows = calibrate(&optimist, &params, &held_out, &[0.2], Mode::Hull).expect("calibrates");
        let r = &rows[0];
        assert_eq!(r.states, 9);
        assert!(close(r.predicted_cost, 0.05) && close(r.evaluated_cost, 0.1), "{r:?}");
        assert!(close(r.cost_optimism, 0.05), "{r:?}");
        let honest = policy_of(&crate::fitted_q::tests::gamble_batch(), params.clone());
        let rows = calibrate(&honest, &params, &held_out, &[0.2], Mode::Hull).expect("calibrates");
        assert!(close(rows[0].cost_optimism, 0.0), "{:?}", rows[0]);
        assert!(close(rows[0].reward_optimism, 0.0), "{:?}", rows[0]);
    }

    #[test]
    fn quantiles_are_read_between_order_statistics() {
        let mut v = vec![3.0, 1.0, 2.0, 4.0, 5.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert!((quantile(&mut v, 0.125) - 1.5).abs() < 1e-12);
    }
}
