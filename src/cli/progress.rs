//! The training progress bar (stderr).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::fitted_q::{IterationReport, Observer};

/// Draws one bar over the iterations, with the residuals of the last one.
pub struct TrainProgress {
    bar: ProgressBar,
}

impl TrainProgress {
    /// A bar on stderr, or a hidden one when `quiet`.
    pub fn new(quiet: bool) -> Self {
        let bar = ProgressBar::new(0);
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} iterations {elapsed} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix("training");
        TrainProgress { bar }
    }

    /// Ends the bar, leaving its last line.
    pub fn finish(&self) {
        self.bar.finish();
    }
}

impl Observer for TrainProgress {
    fn start(&mut self, iterations: usize) {
        self.bar.set_length(iterations as u64);
    }

    fn iteration(&mut self, r: &IterationReport) {
        self.bar.set_position(r.iteration as u64);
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
        self.bar.set_position(0);
    }

    fn stage(&mut self, name: &str) {
        self.bar.set_message(name.to_string());
    }
}
