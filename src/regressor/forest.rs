//! Tree ensembles: fitting in parallel, predicting many rows at once.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::tree::{FitInput, Splitter};
use super::{RegressorKind, Rows, Tree, ValidForestParams};
use crate::rng::Rng;

/// A fitted model mapping rows of `n_features` values to `n_outputs` values.
pub trait Regressor: Send + Sync {
    /// Input width.
    fn n_features(&self) -> usize;
    /// Output width.
    fn n_outputs(&self) -> usize;
    /// Predicts every row of `x` (row-major, `n_features` wide) into `out`
    /// (row-major, `n_outputs` wide), overwriting it. No allocation per row.
    fn predict_into(&self, x: &[f64], out: &mut [f64]);
}

/// An average of regression trees (a single CART tree is a forest of one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forest {
    n_features: usize,
    n_outputs: usize,
    trees: Vec<Tree>,
}

/// A tree grows on a copy of its rows (inputs and targets) when they take
/// from [`COPY_MIN_BYTES`] to this in double precision: each of the trees
/// growing at once holds one (its targets in single precision). At the
/// default settings, a Q-function of 100,000 to 700,000 rows of its action
/// and π/b of 35,000 to 250,000 states.
pub(crate) const COPY_BYTES: usize = 256 << 20;

/// Rows smaller than this are read through their indices: they stay in the
/// caches, where moving whole rows at each split costs more than the
/// scattered reads it saves (15,000 transitions with 30 trees trained 20%
/// slower on copies).
pub(crate) const COPY_MIN_BYTES: usize = 32 << 20;

/// Rows per parallel prediction task: large enough to amortise scheduling.
const PREDICT_CHUNK: usize = 512;

impl ValidForestParams {
    /// Fits on rows `x` with targets `y` (as many rows). Tree `t` draws from
    /// `Rng::stream(seed, t)` and trees are averaged in index order, so the
    /// result is bit-for-bit the same whatever the number of threads.
    ///
    /// `x` and `y` must have as many rows, at least one; the trainers
    /// guarantee it.
    pub fn fit(&self, x: Rows<'_>, y: Rows<'_>, seed: u64) -> Forest {
        debug_assert_eq!(x.len(), y.len());
        debug_assert!(!x.is_empty());
        let p = self.get();
        let weights = output_weights(y);
        let input = FitInput {
            x,
            y,
            weights: &weights,
            min_leaf: p.min_leaf,
            max_depth: p.max_depth,
            max_leaves: p.max_leaves,
            trends: p.leaf_trends,
            copy_bytes: COPY_MIN_BYTES..=COPY_BYTES,
            splitter: match p.kind {
                RegressorKind::Tree => Splitter::Best,
                RegressorKind::ExtraTrees => Splitter::Random {
                    candidates: p.candidates,
                },
            },
        };
        let growth_rows = growth_rows(p, x.len());
        let trees = (0..p.trees as u64)
            .into_par_iter()
            .map(|t| {
                let mut rng = Rng::stream(seed, t);
                match growth_rows {
                    None => Tree::fit(&input, &mut rng),
                    Some(k) => {
                        let rows = sample(x.len(), k, &mut rng);
                        let mut tree = Tree::fit_on(&input, rows, &mut rng);
                        tree.refit_leaves(x, y, y.cols);
                        tree
                    }
                }
            })
            .collect();
        Forest {
            n_features: x.cols,
            n_outputs: y.cols,
            trees,
        }
    }
}

impl ValidForestParams {
    /// Fits as [`ValidForestParams::fit`], but every split is chosen by the
    /// outputs `scored` alone (columns of `y`, increasing): the split
    /// scores add up those outputs only, and each leaf then holds the means
    /// of every output over its rows. With every column scored, the fit is
    /// [`ValidForestParams::fit`]'s, bit for bit.
    pub fn fit_scored(&self, x: Rows<'_>, y: Rows<'_>, seed: u64, scored: &[usize]) -> Forest {
        if scored.is_empty() || scored.len() >= y.cols {
            return self.fit(x, y, seed);
        }
        let ys: Vec<f64> = (0..y.len())
            .flat_map(|i| scored.iter().map(move |&j| y.row(i)[j]))
            .collect();
        let mut forest = self.fit(x, Rows::new(&ys, scored.len()), seed);
        drop(ys);
        forest
            .trees
            .par_iter_mut()
            .for_each(|t| t.refit_leaves(x, y, scored.len()));
        forest.n_outputs = y.cols;
        forest
    }
}

impl Forest {
    /// The same splits, every leaf the mean of the `y` rows whose `x` rows
    /// reach it (`x` the rows the trees were grown on, `y` new targets of
    /// as many outputs).
    pub fn refit(&self, x: Rows<'_>, y: Rows<'_>) -> Forest {
        let mut trees = self.trees.clone();
        let width = self.n_outputs;
        trees.par_iter_mut().for_each(|t| t.refit_leaves(x, y, width));
        Forest {
            n_features: self.n_features,
            n_outputs: y.cols,
            trees,
        }
    }
}

/// The rows each tree of a forest on `n` rows grows on, when fewer than
/// `n` ([`ForestParams::growth_rows_per_leaf`] times the cap on leaves);
/// `None`: every row. Never with leaf trends, which are their rows'.
///
/// [`ForestParams::growth_rows_per_leaf`]: crate::params::ForestParams::growth_rows_per_leaf
pub(crate) fn growth_rows(p: &crate::params::ForestParams, n: usize) -> Option<usize> {
    let k = p.growth_rows_per_leaf.saturating_mul(p.max_leaves);
    (k > 0 && k < n && !p.leaf_trends).then_some(k)
}

/// `k` distinct rows of `0..n`, drawn uniformly (a partial Fisher-Yates
/// shuffle), in increasing order so that a tree reads them in the batch's.
fn sample(n: usize, k: usize, rng: &mut Rng) -> Vec<u32> {
    let mut all: Vec<u32> = (0..n as u32).collect();
    for i in 0..k {
        let j = i + rng.below(n - i);
        all.swap(i, j);
    }
    let mut rows = all[..k].to_vec();
    rows.sort_unstable();
    rows
}

/// Each output weighs 1 / its variance in the split score, so that outputs
/// on different scales (a reward of 10, a cost of 1) count alike. Constant
/// outputs weigh 1 (they never favour a split anyway).
fn output_weights(y: Rows<'_>) -> Vec<f64> {
    let n = y.len() as f64;
    let m = y.cols;
    let mut mean = vec![0.0; m];
    for i in 0..y.len() {
        mean.iter_mut().zip(y.row(i)).for_each(|(a, v)| *a += v / n);
    }
    let mut var = vec![0.0; m];
    for i in 0..y.len() {
        for (j, v) in y.row(i).iter().enumerate() {
            var[j] += (v - mean[j]) * (v - mean[j]) / n;
        }
    }
    var.into_iter().map(|v| if v > 1e-12 { 1.0 / v } else { 1.0 }).collect()
}

impl Forest {
    /// The trees.
    pub fn trees(&self) -> &[Tree] {
        &self.trees
    }

    /// Nodes of all trees (leaves included).
    pub fn node_count(&self) -> usize {
        self.trees.iter().map(Tree::node_count).sum()
    }

    /// Leaves of all trees.
    pub fn leaf_count(&self) -> usize {
        self.trees
            .iter()
            .map(|t| t.leaf_values().len() / self.n_outputs.max(1))
            .sum()
    }

    /// Output values per leaf.
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }

    /// The largest magnitude output `j` takes in any leaf of any tree: no
    /// prediction of that output, at any input, is further from 0.
    ///
    /// # Panics
    /// If `j` is not an output.
    pub fn output_bound(&self, j: usize) -> f64 {
        assert!(j < self.n_outputs, "output out of range");
        self.trees
            .iter()
            .flat_map(|t| t.leaf_values().chunks_exact(self.n_outputs).map(|leaf| leaf[j].abs()))
            .fold(0.0f32, f32::max) as f64
    }

    /// Predicts one row into `out` (`n_outputs` long).
    pub fn predict_row(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for t in &self.trees {
            t.add_into(x, out);
        }
        let inv = 1.0 / self.trees.len() as f64;
        out.iter_mut().for_each(|o| *o *= inv);
    }

    /// Predicts one row into `out` (`n_outputs` long) from each leaf's
    /// mean plus its linear trend at the row, clamped to the box of the
    /// leaf's rows ([`ForestParams::leaf_trends`]); a forest without
    /// trends predicts as [`Forest::predict_row`].
    ///
    /// [`ForestParams::leaf_trends`]: crate::params::ForestParams::leaf_trends
    pub fn predict_row_trends(&self, x: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for t in &self.trees {
            t.add_trend_into(x, self.n_features, out);
        }
        let inv = 1.0 / self.trees.len() as f64;
        out.iter_mut().for_each(|o| *o *= inv);
    }

    /// True when the leaves hold their rows' linear trends.
    pub fn has_trends(&self) -> bool {
        self.trees.iter().any(|t| !t.trends().is_empty())
    }

    /// Every tree's leaf trends, tree after tree (empty ones without).
    pub(crate) fn trends(&self) -> Vec<&[f32]> {
        self.trees.iter().map(Tree::trends).collect()
    }

    /// Sets the trees' leaf trends read from a model file, one per tree;
    /// [`Forest::validate`] checks them.
    pub(crate) fn set_trends(&mut self, trends: Vec<Vec<f32>>) -> Result<(), String> {
        if trends.len() != self.trees.len() {
            return Err(format!("trends for {} trees of {}", trends.len(), self.trees.len()));
        }
        self.trees.iter_mut().zip(trends).for_each(|(t, v)| t.set_trends(v));
        Ok(())
    }

    /// Predicts outputs `offset..offset + out.len()` of one row into `out`:
    /// what [`Forest::predict_row`] gives there, without the other outputs.
    ///
    /// # Panics
    /// If the range runs past the outputs.
    pub fn predict_row_range(&self, x: &[f64], offset: usize, out: &mut [f64]) {
        self.predict_row_range_bound(x, offset, out, 0.0);
    }

    /// [`Forest::predict_row_range`], with `kappa` times the trees' spread
    /// added to every odd output ([`Forest::predict_bound_into`]).
    ///
    /// # Panics
    /// If the range runs past the outputs or starts at an odd output.
    pub fn predict_row_range_bound(&self, x: &[f64], offset: usize, out: &mut [f64], kappa: f64) {
        assert!(offset + out.len() <= self.n_outputs, "outputs out of range");
        assert!(
            offset.is_multiple_of(2) || kappa == 0.0,
            "a bound's range starts at an even output"
        );
        out.iter_mut().for_each(|o| *o = 0.0);
        let mut squares = vec![0.0; if kappa > 0.0 { out.len() } else { 0 }];
        // The trees are walked together, a level at a time, so that the
        // memory reads of different trees overlap instead of waiting on each
        // other (one row alone is latency-bound); the leaves are then added
        // in tree order, which keeps the sums bit-identical to
        // `predict_chunk`'s. A tree whose walk has ended leaves the lanes at
        // once (the last walking one takes its place), so that a pass steps
        // only trees still walking: trees of one forest end at depths from 5
        // to 20, and checking the ended ones cost a third of an act.
        const LANES: usize = 16;
        let (mut at, mut lanes) = ([0usize; LANES], [0usize; LANES]);
        for trees in self.trees.chunks(LANES) {
            let n = trees.len();
            at[..n].fill(0);
            lanes[..n].iter_mut().enumerate().for_each(|(k, l)| *l = k);
            let mut walking = n;
            while walking > 0 {
                let mut k = 0;
                while k < walking {
                    let t = lanes[k];
                    match trees[t].step(at[t], x) {
                        Ok(child) => {
                            at[t] = child;
                            k += 1;
                        }
                        // At a leaf: where its outputs start.
                        Err(leaf) => {
                            at[t] = leaf;
                            walking -= 1;
                            lanes[k] = lanes[walking];
                        }
                    }
                }
            }
            for (t, &leaf) in trees.iter().zip(&at[..n]) {
                let v = t.values_at(leaf + offset, out.len());
                out.iter_mut().zip(v).for_each(|(o, v)| *o += *v as f64);
                squares
                    .iter_mut()
                    .zip(v)
                    .skip(1)
                    .step_by(2)
                    .for_each(|(q, v)| *q += (*v as f64).powi(2));
            }
        }
        self.finish(out, &squares, kappa);
    }

    /// Turns sums over the trees into means, and with `kappa > 0` adds
    /// `kappa` times the trees' standard deviation (from the sums of
    /// squares of the odd outputs, `squares[o]` for output `o`) to every odd
    /// output.
    fn finish(&self, out: &mut [f64], squares: &[f64], kappa: f64) {
        let inv = 1.0 / self.trees.len() as f64;
        out.iter_mut().for_each(|o| *o *= inv);
        if kappa > 0.0 {
            for (o, q) in out.iter_mut().zip(squares).skip(1).step_by(2) {
                *o += kappa * (q * inv - *o * *o).max(0.0).sqrt();
            }
        }
    }

    fn predict_chunk(&self, x: &[f64], out: &mut [f64], kappa: f64) {
        let (d, m) = (self.n_features, self.n_outputs);
        out.iter_mut().for_each(|o| *o = 0.0);
        let mut squares = vec![0.0; if kappa > 0.0 { out.len() } else { 0 }];
        // Tree-major: one tree's nodes stay in cache across the chunk's rows.
        // Rows walk down a tree `ROWS` at a time, a level for each in turn,
        // so that the walks' node reads overlap instead of each waiting on
        // the last (one walk is a chain of dependent loads); each row's
        // leaf is then added as a walk alone would add it.
        const ROWS: usize = 8;
        let mut leaves = [0usize; ROWS];
        for t in &self.trees {
            for (xs, os) in x.chunks(ROWS * d).zip(out.chunks_mut(ROWS * m)) {
                let rows = xs.len() / d;
                let mut at = [0usize; ROWS];
                let mut walking = rows;
                let mut lanes: [usize; ROWS] = std::array::from_fn(|k| k);
                while walking > 0 {
                    let mut k = 0;
                    while k < walking {
                        let r = lanes[k];
                        match t.step(at[r], &xs[r * d..(r + 1) * d]) {
                            Ok(child) => {
                                at[r] = child;
                                k += 1;
                            }
                            Err(leaf) => {
                                leaves[r] = leaf;
                                walking -= 1;
                                lanes[k] = lanes[walking];
                            }
                        }
                    }
                }
                for (r, or) in os.chunks_exact_mut(m).enumerate() {
                    let v = t.values_at(leaves[r], m);
                    or.iter_mut().zip(v).for_each(|(o, v)| *o += *v as f64);
                }
            }
            if kappa > 0.0 {
                for (xr, qr) in x.chunks_exact(d).zip(squares.chunks_exact_mut(m)) {
                    t.add_squares_into(xr, qr);
                }
            }
        }
        for (or, qr) in out
            .chunks_exact_mut(m)
            .zip(squares.chunks_exact(m).chain(std::iter::repeat(&[][..])))
        {
            self.finish(or, qr, kappa);
        }
    }

    /// Predicts every row of `x` into `out`, as [`Regressor::predict_into`],
    /// and adds `kappa` times the spread of the trees' predictions (their
    /// standard deviation) to every odd output: with outputs in
    /// `[q_r, q_c]` pairs, an upper bound of each cost that is as far above
    /// the mean as the trees disagree there. `kappa = 0` is the mean.
    pub fn predict_bound_into(&self, x: &[f64], out: &mut [f64], kappa: f64) {
        let (d, m) = (self.n_features, self.n_outputs);
        debug_assert_eq!(x.len() / d * m, out.len());
        if x.len() == d {
            self.predict_row_range_bound(x, 0, out, kappa);
            return;
        }
        if x.len() / d <= PREDICT_CHUNK {
            self.predict_chunk(x, out, kappa);
            return;
        }
        x.par_chunks(PREDICT_CHUNK * d)
            .zip(out.par_chunks_mut(PREDICT_CHUNK * m))
            .for_each(|(xc, oc)| self.predict_chunk(xc, oc, kappa));
    }

    /// Checks a forest read from a file against the widths it must have.
    pub(crate) fn validate(&self, n_features: usize, n_outputs: usize) -> Result<(), String> {
        if self.n_features != n_features || self.n_outputs != n_outputs {
            return Err(format!(
                "a regressor maps {} inputs to {} outputs, expected {n_features} to {n_outputs}",
                self.n_features, self.n_outputs
            ));
        }
        if self.trees.is_empty() {
            return Err("a regressor has no tree".into());
        }
        self.trees.iter().try_for_each(|t| t.validate(n_features, n_outputs))
    }
}

impl Regressor for Forest {
    fn n_features(&self) -> usize {
        self.n_features
    }

    fn n_outputs(&self) -> usize {
        self.n_outputs
    }

    fn predict_into(&self, x: &[f64], out: &mut [f64]) {
        self.predict_bound_into(x, out, 0.0);
    }
}
