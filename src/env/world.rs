//! The seed paper's continuous N x N world (Section 5), exactly as
//! docs/formats.md §2 specifies it: its JSON file, its checks and its dynamics.

use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize, de::Error as _};

use super::{Env, EnvError, Step};
use crate::rng::Rng;

/// Action 0: x + 1.
pub const MOVE_RIGHT: usize = 0;
/// Action 1: y + 1.
pub const MOVE_BOTTOM: usize = 1;
/// Action 2: stay and end the episode with reward 0 and cost 0.
pub const DONT_MOVE: usize = 2;
/// The action names, in index order.
pub const ACTION_NAMES: [&str; 3] = ["move_right", "move_bottom", "dont_move"];

/// How many uniform draws [`Env::sample_state`] tries before giving up.
const SAMPLE_ATTEMPTS: usize = 10_000;

/// The built-in 5x5 world; kept as a file so it can be tuned, read and
/// copied by users without touching the code.
const PAPER_5X5_JSON: &str = include_str!("../../worlds/paper-5x5.json");

/// A closed disc: a point at distance <= `radius` from `center` is inside.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Disc {
    #[serde(deserialize_with = "de_point")]
    pub center: [f64; 2],
    pub radius: f64,
}

impl Disc {
    /// True when `p` is in the closed disc.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let dx = p[0] - self.center[0];
        let dy = p[1] - self.center[1];
        // sqrt and the basic operations are correctly rounded in IEEE 754, so
        // the test gives the same answer on every platform, even on the rim.
        (dx * dx + dy * dy).sqrt() <= self.radius
    }
}

/// A 2-D world (docs/formats.md §2). Fields are public so worlds can be built in
/// code; [`World::validate`] checks what [`World::from_json_str`] checks.
///
/// Unknown JSON fields are ignored so that files written for a later version
/// (with new optional fields) still load. `holes` may be omitted (no hole).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// N: states are in [0, N - 1]^2.
    #[serde(deserialize_with = "de_size")]
    pub size: usize,
    /// Where evaluation episodes start.
    #[serde(deserialize_with = "de_point")]
    pub start: [f64; 2],
    /// Reaching it gives reward 1 and ends the episode.
    pub goal: Disc,
    /// Falling into one gives cost 1 and ends the episode.
    #[serde(default)]
    pub holes: Vec<Disc>,
    /// Standard deviation of the Gaussian noise added to each coordinate by a move.
    pub noise_std: f64,
    /// Maximum number of steps of an episode.
    #[serde(deserialize_with = "de_horizon")]
    pub horizon: usize,
    /// Features appended to the state that carry nothing: each uniform in
    /// [0, N - 1], drawn afresh by every move (and by a batch's state
    /// draws), half-way at the start. A policy must learn to ignore them:
    /// states are `2 + distractors` wide. 0 (the default) is the 2-D world.
    #[serde(default, skip_serializing_if = "is_zero", deserialize_with = "de_distractors")]
    pub distractors: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// Most distractor features a world may have.
pub const MAX_DISTRACTORS: usize = 1000;

impl World {
    /// Reads, parses and checks a world file.
    pub fn load(path: impl AsRef<Path>) -> Result<World, EnvError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| EnvError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        World::from_json_str(&text, &path.display().to_string())
    }

    /// Parses and checks a world from JSON text; `source_name` (a file name,
    /// "request body", ...) is put in the error messages.
    pub fn from_json_str(text: &str, source_name: &str) -> Result<World, EnvError> {
        let world: World = serde_json::from_str(text).map_err(|e| EnvError::Json {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        world.validate().map_err(|e| match e {
            EnvError::Invalid { field, message } => EnvError::Invalid {
                field,
                message: format!("{message} (in {source_name})"),
            },
            other => other,
        })?;
        Ok(world)
    }

    /// The world as pretty-printed JSON, in the format [`World::load`] reads.
    ///
    /// Non-finite numbers (which [`World::validate`] rejects) come out as
    /// `null`, as serde_json writes them.
    pub fn to_json_pretty(&self) -> String {
        match serde_json::to_string_pretty(self) {
            Ok(s) => s,
            // Only maps with non-string keys or a failing writer can make
            // serde_json fail; a World has neither.
            Err(e) => unreachable!("a World always serializes to JSON: {e}"),
        }
    }

    /// Checks every value against its domain; the error names the first
    /// offending field and the value found.
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.size < 2 {
            return Err(invalid("size", format!("must be an integer >= 2, found {}", self.size)));
        }
        check_point("start", self.start, self.max_coord())?;
        check_point("goal.center", self.goal.center, self.max_coord())?;
        check_radius("goal.radius", self.goal.radius)?;
        for (i, hole) in self.holes.iter().enumerate() {
            check_point(&format!("holes[{i}].center"), hole.center, self.max_coord())?;
            check_radius(&format!("holes[{i}].radius"), hole.radius)?;
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(invalid(
                "noise_std",
                format!("must be a finite number >= 0, found {}", self.noise_std),
            ));
        }
        if self.distractors > MAX_DISTRACTORS {
            return Err(invalid(
                "distractors",
                format!(
                    "must be an integer in 0..={MAX_DISTRACTORS}, found {}",
                    self.distractors
                ),
            ));
        }
        if self.horizon < 1 {
            return Err(invalid(
                "horizon",
                format!("must be an integer >= 1, found {}", self.horizon),
            ));
        }
        Ok(())
    }

    /// The project's built-in 5x5 world, `worlds/paper-5x5.json`.
    ///
    /// # Panics
    /// Only if that file, embedded at compile time, is broken; a unit test
    /// guards against it.
    pub fn paper_5x5() -> World {
        match World::from_json_str(PAPER_5X5_JSON, "worlds/paper-5x5.json (built in)") {
            Ok(w) => w,
            Err(e) => panic!("the built-in world is broken: {e}"),
        }
    }

    /// The largest coordinate, N - 1.
    pub fn max_coord(&self) -> f64 {
        self.size as f64 - 1.0
    }

    /// True when `p` ends an episode: inside the goal or any hole.
    pub fn is_terminal(&self, p: [f64; 2]) -> bool {
        self.goal.contains(p) || self.holes.iter().any(|h| h.contains(p))
    }

    /// Appends the distractor features, uniform in [0, N - 1].
    fn draw_distractors(&self, state: &mut Vec<f64>, rng: &mut Rng) {
        let hi = self.max_coord();
        state.extend((0..self.distractors).map(|_| rng.uniform_in(0.0, hi)));
    }

    /// Clips to [0, N - 1]; `max`/`min` rather than `clamp`, which panics on
    /// the empty range an unchecked world with size 0 would give.
    fn clip(&self, v: f64) -> f64 {
        v.max(0.0).min(self.max_coord())
    }
}

impl Env for World {
    fn state_dim(&self) -> usize {
        2 + self.distractors
    }

    fn n_actions(&self) -> usize {
        ACTION_NAMES.len()
    }

    fn action_names(&self) -> Vec<String> {
        ACTION_NAMES.iter().map(|s| s.to_string()).collect()
    }

    fn start(&self) -> Vec<f64> {
        let mut s = self.start.to_vec();
        s.resize(self.state_dim(), self.max_coord() / 2.0);
        s
    }

    /// docs/formats.md §2. A move always draws two normals (x noise, then y noise),
    /// even with `noise_std == 0`, so the random stream advances the same way
    /// whatever the noise level, then one uniform per distractor;
    /// `dont_move` draws nothing.
    ///
    /// # Panics
    /// If `state` has fewer than 2 entries or `action >= 3`: both are
    /// programming errors of the caller, never user input.
    fn step(&self, state: &[f64], action: usize, rng: &mut Rng) -> Step {
        let (dx, dy) = match action {
            MOVE_RIGHT => (1.0, 0.0),
            MOVE_BOTTOM => (0.0, 1.0),
            DONT_MOVE => {
                return Step {
                    next_state: state.to_vec(),
                    reward: 0.0,
                    cost: 0.0,
                    done: true,
                };
            }
            _ => panic!("action {action} is out of range for a 2-D world (0..3)"),
        };
        let noise_x = rng.normal();
        let noise_y = rng.normal();
        let p = [
            self.clip(state[0] + dx + self.noise_std * noise_x),
            self.clip(state[1] + dy + self.noise_std * noise_y),
        ];
        // The goal is tested first: a point in both the goal and a hole is a success.
        let (reward, cost, done) = if self.goal.contains(p) {
            (1.0, 0.0, true)
        } else if self.holes.iter().any(|h| h.contains(p)) {
            (0.0, 1.0, true)
        } else {
            (0.0, 0.0, false)
        };
        let mut next_state = p.to_vec();
        self.draw_distractors(&mut next_state, rng);
        Step {
            next_state,
            reward,
            cost,
            done,
        }
    }

    fn horizon(&self) -> usize {
        self.horizon
    }

    /// Rejection sampling over [0, N - 1]^2 (x drawn before y), rejecting
    /// points in the goal or a hole. After 10,000 rejected draws (a world
    /// almost entirely covered by discs) it returns the start state rather
    /// than loop forever.
    fn sample_state(&self, rng: &mut Rng) -> Vec<f64> {
        let hi = self.max_coord();
        for _ in 0..SAMPLE_ATTEMPTS {
            let x = rng.uniform_in(0.0, hi);
            let y = rng.uniform_in(0.0, hi);
            if !self.is_terminal([x, y]) {
                let mut s = vec![x, y];
                self.draw_distractors(&mut s, rng);
                return s;
            }
        }
        self.start()
    }
}

fn invalid(field: &str, message: String) -> EnvError {
    EnvError::Invalid {
        field: field.to_string(),
        message,
    }
}

fn check_point(field: &str, p: [f64; 2], max: f64) -> Result<(), EnvError> {
    if p.iter().all(|v| v.is_finite() && (0.0..=max).contains(v)) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be [x, y] with both coordinates in [0, {max}], found {p:?}"),
        ))
    }
}

fn check_radius(field: &str, r: f64) -> Result<(), EnvError> {
    if r.is_finite() && r > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be a finite number > 0, found {r}")))
    }
}

/// Reads `[x, y]`: serde's own message for a wrong length of a fixed array
/// ("trailing characters") does not say what was expected.
fn de_point<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    match v[..] {
        [x, y] => Ok([x, y]),
        _ => Err(D::Error::custom(format!(
            "a point must be [x, y] (2 numbers), found {v:?}"
        ))),
    }
}

fn de_size<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    de_count(d, "size", 2)
}

fn de_horizon<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    de_count(d, "horizon", 1)
}

fn de_distractors<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    de_count(d, "distractors", 0)
}

/// Reads a count with a message naming the field: serde's own message for a
/// negative or fractional `usize` says neither which field nor what is valid.
/// An integral float such as `5.0` is taken as the integer it denotes.
fn de_count<'de, D: Deserializer<'de>>(d: D, field: &str, min: usize) -> Result<usize, D::Error> {
    let n = serde_json::Number::deserialize(d)?;
    let as_count = n.as_u64().and_then(|u| usize::try_from(u).ok()).or_else(|| {
        n.as_f64()
            .filter(|f| f.fract() == 0.0 && *f >= 0.0 && *f <= 9_007_199_254_740_992.0)
            .map(|f| f as usize)
    });
    as_count.ok_or_else(|| D::Error::custom(format!("`{field}` must be an integer >= {min}, found {n}")))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "a failing test should panic")]
mod tests {
    use super::*;

    #[test]
    fn built_in_world_parses_and_is_valid() {
        let w = World::paper_5x5();
        assert_eq!(w.size, 5);
        assert_eq!(w.start, [0.0, 0.0]);
        assert_eq!(w.goal.center, [4.0, 4.0]);
        assert_eq!(w.horizon, 20);
        assert!(w.validate().is_ok());
    }

    #[test]
    fn rim_of_a_disc_is_inside() {
        let d = Disc {
            center: [2.0, 0.0],
            radius: 0.5,
        };
        assert!(d.contains([2.5, 0.0]));
        assert!(d.contains([2.0, 0.5]));
        assert!(!d.contains([2.5000001, 0.0]));
    }

    #[test]
    fn counts_reject_negative_and_fractional_values_by_name() {
        let base = |size: &str| {
            format!(
                r#"{{"size": {size}, "start": [0, 0], "goal": {{"center": [1, 1], "radius": 0.5}},
                    "noise_std": 0, "horizon": 3}}"#
            )
        };
        for bad in ["-3", "2.5"] {
            let err = World::from_json_str(&base(bad), "w.json").unwrap_err().to_string();
            assert!(err.contains("`size`") && err.contains(bad), "{err}");
            assert!(err.contains("line") && err.contains("column"), "{err}");
        }
        let w = World::from_json_str(&base("4.0"), "w.json").unwrap();
        assert_eq!(w.size, 4);
    }
}
