//! Regressors: multi-output regression trees (CART) and extra-trees.
//!
//! Fitted-Q needs a regressor that is fast to refit many times, handles
//! several outputs at once (Q_r and Q_c, or one output per grid budget), and
//! is deterministic. A [`ForestParams`] is checked once into
//! [`ValidForestParams`]; [`ValidForestParams::fit`] returns a [`Forest`],
//! whose predictions cannot fail.

mod forest;
mod tree;

pub use crate::params::{ForestParams, RegressorKind, ValidForestParams};
pub(crate) use forest::{COPY_BYTES, COPY_MIN_BYTES};
pub use forest::{Forest, Regressor};
pub use tree::Tree;

/// A row-major matrix view: `data.len() == rows * cols`.
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    pub data: &'a [f64],
    pub cols: usize,
}

impl<'a> Rows<'a> {
    /// A view of `data` as rows of `cols` values.
    pub fn new(data: &'a [f64], cols: usize) -> Self {
        debug_assert!(cols > 0 && data.len().is_multiple_of(cols));
        Rows { data, cols }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.cols.max(1)
    }

    /// True when there is no row.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &'a [f64] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
}

#[cfg(test)]
mod tests;
