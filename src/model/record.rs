//! The policy as the model file encodes it (postcard, positional): the
//! layout of format 1, kept byte for byte, so that a model keeps its bytes
//! and its fingerprint.
//!
//! | field | FTQ | BFTQ |
//! |---|---|---|
//! | algorithm | `ftq` | `bftq` |
//! | state_dim, action_names, grid | | |
//! | lambda | λ | the training settings' λ (written, not read: BFTQ has no λ) |
//! | q | the Q-functions | the plain policy's |
//! | pi_b | none | the plain policy's π and b |
//!
//! Format 2 appends the price-floor variants (`Vec<Variant>`), which a
//! build that does not know floors refuses.

use serde::{Deserialize, Serialize};

use crate::params::Algorithm;
use crate::policy::{BudgetModel, BudgetedPolicy, FTQ_GRID, Kind, QFunctions, Variant};

/// The record being written, borrowed from a policy.
#[derive(Debug, Serialize)]
pub(super) struct RecordRef<'a> {
    algorithm: Algorithm,
    state_dim: usize,
    action_names: &'a [String],
    grid: &'a [f64],
    lambda: f64,
    q: &'a QFunctions,
    pi_b: Option<&'a BudgetModel>,
}

/// The record as read.
#[derive(Debug, Deserialize)]
pub(super) struct Record {
    algorithm: Algorithm,
    state_dim: usize,
    action_names: Vec<String>,
    grid: Vec<f64>,
    lambda: f64,
    q: QFunctions,
    pi_b: Option<BudgetModel>,
}

impl<'a> RecordRef<'a> {
    /// The record of `policy`; `lambda` is the training settings' λ (a BFTQ
    /// policy has none of its own, but its record keeps the field).
    pub(super) fn of(policy: &'a BudgetedPolicy, lambda: f64) -> (Self, &'a [Variant]) {
        let (lambda, q, pi_b, floored) = match policy.kind() {
            Kind::Ftq { lambda, q } => (*lambda, q, None, &[][..]),
            Kind::Bftq { variants } => (lambda, &variants[0].q, Some(&variants[0].pi_b), &variants[1..]),
        };
        let record = RecordRef {
            algorithm: policy.algorithm(),
            state_dim: policy.state_dim(),
            action_names: policy.action_names(),
            grid: policy.grid(),
            lambda,
            q,
            pi_b,
        };
        (record, floored)
    }
}

impl Record {
    /// The policy of a record and the variants read after it.
    pub(super) fn into_policy(self, floored: Vec<Variant>) -> Result<BudgetedPolicy, String> {
        match (self.algorithm, self.pi_b) {
            (Algorithm::Ftq, _) if self.grid != FTQ_GRID => Err("an FTQ model with a budget grid".into()),
            (Algorithm::Ftq, None) if floored.is_empty() => {
                BudgetedPolicy::ftq(self.state_dim, self.action_names, self.lambda, self.q)
            }
            (Algorithm::Ftq, None) => Err("an FTQ model with price floors".into()),
            (Algorithm::Ftq, Some(_)) => Err("an FTQ model with a π and b".into()),
            (Algorithm::Bftq, None) => Err("a BFTQ model without its π and b".into()),
            (Algorithm::Bftq, Some(_)) if !self.lambda.is_finite() => Err("λ is not finite".into()),
            (Algorithm::Bftq, Some(pi_b)) => {
                let plain = Variant {
                    floor: 0.0,
                    q: self.q,
                    pi_b,
                };
                let variants = std::iter::once(plain).chain(floored).collect();
                BudgetedPolicy::bftq(self.state_dim, self.action_names, self.grid, variants)
            }
        }
    }
}
