//! Simulators: the [`Env`] trait, the paper's continuous 2-D [`World`]
//! (docs/formats.md §2) and [`generate`], the batch generator behind
//! `bftq generate` (docs/formats.md §3).

mod error;
mod generate;
mod random;
mod world;

pub use error::EnvError;
pub use generate::generate;
pub use random::{default_hole_count, max_hole_count};
pub use world::{ACTION_NAMES, DONT_MOVE, Disc, MOVE_BOTTOM, MOVE_RIGHT, World};

use crate::rng::Rng;

/// The outcome of one [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub next_state: Vec<f64>,
    pub reward: f64,
    pub cost: f64,
    /// The episode ended on this step (terminal state, not a horizon cut).
    pub done: bool,
}

/// A simulated budgeted MDP: what the batch generator and the evaluator need.
///
/// Every random draw goes through the caller's [`Rng`], so a seed fixes an
/// episode or a batch completely.
pub trait Env: Send + Sync {
    /// Length of a state vector.
    fn state_dim(&self) -> usize;

    /// Number of actions; actions are the indices `0..n_actions()`.
    fn n_actions(&self) -> usize;

    /// One name per action, in index order.
    fn action_names(&self) -> Vec<String>;

    /// The state every evaluation episode starts from.
    fn start(&self) -> Vec<f64>;

    /// One transition from `state` under `action`.
    fn step(&self, state: &[f64], action: usize, rng: &mut Rng) -> Step;

    /// Maximum number of steps of an episode; an episode that reaches it ends
    /// with what it collected.
    fn horizon(&self) -> usize;

    /// A state drawn uniformly over the non-terminal part of the state space:
    /// the states of a generated batch.
    fn sample_state(&self, rng: &mut Rng) -> Vec<f64>;
}
