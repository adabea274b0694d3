//! What the benchmarks share: the number of runs and their median.

/// `BFTQ_BENCH_RUNS`, or `default`.
pub fn runs(default: usize) -> usize {
    std::env::var("BFTQ_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The median of `v` (the upper one of an even count).
///
/// # Panics
/// If `v` is empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
