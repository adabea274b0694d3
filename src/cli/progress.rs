//! The training progress bar (stderr).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::fitted_q::{IterationReport, Observer};

/// Draws one bar over the iterations of every variant (the plain policy and
/// each price floor), with the residuals of the last one and the time left
/// at the pace so far.
pub struct TrainProgress {
    bar: ProgressBar,
    variants: u64,
    /// Iterations of the variants before the current one (their caps).
    before: u64,
    cap: u64,
}

impl TrainProgress {
    /// A bar on stderr, or a hidden one when `quiet`, for `variants` runs
    /// of fitted-Q (1 + the number of price floors).
    pub fn new(quiet: bool, variants: usize) -> Self {
        let bar = ProgressBar::new(0);
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} iterations {elapsed}, about {eta} left {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_prefix("training");
        TrainProgress {
            bar,
            variants: variants.max(1) as u64,
            before: 0,
            cap: 0,
        }
    }

    /// Ends the bar, leaving its last line.
    pub fn finish(&self) {
        self.bar.finish();
    }
}

impl Observer for TrainProgress {
    fn start(&mut self, iterations: usize) {
        self.cap = iterations as u64;
        self.bar.set_length(self.cap * self.variants);
    }

    fn iteration(&mut self, r: &IterationReport) {
        self.bar.set_position(self.before + r.iteration as u64);
        let moved = r.target_change.map_or("-".to_string(), |c| format!("{c:.2e}"));
        self.bar.set_message(format!(
            "residual r {:.4} c {:.4}, targets moved {moved}",
            r.residual_r, r.residual_c
        ));
        self.bar.suspend(|| {
            tracing::debug!(
                iteration = r.iteration,
                residual_r = r.residual_r,
                residual_c = r.residual_c,
                target_change = r.target_change.unwrap_or(f64::NAN),
                regression_s = r.regression_s,
                prediction_s = r.prediction_s,
                solve_s = r.solve_s,
                "iteration"
            )
        });
    }

    fn variant(&mut self, name: &str) {
        self.bar.set_prefix(format!("training, {name}"));
        // A variant that converged early leaves its remaining iterations
        // behind: the next one starts after the previous one's cap.
        self.before += self.cap;
        self.bar.set_position(self.before);
    }

    fn stage(&mut self, name: &str) {
        self.bar.set_message(name.to_string());
    }
}
