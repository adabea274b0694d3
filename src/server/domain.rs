//! Newtypes that check themselves: episode ids and budgets; and the server's
//! source of fresh ids and seeds.

use std::fmt;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize, Serializer};

use crate::rng::Rng;

/// An episode's id: 128 random bits, written as 32 lowercase hex digits.
///
/// Ids are handles, not secrets: they are unique and hard to hit by chance,
/// but drawn from a non-cryptographic generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EpisodeId(u128);

/// A string that is not an episode id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("an episode id is 32 lowercase hex digits")]
pub struct InvalidEpisodeId;

impl EpisodeId {
    pub(crate) fn from_bits(bits: u128) -> Self {
        EpisodeId(bits)
    }

    /// Which of `n` shards holds this id (the bits are random, so the low
    /// ones spread evenly).
    pub(crate) fn shard(self, n: usize) -> usize {
        (self.0 as u64 % n as u64) as usize
    }
}

impl FromStr for EpisodeId {
    type Err = InvalidEpisodeId;

    fn from_str(s: &str) -> Result<Self, InvalidEpisodeId> {
        // One spelling per id: uppercase would make two strings name one episode.
        let canonical = s.len() == 32 && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        if !canonical {
            return Err(InvalidEpisodeId);
        }
        u128::from_str_radix(s, 16).map(EpisodeId).map_err(|_| InvalidEpisodeId)
    }
}

impl fmt::Display for EpisodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:032x}", self.0)
    }
}

impl Serialize for EpisodeId {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A budget as a request gives it: finite and >= 0 (it may exceed the
/// model's grid; the policy clamps it and says so).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "f64", into = "f64")]
pub struct Budget(f64);

/// A budget that is negative or not finite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("must be a finite number >= 0, found {0}")]
pub struct InvalidBudget(pub f64);

impl Budget {
    /// Checks `value`.
    pub fn new(value: f64) -> Result<Budget, InvalidBudget> {
        if value.is_finite() && value >= 0.0 {
            Ok(Budget(value))
        } else {
            Err(InvalidBudget(value))
        }
    }

    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }
}

impl TryFrom<f64> for Budget {
    type Error = InvalidBudget;
    fn try_from(value: f64) -> Result<Self, InvalidBudget> {
        Budget::new(value)
    }
}

impl From<Budget> for f64 {
    fn from(b: Budget) -> f64 {
        b.0
    }
}

/// An integer >= 0 in a request (a seed, a step), read as JSON Schema
/// reads one: `42`, and also `42.0` or `4.2e1`, which are the same number
/// (the spec says `integer`, and for JSON Schema that is any number with no
/// fractional part). Written with a fraction or an exponent, it must be at
/// most 2^53: beyond that such a literal may not be the integer it looks
/// like once read as a double.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Whole(pub u64);

/// The largest integer below which every integer is a double.
const EXACT_IN_F64: f64 = 9_007_199_254_740_992.0;

impl<'de> Deserialize<'de> for Whole {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Whole;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an integer >= 0 (at most 2^53 if written with a fraction or an exponent)")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Whole, E> {
                Ok(Whole(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Whole, E> {
                u64::try_from(v)
                    .map(Whole)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Whole, E> {
                if v.fract() == 0.0 && (0.0..=EXACT_IN_F64).contains(&v) {
                    Ok(Whole(v as u64))
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Float(v), &self))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// Fresh ids and seeds: a per-process seed from the OS (std's randomly keyed
/// hasher, the clock and the pid) and a counter, each draw its own stream.
#[derive(Debug)]
pub(crate) struct Entropy {
    seed: u64,
    counter: AtomicU64,
}

impl Entropy {
    pub(crate) fn from_os() -> Self {
        use std::hash::{BuildHasher, RandomState};
        let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
        let seed = RandomState::new().hash_one((now.as_nanos(), std::process::id()));
        Entropy {
            seed,
            counter: AtomicU64::new(0),
        }
    }

    /// A generator no other call of this process gets.
    pub(crate) fn rng(&self) -> Rng {
        Rng::stream(self.seed, self.counter.fetch_add(1, Ordering::Relaxed))
    }
}

/// The admin API's bearer token. Its `Debug` does not show it; comparing
/// a presented token takes the same time wherever they differ.
#[derive(Clone)]
pub struct AdminToken(String);

/// Two tokens are equal as [`AdminToken::matches`] says, in constant time.
impl PartialEq for AdminToken {
    fn eq(&self, other: &AdminToken) -> bool {
        self.matches(other.0.as_bytes())
    }
}

impl Eq for AdminToken {}

impl std::fmt::Debug for AdminToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AdminToken(<redacted>)")
    }
}

impl AdminToken {
    /// A token: printable ASCII without spaces (what an `Authorization`
    /// header carries), not empty.
    pub fn new(token: &str) -> Result<AdminToken, String> {
        if token.is_empty() || !token.bytes().all(|b| b.is_ascii_graphic()) {
            return Err("the admin token must be printable ASCII without spaces, and not empty".into());
        }
        if token.len() < 16 {
            tracing::warn!("the admin token is shorter than 16 characters: easy to guess");
        }
        Ok(AdminToken(token.to_string()))
    }

    /// Whether `presented` is the token, in time that depends on the
    /// lengths only, never on where the bytes differ.
    pub fn matches(&self, presented: &[u8]) -> bool {
        let token = self.0.as_bytes();
        let mut diff = u8::from(token.len() != presented.len());
        for (i, &b) in token.iter().enumerate() {
            diff |= b ^ presented.get(i).copied().unwrap_or(!b);
        }
        std::hint::black_box(diff) == 0
    }
}

/// `t` as RFC 3339 in UTC with milliseconds, e.g. `2026-12-12T05:11:00.000Z`.
pub(crate) fn rfc3339(t: SystemTime) -> String {
    let d = t.duration_since(UNIX_EPOCH).unwrap_or_default();
    let secs = d.as_secs();
    let (y, m, day) = civil_from_days((secs / 86_400) as i64);
    let rem = secs % 86_400;
    format!(
        "{y:04}-{m:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        d.subsec_millis()
    )
}

/// Days since 1970-01-01 to (year, month, day) in the proleptic Gregorian
/// calendar (H. Hinnant's `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn ids_round_trip_and_refuse_other_spellings() {
        let id = EpisodeId::from_bits(0x0123_4567_89ab_cdef_0011_2233_4455_6677);
        let text = id.to_string();
        assert_eq!(text, "0123456789abcdef0011223344556677");
        assert_eq!(text.parse::<EpisodeId>(), Ok(id));
        for bad in [
            "",
            "0123",
            &text.to_uppercase(),
            &format!("{text}0"),
            "g123456789abcdef0011223344556677",
        ] {
            assert_eq!(bad.parse::<EpisodeId>(), Err(InvalidEpisodeId), "{bad:?}");
        }
    }

    #[test]
    fn budgets_are_finite_and_not_negative() {
        assert_eq!(Budget::new(0.0).map(Budget::get), Ok(0.0));
        assert_eq!(Budget::new(100.0).map(Budget::get), Ok(100.0));
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            assert!(Budget::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn whole_numbers_may_be_written_as_json_schema_allows() {
        let read = |json: &str| serde_json::from_str::<Whole>(json).map(|w| w.0).ok();
        assert_eq!(read("42"), Some(42));
        assert_eq!(read("42.0"), Some(42));
        assert_eq!(read("4.2e1"), Some(42));
        assert_eq!(read("-0.0"), Some(0));
        assert_eq!(read("18446744073709551615"), Some(u64::MAX));
        assert_eq!(read("9007199254740992.0"), Some(1 << 53));
        for bad in [
            "-1",
            "1.5",
            "9007199254740994.0",
            "1e19",
            "18446744073709551616",
            "\"1\"",
            "null",
        ] {
            assert_eq!(read(bad), None, "{bad}");
        }
    }

    #[test]
    fn admin_tokens_match_only_themselves() {
        let t = AdminToken::new("s3cret-token-0123").expect("a valid token");
        assert!(t.matches(b"s3cret-token-0123"));
        for other in [
            &b"s3cret-token-0124"[..],
            b"s3cret-token-012",
            b"s3cret-token-01234",
            b"",
            b"S3cret-token-0123",
        ] {
            assert!(!t.matches(other), "{:?}", String::from_utf8_lossy(other));
        }
        assert!(AdminToken::new("").is_err());
        assert!(AdminToken::new("two words").is_err());
        assert_eq!(format!("{t:?}"), "AdminToken(<redacted>)");
    }

    #[test]
    fn rfc3339_matches_known_dates() {
        let at = |s| rfc3339(UNIX_EPOCH + Duration::from_millis(s));
        assert_eq!(at(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(at(951_782_400_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(at(1_700_000_000_123), "2023-11-14T22:13:20.123Z");
        assert_eq!(at(4_107_542_399_000), "2100-02-28T23:59:59.000Z");
    }
}
