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
//! build that does not know floors refuses. Format 4 is a Lagrangian
//! model: algorithm `lagrange`, `lambda` and `q` its first price's, no
//! π and b, then [`LagrangeTail`] (its other prices and the free actions).
//! Format 5 is format 4 whose Q-functions' leaves hold linear trends
//! (`leaf_trends`): format 4's bytes, then [`Trends`], every tree's trend
//! values (price, action, tree), which a build that does not read them
//! refuses instead of serving the means alone.

use serde::{Deserialize, Serialize};

use crate::params::Algorithm;
use crate::policy::{BudgetModel, BudgetedPolicy, FTQ_GRID, Kind, Price, QFunctions, Variant};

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

/// What follows the record: nothing (formats 1 and 3 without floors), the
/// price-floor variants (formats 2 and 3), or a Lagrangian model's tail
/// (format 4).
#[derive(Debug)]
pub(super) enum TailRef<'a> {
    Variants(&'a [Variant]),
    Lagrange(LagrangeTailRef<'a>),
}

/// A Lagrangian model's prices after the first, and the actions a zero
/// budget may play.
#[derive(Debug, Serialize)]
pub(super) struct LagrangeTailRef<'a> {
    prices: &'a [Price],
    free: &'a [bool],
}

/// [`LagrangeTailRef`] as read.
#[derive(Debug, Deserialize)]
pub(super) struct LagrangeTail {
    prices: Vec<Price>,
    free: Vec<bool>,
}

/// Every tree's leaf trends of a Lagrangian model: per price, per action,
/// per tree, its trend values ([`crate::regressor::Tree`]).
pub(super) type Trends = Vec<Vec<Vec<Vec<f32>>>>;

/// The trends of a Lagrangian policy's Q-functions as written (borrowed),
/// or `None` when no leaf has one.
pub(super) fn trends_of(policy: &BudgetedPolicy) -> Option<Vec<Vec<Vec<&[f32]>>>> {
    let Kind::Lagrange { prices } = policy.kind() else {
        return None;
    };
    prices.iter().any(|p| p.q.has_trends()).then(|| {
        prices
            .iter()
            .map(|p| p.q.models().iter().map(|m| m.forest().trends()).collect())
            .collect()
    })
}

impl TailRef<'_> {
    /// True when nothing follows the record.
    pub(super) fn is_empty(&self) -> bool {
        matches!(self, TailRef::Variants(v) if v.is_empty())
    }
}

/// The tail's bytes are its content's, with no tag: the format version
/// says which it is.
impl Serialize for TailRef<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            TailRef::Variants(v) => v.serialize(s),
            TailRef::Lagrange(l) => l.serialize(s),
        }
    }
}

impl<'a> RecordRef<'a> {
    /// The record of `policy`; `lambda` is the training settings' λ (a BFTQ
    /// policy has none of its own, but its record keeps the field).
    pub(super) fn of(policy: &'a BudgetedPolicy, lambda: f64) -> (Self, TailRef<'a>) {
        let (lambda, q, pi_b, tail) = match policy.kind() {
            Kind::Ftq { lambda, q } => (*lambda, q, None, TailRef::Variants(&[])),
            Kind::Bftq { variants } => (
                lambda,
                &variants[0].q,
                Some(&variants[0].pi_b),
                TailRef::Variants(&variants[1..]),
            ),
            Kind::Lagrange { prices } => (
                prices[0].lambda,
                &prices[0].q,
                None,
                TailRef::Lagrange(LagrangeTailRef {
                    prices: &prices[1..],
                    free: policy.free_actions(),
                }),
            ),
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
        (record, tail)
    }
}

impl Record {
    /// Gives a Lagrangian record and its tail the trends read after them
    /// (format 5), price by price; checked with the trees when the policy
    /// is assembled.
    pub(super) fn attach_trends(&mut self, tail: Option<&mut LagrangeTail>, trends: Trends) -> Result<(), String> {
        let Some(tail) = tail else {
            return Err("leaf trends without Lagrangian prices".into());
        };
        let n = 1 + tail.prices.len();
        if trends.len() != n {
            return Err(format!("leaf trends for {} prices of {n}", trends.len()));
        }
        let qs = std::iter::once(&mut self.q).chain(tail.prices.iter_mut().map(|p| &mut p.q));
        qs.zip(trends).try_for_each(|(q, t)| q.set_trends(t))
    }

    /// The policy of a record and the variants read after it.
    pub(super) fn into_policy(
        self,
        floored: Vec<Variant>,
        lagrange: Option<LagrangeTail>,
    ) -> Result<BudgetedPolicy, String> {
        match (self.algorithm, lagrange) {
            (Algorithm::Lagrange, None) => return Err("a Lagrangian model without its prices".into()),
            (Algorithm::Lagrange, Some(_)) if self.pi_b.is_some() || !floored.is_empty() => {
                return Err("a Lagrangian model with a π and b or price floors".into());
            }
            (Algorithm::Lagrange, Some(_)) if self.grid != FTQ_GRID => {
                return Err("a Lagrangian model with a budget grid".into());
            }
            (Algorithm::Lagrange, Some(tail)) => {
                let first = Price {
                    lambda: self.lambda,
                    q: self.q,
                };
                let prices = std::iter::once(first).chain(tail.prices).collect();
                return BudgetedPolicy::lagrange(self.state_dim, self.action_names, prices, tail.free);
            }
            (_, Some(_)) => return Err(format!("a {} model with Lagrangian prices", self.algorithm)),
            (_, None) => {}
        }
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
            (Algorithm::Lagrange, _) => Err("a Lagrangian model without its prices".into()),
        }
    }
}
