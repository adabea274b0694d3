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
    values: Vec<f64>,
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
}

/// Reusable buffers of one tree's fit.
struct Scratch {
    sum: Vec<f64>,
    left: Vec<f64>,
    order: Vec<(f64, u32)>,
    features: Vec<usize>,
}

impl Tree {
    /// Fits a tree on all rows of `input`.
    pub(crate) fn fit(input: &FitInput<'_>, rng: &mut Rng) -> Tree {
        let n = input.x.len();
        let m = input.y.cols;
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
            sum: vec![0.0; m],
            left: vec![0.0; m],
            order: Vec::with_capacity(n),
            features: (0..input.x.cols).collect(),
        };
        // Depth-first, explicit stack: (node, lo, hi, depth).
        let mut stack = vec![(0usize, 0usize, n, 0usize)];
        while let Some((node, lo, hi, depth)) = stack.pop() {
            let rows = &mut idx[lo..hi];
            let split = if hi - lo >= 2 * input.min_leaf
                && (input.max_depth == 0 || depth < input.max_depth)
                && !is_pure(input.y, rows)
            {
                find_split(input, rows, rng, &mut scratch)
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
                    stack.push((left, lo, mid, depth + 1));
                }
                None => {
                    let offset = tree.values.len();
                    mean_into(input.y, rows, &mut scratch.sum);
                    tree.values.extend_from_slice(&scratch.sum);
                    tree.nodes[node].left = offset as u32;
                }
            }
        }
        tree
    }

    /// Adds this tree's outputs for row `x` to `out` (`out.len() == n_outputs`).
    #[inline]
    pub fn add_into(&self, x: &[f64], out: &mut [f64]) {
        let mut i = 0usize;
        loop {
            let node = &self.nodes[i];
            if node.feature == LEAF {
                let v = &self.values[node.left as usize..node.left as usize + out.len()];
                out.iter_mut().zip(v).for_each(|(o, v)| *o += v);
                return;
            }
            i = if x[node.feature as usize] <= node.threshold {
                node.left as usize
            } else {
                node.right as usize
            };
        }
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

fn is_pure(y: Rows<'_>, rows: &[u32]) -> bool {
    let first = y.row(rows[0] as usize);
    rows[1..].iter().all(|&r| {
        y.row(r as usize)
            .iter()
            .zip(first)
            .all(|(a, b)| (a - b).abs() <= 1e-12 * (1.0 + b.abs()))
    })
}

fn mean_into(y: Rows<'_>, rows: &[u32], out: &mut [f64]) {
    out.iter_mut().for_each(|o| *o = 0.0);
    for &r in rows {
        out.iter_mut().zip(y.row(r as usize)).for_each(|(o, v)| *o += v);
    }
    let inv = 1.0 / rows.len() as f64;
    out.iter_mut().for_each(|o| *o *= inv);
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

fn find_split(input: &FitInput<'_>, rows: &[u32], rng: &mut Rng, s: &mut Scratch) -> Option<Split> {
    let n = rows.len();
    let y = input.y;
    s.sum.iter_mut().for_each(|v| *v = 0.0);
    for &r in rows {
        s.sum.iter_mut().zip(y.row(r as usize)).for_each(|(o, v)| *o += v);
    }
    let parent: f64 = (0..s.sum.len())
        .map(|j| input.weights[j] * s.sum[j] * s.sum[j] / n as f64)
        .sum();
    let best = match input.splitter {
        Splitter::Best => best_exact(input, rows, s),
        Splitter::Random { candidates } => best_random(input, rows, rng, s, candidates),
    }?;
    let gain = best.gain - parent;
    // A split must reduce the error by more than rounding noise.
    let tol = 1e-12 * (1.0 + parent.abs());
    (gain > tol).then_some(Split { gain, ..best })
}

fn best_exact(input: &FitInput<'_>, rows: &[u32], s: &mut Scratch) -> Option<Split> {
    let n = rows.len();
    let min_leaf = input.min_leaf;
    let mut best: Option<Split> = None;
    for f in 0..input.x.cols {
        s.order.clear();
        s.order.extend(rows.iter().map(|&r| (input.x.row(r as usize)[f], r)));
        s.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        if s.order[0].0 == s.order[n - 1].0 {
            continue;
        }
        s.left.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n - 1 {
            let (xv, r) = s.order[i];
            s.left
                .iter_mut()
                .zip(input.y.row(r as usize))
                .for_each(|(o, v)| *o += v);
            let n_left = i + 1;
            let next = s.order[i + 1].0;
            if n_left < min_leaf || n - n_left < min_leaf || xv == next {
                continue;
            }
            let g = score(input.weights, &s.left, &s.sum, n_left, n);
            if best.as_ref().is_none_or(|b| g > b.gain) {
                let mut threshold = xv + (next - xv) / 2.0;
                if threshold >= next {
                    threshold = xv; // adjacent floats: split at the left value
                }
                best = Some(Split {
                    feature: f,
                    threshold,
                    gain: g,
                });
            }
        }
    }
    best
}

fn best_random(input: &FitInput<'_>, rows: &[u32], rng: &mut Rng, s: &mut Scratch, candidates: usize) -> Option<Split> {
    let n = rows.len();
    let d = input.x.cols;
    let k = if candidates == 0 { d } else { candidates };
    let mut best: Option<Split> = None;
    // Features are visited in a random order; each candidate takes the next
    // non-constant one (wrapping around when k > d).
    for i in (1..d).rev() {
        s.features.swap(i, rng.below(i + 1));
    }
    let mut drawn = 0;
    let mut constant = 0;
    let mut pos = 0;
    while drawn < k && constant < d {
        let f = s.features[pos % d];
        pos += 1;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &r in rows {
            let v = input.x.row(r as usize)[f];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if lo >= hi {
            constant += 1;
            continue;
        }
        constant = 0;
        drawn += 1;
        let mut threshold = rng.uniform_in(lo, hi);
        if threshold >= hi {
            threshold = lo;
        }
        s.left.iter_mut().for_each(|v| *v = 0.0);
        let mut n_left = 0;
        for &r in rows {
            if input.x.row(r as usize)[f] <= threshold {
                n_left += 1;
                s.left
                    .iter_mut()
                    .zip(input.y.row(r as usize))
                    .for_each(|(o, v)| *o += v);
            }
        }
        if n_left < input.min_leaf || n - n_left < input.min_leaf {
            continue;
        }
        let g = score(input.weights, &s.left, &s.sum, n_left, n);
        if best.as_ref().is_none_or(|b| g > b.gain) {
            best = Some(Split {
                feature: f,
                threshold,
                gain: g,
            });
        }
    }
    best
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
