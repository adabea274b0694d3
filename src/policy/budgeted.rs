//! The policy type: FTQ's greedy policy or BFTQ's budgeted one with its
//! price-floor variants, checked whole when it is assembled.

use super::{PolicyError, PolicyTargets, Price, QFunctions, StartTable, Variant, VariantId};
use crate::params::Algorithm;

/// What decides.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    /// FTQ(λ): greedy on `q_r - λ q_c` over a one-point grid; the budget is
    /// passed on unchanged.
    Ftq { lambda: f64, q: QFunctions },
    /// BFTQ: the plain policy (floor 0) first, then one variant per price
    /// floor, in increasing floor.
    Bftq { variants: Vec<Variant> },
    /// A Lagrangian mixture ([`super::lagrange`]): one FTQ(λ) policy per
    /// price, in increasing λ, mixed at an episode's first step.
    Lagrange { prices: Vec<Price> },
}

/// A trained policy: `decide(state, budget) -> Decision`.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetedPolicy {
    pub(super) state_dim: usize,
    pub(super) action_names: Vec<String>,
    /// The Q-functions' budget grid ([`super::FTQ_GRID`] for FTQ).
    pub(super) grid: Vec<f64>,
    pub(super) kind: Kind,
    /// BFTQ: each variant's free actions ([`super::zero_budget`]), read
    /// off its Q_c once when the policy is assembled; Lagrange: one set,
    /// from the batch (recorded in the model).
    pub(super) free: Vec<Vec<bool>>,
    /// Lagrange with `start_neighbours`: the rows its first step reads
    /// ([`super::start`]).
    pub(super) start: Option<StartTable>,
}

impl BudgetedPolicy {
    /// An FTQ(λ) policy; refused when a part does not fit the others.
    pub fn ftq(state_dim: usize, action_names: Vec<String>, lambda: f64, q: QFunctions) -> Result<Self, String> {
        if !lambda.is_finite() {
            return Err("λ is not finite".into());
        }
        let p = BudgetedPolicy {
            state_dim,
            action_names,
            grid: super::FTQ_GRID.to_vec(),
            kind: Kind::Ftq { lambda, q },
            free: Vec::new(),
            start: None,
        };
        p.check_parts()?;
        Ok(p)
    }

    /// A BFTQ policy over `grid` (from 0, increasing): `variants[0]` is the
    /// plain policy (floor 0), the others its price floors in increasing
    /// order; refused when a part does not fit the others.
    pub fn bftq(
        state_dim: usize,
        action_names: Vec<String>,
        grid: Vec<f64>,
        variants: Vec<Variant>,
    ) -> Result<Self, String> {
        let grid_ok = grid.len() >= 2
            && grid[0] == 0.0
            && grid.iter().all(|g| g.is_finite())
            && grid.windows(2).all(|w| w[0] < w[1]);
        if !grid_ok {
            return Err("the budget grid is not increasing from 0".into());
        }
        match variants.first() {
            None => return Err("a BFTQ policy without its π and b".into()),
            Some(v) if v.floor != 0.0 => return Err(format!("the plain policy has floor {}", v.floor)),
            Some(_) => {}
        }
        let floors_ok =
            variants[1..].iter().all(|v| v.floor.is_finite()) && variants.windows(2).all(|w| w[0].floor < w[1].floor);
        if !floors_ok {
            return Err("the price floors are not finite and increasing".into());
        }
        let mut p = BudgetedPolicy {
            state_dim,
            action_names,
            grid,
            kind: Kind::Bftq { variants },
            free: Vec::new(),
            start: None,
        };
        p.check_parts()?;
        // After the shapes are checked: a loaded model's may be wrong.
        p.free = p.variants().iter().map(|v| v.q.free_actions()).collect();
        Ok(p)
    }

    /// A Lagrangian mixture of `prices` (increasing λ, each an FTQ(λ)
    /// policy's Q-functions) whose zero budget may play the `free` actions;
    /// refused when a part does not fit the others.
    pub fn lagrange(
        state_dim: usize,
        action_names: Vec<String>,
        prices: Vec<Price>,
        free: Vec<bool>,
    ) -> Result<Self, String> {
        if prices.is_empty() {
            return Err("a Lagrangian model without prices".into());
        }
        let ok = prices.iter().all(|p| p.lambda.is_finite() && p.lambda >= 0.0)
            && prices.windows(2).all(|w| w[0].lambda < w[1].lambda);
        if !ok {
            return Err("the prices are not finite, >= 0 and increasing".into());
        }
        if free.len() != action_names.len() {
            return Err(format!(
                "{} free-action flags for {} actions",
                free.len(),
                action_names.len()
            ));
        }
        let p = BudgetedPolicy {
            state_dim,
            action_names,
            grid: super::FTQ_GRID.to_vec(),
            kind: Kind::Lagrange { prices },
            free: vec![free],
            start: None,
        };
        p.check_parts()?;
        Ok(p)
    }

    /// Shapes: every model has the state dimension, the actions and the grid.
    fn check_parts(&self) -> Result<(), String> {
        if self.state_dim == 0 {
            return Err("state dimension 0".into());
        }
        let n = self.action_names.len();
        if n == 0 {
            return Err("no action".into());
        }
        let (d, k) = (self.state_dim, self.grid.len());
        match &self.kind {
            Kind::Ftq { q, .. } => q.validate(d, n, k),
            Kind::Lagrange { prices } => prices.iter().try_for_each(|p| p.q.validate(d, n, k)),
            Kind::Bftq { variants } => variants.iter().try_for_each(|v| {
                v.q.validate(d, n, k)?;
                v.pi_b.validate(d, k, PolicyTargets::width(n))
            }),
        }
    }

    /// The same Lagrangian policy whose first step reads its estimates off
    /// `table` ([`super::start`]); refused for another model, or when the
    /// table does not fit the states, actions and prices.
    pub fn with_start(mut self, table: StartTable) -> Result<Self, String> {
        let Kind::Lagrange { prices } = &self.kind else {
            return Err(format!("first-step neighbours for a {} model", self.algorithm()));
        };
        table.validate(self.state_dim, self.n_actions(), prices.len())?;
        self.start = Some(table);
        Ok(self)
    }

    /// The rows a Lagrangian model's first step reads, if it has them.
    pub fn start_table(&self) -> Option<&StartTable> {
        self.start.as_ref()
    }

    /// FTQ, BFTQ or Lagrange, and their parts.
    pub fn kind(&self) -> &Kind {
        &self.kind
    }

    /// The algorithm that trained it.
    pub fn algorithm(&self) -> Algorithm {
        match self.kind {
            Kind::Ftq { .. } => Algorithm::Ftq,
            Kind::Bftq { .. } => Algorithm::Bftq,
            Kind::Lagrange { .. } => Algorithm::Lagrange,
        }
    }

    /// BFTQ's variants (the plain policy first); none for FTQ.
    pub fn variants(&self) -> &[Variant] {
        match &self.kind {
            Kind::Ftq { .. } | Kind::Lagrange { .. } => &[],
            Kind::Bftq { variants } => variants,
        }
    }

    /// True for a BFTQ model trained with price floors: an episode's first
    /// step picks the variant every later step follows.
    pub fn has_floors(&self) -> bool {
        self.variants().len() > 1
    }

    /// The prices a decision can follow (its `floor`), by variant index.
    /// BFTQ: the price floors, 0 (the plain policy) first, then each
    /// variant's; a model trained without floors has the single `[0]`.
    /// Lagrange: its prices λ, each the greedy policy an episode follows.
    pub fn floors(&self) -> Vec<f64> {
        match &self.kind {
            Kind::Ftq { .. } => vec![0.0],
            Kind::Bftq { variants } => variants.iter().map(|v| v.floor).collect(),
            Kind::Lagrange { prices } => prices.iter().map(|p| p.lambda).collect(),
        }
    }

    /// The variant of the price floor `floor` (exact), or
    /// [`PolicyError::NotAFloor`] when the model has no such floor.
    pub fn floor_index(&self, floor: f64) -> Result<VariantId, PolicyError> {
        let floors = self.floors();
        floors
            .iter()
            .position(|&f| f == floor)
            .map(VariantId::new)
            .ok_or(PolicyError::NotAFloor { floor, floors })
    }

    /// State dimension.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// Action names, by index.
    pub fn action_names(&self) -> &[String] {
        &self.action_names
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.action_names.len()
    }

    /// The Q-functions of the plain policy (FTQ's, BFTQ's without floor,
    /// or a Lagrangian model's cheapest price λ).
    pub fn q(&self) -> &QFunctions {
        match &self.kind {
            Kind::Ftq { q, .. } => q,
            Kind::Lagrange { prices } => &prices[0].q,
            Kind::Bftq { variants } => &variants[0].q,
        }
    }

    /// The same policy with every variant's Q_c read as an upper bound
    /// ([`QFunctions::with_cost_kappa`]); FTQ is left as it is.
    pub fn with_cost_kappa(mut self, kappa: f64) -> Self {
        if let Kind::Bftq { variants } = &mut self.kind {
            for v in variants.iter_mut() {
                v.q = std::mem::replace(&mut v.q, QFunctions::new(Vec::new())).with_cost_kappa(kappa);
            }
        }
        self
    }

    /// The κ its Q_c are read with ([`QFunctions::with_cost_kappa`]).
    pub fn cost_kappa(&self) -> f64 {
        self.q().cost_kappa()
    }

    /// Per action, whether a zero budget may play it whatever the state:
    /// its cost with a zero budget is 0 in every leaf of the plain policy's
    /// Q_c ([`super::zero_budget`]); Lagrange: it cost nothing in every row
    /// of the batch. FTQ: none.
    pub fn free_actions(&self) -> &[bool] {
        self.free.first().map_or(&[][..], |f| &f[..])
    }

    /// The budget grid.
    pub fn grid(&self) -> &[f64] {
        &self.grid
    }

    /// The largest budget the policy distinguishes (larger ones are clamped).
    pub fn budget_max(&self) -> f64 {
        self.grid.last().copied().unwrap_or(0.0)
    }

    /// Checks a request's state and budget.
    pub fn check(&self, state: &[f64], budget: f64) -> Result<(), PolicyError> {
        if state.len() != self.state_dim {
            return Err(PolicyError::StateLength {
                expected: self.state_dim,
                found: state.len(),
            });
        }
        if let Some((index, &value)) = state.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PolicyError::StateNotFinite { index, value });
        }
        if !(budget.is_finite() && budget >= 0.0) {
            return Err(PolicyError::Budget(budget));
        }
        Ok(())
    }
}
