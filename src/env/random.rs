//! Random worlds for many-world experiments (the paper's 30 random 10x10
//! worlds), fully determined by a seed.

use std::collections::BTreeSet;

use super::{Disc, World};
use crate::rng::Rng;

/// The paper's hole density: round(0.2 * size^2), 20% of the lattice cells.
pub fn default_hole_count(size: usize) -> usize {
    // Integer arithmetic is exact; squares are never 2.5 mod 5, so there is
    // no tie to round.
    size.saturating_mul(size).saturating_add(2) / 5
}

/// The most holes a random world of this size can hold: every lattice cell
/// but the start cell and the goal cell.
pub fn max_hole_count(size: usize) -> usize {
    size.saturating_mul(size).saturating_sub(2)
}

impl World {
    /// A random world: start (0, 0), goal centred on (size - 1, size - 1)
    /// with radius 0.5, `n_holes` holes of radius 0.5 centred on distinct
    /// integer cells drawn uniformly among all cells but the start and goal
    /// cells, noise_std 0.25, horizon 4 * size.
    ///
    /// The draw is part of the reproducibility promise: cells are numbered
    /// row by row (`x + size * y`), the start cell 0 and the goal cell
    /// size^2 - 1 are left out, and Floyd's algorithm picks the subset with
    /// `Rng::new(seed).below`. Holes are listed in cell order.
    ///
    /// `n_holes` above [`max_hole_count`] is lowered to it. A `size` below 2
    /// gives a world that [`World::validate`] rejects, so callers taking the
    /// size from a user should validate the result.
    pub fn random(size: usize, n_holes: usize, seed: u64) -> World {
        let free = max_hole_count(size);
        let k = n_holes.min(free);
        let mut rng = Rng::new(seed);
        // Floyd's sampling: a uniform k-subset of 0..free in O(k) memory,
        // whatever the size of the world.
        let mut chosen = BTreeSet::new();
        for j in free - k..free {
            let t = rng.below(j + 1);
            if !chosen.insert(t) {
                chosen.insert(j);
            }
        }
        let holes = chosen
            .into_iter()
            .map(|i| {
                // Index i of the free cells is cell i + 1: cell 0 is the start
                // cell and the last cell, never reached, is the goal cell.
                let cell = i + 1;
                Disc {
                    center: [(cell % size) as f64, (cell / size) as f64],
                    radius: 0.5,
                }
            })
            .collect();
        let far = size.saturating_sub(1) as f64;
        World {
            size,
            start: [0.0, 0.0],
            goal: Disc {
                center: [far, far],
                radius: 0.5,
            },
            holes,
            noise_std: 0.25,
            horizon: size.saturating_mul(4),
            distractors: 0,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "a failing test should panic")]
mod tests {
    use super::*;

    #[test]
    fn hole_counts() {
        assert_eq!(default_hole_count(5), 5);
        assert_eq!(default_hole_count(10), 20);
        assert_eq!(default_hole_count(2), 1); // 0.8 rounds to 1
        assert_eq!(default_hole_count(3), 2); // 1.8
        assert_eq!(default_hole_count(4), 3); // 3.2
        assert_eq!(max_hole_count(3), 7);
        assert_eq!(max_hole_count(0), 0);
    }

    #[test]
    fn every_free_cell_can_be_drawn_and_too_many_holes_are_capped() {
        let w = World::random(3, 100, 9);
        assert_eq!(w.holes.len(), 7);
        let mut all = BTreeSet::new();
        for seed in 0..200 {
            for h in World::random(3, 1, seed).holes {
                all.insert((h.center[0] as usize, h.center[1] as usize));
            }
        }
        assert_eq!(all.len(), 7, "{all:?}");
        assert!(!all.contains(&(0, 0)) && !all.contains(&(2, 2)));
    }

    #[test]
    fn tiny_sizes_do_not_panic_and_fail_validation() {
        for size in [0, 1] {
            let w = World::random(size, 3, 1);
            assert!(w.holes.is_empty());
            assert!(w.validate().is_err());
        }
    }
}
