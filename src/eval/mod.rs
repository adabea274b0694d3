//! Rollouts and budget sweeps.
