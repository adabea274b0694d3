//! One multi-output regression tree: fit (CART or randomised splits) and predict.

use serde::{Deserialize, Serialize};

use std::ops::Range;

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
    /// The leaves' linear trends, when the tree was grown with them
    /// ([`FitInput::trends`]; empty otherwise): per leaf, in leaf order, a
    /// block of `3d + m(d + 2)` values (the centre of its rows, the low and
    /// the high corner of their box, the slopes, output after output, then
    /// each output's lowest and highest target among the rows).
    /// Not in the tree's own encoding: a model file carries them apart
    /// (format 5), so that every older file still reads.
    #[serde(skip)]
    trends: Vec<f32>,
}

/// The ridge penalty of a leaf's trend, as a share of each centred
/// feature's own sum of squares: a slope is shrunk by 1 / (1 + 0.1) where
/// the features are uncorrelated, so that a leaf of a few rows does not
/// take its noise for a trend.
pub const TREND_RIDGE: f64 = 0.1;

/// The values of one leaf's trend block for `d` inputs and `m` outputs.
pub(crate) fn trend_len(d: usize, m: usize) -> usize {
    3 * d + m * (d + 2)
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
    /// Leaves per tree at most, 0 for no cap.
    pub max_leaves: usize,
    /// Each leaf also keeps the linear trend of its rows ([`Tree::add_trend_into`]).
    pub trends: bool,
    /// A tree whose rows (inputs and targets) take a number of bytes in
    /// this range, counted in double precision, grows on a copy of them
    /// kept in node order ([`Copied`]), its targets in single precision.
    pub copy_bytes: std::ops::RangeInclusive<usize>,
}

struct Split {
    feature: usize,
    threshold: f64,
    /// The children's score while splits are compared; once chosen (by
    /// `find_split`), how much the split lowers the node's weighted
    /// squared error.
    gain: f64,
    /// Output sums of the rows going left and right: one of them added
    /// row by row, the other the node's sums less it.
    left: Vec<f64>,
    right: Vec<f64>,
}

/// Reusable buffers of one tree's fit.
struct Scratch {
    /// Candidate splits of the random splitter: (feature, threshold).
    candidates: Vec<(usize, f64)>,
    /// Their left and right sums, `candidates x m`, and left counts.
    left: Vec<f64>,
    right: Vec<f64>,
    n_left: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    order: Vec<(f64, u32)>,
    features: Vec<usize>,
    /// The positions of a candidate's rows, of at most [`GATHER`] rows at
    /// a time: those going left from the front, those going right from
    /// the back.
    going: Vec<u32>,
}

impl Tree {
    /// Fits a tree on all rows of `input`.
    pub(crate) fn fit(input: &FitInput<'_>, rng: &mut Rng) -> Tree {
        Tree::fit_on(input, (0..input.x.len() as u32).collect(), rng)
    }

    /// Fits a tree on the rows `idx` of `input` (distinct, increasing). A
    /// sample of the rows is copied whenever it is no larger than the copied
    /// range's top: its rows lie scattered over all of them, out of the
    /// caches however few they are.
    pub(crate) fn fit_on(input: &FitInput<'_>, idx: Vec<u32>, rng: &mut Rng) -> Tree {
        let n = idx.len();
        let (d, m) = (input.x.cols, input.y.cols);
        let all = n == input.x.len();
        let bytes = n.saturating_mul(d + m).saturating_mul(8);
        if input.copy_bytes.contains(&bytes) || (!all && bytes <= *input.copy_bytes.end()) {
            let rows = Copied {
                x: match all {
                    true => input.x.data.to_vec(),
                    false => idx.iter().flat_map(|&i| input.x.row(i as usize)).copied().collect(),
                },
                y: match all {
                    true => input.y.data.iter().map(|&v| v as f32).collect(),
                    false => idx
                        .iter()
                        .flat_map(|&i| input.y.row(i as usize))
                        .map(|&v| v as f32)
                        .collect(),
                },
                n,
                d,
                m,
            };
            Growth::new(input, rows).grow(rng)
        } else {
            // Rows too many to copy: each is a scattered read of its
            // targets (a kilobyte for π and b), so the split scores read
            // each candidate's smaller side only.
            let rows = Indexed {
                x: input.x,
                y: input.y,
                idx,
                smaller_side: bytes > *input.copy_bytes.end(),
            };
            Growth::new(input, rows).grow(rng)
        }
    }

    /// Replaces the leaf values, `scored` outputs each, by the means of the
    /// `y` rows (as many as `x`, the rows the tree was grown on) that reach
    /// each leaf, every output of `y`.
    pub(crate) fn refit_leaves(&mut self, x: Rows<'_>, y: Rows<'_>, scored: usize) {
        let m = y.cols;
        let leaves = self.values.len() / scored;
        let mut sums = vec![0.0f64; leaves * m];
        let mut counts = vec![0usize; leaves];
        for i in 0..x.len() {
            let slot = self.leaf_of(x.row(i)) / scored;
            counts[slot] += 1;
            sums[slot * m..(slot + 1) * m]
                .iter_mut()
                .zip(y.row(i))
                .for_each(|(o, v)| *o += v);
        }
        for node in self.nodes.iter_mut().filter(|n| n.feature == LEAF) {
            node.left = (node.left as usize / scored * m) as u32;
        }
        // The trends were the old targets'.
        self.trends.clear();
        self.values = sums
            .chunks_exact(m)
            .zip(&counts)
            .flat_map(|(s, &c)| {
                // Every leaf holds at least one of the rows it was grown on.
                let inv = 1.0 / c.max(1) as f64;
                s.iter().map(move |v| (v * inv) as f32)
            })
            .collect();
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

    /// Adds this tree's outputs for row `x` to `out` (`n_outputs` of them,
    /// for `d` inputs), each leaf's mean plus its trend at `x`: the row
    /// clamped to the box of the leaf's rows and each output to the range
    /// of their targets, so that no trend runs past the rows that fitted
    /// it. Without trends, [`Tree::add_into`].
    pub(crate) fn add_trend_into(&self, x: &[f64], d: usize, out: &mut [f64]) {
        let m = out.len();
        let leaf = self.leaf_of(x);
        let v = self.values_at(leaf, m);
        if self.trends.is_empty() {
            out.iter_mut().zip(v).for_each(|(o, v)| *o += *v as f64);
            return;
        }
        let block = &self.trends[leaf / m * trend_len(d, m)..][..trend_len(d, m)];
        let (centre, rest) = block.split_at(d);
        let (low, rest) = rest.split_at(d);
        let (high, rest) = rest.split_at(d);
        let (slopes, range) = rest.split_at(m * d);
        for (j, (o, s)) in out.iter_mut().zip(slopes.chunks_exact(d)).enumerate() {
            let mut value = f64::from(v[j]);
            for f in 0..d {
                let at = x[f].clamp(f64::from(low[f]), f64::from(high[f]));
                value += f64::from(s[f]) * (at - f64::from(centre[f]));
            }
            *o += value.clamp(f64::from(range[j]), f64::from(range[m + j]));
        }
    }

    /// The leaves' trends (empty without them), leaf after leaf.
    pub(crate) fn trends(&self) -> &[f32] {
        &self.trends
    }

    /// Sets the leaves' trends read from a model file; [`Tree::validate`]
    /// checks them.
    pub(crate) fn set_trends(&mut self, trends: Vec<f32>) {
        self.trends = trends;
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
        let leaves = self.values.len() / n_outputs.max(1);
        let want = leaves * trend_len(n_features, n_outputs);
        // A leaf's trend block is found from its offset: whole leaves only.
        let aligned = self.values.len().is_multiple_of(n_outputs.max(1))
            && self
                .nodes
                .iter()
                .all(|n| n.feature != LEAF || (n.left as usize).is_multiple_of(n_outputs.max(1)));
        if !self.trends.is_empty() && !aligned {
            return Err("a tree with trends has leaf values out of step with its outputs".into());
        }
        if !self.trends.is_empty() && self.trends.len() != want {
            return Err(format!(
                "a tree's trends hold {} values, expected {want} ({leaves} leaves)",
                self.trends.len()
            ));
        }
        if self.trends.iter().any(|v| !v.is_finite()) {
            return Err("a leaf trend is not finite".into());
        }
        // Every low corner at or below its high one: the clamps need it.
        let (d, m) = (n_features, n_outputs);
        for block in self.trends.chunks_exact(trend_len(d, m).max(1)) {
            let ordered = |lo: &[f32], hi: &[f32]| lo.iter().zip(hi).all(|(l, h)| l <= h);
            let targets = &block[3 * d + m * d..];
            if !ordered(&block[d..2 * d], &block[2 * d..3 * d]) || !ordered(&targets[..m], &targets[m..]) {
                return Err("a leaf trend's box or range is inverted".into());
            }
        }
        Ok(())
    }
}

/// Where a growing tree reads its rows: position `i` is a row of the node
/// whose range holds `i`; a split moves its left rows before its right ones.
trait Layout {
    fn len(&self) -> usize;
    /// Inputs of the row at position `i`.
    fn x(&self, i: usize) -> &[f64];
    /// Adds the targets of the row at position `i` to `out`.
    fn add_y(&self, i: usize, out: &mut [f64]);
    fn swap(&mut self, i: usize, j: usize);
    /// Whether the split scores add each candidate's smaller side (and
    /// take the other's sums as the node's less those) instead of its left
    /// side always: half the rows on average, and other roundings.
    fn smaller_side(&self) -> bool {
        false
    }
}

/// The fit's rows read through row indices, which splits permute: no
/// copy, but each row is a scattered read.
struct Indexed<'a> {
    x: Rows<'a>,
    y: Rows<'a>,
    idx: Vec<u32>,
    smaller_side: bool,
}

impl Layout for Indexed<'_> {
    fn len(&self) -> usize {
        self.idx.len()
    }

    #[inline]
    fn x(&self, i: usize) -> &[f64] {
        self.x.row(self.idx[i] as usize)
    }

    #[inline]
    fn add_y(&self, i: usize, out: &mut [f64]) {
        out.iter_mut()
            .zip(self.y.row(self.idx[i] as usize))
            .for_each(|(o, v)| *o += v);
    }

    #[inline]
    fn swap(&mut self, i: usize, j: usize) {
        self.idx.swap(i, j);
    }

    fn smaller_side(&self) -> bool {
        self.smaller_side
    }
}

/// A copy of the rows that splits permute in place: a node's rows are
/// contiguous in memory, so the split scores read them as a stream (they
/// waited on scattered reads of the targets for most of a large fit).
/// The targets are copied in single precision, as the leaves keep them,
/// which halves the bytes the scores stream; their sums stay double.
struct Copied {
    x: Vec<f64>,
    y: Vec<f32>,
    n: usize,
    d: usize,
    m: usize,
}

impl Layout for Copied {
    fn len(&self) -> usize {
        self.n
    }

    #[inline]
    fn x(&self, i: usize) -> &[f64] {
        &self.x[i * self.d..(i + 1) * self.d]
    }

    #[inline]
    fn add_y(&self, i: usize, out: &mut [f64]) {
        out.iter_mut()
            .zip(&self.y[i * self.m..(i + 1) * self.m])
            .for_each(|(o, v)| *o += f64::from(*v));
    }

    #[inline]
    fn swap(&mut self, i: usize, j: usize) {
        if i != j {
            swap_rows(&mut self.x, self.d, i, j);
            swap_rows(&mut self.y, self.m, i, j);
        }
    }
}

/// Swaps rows `i` and `j` (`i != j`) of a row-major matrix of `width` columns.
#[inline]
fn swap_rows<T>(data: &mut [T], width: usize, i: usize, j: usize) {
    let (a, b) = (i.min(j), i.max(j));
    let (head, tail) = data.split_at_mut(b * width);
    head[a * width..(a + 1) * width].swap_with_slice(&mut tail[..width]);
}

/// A tree being grown: its nodes so far, its rows (each node's a
/// contiguous range of positions) and the split search's buffers.
struct Growth<'a, 'b, L> {
    input: &'b FitInput<'a>,
    tree: Tree,
    rows: L,
    scratch: Scratch,
}

/// A node of a best-first growth waiting for its split: its rows
/// `lo..hi`, depth, output sums and best split.
struct Open {
    node: usize,
    lo: usize,
    hi: usize,
    depth: usize,
    sum: Vec<f64>,
    split: Split,
}

/// Orders the open nodes by gain, then the older node first: a total,
/// deterministic order.
struct ByGain(Open);

impl PartialEq for ByGain {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}

impl Eq for ByGain {}

impl PartialOrd for ByGain {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for ByGain {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0
            .split
            .gain
            .total_cmp(&other.0.split.gain)
            .then(other.0.node.cmp(&self.0.node))
    }
}

impl<'a, 'b, L: Layout> Growth<'a, 'b, L> {
    fn new(input: &'b FitInput<'a>, rows: L) -> Self {
        let d = input.x.cols;
        Growth {
            input,
            tree: Tree {
                nodes: vec![Node {
                    feature: LEAF,
                    threshold: 0.0,
                    left: 0,
                    right: 0,
                }],
                values: Vec::new(),
                trends: Vec::new(),
            },
            scratch: Scratch {
                candidates: Vec::new(),
                left: Vec::new(),
                right: Vec::new(),
                n_left: Vec::new(),
                lo: vec![0.0; d],
                hi: vec![0.0; d],
                order: Vec::with_capacity(rows.len()),
                features: (0..d).collect(),
                going: Vec::new(),
            },
            rows,
        }
    }

    /// Grows the tree on every row.
    fn grow(mut self, rng: &mut Rng) -> Tree {
        let (n, m) = (self.rows.len(), self.input.y.cols);
        let mut sum = vec![0.0; m];
        for i in 0..n {
            self.rows.add_y(i, &mut sum);
        }
        // Leaves of at least `min_leaf` rows: at most n / min_leaf of them,
        // and at most 2^max_depth; a cap above either never binds, and the
        // tree grows depth first.
        let (max_leaves, max_depth) = (self.input.max_leaves, self.input.max_depth);
        let depth_bound = (max_depth > 0 && max_depth < usize::BITS as usize).then(|| 1usize << max_depth);
        let most = depth_bound.map_or(n / self.input.min_leaf.max(1), |b| {
            b.min(n / self.input.min_leaf.max(1))
        });
        if max_leaves > 0 && most > max_leaves {
            self.best_first(sum, rng);
        } else {
            self.depth_first(sum, rng);
        }
        self.tree
    }

    /// The best split of the node with rows `lo..hi`, if it may and should split.
    fn split_of(&mut self, lo: usize, hi: usize, depth: usize, sum: &[f64], rng: &mut Rng) -> Option<Split> {
        let input = self.input;
        if hi - lo >= input.min_leaf.saturating_mul(2) && (input.max_depth == 0 || depth < input.max_depth) {
            find_split(input, &self.rows, lo..hi, sum, rng, &mut self.scratch)
        } else {
            None
        }
    }

    /// Turns `node` into an inner node with `split`: partitions its rows and
    /// appends its two children. Returns (left child, the rows' middle).
    fn apply(&mut self, node: usize, lo: usize, hi: usize, split: &Split) -> (usize, usize) {
        let mid = partition(&mut self.rows, lo..hi, split.feature, split.threshold);
        let left = self.tree.nodes.len();
        let blank = self.tree.nodes[node];
        self.tree.nodes.push(blank);
        self.tree.nodes.push(blank);
        self.tree.nodes[node] = Node {
            feature: split.feature as u32,
            threshold: split.threshold,
            left: left as u32,
            right: left as u32 + 1,
        };
        (left, mid)
    }

    /// Makes `node` a leaf holding the mean of its rows `lo..hi` (and,
    /// with trends, their trend).
    fn leaf(&mut self, node: usize, sum: &[f64], lo: usize, hi: usize) {
        let offset = self.tree.values.len();
        let inv = 1.0 / (hi - lo) as f64;
        self.tree.values.extend(sum.iter().map(|v| (v * inv) as f32));
        self.tree.nodes[node].left = offset as u32;
        if self.input.trends {
            let block = trend(&self.rows, lo..hi, self.input.x.cols, sum.len(), TREND_RIDGE);
            self.tree.trends.extend(block.iter().map(|&v| v as f32));
        }
    }

    /// Splits every node that can, depth first, left before right.
    fn depth_first(&mut self, sum: Vec<f64>, rng: &mut Rng) {
        let m = sum.len();
        // An explicit stack of (node, lo, hi, depth); the output sums of each
        // pending node sit on `sums`, in the same order, handed down from the
        // parent's split so no node re-sums its rows.
        let mut stack = vec![(0usize, 0usize, self.rows.len(), 0usize)];
        let mut sums = sum;
        while let Some((node, lo, hi, depth)) = stack.pop() {
            let sum: Vec<f64> = sums.split_off(sums.len() - m);
            match self.split_of(lo, hi, depth, &sum, rng) {
                Some(s) => {
                    let (left, mid) = self.apply(node, lo, hi, &s);
                    stack.push((left + 1, mid, hi, depth + 1));
                    sums.extend_from_slice(&s.right);
                    stack.push((left, lo, mid, depth + 1));
                    sums.extend_from_slice(&s.left);
                }
                None => self.leaf(node, &sum, lo, hi),
            }
        }
    }

    /// Splits, among the nodes that can, the one whose split lowers the
    /// error most, until the tree has `max_leaves` leaves.
    fn best_first(&mut self, sum: Vec<f64>, rng: &mut Rng) {
        let mut open = std::collections::BinaryHeap::new();
        let mut leaves = 1;
        let n = self.rows.len();
        self.consider(0, 0, n, 0, sum, rng, &mut open);
        while leaves < self.input.max_leaves {
            let Some(ByGain(o)) = open.pop() else { break };
            let (left, mid) = self.apply(o.node, o.lo, o.hi, &o.split);
            leaves += 1;
            self.consider(left, o.lo, mid, o.depth + 1, o.split.left, rng, &mut open);
            self.consider(left + 1, mid, o.hi, o.depth + 1, o.split.right, rng, &mut open);
        }
        for ByGain(o) in open.into_sorted_vec() {
            self.leaf(o.node, &o.sum, o.lo, o.hi);
        }
    }

    /// A new node of a best-first growth: open if it has a split, else a leaf.
    #[allow(clippy::too_many_arguments)]
    fn consider(
        &mut self,
        node: usize,
        lo: usize,
        hi: usize,
        depth: usize,
        sum: Vec<f64>,
        rng: &mut Rng,
        open: &mut std::collections::BinaryHeap<ByGain>,
    ) {
        match self.split_of(lo, hi, depth, &sum, rng) {
            Some(split) => open.push(ByGain(Open {
                node,
                lo,
                hi,
                depth,
                sum,
                split,
            })),
            None => self.leaf(node, &sum, lo, hi),
        }
    }
}

/// Variance reduction (times n) of a split, up to the constant parent term,
/// from its sides' sums.
#[inline]
fn score(weights: &[f64], left: &[f64], right: &[f64], n_left: usize, n: usize) -> f64 {
    let (nl, nr) = (n_left as f64, (n - n_left) as f64);
    let mut s = 0.0;
    for j in 0..left.len() {
        let (l, r) = (left[j], right[j]);
        s += weights[j] * (l * l / nl + r * r / nr);
    }
    s
}

fn find_split<L: Layout>(
    input: &FitInput<'_>,
    rows: &L,
    range: Range<usize>,
    sum: &[f64],
    rng: &mut Rng,
    s: &mut Scratch,
) -> Option<Split> {
    let n = range.len() as f64;
    let parent: f64 = (0..sum.len()).map(|j| input.weights[j] * sum[j] * sum[j] / n).sum();
    let best = match input.splitter {
        Splitter::Best => best_exact(input, rows, range, sum, s),
        Splitter::Random { candidates } => best_random(input, rows, range, sum, rng, s, candidates),
    }?;
    // A split must reduce the error by more than rounding noise; a pure node
    // (all targets equal) gains nothing and becomes a leaf here.
    let tol = 1e-12 * (1.0 + parent.abs());
    let gain = best.gain - parent;
    (gain > tol).then_some(Split { gain, ..best })
}

fn best_exact<L: Layout>(
    input: &FitInput<'_>,
    rows: &L,
    range: Range<usize>,
    sum: &[f64],
    s: &mut Scratch,
) -> Option<Split> {
    let n = range.len();
    let m = sum.len();
    let min_leaf = input.min_leaf;
    let mut best: Option<Split> = None;
    let (mut left, mut right) = (vec![0.0; m], vec![0.0; m]);
    for f in 0..input.x.cols {
        s.order.clear();
        s.order.extend(range.clone().map(|i| (rows.x(i)[f], i as u32)));
        s.order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        if s.order[0].0 == s.order[n - 1].0 {
            continue;
        }
        left.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n - 1 {
            let (xv, r) = s.order[i];
            rows.add_y(r as usize, &mut left);
            let n_left = i + 1;
            let next = s.order[i + 1].0;
            if n_left < min_leaf || n - n_left < min_leaf || xv == next {
                continue;
            }
            right
                .iter_mut()
                .zip(sum.iter().zip(&left))
                .for_each(|(r, (t, l))| *r = t - l);
            let g = score(input.weights, &left, &right, n_left, n);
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
                    right: right.clone(),
                });
            }
        }
    }
    best
}

/// Rows whose sides a split score finds before adding their targets.
const GATHER: usize = 4096;

/// Extra-trees: draw the candidate splits (a uniform threshold in the node's
/// range of a random non-constant feature, one per feature by default), then
/// score them all in a single pass over the node's rows.
fn best_random<L: Layout>(
    input: &FitInput<'_>,
    rows: &L,
    range: Range<usize>,
    sum: &[f64],
    rng: &mut Rng,
    s: &mut Scratch,
    candidates: usize,
) -> Option<Split> {
    let d = input.x.cols;
    let m = sum.len();
    s.lo.iter_mut().for_each(|v| *v = f64::INFINITY);
    s.hi.iter_mut().for_each(|v| *v = f64::NEG_INFINITY);
    for i in range.clone() {
        for (f, &v) in rows.x(i).iter().enumerate() {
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
    s.right.clear();
    s.right.resize(k * m, 0.0);
    s.n_left.clear();
    s.n_left.resize(k, 0);
    let n = range.len();
    // Each candidate adds the targets of its left side, row by row, and
    // takes the right side's sums as the node's less those; with
    // `smaller_side`, of its smaller side instead (about a quarter of the
    // node's rows on average instead of half), for which a node of more
    // than `GATHER` rows counts each candidate's left rows first.
    let smaller = rows.smaller_side();
    if smaller && n > GATHER {
        for i in range.clone() {
            let x = rows.x(i);
            for (c, &(f, t)) in s.candidates.iter().enumerate() {
                s.n_left[c] += usize::from(x[f] <= t);
            }
        }
    }
    // Per candidate, `GATHER` rows at a time: the positions of the rows,
    // those going left from the front of the buffer and those going right
    // from its back (no branch on the side to mispredict), then the added
    // side's targets in row order.
    s.going.resize(n.min(GATHER), 0);
    for (c, &(f, t)) in s.candidates.iter().enumerate() {
        let mut added_left = !smaller || n <= GATHER || 2 * s.n_left[c] <= n;
        let mut lo = range.start;
        let mut nl_all = 0;
        while lo < range.end {
            let hi = (lo + GATHER).min(range.end);
            let len = hi - lo;
            let going = &mut s.going[..len];
            let (mut nl, mut nr) = (0, 0);
            for i in lo..hi {
                let left = rows.x(i)[f] <= t;
                // Written at both ends, kept at one: the left count moves
                // on a left row, the right count on a right one.
                going[nl] = i as u32;
                going[len - 1 - nr] = i as u32;
                nl += usize::from(left);
                nr += usize::from(!left);
            }
            nl_all += nl;
            if smaller && n <= GATHER {
                // One chunk: the node itself, whose sides are now known.
                added_left = 2 * nl <= n;
            }
            if added_left {
                let acc = &mut s.left[c * m..(c + 1) * m];
                for &i in &going[..nl] {
                    rows.add_y(i as usize, acc);
                }
            } else {
                let acc = &mut s.right[c * m..(c + 1) * m];
                for &i in going[nl..].iter().rev() {
                    rows.add_y(i as usize, acc);
                }
            }
            lo = hi;
        }
        s.n_left[c] = nl_all;
        let (l, r) = (&mut s.left[c * m..(c + 1) * m], &mut s.right[c * m..(c + 1) * m]);
        if added_left {
            r.iter_mut()
                .zip(sum.iter().zip(l.iter()))
                .for_each(|(r, (t, l))| *r = t - l);
        } else {
            l.iter_mut()
                .zip(sum.iter().zip(r.iter()))
                .for_each(|(l, (t, r))| *l = t - r);
        }
    }
    let mut best: Option<(usize, f64)> = None;
    for c in 0..k {
        let nl = s.n_left[c];
        if nl < input.min_leaf || n - nl < input.min_leaf {
            continue;
        }
        let g = score(
            input.weights,
            &s.left[c * m..(c + 1) * m],
            &s.right[c * m..(c + 1) * m],
            nl,
            n,
        );
        if best.is_none_or(|b| g > b.1) {
            best = Some((c, g));
        }
    }
    best.map(|(c, gain)| Split {
        feature: s.candidates[c].0,
        threshold: s.candidates[c].1,
        gain,
        left: s.left[c * m..(c + 1) * m].to_vec(),
        right: s.right[c * m..(c + 1) * m].to_vec(),
    })
}

/// Moves the rows of `range` going left to its front; returns the position
/// of the first going right.
fn partition<L: Layout>(rows: &mut L, range: Range<usize>, feature: usize, threshold: f64) -> usize {
    let mut mid = range.start;
    for i in range {
        // A left row swaps with the first right one, a right row with
        // itself: the same order, and through indices no branch on the
        // side to mispredict (a copy still skips a row's swap with itself).
        let left = rows.x(i)[feature] <= threshold;
        rows.swap(i, std::hint::select_unpredictable(left, mid, i));
        mid += usize::from(left);
    }
    mid
}

/// The trend block of the rows `range` (`d` inputs, `m` outputs): their
/// centre, the low and high corners of their box, and the slopes of each
/// output's ridge regression on the centred inputs, the penalty `ridge`
/// times each input's own sum of squares (output-major, `m x d`), and the
/// lowest and highest target of each output. A leaf of fewer than
/// `2(d + 1)` rows gets slopes 0 (its mean), and so does an input constant
/// over the leaf's rows (a Lagrangian model's budget input in the feature
/// mode, always 0), the others' slopes fitted without it.
fn trend<L: Layout>(rows: &L, range: Range<usize>, d: usize, m: usize, ridge: f64) -> Vec<f64> {
    let n = range.len() as f64;
    let mut block = vec![0.0; trend_len(d, m)];
    let (centre, rest) = block.split_at_mut(d);
    let (low, rest) = rest.split_at_mut(d);
    let (high, rest) = rest.split_at_mut(d);
    let (slopes, targets) = rest.split_at_mut(m * d);
    low.fill(f64::INFINITY);
    high.fill(f64::NEG_INFINITY);
    targets[..m].fill(f64::INFINITY);
    targets[m..].fill(f64::NEG_INFINITY);
    let (mut mean, mut y) = (vec![0.0; m], vec![0.0; m]);
    for i in range.clone() {
        for (f, &v) in rows.x(i).iter().enumerate() {
            centre[f] += v;
            low[f] = low[f].min(v);
            high[f] = high[f].max(v);
        }
        y.fill(0.0);
        rows.add_y(i, &mut y);
        for (j, &v) in y.iter().enumerate() {
            mean[j] += v;
            targets[j] = targets[j].min(v);
            targets[m + j] = targets[m + j].max(v);
        }
    }
    centre.iter_mut().for_each(|c| *c /= n);
    mean.iter_mut().for_each(|v| *v /= n);
    if range.len() < 2 * (d + 1) {
        return block;
    }
    // The normal equations (X'X + ridge·diag(X'X)) B = X'Y on centred rows.
    let (mut gram, mut cross) = (vec![0.0; d * d], vec![0.0; d * m]);
    for i in range {
        let x = rows.x(i);
        y.fill(0.0);
        rows.add_y(i, &mut y);
        for a in 0..d {
            let xa = x[a] - centre[a];
            for b in 0..d {
                gram[a * d + b] += xa * (x[b] - centre[b]);
            }
            for j in 0..m {
                cross[a * m + j] += xa * (y[j] - mean[j]);
            }
        }
    }
    // The ridge makes the system definite wherever every input varies; an
    // input that does not gets the equation `slope = 0`.
    let scale = (0..d).map(|a| gram[a * d + a]).fold(0.0, f64::max);
    for a in 0..d {
        if gram[a * d + a] <= 1e-12 * scale {
            gram[a * d..(a + 1) * d].fill(0.0);
            (0..d).for_each(|b| gram[b * d + a] = 0.0);
            gram[a * d + a] = 1.0;
            cross[a * m..(a + 1) * m].fill(0.0);
        } else {
            gram[a * d + a] *= 1.0 + ridge;
        }
    }
    if let Some(b) = solve(&mut gram, &mut cross, d, m) {
        for a in 0..d {
            for j in 0..m {
                slopes[j * d + a] = b[a * m + j];
            }
        }
    }
    block
}

/// Solves `g b = r` (`g` `d x d`, `r` `d x m`, row-major) by Gauss-Jordan
/// elimination with partial pivoting, overwriting both; `None` when a
/// pivot is below 1e-12 times the largest diagonal (every input constant
/// over the rows: [`trend`] gives the others a definite system).
fn solve(g: &mut [f64], r: &mut [f64], d: usize, m: usize) -> Option<Vec<f64>> {
    let scale = (0..d).map(|a| g[a * d + a].abs()).fold(0.0, f64::max);
    for col in 0..d {
        let p = (col..d).max_by(|&a, &b| g[a * d + col].abs().total_cmp(&g[b * d + col].abs()))?;
        if g[p * d + col].abs() <= 1e-12 * scale {
            return None;
        }
        for k in 0..d {
            g.swap(col * d + k, p * d + k);
        }
        for k in 0..m {
            r.swap(col * m + k, p * m + k);
        }
        for row in (0..d).filter(|&row| row != col) {
            let f = g[row * d + col] / g[col * d + col];
            for k in 0..d {
                g[row * d + k] -= f * g[col * d + k];
            }
            for k in 0..m {
                r[row * m + k] -= f * r[col * m + k];
            }
        }
    }
    Some((0..d * m).map(|i| r[i] / g[(i / m) * d + i / m]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node's rows read through indices, and the random split chosen
    /// for each of eight seeds.
    struct Node8 {
        x: Vec<f64>,
        y: Vec<f64>,
        sum: Vec<f64>,
        splits: Vec<Split>,
    }

    fn splits_of(n: usize, smaller_side: bool) -> Node8 {
        let mut rng = Rng::new(11);
        let x: Vec<f64> = (0..2 * n).map(|_| rng.uniform()).collect();
        // Targets with no exact sums: a side's sum and the total less the
        // other side's differ in their last bits.
        let y: Vec<f64> = (0..2 * n).map(|_| 0.1 + rng.uniform()).collect();
        let input = FitInput {
            x: Rows::new(&x, 2),
            y: Rows::new(&y, 2),
            weights: &[1.0, 1.0],
            min_leaf: 1,
            max_depth: 0,
            splitter: Splitter::Random { candidates: 0 },
            max_leaves: 0,
            copy_bytes: 0..=0,
            trends: false,
        };
        let rows = Indexed {
            x: input.x,
            y: input.y,
            idx: (0..n as u32).collect(),
            smaller_side,
        };
        let mut growth = Growth::new(&input, rows);
        let sum = (0..n).fold(vec![0.0; 2], |mut s, i| {
            growth.rows.add_y(i, &mut s);
            s
        });
        let splits = (1..=8)
            .map(|seed| {
                best_random(
                    &input,
                    &growth.rows,
                    0..n,
                    &sum,
                    &mut Rng::new(seed),
                    &mut growth.scratch,
                    2,
                )
                .expect("a split")
            })
            .collect();
        Node8 { x, y, sum, splits }
    }

    #[test]
    fn the_split_scores_add_the_left_side_or_the_smaller_one_in_row_order() {
        // 3,000 rows (one gather) and 9,000 (three, the sides counted
        // first when adding the smaller side).
        for n in [3_000, 9_000] {
            let (mut right_added, mut differ) = (0, 0);
            for smaller_side in [false, true] {
                let node = splits_of(n, smaller_side);
                for s in &node.splits {
                    let goes_left = |i: usize| node.x[2 * i + s.feature] <= s.threshold;
                    let side_sum = |l: bool| {
                        (0..n).filter(|&i| goes_left(i) == l).fold(vec![0.0; 2], |mut a, i| {
                            a[0] += node.y[2 * i];
                            a[1] += node.y[2 * i + 1];
                            a
                        })
                    };
                    let less = |a: &[f64]| node.sum.iter().zip(a).map(|(t, v)| t - v).collect::<Vec<f64>>();
                    let n_left = (0..n).filter(|&i| goes_left(i)).count();
                    let (l, r) = (side_sum(true), side_sum(false));
                    if smaller_side && 2 * n_left > n {
                        right_added += 1;
                        assert_eq!((&s.left, &s.right), (&less(&r), &r), "n {n}: the right side added");
                        differ += usize::from(s.left != l);
                    } else {
                        assert_eq!((&s.left, &s.right), (&l, &less(&l)), "n {n}: the left side added");
                    }
                }
            }
            // The cases tell the two ways apart: some added the right side,
            // and some of those sums differ from the left side's in the bits.
            assert!(
                right_added > 0 && differ > 0,
                "n {n}: {right_added} right sides added, {differ} differing"
            );
        }
    }
}
