//! The answers' wire format: what each route writes, built from the
//! domain's types (a decision, an episode, the model) at the edge.

use serde::Serialize;

use super::domain::{EpisodeId, rfc3339};
use super::store::{Acted, EpisodeView};
use crate::dataset::Summary;
use crate::model::Model;
use crate::params::{Algorithm, BudgetMode};
use crate::policy::{Decision, Mode};
use crate::regressor::ForestParams;

/// A decision with the fields an act answer puts before it: `episode_id`,
/// `budget` and `step` (an episode's act), or `budget` and `seed` (a
/// stateless act). Flat and borrowed: one pass of serde over the fields,
/// which are the decision's own, in its order (a test holds them equal).
#[derive(Debug, Serialize)]
pub(crate) struct DecisionAnswer<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    episode_id: Option<EpisodeId>,
    #[serde(skip_serializing_if = "Option::is_none")]
    budget: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    step: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    action: usize,
    action_name: &'a str,
    probabilities: &'a [f64],
    next_budgets: &'a [f64],
    next_budget: f64,
    expected_reward: f64,
    expected_cost: f64,
    infeasible: bool,
    budget_clamped: bool,
    budget_used: f64,
    mode: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    floor: Option<f64>,
    /// The fingerprint of the model that decided.
    #[serde(skip_serializing_if = "Option::is_none")]
    model_version: Option<&'a str>,
}

impl<'a> DecisionAnswer<'a> {
    /// The decision alone.
    pub(crate) fn new(d: &'a Decision) -> Self {
        DecisionAnswer {
            episode_id: None,
            budget: None,
            step: None,
            seed: None,
            action: d.action,
            action_name: &d.action_name,
            probabilities: &d.probabilities,
            next_budgets: &d.next_budgets,
            next_budget: d.next_budget,
            expected_reward: d.expected_reward,
            expected_cost: d.expected_cost,
            infeasible: d.infeasible,
            budget_clamped: d.budget_clamped,
            budget_used: d.budget_used,
            mode: d.mode,
            floor: d.floor.map(|f| f.price),
            model_version: None,
        }
    }

    /// `POST /v1/episodes/{id}/act`.
    pub(crate) fn episode(id: EpisodeId, acted: &'a Acted) -> Self {
        DecisionAnswer {
            episode_id: Some(id),
            budget: Some(acted.budget),
            step: Some(acted.step),
            model_version: Some(&acted.model_version),
            ..Self::new(&acted.decision)
        }
    }

    /// `POST /v1/act`: the decision with the budget and seed it was made
    /// with, so that it can be replayed.
    pub(crate) fn stateless(budget: f64, seed: u64, d: &'a Decision, model_version: &'a str) -> Self {
        DecisionAnswer {
            budget: Some(budget),
            seed: Some(seed),
            model_version: Some(model_version),
            ..Self::new(d)
        }
    }
}

/// An episode as `GET /v1/episodes/{id}` (and its creation) shows it: times
/// in RFC 3339, UTC.
#[derive(Debug, Serialize)]
pub(crate) struct EpisodeAnswer<'a> {
    episode_id: EpisodeId,
    budget: f64,
    step: u64,
    ended: bool,
    seed: u64,
    model_version: &'a str,
    created_at: String,
    last_used_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    floor: Option<f64>,
}

impl<'a> EpisodeAnswer<'a> {
    pub(crate) fn new(v: &'a EpisodeView) -> Self {
        EpisodeAnswer {
            episode_id: v.episode_id,
            budget: v.budget,
            step: v.step,
            ended: v.ended,
            seed: v.seed,
            model_version: &v.model_version,
            created_at: rfc3339(v.created_at),
            last_used_at: rfc3339(v.last_used_at),
            floor: v.floor,
        }
    }
}

/// `GET /v1/model`.
#[derive(Debug, Serialize)]
pub(crate) struct ModelView<'a> {
    model_version: &'a str,
    fingerprint: &'a str,
    state_dim: usize,
    actions: &'a [String],
    budget_grid: &'a [f64],
    budget_max: f64,
    /// Models with price floors only: the floors a decision can follow.
    #[serde(skip_serializing_if = "Option::is_none")]
    price_floors: Option<Vec<f64>>,
    /// Lagrangian models only: the prices λ a decision can follow.
    #[serde(skip_serializing_if = "Option::is_none")]
    lambdas: Option<Vec<f64>>,
    algorithm: Algorithm,
    gamma: f64,
    gamma_c: f64,
    lambda: f64,
    /// The execution mode of every decision of this server.
    mode: Mode,
    training: TrainingView<'a>,
}

#[derive(Debug, Serialize)]
struct TrainingView<'a> {
    bftq_version: &'a str,
    iterations: usize,
    converged: bool,
    total_seconds: f64,
    /// Bellman residuals of Q_r and Q_c at the last iteration.
    final_residual_r: Option<f64>,
    final_residual_c: Option<f64>,
    data_fingerprint: &'a str,
    data_summary: &'a Summary,
    budget_mode: BudgetMode,
    regressor: &'a ForestParams,
    seed: u64,
}

impl<'a> ModelView<'a> {
    pub(crate) fn new(model: &'a Model, fingerprint: &'a str, mode: Mode) -> Self {
        let (info, policy) = (&model.info, &model.policy);
        let last = info.report.iterations.last();
        ModelView {
            model_version: fingerprint,
            fingerprint,
            state_dim: policy.state_dim(),
            actions: policy.action_names(),
            budget_grid: policy.grid(),
            budget_max: policy.budget_max(),
            price_floors: policy.has_floors().then(|| policy.floors()),
            lambdas: (!policy.prices().is_empty()).then(|| policy.floors()),
            algorithm: policy.algorithm(),
            gamma: info.params.gamma,
            gamma_c: info.params.gamma_c,
            lambda: info.params.lambda,
            mode,
            training: TrainingView {
                bftq_version: &info.bftq_version,
                iterations: info.report.iterations.len(),
                converged: info.report.converged,
                total_seconds: info.report.total_s,
                final_residual_r: last.map(|r| r.residual_r),
                final_residual_c: last.map(|r| r.residual_c),
                data_fingerprint: &info.data_fingerprint,
                data_summary: &info.data_summary,
                budget_mode: info.params.budget_mode,
                regressor: &info.params.regressor,
                seed: info.params.seed,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Stepper;

    /// The answer's decision fields are the decision's own, in its order:
    /// `bftq act` (the decision's `Serialize`) and the act answers agree.
    #[test]
    fn a_bare_answer_is_the_decision() {
        let model = crate::server::embedded_model().expect("the default model");
        for (state, budget, mode) in [
            ([0.0, 0.0], 0.2, Mode::Fitted),
            ([3.5, 1.25], 0.0, Mode::Hull),
            ([4.0, 4.0], 5.0, Mode::Hull),
        ] {
            let d = Stepper::new(budget, 3)
                .decide(&model.policy, &state, mode)
                .expect("acts");
            let answer = serde_json::to_string(&DecisionAnswer::new(&d)).expect("writes");
            assert_eq!(answer, serde_json::to_string(&d).expect("writes"));
        }
    }
}
