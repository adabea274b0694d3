//! One episode's state machine: its budget chain (a [`Stepper`]), the last
//! act's inputs for retries, and its lifetime.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant, SystemTime};

use super::StoreError;
use crate::policy::{Decision, Stepper};
use crate::server::domain::EpisodeId;

/// An episode as `GET /v1/episodes/{id}` shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeView {
    pub episode_id: EpisodeId,
    /// The budget the next act is decided with.
    pub budget: f64,
    /// The next step (the number of acts so far).
    pub step: u64,
    pub ended: bool,
    pub seed: u64,
    /// The fingerprint of the model the episode runs on.
    pub model_version: Arc<str>,
    pub created_at: SystemTime,
    pub last_used_at: SystemTime,
    /// Models with price floors only: the floor the first step picked,
    /// which every later step follows.
    pub floor: Option<f64>,
}

/// The model an episode runs on, as the store keeps it: its fingerprint
/// and, in memory, the count of its live episodes (shared by every clone;
/// a Redis store counts in Redis instead).
#[derive(Debug, Clone)]
pub struct ModelKey {
    fingerprint: Arc<str>,
    live: Arc<AtomicUsize>,
}

impl ModelKey {
    /// The key of the model with this fingerprint, no episode counted yet.
    pub fn new(fingerprint: &str) -> Self {
        ModelKey {
            fingerprint: fingerprint.into(),
            live: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// The model's fingerprint (its `model_version`).
    pub fn fingerprint(&self) -> &Arc<str> {
        &self.fingerprint
    }

    /// Live episodes on this model in a memory store.
    /// Sequentially consistent with [`ModelKey::started`]: a drop of the
    /// model counts, then an episode start checks the catalog (see
    /// `Shared::drop_if_unused`).
    pub(super) fn live(&self) -> usize {
        self.live.load(Ordering::SeqCst)
    }

    pub(super) fn started(&self) {
        self.live.fetch_add(1, Ordering::SeqCst);
    }

    pub(super) fn stopped(&self) {
        self.live.fetch_sub(1, Ordering::AcqRel);
    }
}

/// One act: the budget it was decided with, its step and the decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    /// The episode's budget before this act.
    pub budget: f64,
    /// 0-based.
    pub step: u64,
    pub decision: Decision,
    /// A retry of the last step: the same decision again, not a new one.
    pub retry: bool,
    /// The fingerprint of the model the episode runs on (which decided).
    pub model_version: Arc<str>,
    /// The episode's seed (the draw of step `k` is stream `k` of it).
    pub seed: u64,
}

impl Acted {
    pub(super) fn advanced(before: Stepper, decision: Decision, model_version: Arc<str>) -> Self {
        Acted {
            budget: before.budget(),
            step: before.step(),
            seed: before.seed(),
            decision,
            retry: false,
            model_version,
        }
    }

    pub(super) fn retried(before: Stepper, decision: Decision, model_version: Arc<str>) -> Self {
        Acted {
            retry: true,
            ..Acted::advanced(before, decision, model_version)
        }
    }
}

/// What a controller reports of a step it played
/// (`POST /v1/episodes/{id}/feedback`).
#[derive(Debug, Clone, PartialEq)]
pub struct Feedback {
    /// The step played (0-based), one already acted.
    pub step: u64,
    pub reward: f64,
    pub cost: f64,
    /// The state the step led to, when the controller gives it.
    pub next_state: Option<Vec<f64>>,
    /// The episode ended with this step: the feedback ends it.
    pub done: bool,
}

impl Feedback {
    /// A digest of the values, by their bits: the same feedback again has
    /// the same one (never 0, which marks a step without feedback).
    pub fn digest(&self) -> u64 {
        let mut h = crate::hash::Fnv64::default();
        h.write(&self.step.to_le_bytes());
        h.write_f64(self.reward);
        h.write_f64(self.cost);
        match &self.next_state {
            None => h.write(&[0]),
            Some(s) => {
                h.write(&[1]);
                h.write(&(s.len() as u64).to_le_bytes());
                s.iter().for_each(|x| h.write_f64(*x));
            }
        }
        h.write(&[u8::from(self.done)]);
        h.finish().max(1)
    }
}

/// What a feedback did.
#[derive(Debug, Clone, PartialEq)]
pub struct FedBack {
    /// The same feedback for this step again: nothing changed.
    pub repeat: bool,
    /// The fingerprint of the episode's model.
    pub model_version: Arc<str>,
    /// Set when this feedback ended the episode (`done`).
    pub ended: Option<Outcome>,
}

/// An episode's totals when its controller ended it by feedback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The budget the episode started with (none: an episode created by an
    /// older build, which did not keep it).
    pub budget: Option<f64>,
    /// The sums of the rewards and costs reported (undiscounted, as
    /// `bftq eval` counts them).
    pub reward: f64,
    pub cost: f64,
}

/// What decides an act: given the fingerprint of the episode's model and
/// the step's stepper, the decision (a model the server has not loaded is
/// [`StoreError::ModelMismatch`]; a failed decision changes nothing).
pub trait Decide: Fn(&str, &Stepper) -> Result<Decision, StoreError> {}
impl<F: Fn(&str, &Stepper) -> Result<Decision, StoreError>> Decide for F {}

/// What an act on an episode does, whatever store keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Plan {
    /// Decide the next step and move the budget chain on.
    Advance,
    /// A retry of the last step (same step, same state): decide it again
    /// from the stepper it had, and change nothing.
    Retry(Stepper),
}

/// The plan of an act for `step` (none: the next) at `state`, on an
/// episode at `stepper` whose last act was played from `last` (its stepper
/// then, and its state); a step that is neither the next nor a retry of the
/// last is a conflict.
pub(super) fn plan(
    stepper: &Stepper,
    last: Option<(&Stepper, &[f64])>,
    step: Option<u64>,
    state: &[f64],
) -> Result<Plan, StoreError> {
    let next = stepper.step();
    let step = match step {
        Some(step) if step != next => step,
        _ => return Ok(Plan::Advance),
    };
    let conflict = |message: String| StoreError::StepConflict {
        expected: next,
        found: step,
        message,
    };
    // The last act, when there is one, is step `next - 1`.
    let retried = step.checked_add(1) == Some(next);
    match last {
        Some((before, played)) if retried && played == state => Ok(Plan::Retry(*before)),
        Some(_) if retried => Err(conflict(format!("step {step} was already played with another state"))),
        _ if step > next => Err(conflict(format!("step {step} skips ahead: the next step is {next}"))),
        _ => Err(conflict(format!(
            "step {step} is stale: the next step is {next}, and only the last one can be retried"
        ))),
    }
}

/// The last act, to answer a retry of its step by deciding it again from
/// the same inputs: an episode keeps no decision.
#[derive(Debug)]
struct Last {
    /// The stepper as it was before the act.
    before: Stepper,
    state: Vec<f64>,
}

#[derive(Debug)]
pub(super) struct Episode {
    stepper: Stepper,
    model: ModelKey,
    created_at: SystemTime,
    /// When it was created and last used, by the monotonic clock: the
    /// wall-clock time of the last use is `created_at` plus their
    /// difference, so a use reads one clock, not two.
    created: Instant,
    last_used: Instant,
    pub(super) ended: bool,
    /// Removed from the store (expired or forgotten): an act that found the
    /// entry just before must not use it.
    pub(super) gone: bool,
    last: Option<Last>,
    /// The budget it started with.
    budget0: f64,
    /// The digest of each step's feedback (0: none yet), by step.
    fed: Vec<u64>,
    reward: f64,
    cost: f64,
}

impl Episode {
    pub(super) fn new(stepper: Stepper, model: ModelKey, now: Instant, wall: SystemTime) -> Self {
        Episode {
            stepper,
            model,
            created_at: wall,
            created: now,
            last_used: now,
            ended: false,
            gone: false,
            last: None,
            budget0: stepper.budget(),
            fed: Vec::new(),
            reward: 0.0,
            cost: 0.0,
        }
    }

    /// Takes the feedback of an acted step: the same again is a repeat that
    /// changes nothing (even once ended); other values for a step that has
    /// one are a conflict. Returns whether it is a repeat; the caller ends
    /// the episode when `done` (see [`Episode::outcome`]).
    pub(super) fn feedback(&mut self, id: EpisodeId, fb: &Feedback, now: Instant) -> Result<bool, StoreError> {
        let digest = fb.digest();
        let step = usize::try_from(fb.step).ok();
        match step.and_then(|k| self.fed.get(k)) {
            Some(&d) if d == digest => return Ok(true),
            Some(&d) if d != 0 => return Err(StoreError::FeedbackConflict { step: fb.step }),
            _ => {}
        }
        if self.ended {
            return Err(StoreError::EpisodeEnded(id));
        }
        let next = self.stepper.step();
        let k = match step {
            Some(k) if fb.step < next => k,
            _ => return Err(StoreError::NotActed { step: fb.step, next }),
        };
        if self.fed.len() <= k {
            self.fed.resize(k + 1, 0);
        }
        self.fed[k] = digest;
        self.reward += fb.reward;
        self.cost += fb.cost;
        self.touch(now);
        Ok(false)
    }

    /// The totals reported so far.
    pub(super) fn outcome(&self) -> Outcome {
        Outcome {
            budget: Some(self.budget0),
            reward: self.reward,
            cost: self.cost,
        }
    }

    pub(super) fn expired(&self, now: Instant, ttl: Duration) -> bool {
        now.saturating_duration_since(self.last_used) > ttl
    }

    /// The model the episode runs on.
    pub(super) fn model(&self) -> &ModelKey {
        &self.model
    }

    pub(super) fn touch(&mut self, now: Instant) {
        self.last_used = now;
    }

    /// Ends the episode; it keeps no retry record.
    pub(super) fn end(&mut self, now: Instant) {
        self.ended = true;
        self.last = None;
        self.touch(now);
    }

    /// Acts at `state`: the next step, or (with `step`) a retry of the last
    /// one with the same state. `decide` makes the decision from the
    /// stepper of that step and the episode's model.
    pub(super) fn act(
        &mut self,
        state: &[f64],
        step: Option<u64>,
        now: Instant,
        decide: impl Decide,
    ) -> Result<Acted, StoreError> {
        let last = self.last.as_ref().map(|l| (&l.before, l.state.as_slice()));
        let model = self.model.fingerprint.clone();
        match plan(&self.stepper, last, step, state)? {
            Plan::Retry(before) => {
                let decision = decide(&model, &before)?;
                self.touch(now);
                Ok(Acted::retried(before, decision, model))
            }
            Plan::Advance => {
                let before = self.stepper;
                let decision = decide(&model, &before)?;
                self.stepper.advance(&decision);
                // The last state's buffer is reused: no allocation per act.
                let mut kept = self.last.take().map(|l| l.state).unwrap_or_default();
                kept.clear();
                kept.extend_from_slice(state);
                self.last = Some(Last { before, state: kept });
                self.touch(now);
                Ok(Acted::advanced(before, decision, model))
            }
        }
    }

    pub(super) fn view(&self, id: EpisodeId) -> EpisodeView {
        EpisodeView {
            episode_id: id,
            budget: self.stepper.budget(),
            step: self.stepper.step(),
            ended: self.ended,
            seed: self.stepper.seed(),
            model_version: self.model.fingerprint.clone(),
            created_at: self.created_at,
            last_used_at: self
                .created_at
                .checked_add(self.last_used.saturating_duration_since(self.created))
                .unwrap_or(self.created_at),
            floor: self.stepper.floor(),
        }
    }
}
