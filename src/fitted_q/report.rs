//! What a training run reports, per iteration and in total.

use serde::{Deserialize, Serialize};

/// One iteration of fitted-Q.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    /// 1-based.
    pub iteration: usize,
    /// Bellman residual of Q_r: RMS of (target - current Q_r) over the batch
    /// rows and grid budgets.
    pub residual_r: f64,
    /// Bellman residual of Q_c.
    pub residual_c: f64,
    /// RMS change of the targets since the previous iteration (none at the first).
    pub target_change: Option<f64>,
    /// Seconds fitting the regressors.
    pub regression_s: f64,
    /// Seconds predicting Q at batch and next states.
    pub prediction_s: f64,
    /// Seconds building hulls and solving (BFTQ) or taking maxima (FTQ).
    pub solve_s: f64,
}

/// The whole run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrainReport {
    pub iterations: Vec<IterationReport>,
    /// True when the targets moved less than the tolerance before the cap.
    pub converged: bool,
    /// Seconds fitting π and b after the last iteration (BFTQ).
    pub policy_fit_s: f64,
    /// Seconds in all (the price-floor variants included).
    pub total_s: f64,
    /// The runs of the price-floor variants, in order (the fields above are
    /// the plain policy's, but for `total_s`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub floored: Vec<FloorReport>,
    /// A Lagrangian model: the runs of its prices after the first, in
    /// order (the fields above are the first price's, but for `total_s`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prices: Vec<PriceReport>,
}

/// The run of one price of a Lagrangian model.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PriceReport {
    pub lambda: f64,
    pub iterations: Vec<IterationReport>,
    pub converged: bool,
    pub total_s: f64,
}

/// The run of one price-floor variant.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FloorReport {
    pub floor: f64,
    pub iterations: Vec<IterationReport>,
    pub converged: bool,
    pub policy_fit_s: f64,
    pub total_s: f64,
}

impl TrainReport {
    /// Seconds of (regression, prediction, hull+SOLVE) summed over the
    /// iterations (the policy fit is `policy_fit_s`, apart).
    pub fn split(&self) -> (f64, f64, f64) {
        self.iterations.iter().fold((0.0, 0.0, 0.0), |acc, r| {
            (acc.0 + r.regression_s, acc.1 + r.prediction_s, acc.2 + r.solve_s)
        })
    }
}

/// Watches a training run (the CLI draws a progress bar with it).
pub trait Observer {
    /// Training starts: `iterations` is the cap.
    fn start(&mut self, _iterations: usize) {}
    /// An iteration ended.
    fn iteration(&mut self, _report: &IterationReport) {}
    /// A named stage begins (e.g. fitting the policies).
    fn stage(&mut self, _name: &str) {}
    /// The training of another variant of the policy begins (a price
    /// floor, or a Lagrangian model's next price); its iterations follow,
    /// counted from 1.
    fn variant(&mut self, _name: &str) {}
}

/// An observer that ignores everything.
impl Observer for () {}
