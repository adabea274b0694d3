//! Regressor hyperparameters, checked once.

use serde::{Deserialize, Serialize};

use super::ParamsError;

/// Which tree learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegressorKind {
    /// One CART tree: exact best split over every feature (variance reduction).
    Tree,
    /// Extremely randomised trees (Geurts et al. 2006), the regressor of
    /// Ernst et al. 2005 for fitted-Q: random thresholds, best of several
    /// candidate splits per node, trees averaged.
    ExtraTrees,
}

kebab_enum_str!(RegressorKind, Tree => "tree", ExtraTrees => "extra-trees");

/// The default cap on leaves per tree of the Q-functions: a forest on up to
/// 5,120 rows (with the default min leaf of 5; an action's share of 15,000
/// transitions is about 5,000) grows the same trees as without a cap; past
/// that its leaves grow with the batch (about 33 rows a leaf at 100,000
/// transitions), which keeps SOLVE from picking the actions whose cost
/// came out low in a handful of rows (docs/quality.md).
pub const DEFAULT_MAX_LEAVES: usize = 1024;

/// The default cap on leaves per tree of π and b, which are fitted on every
/// row: a forest on up to 20,480 rows grows the same trees as without a
/// cap; a million-row one stays tens of megabytes instead of hundreds.
pub const DEFAULT_POLICY_MAX_LEAVES: usize = 4096;

/// Settings of a tree ensemble, as a user gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForestParams {
    pub kind: RegressorKind,
    /// Number of trees (forced to 1 for `tree`).
    pub trees: usize,
    /// Minimum number of samples in a leaf.
    pub min_leaf: usize,
    /// Maximum depth (0 = unlimited).
    pub max_depth: usize,
    /// Candidate splits per node for extra-trees (0 = one per feature).
    pub candidates: usize,
    /// Leaves per tree at most of the Q-functions, and of π and b unless
    /// `policy_max_leaves` says otherwise (0 = no cap). A tree that would grow more is
    /// grown best first: the split that lowers the error most is made
    /// next, so the leaves go where the targets change and a flat region
    /// stays one leaf. Bounds a model's size, its load time and the time of
    /// a walk down a tree whatever the batch's size; a tree on fewer than
    /// `max_leaves x min_leaf` rows is the same with or without it.
    /// Left out of a model's record when 0, which a record without it
    /// means: models trained before the cap keep their fingerprints.
    #[serde(skip_serializing_if = "is_uncapped")]
    pub max_leaves: usize,
    /// Leaves per tree at most of the π and b forests (0 = no cap); `None`:
    /// `max_leaves`, which a record without it means (models trained
    /// before the two caps had one for every forest).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy_max_leaves: Option<usize>,
    /// Grid budgets whose outputs choose the splits of a budget model
    /// (`axis` budget mode), evenly spaced from the first to the last; 0:
    /// every budget. The leaves still hold every budget's mean: neighbouring
    /// budgets' Q-values (and π and b) move together, so a few of them find
    /// the same splits for a fraction of the sums. Left out of a model's
    /// record when 0, which a record without it means.
    #[serde(skip_serializing_if = "is_uncapped")]
    pub split_budgets: usize,
    /// Each leaf of the Q-functions also keeps the linear trend of its rows
    /// (a ridge regression on their centred inputs, clamped to their box),
    /// which a Lagrangian model reads wherever it values a state: its
    /// first step's estimates and the next-state values of its Bellman
    /// targets (its greedy choices read the means). A leaf's mean is the
    /// value of its rows' centre, not of the edge of the state space where
    /// an episode starts (docs/quality.md). Never for π and b. Left out of a model's record
    /// when false, which a record without it means.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub leaf_trends: bool,
    /// A tree of a capped forest grows on at most this many rows per leaf
    /// of its cap, drawn per tree without replacement (0: on every row);
    /// its leaves then hold the means of every row that reaches them: a
    /// large batch's trees grow in a fraction of the time, their splits
    /// placed from the sample (docs/performance.md). Forests on fewer rows
    /// than this times their cap, and those with leaf trends, grow on
    /// every row. Left out of a model's record when 0, which a record
    /// without it means.
    #[serde(skip_serializing_if = "is_uncapped")]
    pub growth_rows_per_leaf: usize,
}

fn is_uncapped(v: &usize) -> bool {
    *v == 0
}

impl Default for ForestParams {
    fn default() -> Self {
        ForestParams {
            kind: RegressorKind::ExtraTrees,
            trees: 10,
            min_leaf: 5,
            max_depth: 0,
            candidates: 0,
            max_leaves: DEFAULT_MAX_LEAVES,
            policy_max_leaves: Some(DEFAULT_POLICY_MAX_LEAVES),
            split_budgets: 0,
            leaf_trends: false,
            growth_rows_per_leaf: 0,
        }
    }
}

/// [`ForestParams`] that passed [`ForestParams::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidForestParams(pub(crate) ForestParams);

impl ForestParams {
    /// Checks the settings once, so that fitting never has to.
    pub fn check(self) -> Result<ValidForestParams, ParamsError> {
        if self.trees == 0 || self.trees > 10_000 {
            return Err(ParamsError::new("trees", "an integer in 1..=10000", self.trees));
        }
        if self.min_leaf == 0 {
            return Err(ParamsError::new("min_leaf", "an integer >= 1", self.min_leaf));
        }
        if self.candidates > 1_000 {
            return Err(ParamsError::new(
                "candidates",
                "an integer in 0..=1000",
                self.candidates,
            ));
        }
        if self.split_budgets == 1 || self.split_budgets > 1001 {
            return Err(ParamsError::new(
                "split_budgets",
                "0 (every budget) or an integer in 2..=1001",
                self.split_budgets,
            ));
        }
        if self.growth_rows_per_leaf != 0 && self.growth_rows_per_leaf < self.min_leaf.saturating_mul(2) {
            return Err(ParamsError::new(
                "growth_rows_per_leaf",
                "0 (every row) or an integer >= 2 x min_leaf",
                self.growth_rows_per_leaf,
            ));
        }
        let mut p = self;
        if p.kind == RegressorKind::Tree {
            p.trees = 1;
        }
        Ok(ValidForestParams(p))
    }
}

impl ValidForestParams {
    /// The checked settings.
    pub fn get(&self) -> &ForestParams {
        &self.0
    }

    /// The settings of the π and b forests: these, with their own cap and
    /// no leaf trends.
    pub fn for_policy(&self) -> ValidForestParams {
        let mut p = self.without_trends().0;
        p.max_leaves = p.policy_max_leaves.unwrap_or(p.max_leaves);
        p.policy_max_leaves = None;
        ValidForestParams(p)
    }

    /// These settings with mean leaves only: the same trees.
    pub fn without_trends(&self) -> ValidForestParams {
        let mut p = self.0;
        p.leaf_trends = false;
        ValidForestParams(p)
    }
}
