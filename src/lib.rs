//! # bftq: Budgeted Fitted-Q
//!
//! From a batch of logged transitions `(s, a, r, c, s', done)`, bftq fits a
//! *budgeted* policy with Budgeted Fitted-Q (Carrara et al., "A Fitted-Q
//! Algorithm for Budgeted MDPs"): two Q-functions over (state, action,
//! budget), `q_r` for reward and `q_c` for cost, and a policy that, for any
//! budget, plays the best mixture of two actions whose expected cost stays
//! within the budget. The budget is an input of the policy: one model serves
//! every budget. The FTQ(λ) baseline (Fitted-Q on `r - λ c`) is built with
//! the same parts.
//!
//! # Layout
//! - `cli` (feature `cli`): the `bftq` command line: flags, progress bars, output.
//! - [`dataset`]: `Transition`, `Batch`, the batch CSV format (read, write, errors with line and column).
//! - [`regressor`]: fit/predict traits, multi-output regression trees and extra-trees.
//! - [`hull`]: the upper concave hull of (Q_c, Q_r) points and SOLVE, the mixture for a budget.
//! - [`fitted_q`]: the BFTQ and FTQ(λ) trainers: a batch in, a [`policy::BudgetedPolicy`] out.
//! - [`policy`]: everything serving needs: `BudgetedPolicy::decide(state, budget) -> Decision`, fitted or exact-hull execution, the Q-functions and π/b it reads, the `Stepper` of an episode's budget chain.
//! - [`model`]: the versioned, checksummed model file: save, load, validate.
//! - [`params`]: training hyperparameters, checked once into valid types.
//! - [`env`]: simulators: the `Env` trait and the paper's continuous 2-D world.
//! - [`eval`]: rollouts and budget sweeps.
//! - [`optimum`]: the reference frontier of the 2-D world: the constrained-MDP LP on a lattice, checked by simulation.
//! - `server` (feature `server`): the HTTP service (axum): routes, episode store, API errors, config.
//! - [`rng`], [`hash`]: the portable random stream and the FNV-1a fingerprint.
//!
//! # Features
//! `server` (the HTTP service) and `cli` (the `bftq` binary) are on by
//! default. With `default-features = false` the crate is the engine, the
//! policy and the model file, without axum, tokio, clap or indicatif: what
//! a Rust controller needs to load a model and decide in-process
//! (`examples/embed.rs`).

/// `FromStr` and `Display` for a unit enum by its kebab-case names (the
/// names the CLI flags, config files and JSON use).
macro_rules! kebab_enum_str {
    ($t:ty, $($v:ident => $s:literal),+) => {
        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($s => Ok(<$t>::$v),)+
                    _ => Err(format!("unknown value {s:?}: expected one of {}", [$($s),+].join(", "))),
                }
            }
        }
        impl $t {
            /// The kebab-case name.
            pub fn as_str(&self) -> &'static str {
                match self { $(<$t>::$v => $s,)+ }
            }
        }
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

#[cfg(feature = "cli")]
pub mod cli;
pub mod dataset;
pub mod env;
pub mod error;
pub mod eval;
pub mod fitted_q;
pub mod hash;
pub mod hull;
pub mod model;
pub mod optimum;
pub mod params;
pub mod policy;
pub mod regressor;
pub mod rng;
#[cfg(feature = "server")]
pub mod server;

pub use error::{Error, Result};
