//! The upper concave hull of (Q_c, Q_r) points and SOLVE (paper §4.5).
//!
//! At a state `s`, every action `a` and every grid budget `β_k` give a point
//! `(Q_c(s, a, β_k), Q_r(s, a, β_k))`. The best feasible randomisation for a
//! budget `β` mixes two points of the upper concave frontier of that cloud:
//! the last one at or below `β` and the first one above it.
//!
//! Algorithm 1 as printed in the paper stops at the first hull point *below*
//! the budget and mixes it with the next one; this module implements the
//! corrected rule (see [`Hull::solve`]).

mod frontier;

#[cfg(test)]
use frontier::not_above;
pub use frontier::{Feasibility, Hull, Mixture, Point};

#[cfg(test)]
mod tests;
