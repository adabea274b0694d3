//! The episode store: live episodes, their budget chain, expiry and limits.
//!
//! Locking, hidden behind [`EpisodeStore::start`], [`act`](EpisodeStore::act),
//! [`get`](EpisodeStore::get) and [`end`](EpisodeStore::end):
//! - a fixed set of shards, each a `Mutex<HashMap>` from id to episode, held
//!   only to find, insert or remove an entry;
//! - one `Mutex` per episode, held for the whole of an act (the policy call
//!   included, a few µs), so acts on one episode are serialized while acts
//!   on different episodes never wait for each other;
//! - never two at once, except that the sweeper, holding a shard, *tries* an
//!   episode's lock and skips it if busy (a busy episode is in use, not idle),
//!   so there is no lock order to get wrong. No lock is held across `.await`:
//!   nothing here is async.
//!
//! Lifetimes: an episode expires when unused (created, acted on, retried or
//! ended) for longer than the TTL: the sweeper removes it, and any access
//! finding it expired removes it too. `--max-episodes` caps *live* episodes;
//! an ended one stops counting at once, and is kept as ended until its TTL so
//! that later calls get 409 rather than 404; at most another `max_episodes`
//! ended episodes are kept, beyond which an ended episode is forgotten at
//! once (later calls get 404).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, TryLockError};
use std::time::{Duration, Instant, SystemTime};

use serde::ser::SerializeStruct;
use serde::{Serialize, Serializer};

use super::domain::{Budget, Entropy, EpisodeId, rfc3339};
use super::error::ApiError;
use crate::policy::Decision;

const SHARDS: usize = 64;

/// Limits of the store.
#[derive(Debug, Clone, PartialEq)]
pub struct StoreConfig {
    /// Idle time after which an episode is forgotten.
    pub ttl: Duration,
    /// Live episodes at most.
    pub max_episodes: usize,
    /// How often the background sweeper looks for expired episodes.
    pub sweep_every: Duration,
}

/// An episode as `GET /v1/episodes/{id}` shows it (times in RFC 3339, UTC).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeView {
    pub episode_id: EpisodeId,
    /// The budget the next act is decided with.
    pub budget: f64,
    /// The next step (the number of acts so far).
    pub step: u64,
    pub ended: bool,
    pub seed: u64,
    /// The fingerprint of the model the episode runs on.
    #[serde(serialize_with = "as_str")]
    pub model_version: Arc<str>,
    #[serde(serialize_with = "as_rfc3339")]
    pub created_at: SystemTime,
    #[serde(serialize_with = "as_rfc3339")]
    pub last_used_at: SystemTime,
    /// Models with price floors only: the floor the first step picked,
    /// which every later step follows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor: Option<f64>,
}

fn as_str<S: Serializer>(v: &Arc<str>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v)
}

fn as_rfc3339<S: Serializer>(t: &SystemTime, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&rfc3339(*t))
}

/// One act: the budget it was decided with, its step and the decision
/// (serialized as one flat object: `budget`, `step`, the decision's fields).
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    /// The episode's budget before this act.
    pub budget: f64,
    /// 0-based.
    pub step: u64,
    pub decision: Decision,
}

impl Acted {
    /// How many fields [`Acted::serialize_fields`] writes, at most.
    pub const FIELDS: usize = 2 + Decision::FIELDS;

    /// Writes `budget`, `step` and the decision's fields into a struct being
    /// serialized.
    pub fn serialize_fields<S: SerializeStruct>(&self, s: &mut S) -> Result<(), S::Error> {
        s.serialize_field("budget", &self.budget)?;
        s.serialize_field("step", &self.step)?;
        self.decision.serialize_fields(s)
    }

    /// Writes the same fields as [`Acted::serialize_fields`] into an object
    /// being written.
    pub fn write_fields(&self, o: &mut crate::json::Object<'_>) {
        o.f64("budget", self.budget);
        o.u64("step", self.step);
        self.decision.write_fields(o);
    }
}

impl Serialize for Acted {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut s = serializer.serialize_struct("Acted", Self::FIELDS)?;
        self.serialize_fields(&mut s)?;
        s.end()
    }
}

/// What an act is decided from: the episode's budget, seed and step, and
/// the price-floor variant (none at the first step, then the one the first
/// decision named).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActInput {
    pub budget: f64,
    pub seed: u64,
    pub step: u64,
    pub floor: Option<usize>,
    /// A retry of the last step: the same inputs again, so the same
    /// decision (decisions depend only on the model, the seed and the
    /// states), not a new one.
    pub retry: bool,
}

/// What a retry of the last step needs besides the episode: the state it
/// was played at and the budget it was decided with. (Its step is the one
/// before the episode's; its floor the episode's, but none at step 0.)
#[derive(Debug)]
struct Last {
    state: Vec<f64>,
    budget: f64,
}

#[derive(Debug)]
struct Episode {
    budget: f64,
    step: u64,
    seed: u64,
    model_version: Arc<str>,
    created_at: SystemTime,
    /// When it was created and last used, by the monotonic clock: the
    /// wall-clock time of the last use is `created_at` plus their
    /// difference, so a use reads one clock, not two.
    created: Instant,
    last_used: Instant,
    ended: bool,
    /// Removed from the store (expired or forgotten): an act that found the
    /// entry just before must not use it.
    gone: bool,
    /// The last act's state and inputs, to answer a retry of its step by
    /// deciding it again: an episode keeps no decision.
    last: Option<Last>,
    /// The policy variant (price floor) its first step picked, and that
    /// floor (models with floors only).
    floor: Option<usize>,
    last_floor: Option<f64>,
}

impl Episode {
    fn expired(&self, now: Instant, ttl: Duration) -> bool {
        now.saturating_duration_since(self.last_used) > ttl
    }

    fn touch(&mut self, now: Instant) {
        self.last_used = now;
    }

    /// Decides the next step and moves the budget chain on.
    fn advance<F>(&mut self, state: &[f64], now: Instant, decide: F) -> Result<Acted, ApiError>
    where
        F: FnOnce(ActInput) -> Result<Decision, ApiError>,
    {
        let input = ActInput {
            budget: self.budget,
            seed: self.seed,
            step: self.step,
            floor: self.floor,
            retry: false,
        };
        let decision = decide(input)?;
        // The first decision picks the price-floor variant; the episode keeps it.
        self.floor = Some(decision.variant);
        self.last_floor = decision.floor;
        self.budget = decision.next_budget;
        self.step += 1;
        // The last state's buffer is reused: no allocation per act.
        let mut kept = self.last.take().map(|l| l.state).unwrap_or_default();
        kept.clear();
        kept.extend_from_slice(state);
        self.last = Some(Last {
            state: kept,
            budget: input.budget,
        });
        self.touch(now);
        Ok(Acted {
            budget: input.budget,
            step: input.step,
            decision,
        })
    }

    /// An act for a `step` other than the next: the last act decided again
    /// from its inputs if it is a retry of it (same step, same state), else
    /// a conflict.
    fn replay<F>(&mut self, step: u64, state: &[f64], now: Instant, decide: F) -> Result<Acted, ApiError>
    where
        F: FnOnce(ActInput) -> Result<Decision, ApiError>,
    {
        let next = self.step;
        let conflict = |message: String| ApiError::StepConflict {
            expected: next,
            found: step,
            message,
        };
        // The last act, when there is one, is step `next - 1`.
        let retried = step.checked_add(1) == Some(next);
        match &self.last {
            Some(last) if retried && last.state == state => {
                let input = ActInput {
                    budget: last.budget,
                    seed: self.seed,
                    step,
                    // The first step decides without a floor and picks the
                    // one every later step follows.
                    floor: self.floor.filter(|_| step > 0),
                    retry: true,
                };
                let decision = decide(input)?;
                self.touch(now);
                Ok(Acted {
                    budget: input.budget,
                    step,
                    decision,
                })
            }
            Some(_) if retried => Err(conflict(format!("step {step} was already played with another state"))),
            _ if step > next => Err(conflict(format!("step {step} skips ahead: the next step is {next}"))),
            _ => Err(conflict(format!(
                "step {step} is stale: the next step is {next}, and only the last one can be retried"
            ))),
        }
    }

    fn view(&self, id: EpisodeId) -> EpisodeView {
        EpisodeView {
            episode_id: id,
            budget: self.budget,
            step: self.step,
            ended: self.ended,
            seed: self.seed,
            model_version: self.model_version.clone(),
            created_at: self.created_at,
            last_used_at: self
                .created_at
                .checked_add(self.last_used.saturating_duration_since(self.created))
                .unwrap_or(self.created_at),
            floor: self.last_floor,
        }
    }
}

type Shard = Mutex<HashMap<EpisodeId, Arc<Mutex<Episode>>, BuildHasherDefault<IdHasher>>>;

/// The hash of an episode id: its high 64 bits. Ids are random bits drawn
/// by the server: a client gets the ids it is given and can only keep some
/// and end others, and a cluster of ids colliding in one shard's table
/// would have to match the shard's 6 bits and the table's bucket bits, so
/// their map needs no keyed hash. The low bits pick the shard, so within one
/// shard they are alike and must not be the hash.
#[derive(Debug, Default)]
struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write_u128(&mut self, bits: u128) {
        self.0 = (bits >> 64) as u64;
    }

    /// Not what an [`EpisodeId`] hashes with (it writes one `u128`), but
    /// correct for anything.
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(b);
        }
    }
}

/// Every episode of a server.
#[derive(Debug)]
pub struct EpisodeStore {
    shards: Box<[Shard]>,
    live: AtomicUsize,
    ended: AtomicUsize,
    config: StoreConfig,
    model_version: Arc<str>,
    entropy: Entropy,
    last_sweep: Mutex<Instant>,
}

/// A poisoned lock only means a panic elsewhere; episodes are changed only
/// after their decision succeeded, so what the lock guards is still whole.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn try_lock<T>(m: &Mutex<T>) -> Option<MutexGuard<'_, T>> {
    match m.try_lock() {
        Ok(g) => Some(g),
        Err(TryLockError::Poisoned(p)) => Some(p.into_inner()),
        Err(TryLockError::WouldBlock) => None,
    }
}

impl EpisodeStore {
    /// An empty store whose episodes run on the model `model_version`.
    pub fn new(config: StoreConfig, model_version: &str) -> Self {
        EpisodeStore {
            shards: (0..SHARDS).map(|_| Mutex::new(HashMap::default())).collect(),
            live: AtomicUsize::new(0),
            ended: AtomicUsize::new(0),
            config,
            model_version: model_version.into(),
            entropy: Entropy::from_os(),
            last_sweep: Mutex::new(Instant::now()),
        }
    }

    /// The store's limits.
    pub fn config(&self) -> &StoreConfig {
        &self.config
    }

    /// Live (not ended, not expired-and-swept) episodes.
    pub fn live(&self) -> usize {
        self.live.load(Ordering::Acquire)
    }

    /// A seed for a request that gave none.
    pub fn fresh_seed(&self) -> u64 {
        self.entropy.rng().next_u64()
    }

    /// Starts an episode with `budget`, and `seed` or a fresh one.
    pub fn start(&self, budget: Budget, seed: Option<u64>) -> Result<EpisodeView, ApiError> {
        self.reserve()?;
        let mut rng = self.entropy.rng();
        let seed = seed.unwrap_or_else(|| rng.next_u64());
        let (now, started) = (SystemTime::now(), Instant::now());
        let episode = Episode {
            budget: budget.get(),
            step: 0,
            seed,
            model_version: self.model_version.clone(),
            created_at: now,
            created: started,
            last_used: started,
            ended: false,
            gone: false,
            last: None,
            floor: None,
            last_floor: None,
        };
        loop {
            let id = EpisodeId::from_bits((u128::from(rng.next_u64()) << 64) | u128::from(rng.next_u64()));
            let mut shard = lock(&self.shards[id.shard(SHARDS)]);
            if let std::collections::hash_map::Entry::Vacant(slot) = shard.entry(id) {
                let view = episode.view(id);
                slot.insert(Arc::new(Mutex::new(episode)));
                return Ok(view);
            }
        }
    }

    /// Acts on episode `id` at `state`: `decide` makes the decision from
    /// its [`ActInput`], under the episode's lock. With `step`, the act must
    /// be the next step, or a retry of the last one with the same state,
    /// which `decide` is asked again with the same inputs (`retry` set) and
    /// which changes nothing.
    pub fn act<F>(&self, id: EpisodeId, state: &[f64], step: Option<u64>, decide: F) -> Result<Acted, ApiError>
    where
        F: FnOnce(ActInput) -> Result<Decision, ApiError>,
    {
        self.with_episode(id, |ep, now| {
            if ep.ended {
                return Err(ApiError::EpisodeEnded(id));
            }
            match step {
                Some(step) if step != ep.step => ep.replay(step, state, now, decide),
                _ => ep.advance(state, now, decide),
            }
        })
    }

    /// The episode `id` (reading it does not count as using it).
    pub fn get(&self, id: EpisodeId) -> Result<EpisodeView, ApiError> {
        self.with_episode(id, |ep, _| Ok(ep.view(id)))
    }

    /// Ends episode `id`.
    pub fn end(&self, id: EpisodeId) -> Result<(), ApiError> {
        self.with_episode(id, |ep, now| {
            if ep.ended {
                return Err(ApiError::EpisodeEnded(id));
            }
            ep.ended = true;
            ep.last = None;
            ep.touch(now);
            self.live.fetch_sub(1, Ordering::AcqRel);
            let max = self.config.max_episodes;
            if self
                .ended
                .fetch_update(Ordering::AcqRel, Ordering::Acquire, |c| (c < max).then_some(c + 1))
                .is_err()
            {
                ep.gone = true; // no room to remember it
            }
            Ok(())
        })
    }

    /// Removes expired episodes; returns how many.
    pub fn sweep(&self) -> usize {
        *lock(&self.last_sweep) = Instant::now();
        let (now, ttl) = (Instant::now(), self.config.ttl);
        let mut removed = 0;
        for shard in self.shards.iter() {
            lock(shard).retain(|_, entry| {
                let Some(mut ep) = try_lock(entry) else {
                    return true;
                };
                if !ep.gone && ep.expired(now, ttl) {
                    self.retire(&mut ep);
                    removed += 1;
                }
                !ep.gone
            });
        }
        removed
    }

    /// Takes a live-episode slot, sweeping first if the cap is reached (at
    /// most once a second, so a flood of refused creates cannot keep the
    /// shards busy).
    fn reserve(&self) -> Result<(), ApiError> {
        let max = self.config.max_episodes;
        let take = || {
            self.live
                .fetch_update(Ordering::AcqRel, Ordering::Acquire, |c| (c < max).then_some(c + 1))
                .is_ok()
        };
        if take() {
            return Ok(());
        }
        let due = try_lock(&self.last_sweep)
            .is_some_and(|last| last.elapsed() >= self.config.sweep_every.min(Duration::from_secs(1)));
        if due && self.sweep() > 0 && take() {
            return Ok(());
        }
        Err(ApiError::TooManyEpisodes(max))
    }

    /// Runs `f` on episode `id` under its lock, after the lazy expiry check;
    /// removes the entry afterwards if it is gone.
    fn with_episode<R>(
        &self,
        id: EpisodeId,
        f: impl FnOnce(&mut Episode, Instant) -> Result<R, ApiError>,
    ) -> Result<R, ApiError> {
        let unknown = || ApiError::UnknownEpisode(id.to_string());
        let shard = &self.shards[id.shard(SHARDS)];
        let entry = lock(shard).get(&id).cloned().ok_or_else(unknown)?;
        let mut ep = lock(&entry);
        let now = Instant::now();
        if !ep.gone && ep.expired(now, self.config.ttl) {
            self.retire(&mut ep);
        }
        let result = if ep.gone { Err(unknown()) } else { f(&mut ep, now) };
        let gone = ep.gone;
        drop(ep);
        if gone {
            let mut map = lock(shard);
            if map.get(&id).is_some_and(|e| Arc::ptr_eq(e, &entry)) {
                map.remove(&id);
            }
        }
        result
    }

    /// Marks an expired episode gone and frees its slot (exactly once: only
    /// under its lock, and only if not gone yet).
    fn retire(&self, ep: &mut Episode) {
        ep.gone = true;
        let counter = if ep.ended { &self.ended } else { &self.live };
        counter.fetch_sub(1, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests;
