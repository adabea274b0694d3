use super::*;
use crate::rng::Rng;

fn tree_params(min_leaf: usize) -> ValidForestParams {
    ForestParams {
        kind: RegressorKind::Tree,
        trees: 1,
        min_leaf,
        max_depth: 0,
        candidates: 0,
        max_leaves: 0,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid")
}

fn predict(f: &Forest, x: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; x.len() / f.n_features() * f.n_outputs()];
    f.predict_into(x, &mut out);
    out
}

#[test]
fn a_single_tree_with_leaf_one_interpolates_exactly() {
    // Three one-hot states, two outputs: the tree must reproduce each row.
    let x = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let y = [10.0, 2.0, 5.0, 5.0, 9.0, 0.0];
    let f = tree_params(1).fit(Rows::new(&x, 3), Rows::new(&y, 2), 0);
    assert_eq!(predict(&f, &x), y.to_vec());
    // Constant targets give a single leaf.
    let f = tree_params(1).fit(Rows::new(&x, 3), Rows::new(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 2), 0);
    assert_eq!(f.trees()[0].node_count(), 1);
}

#[test]
fn cart_finds_the_variance_reducing_threshold() {
    // y = 0 for x < 0.5, y = 1 above; the exact split lies halfway between 0.4 and 0.6.
    let x = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    let y = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    let f = tree_params(1).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(f.trees()[0].node_count(), 3);
    assert_eq!(predict(&f, &[0.49, 0.51]), vec![0.0, 1.0]);
}

#[test]
fn min_leaf_bounds_leaf_sizes() {
    let x: Vec<f64> = (0..10).map(|i| i as f64).collect();
    let y: Vec<f64> = (0..10).map(|i| (i * i) as f64).collect();
    let f = tree_params(5).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(f.trees()[0].node_count(), 3);
    // Leaves are the means of 0..5 and 5..10.
    assert_eq!(predict(&f, &[0.0, 9.0]), vec![6.0, 51.0]);
}

fn smooth_problem(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for _ in 0..n {
        let (a, b) = (rng.uniform(), rng.uniform());
        x.extend([a, b]);
        y.extend([(3.0 * a).sin() + b, a * b]);
    }
    (x, y)
}

fn extra(trees: usize) -> ValidForestParams {
    ForestParams {
        kind: RegressorKind::ExtraTrees,
        trees,
        min_leaf: 2,
        max_depth: 0,
        candidates: 0,
        max_leaves: 0,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid")
}

#[test]
fn extra_trees_learn_a_smooth_two_output_function() {
    let (x, y) = smooth_problem(4000, 1);
    let f = extra(20).fit(Rows::new(&x, 2), Rows::new(&y, 2), 7);
    let (xt, yt) = smooth_problem(500, 2);
    let p = predict(&f, &xt);
    let mse: f64 = p.iter().zip(&yt).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / p.len() as f64;
    assert!(mse < 2e-3, "test mse {mse}");
}

#[test]
fn fits_are_bit_identical_whatever_the_thread_count() {
    let (x, y) = smooth_problem(3000, 3);
    let fit_with = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| extra(8).fit(Rows::new(&x, 2), Rows::new(&y, 2), 11))
    };
    let one = fit_with(1);
    let two = fit_with(2);
    assert_eq!(one, two);
    let p1 = predict(&one, &x);
    let p2 = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool")
        .install(|| predict(&two, &x));
    assert!(p1.iter().zip(&p2).all(|(a, b)| a.to_bits() == b.to_bits()));
    // Another seed gives another forest.
    assert_ne!(one, extra(8).fit(Rows::new(&x, 2), Rows::new(&y, 2), 12));
}

#[test]
fn params_are_checked_once() {
    let bad = ForestParams {
        trees: 0,
        ..ForestParams::default()
    };
    let err = bad.check().expect_err("zero trees");
    assert!(err.to_string().contains("trees"), "{err}");
    let bad = ForestParams {
        min_leaf: 0,
        ..ForestParams::default()
    };
    assert!(bad.check().is_err());
    // One budget cannot stand for the grid's: 0 (all) or at least 2.
    for (split_budgets, ok) in [(0, true), (1, false), (2, true), (1002, false)] {
        let p = ForestParams {
            split_budgets,
            ..ForestParams::default()
        };
        assert_eq!(p.check().is_ok(), ok, "{split_budgets}");
    }
    // A single tree ignores a tree count.
    let p = ForestParams {
        kind: RegressorKind::Tree,
        trees: 30,
        ..ForestParams::default()
    };
    assert_eq!(p.check().expect("valid").get().trees, 1);
}

#[test]
fn models_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Forest>();
    check::<Tree>();
}

#[test]
fn one_row_alone_predicts_what_it_does_in_a_batch() {
    // The one-row path walks the trees together; the batch path one tree at
    // a time over the rows. Same leaves, same order of sums: same bits.
    let mut rng = Rng::new(4);
    let (n, d, m) = (300, 3, 5);
    let x: Vec<f64> = (0..n * d).map(|_| rng.uniform()).collect();
    let y: Vec<f64> = (0..n * m).map(|_| rng.uniform()).collect();
    let params = ForestParams {
        kind: RegressorKind::ExtraTrees,
        trees: 20,
        min_leaf: 2,
        max_depth: 0,
        candidates: 3,
        max_leaves: 0,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid");
    let f = params.fit(Rows::new(&x, d), Rows::new(&y, m), 9);
    let batch = predict(&f, &x);
    for (i, row) in x.chunks_exact(d).enumerate() {
        assert_eq!(predict(&f, row), batch[i * m..(i + 1) * m].to_vec(), "row {i}");
        let mut part = vec![0.0; 2];
        f.predict_row_range(row, 3, &mut part);
        assert_eq!(part, batch[i * m + 3..i * m + 5].to_vec(), "row {i}, outputs 3..5");
    }
}

#[test]
fn the_cost_bound_is_the_mean_plus_kappa_times_the_trees_spread() {
    // Two outputs per row (a reward, a cost), 1-D input, stumps of
    // extra-trees: thresholds drawn at random, so the trees disagree
    // between the rows.
    let x: Vec<f64> = (0..12).map(f64::from).collect();
    let y: Vec<f64> = (0..12)
        .flat_map(|i| [f64::from(i), if i % 3 == 0 { 1.0 } else { 0.0 }])
        .collect();
    let f = ForestParams {
        kind: RegressorKind::ExtraTrees,
        trees: 8,
        min_leaf: 2,
        max_depth: 2,
        candidates: 1,
        max_leaves: 0,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid")
    .fit(Rows::new(&x, 1), Rows::new(&y, 2), 3);
    let queries = [0.5, 3.0, 5.5, 7.2, 10.9];
    let mut spread_seen = false;
    for kappa in [0.0, 0.5, 2.0] {
        let mut bound = vec![0.0; queries.len() * 2];
        f.predict_bound_into(&queries, &mut bound, kappa);
        for (q, b) in queries.iter().zip(bound.chunks_exact(2)) {
            // Each tree's own prediction, by hand.
            let per_tree: Vec<[f64; 2]> = f
                .trees()
                .iter()
                .map(|t| {
                    let mut o = [0.0; 2];
                    t.add_into(&[*q], &mut o);
                    o
                })
                .collect();
            let n = per_tree.len() as f64;
            let mean = |j: usize| per_tree.iter().map(|o| o[j]).sum::<f64>() / n;
            let (r, c) = (mean(0), mean(1));
            let sd = (per_tree.iter().map(|o| (o[1] - c).powi(2)).sum::<f64>() / n).sqrt();
            spread_seen |= sd > 0.05;
            assert!((b[0] - r).abs() < 1e-12, "the reward is the mean at {q}");
            assert!(
                (b[1] - (c + kappa * sd)).abs() < 1e-9,
                "cost at {q}, κ {kappa}: {} against {}",
                b[1],
                c + kappa * sd
            );
            // One row alone (the serving path) reads the same.
            let mut one = [0.0; 2];
            f.predict_row_range_bound(&[*q], 0, &mut one, kappa);
            assert!((one[1] - b[1]).abs() < 1e-12 && one[0] == b[0]);
        }
        if kappa == 0.0 {
            assert_eq!(bound, predict(&f, &queries), "κ = 0 is the mean, bit for bit");
        }
    }
    assert!(spread_seen, "the trees agree everywhere: the test shows nothing");
}

fn capped(kind: RegressorKind, trees: usize, min_leaf: usize, max_leaves: usize) -> ValidForestParams {
    ForestParams {
        kind,
        trees,
        min_leaf,
        max_depth: 0,
        candidates: 0,
        max_leaves,
        policy_max_leaves: None,
        split_budgets: 0,
        leaf_trends: false,
        growth_rows_per_leaf: 0,
    }
    .check()
    .expect("valid")
}

fn leaves(f: &Forest) -> Vec<usize> {
    f.trees()
        .iter()
        .map(|t| t.leaf_values().len() / f.n_outputs())
        .collect()
}

#[test]
fn a_leaf_cap_splits_where_the_error_falls_most_first() {
    // y = 0, 0, 1, 1, 10, 10, 20, 20 at x = 0..8. The root splits at 3.5
    // (means 0.5 and 15). Splitting the left half removes an error of 1
    // (four squares of 0.5), the right half one of 100 (four of 5): with
    // three leaves the right half is split and the left one stays whole,
    // though a depth-first growth would reach it first.
    let x: Vec<f64> = (0..8).map(f64::from).collect();
    let y = [0.0, 0.0, 1.0, 1.0, 10.0, 10.0, 20.0, 20.0];
    let f = capped(RegressorKind::Tree, 1, 1, 3).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(leaves(&f), vec![3]);
    assert_eq!(predict(&f, &x), vec![0.5, 0.5, 0.5, 0.5, 10.0, 10.0, 20.0, 20.0]);
    // Two leaves: the root's split alone.
    let f = capped(RegressorKind::Tree, 1, 1, 2).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(predict(&f, &x), vec![0.5, 0.5, 0.5, 0.5, 15.0, 15.0, 15.0, 15.0]);
    // One leaf: the mean, 7.75.
    let f = capped(RegressorKind::Tree, 1, 1, 1).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(predict(&f, &[3.0]), vec![7.75]);
    // Four leaves or more: every step, as without a cap.
    let f = capped(RegressorKind::Tree, 1, 1, 4).fit(Rows::new(&x, 1), Rows::new(&y, 1), 0);
    assert_eq!(predict(&f, &x), y.to_vec());
}

#[test]
fn a_leaf_cap_bounds_every_tree_and_changes_nothing_where_it_cannot_bind() {
    let (x, y) = smooth_problem(3000, 5);
    let (x, y) = (Rows::new(&x, 2), Rows::new(&y, 2));
    let free = capped(RegressorKind::ExtraTrees, 6, 2, 0).fit(x, y, 4);
    assert!(leaves(&free).iter().all(|&l| l > 300), "{:?}", leaves(&free));
    let small = capped(RegressorKind::ExtraTrees, 6, 2, 100).fit(x, y, 4);
    assert!(leaves(&small).iter().all(|&l| l == 100), "{:?}", leaves(&small));
    // A capped forest still learns the function, less finely.
    let (xt, yt) = smooth_problem(500, 6);
    let mse = |f: &Forest| {
        let p = predict(f, &xt);
        p.iter().zip(&yt).map(|(a, b)| (a - b) * (a - b)).sum::<f64>() / p.len() as f64
    };
    assert!(
        mse(&small) < 0.01 && mse(&small) > mse(&free),
        "{} {}",
        mse(&small),
        mse(&free)
    );
    // 3,000 rows with leaves of at least 2 hold at most 1,500 leaves: a cap
    // of 1,500 cannot bind, and the forest is the uncapped one, bit for bit.
    assert_eq!(capped(RegressorKind::ExtraTrees, 6, 2, 1500).fit(x, y, 4), free);
}

#[test]
fn growing_on_a_copy_of_the_rows_is_the_fit_of_their_single_precision_targets() {
    use super::tree::{FitInput, Splitter};
    let (x, y) = smooth_problem(2000, 8);
    // The copy holds the targets in single precision, summed in double.
    let single: Vec<f64> = y.iter().map(|&v| f64::from(v as f32)).collect();
    assert!(single != y, "the problem's targets are not all single precision");
    let weights = [1.0, 2.0];
    for (splitter, max_leaves) in [
        (Splitter::Random { candidates: 2 }, 0),
        (Splitter::Random { candidates: 2 }, 40),
        (Splitter::Best, 0),
        (Splitter::Best, 40),
    ] {
        let fit = |y: &[f64], most: usize| {
            let input = FitInput {
                x: Rows::new(&x, 2),
                y: Rows::new(y, 2),
                weights: &weights,
                min_leaf: 3,
                max_depth: 0,
                splitter,
                max_leaves,
                copy_bytes: 0..=most,
                trends: false,
            };
            Tree::fit(&input, &mut Rng::new(5))
        };
        // 2,000 rows of 4 values: 64,000 bytes.
        let (indexed, copied) = (fit(&y, 63_999), fit(&y, 64_000));
        assert!(
            indexed.node_count() > 20,
            "{splitter:?}: a tree of {} nodes",
            indexed.node_count()
        );
        // Bit for bit the fit of the rounded targets read through indices.
        assert_eq!(fit(&single, 63_999), copied, "{splitter:?}, max leaves {max_leaves}");
        // And the double-precision fit's splits, its leaves within rounding.
        assert_eq!(indexed.node_count(), copied.node_count(), "{splitter:?}");
        for row in x.chunks_exact(2) {
            let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
            indexed.add_into(row, &mut a);
            copied.add_into(row, &mut b);
            // A leaf's mean of rounded targets: a few single-precision ulps.
            assert!(
                a.iter().zip(&b).all(|(p, q)| (p - q).abs() <= 1e-6 * (1.0 + p.abs())),
                "{a:?} {b:?}"
            );
        }
    }
}

#[test]
fn splits_chosen_by_some_outputs_leave_every_outputs_mean_in_the_leaves() {
    // Four outputs: the first two the smooth problem's, the last two the
    // same plus 10 and times 3.
    let (x, y2) = smooth_problem(2000, 3);
    let y: Vec<f64> = y2
        .chunks_exact(2)
        .flat_map(|r| [r[0], r[1], r[0] + 10.0, 3.0 * r[1]])
        .collect();
    let p = extra(3);
    // Every output scored: the plain fit, bit for bit.
    let all = p.fit(Rows::new(&x, 2), Rows::new(&y, 4), 5);
    assert_eq!(p.fit_scored(Rows::new(&x, 2), Rows::new(&y, 4), 5, &[0, 1, 2, 3]), all);
    // Scored by the first two: the trees of a fit on them alone, and each
    // leaf the mean of all four outputs of its rows.
    let two: Vec<f64> = y2.clone();
    let by_two = p.fit(Rows::new(&x, 2), Rows::new(&two, 2), 5);
    let scored = p.fit_scored(Rows::new(&x, 2), Rows::new(&y, 4), 5, &[0, 1]);
    assert_eq!((scored.n_outputs(), scored.leaf_count()), (4, by_two.leaf_count()));
    let (xt, _) = smooth_problem(300, 4);
    let (p2, p4) = (predict(&by_two, &xt), predict(&scored, &xt));
    for (a, b) in p2.chunks_exact(2).zip(p4.chunks_exact(4)) {
        assert!((a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5, "{a:?} {b:?}");
        assert!(
            (b[2] - b[0] - 10.0).abs() < 1e-4 && (b[3] - 3.0 * b[1]).abs() < 1e-4,
            "{b:?}"
        );
    }
}

#[test]
fn a_refit_keeps_the_splits_and_takes_the_new_targets_means() {
    let (x, y) = smooth_problem(2000, 5);
    let f = extra(3).fit(Rows::new(&x, 2), Rows::new(&y, 2), 9);
    // The same targets: the same forest (the leaves' means in row order
    // instead of the growth's, equal to f32 precision).
    let same = f.refit(Rows::new(&x, 2), Rows::new(&y, 2));
    let (xt, _) = smooth_problem(300, 6);
    let (a, b) = (predict(&f, &xt), predict(&same, &xt));
    assert!(a.iter().zip(&b).all(|(u, v)| (u - v).abs() < 1e-5));
    // Targets doubled: every prediction doubles; the splits are the same.
    let doubled: Vec<f64> = y.iter().map(|v| 2.0 * v).collect();
    let twice = f.refit(Rows::new(&x, 2), Rows::new(&doubled, 2));
    assert_eq!(twice.leaf_count(), f.leaf_count());
    let c = predict(&twice, &xt);
    assert!(
        a.iter().zip(&c).all(|(u, v)| (2.0 * u - v).abs() < 1e-4),
        "{:?}",
        &c[..4]
    );
}

/// One CART tree of a single leaf over `x` (one input), with trends.
fn one_leaf_with_trends(x: &[f64], y: &[f64]) -> Forest {
    let p = ForestParams {
        leaf_trends: true,
        ..*tree_params(x.len()).get()
    };
    p.check().expect("valid").fit(Rows::new(x, 1), Rows::new(y, 1), 0)
}

fn trend_at(f: &Forest, x: f64) -> f64 {
    let mut out = [0.0];
    f.predict_row_trends(&[x], &mut out);
    out[0]
}

#[test]
fn a_leaf_trend_is_the_ridge_slope_of_its_rows_clamped_to_their_box_and_range() {
    // y = 2x + 1 at x = 0..5: centre 2.5, mean 6, Σ(x - 2.5)² = 17.5 and
    // Σ(x - 2.5)(y - 6) = 35, so the slope is 35 / (17.5 · 1.1) = 20 / 11.
    let x = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let f = one_leaf_with_trends(&x, &x.map(|v| 2.0 * v + 1.0));
    assert_eq!(f.trees()[0].node_count(), 1);
    assert!(f.has_trends());
    let slope = 20.0 / 11.0;
    assert!((trend_at(&f, 0.0) - (6.0 - 2.5 * slope)).abs() < 1e-5);
    assert!((trend_at(&f, 5.0) - (6.0 + 2.5 * slope)).abs() < 1e-5);
    assert!((trend_at(&f, 2.5) - 6.0).abs() < 1e-5);
    // Past the rows' box the trend stops at its edge.
    assert_eq!(trend_at(&f, -3.0), trend_at(&f, 0.0));
    assert_eq!(trend_at(&f, 9.0), trend_at(&f, 5.0));
    // The means alone: 6 everywhere.
    assert_eq!(predict(&f, &[0.0]), vec![6.0]);
    // y = 10 at x = 5 only: mean 10/6, slope 25 / (17.5 · 1.1) = 100/77;
    // at x = 0 the line gives 10/6 - 2.5 · 100/77 < 0, below every target,
    // so the prediction stops at the lowest, 0.
    let f = one_leaf_with_trends(&x, &[0.0, 0.0, 0.0, 0.0, 0.0, 10.0]);
    assert_eq!(trend_at(&f, 0.0), 0.0);
    assert!((trend_at(&f, 4.0) - (10.0 / 6.0 + 1.5 * 100.0 / 77.0)).abs() < 1e-5);
    // Fewer than 2(d + 1) = 4 rows: no slope, the mean.
    let f = one_leaf_with_trends(&[0.0, 1.0, 2.0], &[0.0, 1.0, 2.0]);
    assert!((trend_at(&f, 0.0) - 1.0).abs() < 1e-6);
    // A constant input: no slope either.
    let f = one_leaf_with_trends(&[1.0; 6], &x);
    assert!((trend_at(&f, 1.0) - 2.5).abs() < 1e-6);
    // Beside a constant input (a budget input that is always 0), the
    // other's slope is fitted as alone: 20/11 again.
    let x2: Vec<f64> = x.iter().flat_map(|&v| [v, 0.0]).collect();
    let p = ForestParams {
        leaf_trends: true,
        ..*tree_params(6).get()
    };
    let f = p
        .check()
        .expect("valid")
        .fit(Rows::new(&x2, 2), Rows::new(&x.map(|v| 2.0 * v + 1.0), 1), 0);
    let mut out = [0.0];
    f.predict_row_trends(&[0.0, 0.0], &mut out);
    assert!((out[0] - (6.0 - 2.5 * slope)).abs() < 1e-5, "{out:?}");
}

#[test]
fn trends_leave_the_trees_and_their_means_as_they_were() {
    let mut rng = Rng::new(3);
    let x: Vec<f64> = (0..600).map(|_| rng.uniform()).collect();
    let y: Vec<f64> = x.chunks_exact(2).flat_map(|r| [r[0] * r[1], r[0] - r[1]]).collect();
    let plain = ForestParams::default().check().expect("valid");
    let with = ForestParams {
        leaf_trends: true,
        ..ForestParams::default()
    }
    .check()
    .expect("valid");
    let (a, b) = (
        plain.fit(Rows::new(&x, 2), Rows::new(&y, 2), 9),
        with.fit(Rows::new(&x, 2), Rows::new(&y, 2), 9),
    );
    assert!(!a.has_trends() && b.has_trends());
    assert_eq!(predict(&a, &x), predict(&b, &x));
    // At a corner of the square the trends extrapolate the product's and
    // the difference's slopes towards it; the means are a box's average.
    let (mut mean, mut trend) = ([0.0; 2], [0.0; 2]);
    a.predict_row(&[0.0, 0.0], &mut mean);
    b.predict_row_trends(&[0.0, 0.0], &mut trend);
    assert!(trend[0].abs() < mean[0].abs(), "{trend:?} {mean:?}");
    // π and b never have them.
    assert!(!with.for_policy().get().leaf_trends);
}

#[test]
fn trees_grown_on_a_sample_hold_every_rows_means() {
    // 2,000 rows, a cap of 8 leaves and 25 rows a leaf: each tree grows on
    // 200 rows drawn for it, and its leaves are the means of all 2,000.
    let mut rng = Rng::new(21);
    let (n, d, m) = (2000, 2, 3);
    let x: Vec<f64> = (0..n * d).map(|_| rng.uniform()).collect();
    let y: Vec<f64> = (0..n)
        .flat_map(|i| {
            let s = &x[i * d..(i + 1) * d];
            [s[0], s[0] * s[1], (s[1] > 0.5) as u8 as f64]
        })
        .collect();
    let params = |per_leaf: usize, trends: bool| {
        ForestParams {
            kind: RegressorKind::ExtraTrees,
            trees: 4,
            min_leaf: 5,
            max_depth: 0,
            candidates: 0,
            max_leaves: 8,
            policy_max_leaves: None,
            split_budgets: 0,
            leaf_trends: trends,
            growth_rows_per_leaf: per_leaf,
        }
        .check()
        .expect("valid")
    };
    let (xs, ys) = (Rows::new(&x, d), Rows::new(&y, m));
    let all = params(0, false).fit(xs, ys, 3);
    let sampled = params(25, false).fit(xs, ys, 3);
    assert_ne!(sampled, all);
    // Refitting the leaves on every row changes none of them.
    assert_eq!(sampled.refit(xs, ys), sampled);
    assert!(sampled.trees().iter().all(|t| t.leaf_values().len() / m <= 8));
    // Every row is predicted from leaves fitted on all rows: the forest's
    // mean over the rows is the rows' mean, output by output.
    let out = predict(&sampled, &x);
    for j in 0..m {
        let (p, t): (f64, f64) = (0..n).fold((0.0, 0.0), |(p, t), i| (p + out[i * m + j], t + y[i * m + j]));
        assert!((p - t).abs() / n as f64 <= 1e-6, "output {j}: {p} against {t}");
    }
    // A sample as large as the rows, or leaf trends: every row, bit for bit.
    assert_eq!(params(250, false).fit(xs, ys, 3), all);
    assert_eq!(params(25, true).fit(xs, ys, 3), params(0, true).fit(xs, ys, 3));
    // Fewer rows a leaf than two leaves' minimum are refused.
    let too_few = ForestParams {
        growth_rows_per_leaf: 9,
        min_leaf: 5,
        ..ForestParams::default()
    };
    let e = too_few.check().expect_err("refused");
    assert!(e.to_string().contains("growth_rows_per_leaf"), "{e}");
}

#[test]
fn a_split_over_several_gathers_sums_every_row_once_in_row_order() {
    // 10,000 rows (more than two gathers of the split scores) in random
    // order, two state values, two outputs that follow the first; one extra
    // tree of two leaves: it splits on the first value, its left leaf is
    // the sum of its rows' targets in row order over their count and its
    // right leaf the total less that sum, to the bit.
    let n = 10_000;
    let mut rng = Rng::new(7);
    let x: Vec<f64> = (0..2 * n).map(|_| rng.uniform()).collect();
    let y: Vec<f64> = (0..n)
        .flat_map(|i| [3.0 * x[2 * i] + 0.1 * x[2 * i + 1], (7.0 * x[2 * i]).sin()])
        .collect();
    let f = capped(RegressorKind::ExtraTrees, 1, 5, 2).fit(Rows::new(&x, 2), Rows::new(&y, 2), 3);
    assert_eq!(leaves(&f), vec![2]);
    let p = predict(&f, &x);
    let first = [p[0], p[1]];
    let side: Vec<bool> = (0..n).map(|i| [p[2 * i], p[2 * i + 1]] == first).collect();
    let separated = |j: usize, left: bool| {
        let top = (0..n)
            .filter(|&i| side[i] == left)
            .map(|i| x[2 * i + j])
            .fold(f64::MIN, f64::max);
        let bottom = (0..n)
            .filter(|&i| side[i] != left)
            .map(|i| x[2 * i + j])
            .fold(f64::MAX, f64::min);
        top < bottom
    };
    // The side of row 0 is left or right: find which by the separation.
    let (j, first_is_left) = [(0, true), (0, false), (1, true), (1, false)]
        .into_iter()
        .find(|&(j, l)| separated(j, l))
        .expect("one state value separates the leaves");
    // The targets follow the first state value; the second is noise.
    assert_eq!(j, 0);
    let is_left = |i: usize| side[i] == first_is_left;
    let n_left = (0..n).filter(|&i| is_left(i)).count();
    assert!(n_left >= 5 && n - n_left >= 5, "{n_left} rows left");
    for o in 0..2 {
        let total = (0..n).fold(0.0, |s, i| s + y[2 * i + o]);
        let left = (0..n).filter(|&i| is_left(i)).fold(0.0, |s, i| s + y[2 * i + o]);
        let want_left = (left * (1.0 / n_left as f64)) as f32;
        let want_right = ((total - left) * (1.0 / (n - n_left) as f64)) as f32;
        let at = |l: bool| {
            (0..n)
                .find(|&i| is_left(i) == l)
                .map(|i| p[2 * i + o])
                .expect("rows on both sides")
        };
        assert_eq!(at(true), f64::from(want_left), "output {o}, left leaf (split on {j})");
        assert_eq!(at(false), f64::from(want_right), "output {o}, right leaf");
    }
}
