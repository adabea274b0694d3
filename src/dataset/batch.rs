//! The in-memory batch of logged transitions.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::hash::Fnv64;

/// One logged transition (s, a, r, c, s', done), borrowed from a [`Batch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    pub state: &'a [f64],
    pub action: usize,
    pub reward: f64,
    pub cost: f64,
    pub next_state: &'a [f64],
    pub done: bool,
}

/// A batch of transitions stored column-wise: states and next states are
/// row-major `len() x state_dim` matrices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    pub state_dim: usize,
    pub n_actions: usize,
    pub states: Vec<f64>,
    pub actions: Vec<usize>,
    pub rewards: Vec<f64>,
    pub costs: Vec<f64>,
    pub next_states: Vec<f64>,
    pub dones: Vec<bool>,
}

impl Batch {
    /// An empty batch for states of dimension `state_dim` and `n_actions` actions.
    pub fn new(state_dim: usize, n_actions: usize) -> Self {
        Batch {
            state_dim,
            n_actions,
            ..Default::default()
        }
    }

    /// Appends a transition. The caller guarantees the slice lengths and the
    /// action index (the CSV reader and the simulators check them).
    pub fn push(&mut self, t: Transition<'_>) {
        debug_assert_eq!(t.state.len(), self.state_dim);
        debug_assert_eq!(t.next_state.len(), self.state_dim);
        self.states.extend_from_slice(t.state);
        self.actions.push(t.action);
        self.rewards.push(t.reward);
        self.costs.push(t.cost);
        self.next_states.extend_from_slice(t.next_state);
        self.dones.push(t.done);
        self.n_actions = self.n_actions.max(t.action + 1);
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True when the batch holds no transition.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// State of transition `i`.
    pub fn state(&self, i: usize) -> &[f64] {
        &self.states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// Next state of transition `i`.
    pub fn next_state(&self, i: usize) -> &[f64] {
        &self.next_states[i * self.state_dim..(i + 1) * self.state_dim]
    }

    /// Transition `i`.
    pub fn get(&self, i: usize) -> Transition<'_> {
        Transition {
            state: self.state(i),
            action: self.actions[i],
            reward: self.rewards[i],
            cost: self.costs[i],
            next_state: self.next_state(i),
            done: self.dones[i],
        }
    }

    /// Iterates over the transitions in order.
    pub fn iter(&self) -> impl Iterator<Item = Transition<'_>> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// A fingerprint of the batch content (dimensions and every value, bit
    /// for bit), recorded in model files to tell which data trained them.
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv64::default();
        h.write(&(self.state_dim as u64).to_le_bytes());
        h.write(&(self.n_actions as u64).to_le_bytes());
        for t in self.iter() {
            t.state.iter().for_each(|x| h.write_f64(*x));
            h.write(&(t.action as u64).to_le_bytes());
            h.write_f64(t.reward);
            h.write_f64(t.cost);
            t.next_state.iter().for_each(|x| h.write_f64(*x));
            h.write(&[t.done as u8]);
        }
        h.finish()
    }

    /// Counts and rates, for the one-line summary printed on load.
    pub fn summary(&self) -> Summary {
        let n = self.len();
        let mut per_action = vec![0usize; self.n_actions];
        for &a in &self.actions {
            per_action[a] += 1;
        }
        let rate = |v: &[f64]| {
            if n == 0 { 0.0 } else { v.iter().sum::<f64>() / n as f64 }
        };
        Summary {
            transitions: n,
            terminal_fraction: if n == 0 {
                0.0
            } else {
                self.dones.iter().filter(|d| **d).count() as f64 / n as f64
            },
            reward_rate: rate(&self.rewards),
            cost_rate: rate(&self.costs),
            per_action,
        }
    }
}

/// What a batch holds, in numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub transitions: usize,
    pub terminal_fraction: f64,
    /// Mean reward per transition.
    pub reward_rate: f64,
    /// Mean cost per transition.
    pub cost_rate: f64,
    pub per_action: Vec<usize>,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} transitions, {:.1}% terminal, reward {:.4}/transition, cost {:.4}/transition, per action [",
            self.transitions,
            100.0 * self.terminal_fraction,
            self.reward_rate,
            self.cost_rate
        )?;
        for (a, c) in self.per_action.iter().enumerate() {
            if a > 0 {
                write!(f, ", ")?;
            }
            write!(f, "a{a}: {c}")?;
        }
        write!(f, "]")
    }
}
