//! A hyperparameter outside its range.

use thiserror::Error;

/// A hyperparameter outside its range.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("invalid {name}: expected {expected}, found {found}")]
pub struct ParamsError {
    pub name: &'static str,
    pub expected: &'static str,
    pub found: String,
}

impl ParamsError {
    pub(crate) fn new(name: &'static str, expected: &'static str, found: impl std::fmt::Display) -> Self {
        ParamsError {
            name,
            expected,
            found: found.to_string(),
        }
    }
}
