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
//!   so there is no lock order to get wrong. No lock of the memory store is
//!   held across `.await`: nothing of it is async (the Redis store's own
//!   locks are tokio's, see [`redis`]).
//!
//! Lifetimes: an episode expires when unused (created, acted on, retried or
//! ended) for longer than the TTL: the sweeper removes it, and any access
//! finding it expired removes it too. `--max-episodes` caps *live* episodes;
//! an ended one stops counting at once, and is kept as ended until its TTL so
//! that later calls get 409 rather than 404; at most another `max_episodes`
//! ended episodes are kept, beyond which an ended episode is forgotten at
//! once (later calls get 404).

mod clock;
mod episode;
mod error;
mod redis;

pub use clock::{Clock, ManualClock, SystemClock};
pub use episode::{Acted, Decide, EpisodeView, FedBack, Feedback, ModelKey, Outcome};
pub use error::StoreError;
pub use redis::RedisStore;

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, TryLockError};
use std::time::{Duration, Instant};

use episode::Episode;

use super::domain::{Budget, Entropy, EpisodeId};
use crate::policy::Stepper;

const SHARDS: usize = 64;

/// Where `bftq serve` keeps its episodes (`--store`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum StoreSpec {
    /// This process's memory: fastest; a restart loses every episode, and
    /// replicas do not share them.
    #[default]
    Memory,
    /// Redis at `url` (`redis://HOST:PORT[/DB]`), keys under `prefix:`:
    /// shared by every replica, kept across restarts.
    Redis { url: String, prefix: String },
}

impl StoreSpec {
    /// `memory`, or a `redis://` URL with the key prefix `prefix`.
    pub fn parse(store: &str, prefix: &str) -> Result<Self, String> {
        if store == "memory" {
            return Ok(StoreSpec::Memory);
        }
        if !(store.starts_with("redis://") || store.starts_with("rediss://")) {
            return Err(format!("--store {store:?}: expected memory or redis://HOST:PORT[/DB]"));
        }
        let prefix_ok = !prefix.is_empty() && prefix.bytes().all(|b| b.is_ascii_graphic() && b != b':');
        if !prefix_ok {
            return Err(format!(
                "--store-prefix {prefix:?}: expected printable ASCII without ':' or spaces"
            ));
        }
        Ok(StoreSpec::Redis {
            url: store.to_string(),
            prefix: prefix.to_string(),
        })
    }
}

/// The episodes of a server, in memory or in Redis: the same answers to
/// the same calls (one behavioural suite runs against both).
#[derive(Debug)]
pub enum Episodes {
    Memory(EpisodeStore),
    Redis(Box<RedisStore>),
}

impl Episodes {
    /// Opens the store `spec` names; a Redis store must be reachable now.
    pub async fn open(spec: &StoreSpec, config: StoreConfig, clock: Arc<dyn Clock>) -> Result<Self, StoreError> {
        Ok(match spec {
            StoreSpec::Memory => Episodes::Memory(EpisodeStore::with_clock(config, clock)),
            StoreSpec::Redis { url, prefix } => {
                Episodes::Redis(Box::new(RedisStore::connect(url, prefix, config).await?))
            }
        })
    }

    /// `memory` or `redis`.
    pub fn kind(&self) -> &'static str {
        match self {
            Episodes::Memory(_) => "memory",
            Episodes::Redis(_) => "redis",
        }
    }

    /// The store's limits.
    pub fn config(&self) -> &StoreConfig {
        match self {
            Episodes::Memory(s) => s.config(),
            Episodes::Redis(s) => s.config(),
        }
    }

    /// A seed for a request that gave none.
    pub fn fresh_seed(&self) -> u64 {
        match self {
            Episodes::Memory(s) => s.fresh_seed(),
            Episodes::Redis(s) => s.fresh_seed(),
        }
    }

    /// Whether the store can be used now (Redis answers PING).
    pub async fn ready(&self) -> Result<(), StoreError> {
        match self {
            Episodes::Memory(_) => Ok(()),
            Episodes::Redis(s) => s.ping().await,
        }
    }

    /// Live episodes (with Redis, every replica's).
    pub async fn live(&self) -> Result<usize, StoreError> {
        match self {
            Episodes::Memory(s) => Ok(s.live()),
            Episodes::Redis(s) => s.live().await,
        }
    }

    /// Live episodes on `model` (with Redis, every replica's).
    pub async fn live_on(&self, model: &ModelKey) -> Result<usize, StoreError> {
        match self {
            Episodes::Memory(_) => Ok(model.live()),
            Episodes::Redis(s) => s.live_on(model.fingerprint()).await,
        }
    }

    /// Starts an episode on `model` with `budget`, and `seed` or a fresh one.
    pub async fn start(&self, budget: Budget, seed: Option<u64>, model: &ModelKey) -> Result<EpisodeView, StoreError> {
        match self {
            Episodes::Memory(s) => s.start(budget, seed, model),
            Episodes::Redis(s) => s.start(budget, seed, model.fingerprint()).await,
        }
    }

    /// Acts on episode `id` at `state` (see [`EpisodeStore::act`]); with
    /// Redis, `decide` may be asked again when an act on another replica
    /// moved the episode on first.
    pub async fn act(
        &self,
        id: EpisodeId,
        state: &[f64],
        step: Option<u64>,
        decide: impl Decide,
    ) -> Result<Acted, StoreError> {
        match self {
            Episodes::Memory(s) => s.act(id, state, step, decide),
            Episodes::Redis(s) => s.act(id, state, step, decide).await,
        }
    }

    /// The episode `id` (reading it does not count as using it).
    pub async fn get(&self, id: EpisodeId) -> Result<EpisodeView, StoreError> {
        match self {
            Episodes::Memory(s) => s.get(id),
            Episodes::Redis(s) => s.get(id).await,
        }
    }

    /// Ends episode `id`.
    pub async fn end(&self, id: EpisodeId) -> Result<(), StoreError> {
        match self {
            Episodes::Memory(s) => s.end(id),
            Episodes::Redis(s) => s.end(id).await,
        }
    }

    /// Takes the feedback of a step of episode `id` (see
    /// [`EpisodeStore::feedback`]).
    pub async fn feedback(&self, id: EpisodeId, feedback: &Feedback) -> Result<FedBack, StoreError> {
        match self {
            Episodes::Memory(s) => s.feedback(id, feedback),
            Episodes::Redis(s) => s.feedback(id, feedback).await,
        }
    }

    /// Removes expired episodes of the memory store (Redis expires its own).
    pub fn sweep(&self) -> usize {
        match self {
            Episodes::Memory(s) => s.sweep(),
            Episodes::Redis(_) => 0,
        }
    }
}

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
    entropy: Entropy,
    clock: Arc<dyn Clock>,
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
    /// An empty store.
    pub fn new(config: StoreConfig) -> Self {
        Self::with_clock(config, Arc::new(SystemClock))
    }

    /// The same, with expiry and times by `clock`.
    pub fn with_clock(config: StoreConfig, clock: Arc<dyn Clock>) -> Self {
        EpisodeStore {
            shards: (0..SHARDS).map(|_| Mutex::new(HashMap::default())).collect(),
            live: AtomicUsize::new(0),
            ended: AtomicUsize::new(0),
            config,
            entropy: Entropy::from_os(),
            last_sweep: Mutex::new(clock.now()),
            clock,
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

    /// Starts an episode on `model` with `budget`, and `seed` or a fresh one.
    pub fn start(&self, budget: Budget, seed: Option<u64>, model: &ModelKey) -> Result<EpisodeView, StoreError> {
        self.reserve()?;
        model.started();
        let mut rng = self.entropy.rng();
        let seed = seed.unwrap_or_else(|| rng.next_u64());
        let stepper = Stepper::new(budget.get(), seed);
        let episode = Episode::new(stepper, model.clone(), self.clock.now(), self.clock.wall());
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
    /// the step's [`Stepper`], under the episode's lock. With `step`, the
    /// act must be the next step, or a retry of the last one with the same
    /// state, which `decide` is asked again with the same stepper (the
    /// answer has `retry` set) and which changes nothing.
    pub fn act(
        &self,
        id: EpisodeId,
        state: &[f64],
        step: Option<u64>,
        decide: impl Decide,
    ) -> Result<Acted, StoreError> {
        self.with_episode(id, |ep, now| {
            if ep.ended {
                return Err(StoreError::EpisodeEnded(id));
            }
            ep.act(state, step, now, decide)
        })
    }

    /// The episode `id` (reading it does not count as using it).
    pub fn get(&self, id: EpisodeId) -> Result<EpisodeView, StoreError> {
        self.with_episode(id, |ep, _| Ok(ep.view(id)))
    }

    /// Ends episode `id`.
    pub fn end(&self, id: EpisodeId) -> Result<(), StoreError> {
        self.with_episode(id, |ep, now| {
            if ep.ended {
                return Err(StoreError::EpisodeEnded(id));
            }
            self.finish(ep, now);
            Ok(())
        })
    }

    /// Takes the feedback of step `feedback.step` of episode `id`: the step
    /// must have been acted; the same feedback again changes nothing (a
    /// repeat, even after the episode ended); other values for a step with
    /// feedback are a conflict; `done` ends the episode.
    pub fn feedback(&self, id: EpisodeId, feedback: &Feedback) -> Result<FedBack, StoreError> {
        self.with_episode(id, |ep, now| {
            let repeat = ep.feedback(id, feedback, now)?;
            let ended = (!repeat && feedback.done).then(|| {
                self.finish(ep, now);
                ep.outcome()
            });
            Ok(FedBack {
                repeat,
                model_version: ep.model().fingerprint().clone(),
                ended,
            })
        })
    }

    /// Ends a live episode: its slot freed, kept as ended while there is
    /// room.
    fn finish(&self, ep: &mut Episode, now: Instant) {
        ep.end(now);
        self.live.fetch_sub(1, Ordering::AcqRel);
        ep.model().stopped();
        let max = self.config.max_episodes;
        if self
            .ended
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |c| (c < max).then_some(c + 1))
            .is_err()
        {
            ep.gone = true; // no room to remember it
        }
    }

    /// Removes expired episodes; returns how many.
    pub fn sweep(&self) -> usize {
        let (now, ttl) = (self.clock.now(), self.config.ttl);
        *lock(&self.last_sweep) = now;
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
    fn reserve(&self) -> Result<(), StoreError> {
        let max = self.config.max_episodes;
        let take = || {
            self.live
                .fetch_update(Ordering::AcqRel, Ordering::Acquire, |c| (c < max).then_some(c + 1))
                .is_ok()
        };
        if take() {
            return Ok(());
        }
        let now = self.clock.now();
        let due = try_lock(&self.last_sweep).is_some_and(|last| {
            now.saturating_duration_since(*last) >= self.config.sweep_every.min(Duration::from_secs(1))
        });
        if due && self.sweep() > 0 && take() {
            return Ok(());
        }
        Err(StoreError::TooManyEpisodes(max))
    }

    /// Runs `f` on episode `id` under its lock, after the lazy expiry check;
    /// removes the entry afterwards if it is gone.
    fn with_episode<R>(
        &self,
        id: EpisodeId,
        f: impl FnOnce(&mut Episode, Instant) -> Result<R, StoreError>,
    ) -> Result<R, StoreError> {
        let unknown = || StoreError::UnknownEpisode(id);
        let shard = &self.shards[id.shard(SHARDS)];
        let entry = lock(shard).get(&id).cloned().ok_or_else(unknown)?;
        let mut ep = lock(&entry);
        let now = self.clock.now();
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
        if ep.ended {
            self.ended.fetch_sub(1, Ordering::AcqRel);
        } else {
            self.live.fetch_sub(1, Ordering::AcqRel);
            ep.model().stopped();
        }
    }
}

#[cfg(test)]
mod tests;
