//! Episodes in Redis, shared by every `bftq serve` pointed at the same
//! Redis and prefix: an act may reach any replica, retries included.
//!
//! Keys (`P` is `--store-prefix`):
//!
//! | key | type | what |
//! |---|---|---|
//! | `P:ep:{id}` | hash | `e`: the episode (postcard [`Record`]), `s`: its next step, `x`: `1` once ended, `b0`: its starting budget, `f:{k}`: the digest of step `k`'s feedback, `R` and `C`: the rewards and costs reported |
//! | `P:live` | sorted set | the live episodes' ids, scored by when they expire (ms) |
//! | `P:ended` | sorted set | the ended episodes kept (at most `--max-episodes`), scored likewise |
//! | `P:models:{fingerprint}:live` | sorted set | the live episodes on one model, scored likewise |
//!
//! Every write is one Lua script, atomic in Redis: creating checks the
//! live-episode cap; an act is a compare-and-set on the step (the record is
//! written only if the step is still the one the decision was made for; a
//! lost race is decided again from the record the script returns); ending
//! marks the episode and frees its slot. Expiry is Redis's own (`PEXPIRE`,
//! refreshed by every use), and the sorted set's scores follow it, so a
//! replica that dies leaves nothing behind. Time in the scripts is Redis's
//! (`TIME`), so replicas' clocks need not agree.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use redis::aio::ConnectionManager;
use serde::{Deserialize, Serialize};

use super::episode::{Acted, Decide, EpisodeView, FedBack, Feedback, Outcome, Plan, plan};
use super::{StoreConfig, StoreError};
use crate::policy::{Decision, Stepper, VariantId};
use crate::server::domain::{Budget, Entropy, EpisodeId};

/// How long a store call may take before it counts as Redis being away.
const CALL_TIMEOUT: Duration = Duration::from_secs(2);
/// Lost compare-and-set races an act retries before it gives up (acts on
/// one episode queue per replica, so a race is with another replica).
const MAX_RACES: usize = 64;
/// Acts on one episode within a replica wait for each other on one of
/// these locks (by the id's bits), so that they do not race in Redis.
const LOCK_STRIPES: usize = 1024;
/// Records this replica last wrote or read, at most: an act on an episode
/// whose record is here takes one round trip (the compare-and-set), else
/// two (a read first). A record here may be stale (another replica moved
/// the episode on): the compare-and-set finds out and returns the current
/// one, so it is never trusted beyond a hint.
const CACHED: usize = 1 << 16;

/// Creates an episode: `KEYS` episode, live set, the model's live set;
/// `ARGV` record, ttl ms, max live, id, the starting budget. Returns 1, 0 (the cap is reached)
/// or -1 (the id exists).
const CREATE: &str = r"
local t = redis.call('TIME')
local now = t[1] * 1000 + math.floor(t[2] / 1000)
redis.call('ZREMRANGEBYSCORE', KEYS[2], '-inf', now)
redis.call('ZREMRANGEBYSCORE', KEYS[3], '-inf', now)
if redis.call('ZCARD', KEYS[2]) >= tonumber(ARGV[3]) then return 0 end
if redis.call('EXISTS', KEYS[1]) == 1 then return -1 end
redis.call('HSET', KEYS[1], 'e', ARGV[1], 's', '0', 'x', '0', 'b0', ARGV[5])
redis.call('PEXPIRE', KEYS[1], ARGV[2])
redis.call('ZADD', KEYS[2], now + tonumber(ARGV[2]), ARGV[4])
redis.call('ZADD', KEYS[3], now + tonumber(ARGV[2]), ARGV[4])
return 1
";

/// An act's compare-and-set: `KEYS` episode, live set, the model's live
/// set; `ARGV` the step the
/// decision was made at, the new record, the new step, ttl ms, id.
/// Returns {1} (written), {0} (gone), {2} (ended), {3, record} (another
/// act moved the episode on first: its record), each with a second element
/// (nil but for 3).
const ACT: &str = r"
local t = redis.call('TIME')
local cur = redis.call('HMGET', KEYS[1], 's', 'x')
if not cur[1] then return {0, false} end
if cur[2] == '1' then return {2, false} end
if cur[1] ~= ARGV[1] then return {3, redis.call('HGET', KEYS[1], 'e')} end
redis.call('HSET', KEYS[1], 'e', ARGV[2], 's', ARGV[3])
redis.call('PEXPIRE', KEYS[1], ARGV[4])
local expires = t[1] * 1000 + math.floor(t[2] / 1000) + tonumber(ARGV[4])
redis.call('ZADD', KEYS[2], expires, ARGV[5])
redis.call('ZADD', KEYS[3], expires, ARGV[5])
return {1, false}
";

/// A use that changes nothing (a retry of the last step): the TTL
/// refreshed, if the episode is still at the step the retry was decided
/// for. `KEYS` episode, live set, the model's live set; `ARGV` ttl ms, id,
/// the episode's next
/// step. Returns as [`ACT`] does.
const TOUCH: &str = r"
local t = redis.call('TIME')
local cur = redis.call('HMGET', KEYS[1], 's', 'x')
if not cur[1] then return {0, false} end
if cur[2] == '1' then return {2, false} end
if cur[1] ~= ARGV[3] then return {3, redis.call('HGET', KEYS[1], 'e')} end
redis.call('PEXPIRE', KEYS[1], ARGV[1])
local expires = t[1] * 1000 + math.floor(t[2] / 1000) + tonumber(ARGV[1])
redis.call('ZADD', KEYS[2], expires, ARGV[2])
redis.call('ZADD', KEYS[3], expires, ARGV[2])
return {1, false}
";

/// Ends an episode: `KEYS` episode, live set, ended set, the model's live
/// set; `ARGV` ttl ms,
/// id, max ended. Returns 1, 0 (gone) or 2 (already ended). As in memory,
/// at most `max ended` ended episodes are kept (until their TTL, answering
/// 409); past it an ended episode is forgotten at once (404).
const END: &str = r"
local t = redis.call('TIME')
local now = t[1] * 1000 + math.floor(t[2] / 1000)
local x = redis.call('HGET', KEYS[1], 'x')
if not x then return 0 end
if x == '1' then return 2 end
redis.call('ZREM', KEYS[2], ARGV[2])
redis.call('ZREM', KEYS[4], ARGV[2])
redis.call('ZREMRANGEBYSCORE', KEYS[3], '-inf', now)
if redis.call('ZCARD', KEYS[3]) >= tonumber(ARGV[3]) then
  redis.call('DEL', KEYS[1])
  return 1
end
redis.call('HSET', KEYS[1], 'x', '1')
redis.call('PEXPIRE', KEYS[1], ARGV[1])
redis.call('ZADD', KEYS[3], now + tonumber(ARGV[1]), ARGV[2])
return 1
";

/// A step's feedback: `KEYS` episode, live set, ended set, the model's
/// live set; `ARGV` step, digest, reward, cost, done (0/1), ttl ms, id, max
/// ended. Returns five elements (nil where there is nothing): {0} (gone),
/// {1} (the same feedback again), {2} (ended), {3, next step} (not acted
/// yet), {4} (other feedback for the step), or
/// {5 (taken) or 6 (taken, and the episode ended), record, reward total,
/// cost total, starting budget}. Feedback is kept as `f:{step}` (its
/// digest) with the totals `R` and `C`; ending is [`END`]'s.
const FEEDBACK: &str = r"
local t = redis.call('TIME')
local now = t[1] * 1000 + math.floor(t[2] / 1000)
local cur = redis.call('HMGET', KEYS[1], 's', 'x', 'f:' .. ARGV[1])
if not cur[1] then return {0, false, false, false, false} end
if cur[3] then
  if cur[3] == ARGV[2] then return {1, false, false, false, false} end
  return {4, false, false, false, false}
end
if cur[2] == '1' then return {2, false, false, false, false} end
if tonumber(ARGV[1]) >= tonumber(cur[1]) then return {3, cur[1], false, false, false} end
redis.call('HSET', KEYS[1], 'f:' .. ARGV[1], ARGV[2])
local r = redis.call('HINCRBYFLOAT', KEYS[1], 'R', ARGV[3])
local c = redis.call('HINCRBYFLOAT', KEYS[1], 'C', ARGV[4])
local rest = redis.call('HMGET', KEYS[1], 'e', 'b0')
if ARGV[5] == '1' then
  redis.call('ZREM', KEYS[2], ARGV[7])
  redis.call('ZREM', KEYS[4], ARGV[7])
  redis.call('ZREMRANGEBYSCORE', KEYS[3], '-inf', now)
  if redis.call('ZCARD', KEYS[3]) >= tonumber(ARGV[8]) then
    redis.call('DEL', KEYS[1])
  else
    redis.call('HSET', KEYS[1], 'x', '1')
    redis.call('PEXPIRE', KEYS[1], ARGV[6])
    redis.call('ZADD', KEYS[3], now + tonumber(ARGV[6]), ARGV[7])
  end
  return {6, rest[1], r, c, rest[2]}
end
redis.call('PEXPIRE', KEYS[1], ARGV[6])
redis.call('ZADD', KEYS[2], now + tonumber(ARGV[6]), ARGV[7])
redis.call('ZADD', KEYS[4], now + tonumber(ARGV[6]), ARGV[7])
return {5, rest[1], r, c, rest[2]}
";

/// Live episodes: `KEYS` a live set (all, or one model's). Drops the
/// expired, counts the rest.
const LIVE: &str = r"
local t = redis.call('TIME')
redis.call('ZREMRANGEBYSCORE', KEYS[1], '-inf', t[1] * 1000 + math.floor(t[2] / 1000))
return redis.call('ZCARD', KEYS[1])
";

/// The layout of [`Record`]: a build reads only its own (replicas of
/// different builds on one prefix must agree on it).
const RECORD_VERSION: u8 = 1;

/// What is kept of an episode (postcard; floats keep their bits).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Record {
    /// [`RECORD_VERSION`].
    version: u8,
    model_version: String,
    seed: u64,
    step: u64,
    budget: f64,
    variant: Option<usize>,
    floor: Option<f64>,
    created_ms: u64,
    last_used_ms: u64,
    /// The last act: its step's budget, variant and floor, and its state.
    last: Option<LastAct>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct LastAct {
    budget: f64,
    variant: Option<usize>,
    floor: Option<f64>,
    state: Vec<f64>,
}

impl Record {
    fn stepper(&self) -> Stepper {
        Stepper::resume(
            self.budget,
            self.seed,
            self.step,
            self.variant.map(VariantId::new),
            self.floor,
        )
    }

    /// The stepper the last act was decided with, and its state.
    fn last(&self) -> Option<(Stepper, &[f64])> {
        let l = self.last.as_ref()?;
        let step = self.step.checked_sub(1)?;
        let before = Stepper::resume(l.budget, self.seed, step, l.variant.map(VariantId::new), l.floor);
        Some((before, &l.state))
    }

    /// The record after `decision` was played at `state` from `before`.
    fn advanced(&self, before: &Stepper, decision: &Decision, state: &[f64], now_ms: u64) -> Record {
        let mut after = *before;
        after.advance(decision);
        Record {
            step: after.step(),
            budget: after.budget(),
            variant: after.variant().map(VariantId::index),
            floor: after.floor(),
            last_used_ms: now_ms,
            last: Some(LastAct {
                budget: before.budget(),
                variant: before.variant().map(VariantId::index),
                floor: before.floor(),
                state: state.to_vec(),
            }),
            ..self.clone()
        }
    }

    fn view(&self, id: EpisodeId, ended: bool) -> EpisodeView {
        let at = |ms: u64| UNIX_EPOCH + Duration::from_millis(ms);
        EpisodeView {
            episode_id: id,
            budget: self.budget,
            step: self.step,
            ended,
            seed: self.seed,
            model_version: self.model_version.as_str().into(),
            created_at: at(self.created_ms),
            last_used_at: at(self.last_used_ms),
            floor: self.floor,
        }
    }
}

fn now_ms() -> u64 {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

/// The episode store in Redis.
pub struct RedisStore {
    conn: ConnectionManager,
    prefix: String,
    config: StoreConfig,
    entropy: Entropy,
    /// Held by an act for its read, decision and compare-and-set; each
    /// stripe also keeps the records of its episodes ([`CACHED`]).
    stripes: Box<[tokio::sync::Mutex<HashMap<EpisodeId, Record>>]>,
    create: redis::Script,
    act: redis::Script,
    touch: redis::Script,
    end: redis::Script,
    feedback: redis::Script,
    live: redis::Script,
}

impl std::fmt::Debug for RedisStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RedisStore")
            .field("prefix", &self.prefix)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

fn unavailable(e: impl std::fmt::Display) -> StoreError {
    StoreError::Unavailable(e.to_string())
}

impl RedisStore {
    /// Connects to the Redis at `url` (`redis://HOST:PORT[/DB]`); keys start
    /// with `prefix:`. Fails when Redis cannot be reached now; once
    /// connected, the connection is re-made by itself whenever it drops.
    pub async fn connect(url: &str, prefix: &str, config: StoreConfig) -> Result<Self, StoreError> {
        let client = redis::Client::open(url).map_err(|e| StoreError::Unavailable(format!("{url}: {e}")))?;
        let conn = tokio::time::timeout(CALL_TIMEOUT, client.get_connection_manager())
            .await
            .map_err(|_| StoreError::Unavailable(format!("{url}: no answer within {CALL_TIMEOUT:?}")))?
            .map_err(|e| StoreError::Unavailable(format!("{url}: {e}")))?;
        let store = RedisStore {
            conn,
            prefix: prefix.to_string(),
            config,
            entropy: Entropy::from_os(),
            stripes: (0..LOCK_STRIPES)
                .map(|_| tokio::sync::Mutex::new(HashMap::new()))
                .collect(),
            create: redis::Script::new(CREATE),
            act: redis::Script::new(ACT),
            touch: redis::Script::new(TOUCH),
            end: redis::Script::new(END),
            feedback: redis::Script::new(FEEDBACK),
            live: redis::Script::new(LIVE),
        };
        store.ping().await.map_err(|e| match e {
            StoreError::Unavailable(why) => StoreError::Unavailable(format!("{url}: {why}")),
            other => other,
        })?;
        Ok(store)
    }

    fn key(&self, id: EpisodeId) -> String {
        format!("{}:ep:{id}", self.prefix)
    }

    fn live_key(&self) -> String {
        format!("{}:live", self.prefix)
    }

    fn ended_key(&self) -> String {
        format!("{}:ended", self.prefix)
    }

    fn model_live_key(&self, model: &str) -> String {
        format!("{}:models:{model}:live", self.prefix)
    }

    fn ttl_ms(&self) -> u64 {
        u64::try_from(self.config.ttl.as_millis()).unwrap_or(u64::MAX).max(1)
    }

    /// The store's limits.
    pub fn config(&self) -> &StoreConfig {
        &self.config
    }

    /// A seed for a request that gave none.
    pub fn fresh_seed(&self) -> u64 {
        self.entropy.rng().next_u64()
    }

    /// Runs one Redis call within [`CALL_TIMEOUT`].
    async fn call<T: redis::FromRedisValue>(
        &self,
        what: &str,
        cmd: impl AsyncFnOnce(&mut ConnectionManager) -> redis::RedisResult<T>,
    ) -> Result<T, StoreError> {
        let mut conn = self.conn.clone();
        match tokio::time::timeout(CALL_TIMEOUT, cmd(&mut conn)).await {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(e)) => Err(unavailable(format_args!("redis {what}: {e}"))),
            Err(_) => Err(unavailable(format_args!(
                "redis {what}: no answer within {CALL_TIMEOUT:?}"
            ))),
        }
    }

    /// PING: is Redis there?
    pub async fn ping(&self) -> Result<(), StoreError> {
        let pong: String = self
            .call("PING", async |c| redis::cmd("PING").query_async(c).await)
            .await?;
        if pong == "PONG" {
            Ok(())
        } else {
            Err(unavailable(format_args!("PING answered {pong:?}")))
        }
    }

    /// Live episodes (of this prefix, every replica's).
    pub async fn live(&self) -> Result<usize, StoreError> {
        self.count(self.live_key()).await
    }

    /// Live episodes on the model `fingerprint` (every replica's).
    pub async fn live_on(&self, fingerprint: &str) -> Result<usize, StoreError> {
        self.count(self.model_live_key(fingerprint)).await
    }

    async fn count(&self, key: String) -> Result<usize, StoreError> {
        let n: u64 = self
            .call("live", async |c| self.live.key(&key).invoke_async(c).await)
            .await?;
        Ok(usize::try_from(n).unwrap_or(usize::MAX))
    }

    /// Starts an episode on the model `fingerprint` with `budget`, and
    /// `seed` or a fresh one.
    pub async fn start(&self, budget: Budget, seed: Option<u64>, fingerprint: &str) -> Result<EpisodeView, StoreError> {
        let mut rng = self.entropy.rng();
        let seed = seed.unwrap_or_else(|| rng.next_u64());
        let now = now_ms();
        let record = Record {
            version: RECORD_VERSION,
            model_version: fingerprint.to_string(),
            seed,
            step: 0,
            budget: budget.get(),
            variant: None,
            floor: None,
            created_ms: now,
            last_used_ms: now,
            last: None,
        };
        let blob = postcard::to_stdvec(&record).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        let (ttl, live, max) = (self.ttl_ms(), self.live_key(), self.config.max_episodes);
        let model_live = self.model_live_key(fingerprint);
        loop {
            let id = EpisodeId::from_bits((u128::from(rng.next_u64()) << 64) | u128::from(rng.next_u64()));
            let key = self.key(id);
            let created: i64 = self
                .call("create", async |c| {
                    self.create
                        .key(&key)
                        .key(&live)
                        .key(&model_live)
                        .arg(&blob)
                        .arg(ttl)
                        .arg(max)
                        .arg(id.to_string())
                        .arg(budget.get())
                        .invoke_async(c)
                        .await
                })
                .await?;
            match created {
                1 => return Ok(record.view(id, false)),
                0 => return Err(StoreError::TooManyEpisodes(max)),
                _ => continue, // an id drawn twice: draw again
            }
        }
    }

    /// The episode's record and whether it has ended.
    async fn read(&self, id: EpisodeId) -> Result<(Record, bool), StoreError> {
        let key = self.key(id);
        let (blob, ended): (Option<Vec<u8>>, Option<String>) = self
            .call("read", async |c| {
                redis::cmd("HMGET").arg(&key).arg("e").arg("x").query_async(c).await
            })
            .await?;
        let blob = blob.ok_or(StoreError::UnknownEpisode(id))?;
        Ok((decode(&blob)?, ended.as_deref() == Some("1")))
    }

    /// The record of an episode that has not ended.
    async fn read_live(&self, id: EpisodeId) -> Result<Record, StoreError> {
        match self.read(id).await? {
            (_, true) => Err(StoreError::EpisodeEnded(id)),
            (record, false) => Ok(record),
        }
    }

    /// The episode `id` (reading it does not count as using it).
    pub async fn get(&self, id: EpisodeId) -> Result<EpisodeView, StoreError> {
        let (record, ended) = self.read(id).await?;
        Ok(record.view(id, ended))
    }

    /// Acts on episode `id` at `state`, as [`super::EpisodeStore::act`]
    /// does; a race lost to an act on another replica is decided again from
    /// the episode as that act left it.
    pub async fn act(
        &self,
        id: EpisodeId,
        state: &[f64],
        step: Option<u64>,
        decide: impl Decide,
    ) -> Result<Acted, StoreError> {
        let mut cached = self.stripes[id.shard(LOCK_STRIPES)].lock().await;
        let result = self.act_on(id, state, step, &decide, cached.remove(&id)).await;
        if let Ok((_, record)) = &result {
            if cached.len() >= CACHED / LOCK_STRIPES {
                cached.clear();
            }
            cached.insert(id, record.clone());
        }
        result.map(|(acted, _)| acted)
    }

    /// An act from `known` (a record of the episode this replica saw, maybe
    /// stale) or, without one, from the record read now; the act and the
    /// record as it left it.
    async fn act_on(
        &self,
        id: EpisodeId,
        state: &[f64],
        step: Option<u64>,
        decide: &impl Decide,
        known: Option<Record>,
    ) -> Result<(Acted, Record), StoreError> {
        // A conflict found on a record from the cache is checked on the
        // record read now: the cache may be behind.
        let mut fresh = known.is_none();
        let mut record = match known {
            Some(record) => record,
            None => self.read_live(id).await?,
        };
        let (key, live, ttl) = (self.key(id), self.live_key(), self.ttl_ms());
        for _ in 0..MAX_RACES {
            // An episode never changes model: a race's record has the same.
            let model: Arc<str> = record.model_version.as_str().into();
            let model_live = self.model_live_key(&model);
            let stepper = record.stepper();
            let last = record.last();
            let mut invocation;
            let planned = match plan(&stepper, last.as_ref().map(|(b, p)| (b, *p)), step, state) {
                Err(StoreError::StepConflict { .. }) if !fresh => {
                    return Box::pin(self.act_on(id, state, step, decide, None)).await;
                }
                planned => planned?,
            };
            let (acted, next) = match planned {
                // A decision that fails on a cached record is asked again
                // on the record read now (the cache may be behind).
                Plan::Retry(before) => {
                    let decision = match decide(&model, &before) {
                        Err(_) if !fresh => return Box::pin(self.act_on(id, state, step, decide, None)).await,
                        d => d?,
                    };
                    let acted = Acted::retried(before, decision, model.clone());
                    invocation = self.touch.prepare_invoke();
                    invocation
                        .key(&key)
                        .key(&live)
                        .key(&model_live)
                        .arg(ttl)
                        .arg(id.to_string())
                        .arg(stepper.step());
                    (acted, None)
                }
                Plan::Advance => {
                    let decision = match decide(&model, &stepper) {
                        Err(_) if !fresh => return Box::pin(self.act_on(id, state, step, decide, None)).await,
                        d => d?,
                    };
                    let next = record.advanced(&stepper, &decision, state, now_ms());
                    let blob = postcard::to_stdvec(&next).map_err(|e| StoreError::Corrupt(e.to_string()))?;
                    invocation = self.act.prepare_invoke();
                    invocation.key(&key).key(&live).key(&model_live);
                    invocation
                        .arg(stepper.step())
                        .arg(blob)
                        .arg(next.step)
                        .arg(ttl)
                        .arg(id.to_string());
                    (Acted::advanced(stepper, decision, model.clone()), Some(next))
                }
            };
            let what = if next.is_some() { "act" } else { "touch" };
            let (code, current): (i64, Option<Vec<u8>>) =
                self.call(what, async |c| invocation.invoke_async(c).await).await?;
            match (code, current) {
                (1, _) => return Ok((acted, next.unwrap_or(record))),
                (2, _) => return Err(StoreError::EpisodeEnded(id)),
                (3, Some(current)) => {
                    record = decode(&current)?;
                    fresh = true;
                }
                (0, _) => return Err(StoreError::UnknownEpisode(id)),
                (code, _) => return Err(StoreError::Corrupt(format!("the {what} script answered {code}"))),
            }
        }
        Err(unavailable(format_args!(
            "episode {id}: {MAX_RACES} acts in a row lost a race"
        )))
    }

    /// The model of episode `id` in this replica's copy of its record, when
    /// no act holds it (an episode never changes model).
    fn cached_model(&self, id: EpisodeId) -> Option<String> {
        self.stripes[id.shard(LOCK_STRIPES)]
            .try_lock()
            .ok()
            .and_then(|c| c.get(&id).map(|r| r.model_version.clone()))
    }

    /// Ends episode `id`.
    pub async fn end(&self, id: EpisodeId) -> Result<(), StoreError> {
        // The model's live set is named by the record (this replica's copy
        // when no act holds it, else Redis's): an episode never changes
        // model. A record this build cannot read names none, and the
        // episode ends all the same.
        let model = match self.cached_model(id) {
            Some(model) => model,
            None => match self.read(id).await {
                Ok((_, true)) => return Err(StoreError::EpisodeEnded(id)),
                Ok((record, false)) => record.model_version,
                Err(StoreError::Corrupt(_)) => String::new(),
                Err(e) => return Err(e),
            },
        };
        let model_live = self.model_live_key(&model);
        let (key, live, ended, ttl) = (self.key(id), self.live_key(), self.ended_key(), self.ttl_ms());
        let max = self.config.max_episodes;
        let code: i64 = self
            .call("end", async |c| {
                let mut invocation = self.end.prepare_invoke();
                invocation
                    .key(&key)
                    .key(&live)
                    .key(&ended)
                    .key(&model_live)
                    .arg(ttl)
                    .arg(id.to_string())
                    .arg(max);
                invocation.invoke_async(c).await
            })
            .await?;
        match code {
            1 => Ok(()),
            2 => Err(StoreError::EpisodeEnded(id)),
            _ => Err(StoreError::UnknownEpisode(id)),
        }
    }
}

impl RedisStore {
    /// Takes the feedback of a step of episode `id`, as
    /// [`super::EpisodeStore::feedback`] does, in one script.
    pub async fn feedback(&self, id: EpisodeId, fb: &Feedback) -> Result<FedBack, StoreError> {
        let (key, live, ended, ttl) = (self.key(id), self.live_key(), self.ended_key(), self.ttl_ms());
        // The model's live set is named by the record; the script needs it
        // before it reads the record, so it is read first (an episode never
        // changes model).
        let model = match self.cached_model(id) {
            Some(model) => model,
            None => match self.read(id).await {
                Ok((record, _)) => record.model_version,
                Err(StoreError::Corrupt(_)) => String::new(),
                Err(e) => return Err(e),
            },
        };
        let model_live = self.model_live_key(&model);
        type Reply = (i64, Option<Vec<u8>>, Option<String>, Option<String>, Option<String>);
        let reply: Reply = self
            .call("feedback", async |c| {
                let mut invocation = self.feedback.prepare_invoke();
                invocation
                    .key(&key)
                    .key(&live)
                    .key(&ended)
                    .key(&model_live)
                    .arg(fb.step)
                    .arg(fb.digest().to_string())
                    .arg(fb.reward.to_string())
                    .arg(fb.cost.to_string())
                    .arg(u8::from(fb.done))
                    .arg(ttl)
                    .arg(id.to_string())
                    .arg(self.config.max_episodes);
                invocation.invoke_async(c).await
            })
            .await?;
        let number = |v: Option<String>, what: &str| -> Result<f64, StoreError> {
            v.as_deref()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| StoreError::Corrupt(format!("the feedback script's {what}: {v:?}")))
        };
        match reply {
            (0, ..) => Err(StoreError::UnknownEpisode(id)),
            (1, ..) => Ok(FedBack {
                repeat: true,
                model_version: model.as_str().into(),
                ended: None,
            }),
            (2, ..) => Err(StoreError::EpisodeEnded(id)),
            (3, next, ..) => {
                let next = next
                    .as_deref()
                    .and_then(|n| std::str::from_utf8(n).ok())
                    .and_then(|n| n.parse().ok())
                    .unwrap_or(0);
                Err(StoreError::NotActed { step: fb.step, next })
            }
            (4, ..) => Err(StoreError::FeedbackConflict { step: fb.step }),
            (code @ (5 | 6), record, reward, cost, budget) => {
                let record = decode(record.as_deref().unwrap_or_default())?;
                let ended = if code == 6 {
                    Some(Outcome {
                        budget: budget.as_deref().and_then(|b| b.parse().ok()),
                        reward: number(reward, "reward total")?,
                        cost: number(cost, "cost total")?,
                    })
                } else {
                    None
                };
                Ok(FedBack {
                    repeat: false,
                    model_version: record.model_version.as_str().into(),
                    ended,
                })
            }
            (code, ..) => Err(StoreError::Corrupt(format!("the feedback script answered {code}"))),
        }
    }
}

fn decode(blob: &[u8]) -> Result<Record, StoreError> {
    match blob.first() {
        Some(&RECORD_VERSION) => {}
        other => {
            let found = other.map_or("none".to_string(), u8::to_string);
            return Err(StoreError::Corrupt(format!(
                "an episode record of layout {found} (this build reads {RECORD_VERSION}): written by another build?"
            )));
        }
    }
    postcard::from_bytes(blob).map_err(|e| StoreError::Corrupt(format!("an episode record: {e}")))
}
