//! One multi-output regression tree: fit (CART or randomised splits) and predict.

use serde::{Deserialize, Serialize};

use super::Rows;
use crate::rng::Rng;

/// Marks a leaf in [`Node::feature`].
const LEAF: u32 = u32::MAX;

/// A node. Internal: go `left` when `x[feature] <= threshold`. Leaf
/// (`feature == LEAF`): the outputs are `values[left .. left + n_outputs]`.
/// Children always come after their parent, which [`Tree::validate`] checks
/// so that a loaded tree cannot loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct Node {
    feature: u32,
    threshold: f64,
    left: u32,
    right: u32,
}

/// A fitted regression tree with `n_outputs` outputs per leaf.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    nodes: Vec<Node>,
    /// Leaf outputs, stored in single precision: the Q-values and policies
    /// need no more, and the model file and the prediction loop halve.
    values: Vec<f32>,
}

/// How a node picks its split.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Splitter {
    /// Exact best threshold over every feature.
    Best,
    /// Best of `candidates` uniform random thresholds on random features.
    Random { candidates: usize },
}

/// Everything a fit reads, shared by the nodes.
pub(crate) struct FitInput<'a> {
    pub x: Rows<'a>,
    pub y: Rows<'a>,
    /// Per-output weight in the split score (1 / variance of the output).
    pub weights: &'a [f64],
    pub min_leaf: usize,
    pub max_depth: usize,
    pub splitter: Splitter,
}

struct Split {
    feature: usize,
    threshold: f64,
    gain: f64,
    /// Output sums of the rows going left.
    left: Vec<f64>,
}

/// Reusable buffers of one tree's fit.
struct Scratch {
    /// Candidate splits of the random splitter: (feature, threshold).
    candidates: Vec<(usize, f64)>,
    /// Their left sums, `candidates x m`, and left counts.
    left: Vec<f64>,
    n_left: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    order: Vec<(f64, u32)>,
    features: Vec<usize>,
}

impl Tree {
    /// Fits a tree on all rows of `input`.
    pub(crate) fn fit(input: &FitInput<'_>, rng: &mut Rng) -> Tree {
        let n = input.x.len();
        let (d, m) = (input.x.cols, input.y.cols);
        let mut tree = Tree {
            nodes: vec![Node {
                feature: LEAF,
                threshold: 0.0,
                left: 0,
                right: 0,
            }],
            values: Vec::new(),
        };
        let mut idx: Vec<u32> = (0..n as u32).collect();
        let mut scratch = Scratch {
            candidates: Vec::new(),
            left: Vec::new(),
            n_left: Vec::new(),
            lo: vec![0.0; d],
            hi: vec![0.0; d],
            order: Vec::with_capacity(n),
            features: (0..d).collect(),
        };
        // Depth-first with an explicit stack of (node, lo, hi, depth); the
        // output sums of each pending node sit on `sums`, in the same order,
        // handed down from the parent's split so no node re-sums its rows.
        let mut stack = vec![(0usize, 0usize, n, 0usize)];
        let mut sums = vec![0.0; m];
        for &r in &idx {
            sums.iter_mut().zip(input.y.row(r as usize)).for_each(|(o, v)| *o += v);
        }
        while let Some((node, lo, hi, depth)) = stack.pop() {
            let sum: Vec<f64> = sums.split_off(sums.len() - m);
            let rows = &mut idx[lo..hi];
            let split = if hi - lo >= 2 * input.min_leaf && (input.max_depth == 0 || depth < input.max_depth) {
                find_split(input, rows, &sum, rng, &mut scratch)
            } else {
                None
            };
            match split {
                Some(s) => {
                    let mid = lo + partition(input.x, rows, s.feature, s.threshold);
                    let left = tree.nodes.len();
                    let blank = tree.nodes[node];
                    tree.nodes.push(blank);
                    tree.nodes.push(blank);
                    tree.nodes[node] = Node {
                        feature: s.feature as u32,
                        threshold: s.threshold,
                        left: left as u32,
                        right: left as u32 + 1,
                    };
                    stack.push((left + 1, mid, hi, depth + 1));
                    sums.extend(sum.iter().zip(&s.left).map(|(t, l)| t - l));
                    stack.push((left, lo, mid, depth + 1));
                    sums.extend_from_slice(&s.left);
                }
                None => {
                    let offset = tree.values.len();
                    let inv = 1.0 / (hi - lo) as f64;
                    tree.values.extend(sum.iter().map(|v| (v * inv) as f32));
                    tree.nodes[node].left = offset as u32;
                }
            }
        }
        tree
    }

    /// Adds this tree's outputs for row `x` to `out` (`out.len() == n_outputs`).
    #[inline]
    pub fn add_into(&self, x: &[f64], out: &mut [f64]) {
        self.add_range_into(x, 0, out);
    }

    /// Adds outputs `offset..offset + out.len()` of this tree for row `x` to
    /// `out` (the range must lie within the outputs).
    #[inline]
    pub fn add_range_into(&self, x: &[f64], offset: usize, out: &mut [f64]) {
        let v = self.values_at(self.leaf_of(x) + offset, out.len());
        out.iter_mut().zip(v).for_each(|(o, v)| *o += *v as f64);
    }

    /// Adds the squares of this tree's odd outputs for row `x` to the odd
    /// places of `out` (`out.len() == n_outputs`; the even places are left).
    #[inline]
    pub(crate) fn add_squares_into(&self, x: &[f64], out: &mut [f64]) {
        let v = self.values_at(self.leaf_of(x), out.len());
        out.iter_mut()
            .zip(v)
            .skip(1)
            .step_by(2)
            .for_each(|(o, v)| *o += (*v as f64).powi(2));
    }

    /// Where the outputs of the leaf holding row `x` start in `values`.
    #[inline]
    fn leaf_of(&self, x: &[f64]) -> usize {
        let mut i = 0usize;
        loop {
            match self.step(i, x) {
                Ok(next) => i = next,
                Err(offset) => return offset,
            }
        }
    }

    /// One step down from node `i` for row `x`: `Ok(child)`, or at a leaf
    /// `Err(offset)`, where its outputs start in `values`.
    #[inline]
    pub(crate) fn step(&self, i: usize, x: &[f64]) -> Result<usize, usize> {
        let node = &self.nodes[i];
        if node.feature == LEAF {
            return Err(node.left as usize);
        }
        Ok(if x[node.feature as usize] <= node.threshold {
            node.left as usize
        } else {
            node.right as usize
        })
    }

    /// The leaf outputs starting at `offset` (from [`Tree::step`]), `len` of them.
    #[inline]
    pub(crate) fn values_at(&self, offset: usize, len: usize) -> &[f32] {
        &self.values[offset..offset + len]
    }

    /// Every leaf's outputs, leaf after leaf (`n_outputs` values each).
    pub(crate) fn leaf_values(&self) -> &[f32] {
        &self.values
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Checks the structure of a tree read from a file: children after their
    /// parent and in range, features in range, leaf values in range, finite
    /// thresholds and values.
    pub(crate) fn validate(&self, n_features: usize, n_outputs: usize) -> Result<(), String> {
        if self.nodes.is_empty() {
            return Err("a tree has no node".into());
        }
        for (i, n) in self.nodes.iter().enumerate() {
            if n.feature == LEAF {
                let end = n.left as usize + n_outputs;
                if end > self.values.len() {
                    return Err(format!("leaf {i} points past the leaf values"));
                }
            } else {
                let ok = (n.feature as usize) < n_features
                    && n.threshold.is_finite()
                    && (n.left as usize) > i
                    && (n.right as usize) > i
                    && (n.left as usize) < self.nodes.len()
                    && (n.right as usize) < self.nodes.len();
                if !ok {
                    return Err(format!("node {i} is malformed"));
                }
            }
        }
        if self.values.iter().any(|v| !v.is_finite()) {
            return Err("a leaf value is not finite".into());
        }
        Ok(())
    }
}

/// Variance reduction (times n) of a split, up to the constant parent term.
#[inline]
fn score(weights: &[f64], left: &[f64], sum: &[f64], n_left: usize, n: usize) -> f64 {
    let (nl, nr) = (n_left as f64, (n - n_left) as f64);
    let mut s = 0.0;
    for j in 0..left.len() {
        let r = sum[j] - left[j];
        s += weights[j] * (left[j] * left[j] / nl + r * r / nr);
    }
    s
}

fn find_split(input: &FitInput<'_>, rows: &[u32], sum: &[f64], rng: &mut Rng, s: &mut Scratch) -> Option<Split> {
    let n = rows.len() as f64;
    let parent: f64 = (0..sum.len()).map(|j| input.weights[j] * sum[j] * sum[j] / n).sum();
    let best = match input.splitter {
        Splitter::Best => best_exact(input, rows, sum, s),
        Splitter::Random { candidates } => best_random(input, rows, sum, rng, s, candidates),
    }?;
    // A split must reduce the error by more than rounding noise; a pure node
    // (all targets equal) gains nothing and becomes a leaf here.
    let tol = 1e-12 * (1.0 + parent.abs());
    (best.gain - parent > tol).then_some(best)
}

fn best_exact(input: &FitInput<'_>, rows: &[u32], sum: &[f64], s: &mut Scratch) -> Option<Split> {
    let n = rows.len();
    let m = sum.len();
    let min_leaf = input.min_leaf;
    let mut best: Option<Split> = None;
    let mut left = vec![0.0; m];
    for f in 0..input.x.cols {
        s.order.clear();
        s.order.extend(rows.iter().map(|&r| (input.x.row(r as usize)[f], r)));
        s.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        if s.order[0].0 == s.order[n - 1].0 {
            continue;
        }
        left.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n - 1 {
            let (xv, r) = s.order[i];
            left.iter_mut().zip(input.y.row(r as usize)).for_each(|(o, v)| *o += v);
            let n_left = i + 1;
            let next = s.order[i + 1].0;
            if n_left < min_leaf || n - n_left < min_leaf || xv == next {
                continue;
            }
            let g = score(input.weights, &left, sum, n_left, n);
            if best.as_ref().is_none_or(|b| g > b.gain) {
                let mut threshold = xv + (next - xv) / 2.0;
                if threshold >= next {
                    threshold = xv; // adjacent floats: split at the left value
                }
                best = Some(Split {
                    feature: f,
                    threshold,
                    gain: g,
                    left: left.clone(),
                });
            }
        }
    }
    best
}

/// Extra-trees: draw the candidate splits (a uniform threshold in the node's
/// range of a random non-constant feature, one per feature by default), then
/// score them all in a single pass over the node's rows.
fn best_random(
    input: &FitInput<'_>,
    rows: &[u32],
    sum: &[f64],
    rng: &mut Rng,
    s: &mut Scratch,
    candidates: usize,
) -> Option<Split> {
    let d = input.x.cols;
    let m = sum.len();
    s.lo.iter_mut().for_each(|v| *v = f64::INFINITY);
    s.hi.iter_mut().for_each(|v| *v = f64::NEG_INFINITY);
    for &r in rows {
        for (f, &v) in input.x.row(r as usize).iter().enumerate() {
            s.lo[f] = s.lo[f].min(v);
            s.hi[f] = s.hi[f].max(v);
        }
    }
    for i in (1..d).rev() {
        s.features.swap(i, rng.below(i + 1));
    }
    let open: Vec<usize> = s.features.iter().copied().filter(|&f| s.lo[f] < s.hi[f]).collect();
    if open.is_empty() {
        return None;
    }
    let k = if candidates == 0 { d } else { candidates };
    s.candidates.clear();
    for c in 0..k {
        let f = open[c % open.len()];
        let mut t = rng.uniform_in(s.lo[f], s.hi[f]);
        if t >= s.hi[f] {
            t = s.lo[f];
        }
        s.candidates.push((f, t));
    }
    s.left.clear();
    s.left.resize(k * m, 0.0);
    s.n_left.clear();
    s.n_left.resize(k, 0);
    for &r in rows {
        let x = input.x.row(r as usize);
        let y = input.y.row(r as usize);
        for (c, &(f, t)) in s.candidates.iter().enumerate() {
            if x[f] <= t {
                s.n_left[c] += 1;
                s.left[c * m..(c + 1) * m].iter_mut().zip(y).for_each(|(o, v)| *o += v);
            }
        }
    }
    let n = rows.len();
    let mut best: Option<(usize, f64)> = None;
    for c in 0..k {
        let nl = s.n_left[c];
        if nl < input.min_leaf || n - nl < input.min_leaf {
            continue;
        }
        let g = score(input.weights, &s.left[c * m..(c + 1) * m], sum, nl, n);
        if best.is_none_or(|b| g > b.1) {
            best = Some((c, g));
        }
    }
    best.map(|(c, gain)| Split {
        feature: s.candidates[c].0,
        threshold: s.candidates[c].1,
        gain,
        left: s.left[c * m..(c + 1) * m].to_vec(),
    })
}

/// Moves the rows going left to the front; returns how many there are.
fn partition(x: Rows<'_>, rows: &mut [u32], feature: usize, threshold: f64) -> usize {
    let mut mid = 0;
    for i in 0..rows.len() {
        if x.row(rows[i] as usize)[feature] <= threshold {
            rows.swap(i, mid);
            mid += 1;
        }
    }
    mid
}
