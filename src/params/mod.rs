//! Training hyperparameters, checked once into valid types.

mod error;
mod forest;

pub use error::ParamsError;
pub use forest::{ForestParams, RegressorKind, ValidForestParams};

use serde::{Deserialize, Serialize};

/// The training algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Budgeted Fitted-Q (paper §4): one model for every budget.
    Bftq,
    /// Fitted-Q on the penalised reward `r - λ c` (paper §3), greedy.
    Ftq,
    /// A Lagrangian mixture: one FTQ(λ) policy per price of `lambdas`, each
    /// with its own Q_r and Q_c; an episode's first step mixes the two
    /// prices whose estimated (cost, reward) at its state bracket the budget
    /// on their upper concave hull, and the episode follows the price drawn.
    Lagrange,
}

/// How the budget reaches the Q-function regressors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BudgetMode {
    /// The paper's: β is an input feature and every transition is duplicated
    /// over the budget grid.
    Feature,
    /// β is an output axis: one multi-output model per action maps a state to
    /// (Q_r, Q_c) at every grid budget.
    Axis,
}

kebab_enum_str!(Algorithm, Bftq => "bftq", Ftq => "ftq", Lagrange => "lagrange");
kebab_enum_str!(BudgetMode, Feature => "feature", Axis => "axis");

/// Everything a training run takes, as a user gives it (flags or a JSON
/// config file with these keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainParams {
    pub algo: Algorithm,
    /// FTQ penalty on the cost.
    pub lambda: f64,
    /// Reward discount.
    pub gamma: f64,
    /// Cost discount.
    pub gamma_c: f64,
    /// Top of the budget grid.
    pub budget_max: f64,
    /// Grid points from 0 to `budget_max`, both included.
    pub budget_steps: usize,
    /// Iteration cap.
    pub iterations: usize,
    /// Stop when the RMS change of the targets falls below this.
    pub tolerance: f64,
    /// Iterations that grow new trees; the later ones keep the trees of
    /// this one and refit their leaves on the new targets (Ernst, Geurts
    /// and Wehenkel, 2005: the iteration is then a contraction, and a
    /// refit costs one pass over the rows instead of a growth). 0: every
    /// iteration grows its trees. Left out of the record when 0.
    #[serde(skip_serializing_if = "is_zero_usize")]
    pub freeze_after: usize,
    pub budget_mode: BudgetMode,
    /// Cross-fitted targets: the batch is split in two folds, each fold's
    /// Q-functions are fitted on targets whose mixture is chosen by its own
    /// Q and valued by the other fold's, so that the errors that make an
    /// action look cheap are not the ones that value it (double Q-learning,
    /// van Hasselt 2010). The final Q-functions are fitted on all rows.
    pub cross_fit: bool,
    /// BFTQ only: every Q_c that SOLVE reads (in the Bellman targets, the fit
    /// of π and b, and serving) is the trees' mean plus `cost_kappa` times
    /// their standard deviation there, an upper bound where the trees
    /// disagree on the cost. 0: the paper's Q_c.
    #[serde(skip_serializing_if = "is_zero")]
    pub cost_kappa: f64,
    /// BFTQ only: price floors, each trained as a variant of the policy
    /// beside the plain one (floor 0). Past an episode's first step, the
    /// variant with floor `φ` never buys reward at less than `φ` per unit of
    /// expected cost and leaves the rest of its budget unspent; the first
    /// step picks, for the episode, the variant whose mixture earns most
    /// within the budget. Empty (the default): the paper's BFTQ alone.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub floors: Vec<f64>,
    /// Lagrange only: the prices λ, one FTQ(λ) policy each (finite, >= 0,
    /// increasing). Left out of the record when empty (every other model).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lambdas: Vec<f64>,
    /// Lagrange only: an episode's first step reads each price's estimates
    /// at its state as the mean of the last iteration's Bellman targets of
    /// the batch rows of that price's action nearest to it (this many, in
    /// states scaled by their standard deviations), kept in the model,
    /// instead of the trees' leaves, which at the edge of the states average
    /// rows that all lie on one side of it. `auto`: 10 rows at 5,000 rows
    /// of the action, growing as the rows' 2/3 power (the rate of a
    /// nearest-neighbour mean's error on 2-D states; what `bftq train
    /// --algo lagrange` sets unless told). 0 (this struct's default): the
    /// trees. Left out of the record when 0.
    #[serde(skip_serializing_if = "StartNeighbours::is_off")]
    pub start_neighbours: StartNeighbours,
    /// The minimum rows of a leaf of the forests that value the next states
    /// in the Bellman targets, grown beside the Q-functions at each
    /// iteration on the same targets (when cross-fitting, one per fold,
    /// valuing the other fold's rows); the Q-functions, with the
    /// regressor's `min_leaf`, still choose every action and mixture.
    /// Smaller leaves average the values of fewer states, and a leaf that
    /// reaches from a safe state to a risky one makes both look alike
    /// (docs/quality.md). 0 (the default): the Q-functions value too. Left
    /// out of the record when 0.
    #[serde(skip_serializing_if = "is_zero_usize")]
    pub value_min_leaf: usize,
    pub regressor: ForestParams,
    pub seed: u64,
    /// Number of actions (default: the largest index in the batch + 1).
    pub actions: Option<usize>,
    /// Names of the actions (default `a0`, `a1`, ...).
    pub action_names: Option<Vec<String>>,
}

impl Default for TrainParams {
    fn default() -> Self {
        TrainParams {
            algo: Algorithm::Bftq,
            lambda: 0.0,
            // Reward slightly discounted: with γ = 1 the errors of the
            // regression ratchet up through the max of SOLVE over the
            // iterations (measured in the README); the cost is not, so the
            // budget bounds the undiscounted expected cost.
            gamma: 0.98,
            gamma_c: 1.0,
            budget_max: 1.0,
            budget_steps: 21,
            iterations: 15,
            tolerance: 1e-4,
            freeze_after: 0,
            budget_mode: BudgetMode::Axis,
            cross_fit: false,
            cost_kappa: 0.0,
            floors: Vec::new(),
            lambdas: Vec::new(),
            start_neighbours: StartNeighbours::Off,
            value_min_leaf: 0,
            regressor: ForestParams::default(),
            seed: 0,
            actions: None,
            action_names: None,
        }
    }
}

/// Settings at 0 are left out of a model's record (and fingerprint), so
/// that a model trained before the setting existed keeps its bytes.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// How many batch rows a Lagrangian model's first step averages
/// (`start_neighbours`): none (the trees), a number, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartNeighbours {
    #[default]
    Off,
    Rows(usize),
    Auto,
}

impl StartNeighbours {
    pub fn is_off(&self) -> bool {
        *self == StartNeighbours::Off
    }

    /// The rows averaged for an action with `n` rows (0 when it has none).
    pub fn rows(&self, n: usize) -> usize {
        let k = match *self {
            StartNeighbours::Off => 0,
            StartNeighbours::Rows(k) => k,
            StartNeighbours::Auto => (10.0 * (n as f64 / 5000.0).powf(2.0 / 3.0)).round() as usize,
        };
        k.clamp(usize::from(n > 0 && !self.is_off()), n)
    }
}

impl std::fmt::Display for StartNeighbours {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartNeighbours::Off => write!(f, "0"),
            StartNeighbours::Rows(k) => write!(f, "{k}"),
            StartNeighbours::Auto => write!(f, "auto"),
        }
    }
}

impl std::str::FromStr for StartNeighbours {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "auto" => Ok(StartNeighbours::Auto),
            t => match t.parse::<usize>() {
                Ok(0) => Ok(StartNeighbours::Off),
                Ok(k) => Ok(StartNeighbours::Rows(k)),
                Err(_) => Err(format!("`auto` or a number of rows, found `{s}`")),
            },
        }
    }
}

/// In a record and a config: `"auto"` or the number (0 for none).
impl Serialize for StartNeighbours {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            StartNeighbours::Off => s.serialize_u64(0),
            StartNeighbours::Rows(k) => s.serialize_u64(*k as u64),
            StartNeighbours::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for StartNeighbours {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = StartNeighbours;

            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "\"auto\" or a whole number of rows >= 0")
            }

            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<StartNeighbours, E> {
                match usize::try_from(v) {
                    Ok(0) => Ok(StartNeighbours::Off),
                    Ok(k) => Ok(StartNeighbours::Rows(k)),
                    Err(_) => Err(E::invalid_value(serde::de::Unexpected::Unsigned(v), &self)),
                }
            }

            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<StartNeighbours, E> {
                match u64::try_from(v) {
                    Ok(u) => self.visit_u64(u),
                    Err(_) => Err(E::invalid_value(serde::de::Unexpected::Signed(v), &self)),
                }
            }

            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<StartNeighbours, E> {
                match v {
                    "auto" => Ok(StartNeighbours::Auto),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// `start_neighbours` at most.
pub const MAX_START_NEIGHBOURS: usize = 10_000;

fn is_zero_usize(v: &usize) -> bool {
    *v == 0
}

/// The most price floors a model may have beside its plain policy.
pub const MAX_FLOORS: usize = 16;

/// The most prices of a Lagrangian model.
pub const MAX_LAMBDAS: usize = 64;

/// The prices `bftq train --algo lagrange` trains when none are given: from
/// 0 (reward alone) to 100 (a unit of cost outweighs any reward below 100),
/// closer together where a world's trade-offs usually turn.
pub const DEFAULT_LAMBDAS: [f64; 13] = [0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0, 100.0];

/// [`TrainParams`] that passed [`TrainParams::check`], with the budget grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidTrainParams {
    params: TrainParams,
    forest: ValidForestParams,
    /// The regressor with `value_min_leaf`, when set.
    value_forest: Option<ValidForestParams>,
    grid: Vec<f64>,
}

fn finite_in(name: &'static str, v: f64, lo: f64, hi: f64, expected: &'static str) -> Result<(), ParamsError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamsError::new(name, expected, v))
    }
}

impl TrainParams {
    /// Checks every setting once; training never re-checks.
    pub fn check(self) -> Result<ValidTrainParams, ParamsError> {
        finite_in("lambda", self.lambda, 0.0, f64::MAX, "a finite number >= 0")?;
        finite_in("gamma", self.gamma, 0.0, 1.0, "a number in [0, 1]")?;
        finite_in("gamma_c", self.gamma_c, 0.0, 1.0, "a number in [0, 1]")?;
        if !(self.budget_max.is_finite() && self.budget_max > 0.0) {
            return Err(ParamsError::new("budget_max", "a finite number > 0", self.budget_max));
        }
        if !(2..=1001).contains(&self.budget_steps) {
            return Err(ParamsError::new(
                "budget_steps",
                "an integer in 2..=1001",
                self.budget_steps,
            ));
        }
        if !(1..=10_000).contains(&self.iterations) {
            return Err(ParamsError::new(
                "iterations",
                "an integer in 1..=10000",
                self.iterations,
            ));
        }
        finite_in("tolerance", self.tolerance, 0.0, f64::MAX, "a finite number >= 0")?;
        finite_in("cost_kappa", self.cost_kappa, 0.0, 100.0, "a number in [0, 100]")?;
        if self.cost_kappa > 0.0 && self.algo != Algorithm::Bftq {
            return Err(ParamsError::new(
                "cost_kappa",
                "0 unless the algorithm is bftq",
                self.cost_kappa,
            ));
        }
        if self.regressor.leaf_trends && self.algo != Algorithm::Lagrange {
            return Err(ParamsError::new(
                "leaf_trends",
                "false unless the algorithm is lagrange (its targets read them)",
                true,
            ));
        }
        if self.regressor.leaf_trends && self.freeze_after > 0 {
            return Err(ParamsError::new(
                "leaf_trends",
                "false with freeze_after (refitted leaves keep no trend)",
                true,
            ));
        }
        if self.value_min_leaf > 0 && self.regressor.leaf_trends {
            return Err(ParamsError::new(
                "value_min_leaf",
                "0 with leaf_trends (the trends value the next states)",
                self.value_min_leaf,
            ));
        }
        if !self.start_neighbours.is_off() && self.algo != Algorithm::Lagrange {
            return Err(ParamsError::new(
                "start_neighbours",
                "0 unless the algorithm is lagrange (its first step reads them)",
                self.start_neighbours,
            ));
        }
        if matches!(self.start_neighbours, StartNeighbours::Rows(k) if k > MAX_START_NEIGHBOURS) {
            return Err(ParamsError::new(
                "start_neighbours",
                "auto or an integer in 0..=10000",
                self.start_neighbours,
            ));
        }
        if self.lambda != 0.0 && self.algo == Algorithm::Lagrange {
            return Err(ParamsError::new(
                "lambda",
                "0 with lagrange (its prices are `lambdas`)",
                self.lambda,
            ));
        }
        if let Some(a) = self.actions
            && !(1..=1000).contains(&a)
        {
            return Err(ParamsError::new("actions", "an integer in 1..=1000", a));
        }
        if let Some(names) = &self.action_names {
            if names.iter().any(|n| n.trim().is_empty()) {
                return Err(ParamsError::new("action_names", "non-empty names", names.join(",")));
            }
            let mut sorted = names.clone();
            sorted.sort();
            sorted.dedup();
            if sorted.len() != names.len() {
                return Err(ParamsError::new("action_names", "distinct names", names.join(",")));
            }
            if let Some(a) = self.actions
                && a != names.len()
            {
                return Err(ParamsError::new("action_names", "one name per action", names.join(",")));
            }
        }
        self.check_floors()?;
        self.check_lambdas()?;
        let forest = self.regressor.check()?;
        let value_forest = match self.value_min_leaf {
            0 => None,
            v => Some(
                ForestParams {
                    min_leaf: v,
                    ..self.regressor
                }
                .check()
                .map_err(|e| match e.name {
                    "min_leaf" => ParamsError::new("value_min_leaf", e.expected, v),
                    _ => e,
                })?,
            ),
        };
        let grid = budget_grid(self.budget_max, self.budget_steps);
        Ok(ValidTrainParams {
            params: self,
            forest,
            value_forest,
            grid,
        })
    }
}

impl TrainParams {
    /// Checks the price floors (also of a model read from a file).
    pub(crate) fn check_floors(&self) -> Result<(), ParamsError> {
        if self.floors.is_empty() {
            return Ok(());
        }
        let list = || self.floors.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
        if self.algo != Algorithm::Bftq {
            return Err(ParamsError::new(
                "floors",
                "no price floor unless the algorithm is bftq",
                list(),
            ));
        }
        if self.floors.len() > MAX_FLOORS
            || self.floors.iter().any(|f| !(f.is_finite() && *f > 0.0))
            || self.floors.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(ParamsError::new(
                "floors",
                "at most 16 finite numbers > 0, increasing",
                list(),
            ));
        }
        Ok(())
    }
}

impl TrainParams {
    /// Checks the prices of a Lagrangian model (also of a model read from a
    /// file): some, with that algorithm only.
    pub(crate) fn check_lambdas(&self) -> Result<(), ParamsError> {
        let list = || self.lambdas.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
        if self.algo != Algorithm::Lagrange {
            return match self.lambdas.is_empty() {
                true => Ok(()),
                false => Err(ParamsError::new(
                    "lambdas",
                    "no prices unless the algorithm is lagrange",
                    list(),
                )),
            };
        }
        if self.lambdas.is_empty()
            || self.lambdas.len() > MAX_LAMBDAS
            || self.lambdas.iter().any(|l| !(l.is_finite() && *l >= 0.0))
            || self.lambdas.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(ParamsError::new(
                "lambdas",
                "1 to 64 finite numbers >= 0, increasing",
                list(),
            ));
        }
        Ok(())
    }
}

/// `steps` budgets evenly spaced from 0 to `max`, both included exactly.
pub fn budget_grid(max: f64, steps: usize) -> Vec<f64> {
    let last = (steps - 1) as f64;
    (0..steps).map(|k| max * k as f64 / last).collect()
}

impl ValidTrainParams {
    /// The checked settings.
    pub fn get(&self) -> &TrainParams {
        &self.params
    }

    /// The checked regressor settings.
    pub fn forest(&self) -> &ValidForestParams {
        &self.forest
    }

    /// The regressor of the forests that value the next states, when they
    /// are not the Q-functions themselves (`value_min_leaf`).
    pub fn value_forest(&self) -> Option<&ValidForestParams> {
        self.value_forest.as_ref()
    }

    /// The budget grid, shared by training and SOLVE.
    pub fn grid(&self) -> &[f64] {
        &self.grid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_hits_its_ends_exactly() {
        let g = budget_grid(5.0, 21);
        assert_eq!((g[0], g[6], g[10], g[20]), (0.0, 1.5, 2.5, 5.0));
        assert_eq!(budget_grid(1.0, 21)[5], 0.25);
    }

    #[test]
    fn bad_values_name_the_parameter() {
        let e = TrainParams {
            gamma: 1.5,
            ..Default::default()
        }
        .check()
        .expect_err("gamma");
        assert_eq!(e.name, "gamma");
        let e = TrainParams {
            budget_steps: 1,
            ..Default::default()
        }
        .check()
        .expect_err("steps");
        assert_eq!(e.name, "budget_steps");
        let e = TrainParams {
            budget_max: f64::NAN,
            ..Default::default()
        }
        .check()
        .expect_err("nan");
        assert_eq!(e.name, "budget_max");
        assert!(TrainParams::default().check().is_ok());
        let floors = |floors: Vec<f64>, algo| TrainParams {
            floors,
            algo,
            ..Default::default()
        };
        for bad in [
            vec![0.0],
            vec![2.0, 1.0],
            vec![1.0, 1.0],
            vec![f64::INFINITY],
            vec![1.0; 17],
        ] {
            let e = floors(bad.clone(), Algorithm::Bftq).check().expect_err("bad floors");
            assert_eq!(e.name, "floors", "{bad:?}");
        }
        let e = floors(vec![1.0], Algorithm::Ftq).check().expect_err("FTQ");
        assert!(e.to_string().contains("unless the algorithm is bftq"), "{e}");
        assert!(floors(vec![0.5, 1.0, 4.0], Algorithm::Bftq).check().is_ok());
    }

    #[test]
    fn config_json_uses_the_flag_names() {
        let p: TrainParams =
            serde_json::from_str(r#"{"algo": "ftq", "lambda": 5, "gamma_c": 0.9, "regressor": {"kind": "tree"}}"#)
                .expect("parses");
        assert_eq!((p.algo, p.lambda, p.gamma_c), (Algorithm::Ftq, 5.0, 0.9));
        assert_eq!(p.regressor.kind, crate::regressor::RegressorKind::Tree);
        assert!(serde_json::from_str::<TrainParams>(r#"{"lamda": 5}"#).is_err());
    }
}
