//! The batch generator behind `bftq generate` (docs/formats.md §3): states uniform
//! over the non-terminal states, actions uniform, one step each.

use rayon::prelude::*;

use super::{Env, Step};
use crate::dataset::{Batch, Transition};
use crate::rng::Rng;

/// `transitions` transitions of `env`: for transition `i`, a state from
/// [`Env::sample_state`], an action uniform in `0..n_actions` and one
/// [`Env::step`], all drawn from `Rng::stream(seed, i)`.
///
/// One stream per transition makes transition `i` depend only on `(seed, i)`:
/// the batch is the same however many threads build it, and a batch of n
/// transitions is the prefix of any larger batch with the same seed.
/// `n_actions` of the batch is `env.n_actions()` even if an action is never
/// drawn. An environment without actions gives an empty batch.
pub fn generate(env: &dyn Env, transitions: usize, seed: u64) -> Batch {
    let n_actions = env.n_actions();
    let mut batch = Batch::new(env.state_dim(), n_actions);
    if n_actions == 0 {
        return batch;
    }
    let rows: Vec<(Vec<f64>, usize, Step)> = (0..transitions)
        .into_par_iter()
        .map(|i| {
            let mut rng = Rng::stream(seed, i as u64);
            let state = env.sample_state(&mut rng);
            let action = rng.below(n_actions);
            let step = env.step(&state, action, &mut rng);
            (state, action, step)
        })
        .collect();
    for (state, action, step) in &rows {
        batch.push(Transition {
            state,
            action: *action,
            reward: step.reward,
            cost: step.cost,
            next_state: &step.next_state,
            done: step.done,
        });
    }
    batch
}
