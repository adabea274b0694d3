//! `bftq play`: a reference controller. It plays a 2-D world against a
//! running server over HTTP (the v1 API: start an episode, act at each
//! step, send the step's feedback) and prints what the episodes realised,
//! per budget. Episode `e` of budget `j` has the seed and the world draws
//! `bftq eval` gives it ([`episode_seed`]), so against a server of the same
//! model and mode it plays `bftq eval`'s episodes, over the network.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Value, json};

use super::args::PlayArgs;
use super::commands::say_results;
use super::load_world;
use crate::env::Env;
use crate::eval::{BudgetResult, Episode, WORLD_STREAM, episode_seed};
use crate::rng::Rng;

/// How long a refused connection is tried again (a server starting).
const CONNECT_WAIT: Duration = Duration::from_secs(10);

/// One keep-alive HTTP/1.1 connection, re-opened when the server closes it.
struct Client {
    host: String,
    stream: Option<BufReader<TcpStream>>,
}

impl Client {
    fn new(server: &str) -> Result<Self> {
        let host = server
            .strip_prefix("http://")
            .with_context(|| format!("--server {server}: expected http://HOST:PORT"))?
            .trim_end_matches('/')
            .to_string();
        Ok(Client { host, stream: None })
    }

    fn connect(&mut self) -> Result<&mut BufReader<TcpStream>> {
        if self.stream.is_none() {
            // A server started just before may not listen yet: refused
            // connections are tried again for a while.
            let deadline = std::time::Instant::now() + CONNECT_WAIT;
            let tcp = loop {
                match TcpStream::connect(&self.host) {
                    Ok(tcp) => break tcp,
                    Err(e)
                        if e.kind() == std::io::ErrorKind::ConnectionRefused
                            && std::time::Instant::now() < deadline =>
                    {
                        std::thread::sleep(Duration::from_millis(50));
                    }
                    Err(e) => return Err(e).with_context(|| format!("connect to {}", self.host)),
                }
            };
            tcp.set_nodelay(true)?;
            tcp.set_read_timeout(Some(Duration::from_secs(30)))?;
            self.stream = Some(BufReader::new(tcp));
        }
        self.stream.as_mut().context("no connection")
    }

    /// Sends one request; returns the status and the JSON body (null if none).
    fn call(&mut self, method: &str, path: &str, body: Option<&Value>) -> Result<(u16, Value)> {
        match self.try_call(method, path, body) {
            Ok(answer) => Ok(answer),
            // A keep-alive connection the server closed: once more, anew.
            Err(_) => {
                self.stream = None;
                self.try_call(method, path, body)
            }
        }
    }

    fn try_call(&mut self, method: &str, path: &str, body: Option<&Value>) -> Result<(u16, Value)> {
        let host = self.host.clone();
        let payload = body.map(Value::to_string).unwrap_or_default();
        let stream = self.connect()?;
        let request = format!(
            "{method} {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{payload}",
            payload.len()
        );
        stream.get_mut().write_all(request.as_bytes())?;
        let mut line = String::new();
        stream.read_line(&mut line)?;
        let status: u16 = line
            .split_whitespace()
            .nth(1)
            .and_then(|s| s.parse().ok())
            .with_context(|| format!("{host} answered {line:?}"))?;
        let mut length = 0;
        let mut close = false;
        loop {
            line.clear();
            stream.read_line(&mut line)?;
            let header = line.trim_end();
            if header.is_empty() {
                break;
            }
            if let Some((name, value)) = header.split_once(':') {
                let value = value.trim();
                if name.eq_ignore_ascii_case("content-length") {
                    length = value.parse().with_context(|| format!("content-length {value:?}"))?;
                } else if name.eq_ignore_ascii_case("connection") && value.eq_ignore_ascii_case("close") {
                    close = true;
                }
            }
        }
        let mut bytes = vec![0; length];
        stream.read_exact(&mut bytes)?;
        if close {
            self.stream = None;
        }
        let value = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes).with_context(|| format!("{method} {path}: the answer is not JSON"))?
        };
        Ok((status, value))
    }

    /// A call that must answer `expected`.
    fn expect(&mut self, expected: u16, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
        let (status, value) = self.call(method, path, body)?;
        if status != expected {
            bail!("{method} {path} answered {status}: {value}");
        }
        Ok(value)
    }
}

/// Plays the episodes and prints their statistics per budget.
pub(super) fn play_cmd(a: PlayArgs) -> Result<()> {
    let world = load_world(a.world.as_deref())?;
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if let Some(b) = a.budgets.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        bail!("budget {b} is not a finite number >= 0");
    }
    let mut client = Client::new(&a.server)?;
    let bar = ProgressBar::new((a.episodes * a.budgets.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("playing [{bar:30}] {pos}/{len} episodes {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut results = Vec::new();
    for (j, &budget) in a.budgets.iter().enumerate() {
        let mut episodes = Vec::with_capacity(a.episodes);
        for e in 0..a.episodes as u64 {
            let seed = episode_seed(a.seed, j, e);
            episodes.push(play_one(&mut client, &world, budget, seed)?);
            bar.inc(1);
        }
        results.push(BudgetResult::of(budget, &episodes));
    }
    bar.finish_and_clear();
    say_results(&results, a.json)
}

/// One episode over HTTP: start, then act and feed back each step; an
/// episode cut by the horizon is ended by DELETE.
fn play_one(client: &mut Client, world: &dyn Env, budget: f64, seed: u64) -> Result<Episode> {
    let created = client.expect(
        201,
        "POST",
        "/v1/episodes",
        Some(&json!({"budget": budget, "seed": seed})),
    )?;
    let id = created["episode_id"]
        .as_str()
        .context("the episode answer has no episode_id")?
        .to_string();
    let mut state = world.start();
    let mut rng = Rng::stream(seed, WORLD_STREAM);
    let mut ep = Episode::empty();
    let mut ended = false;
    for t in 0..world.horizon() {
        let acted = client.expect(
            200,
            "POST",
            &format!("/v1/episodes/{id}/act"),
            Some(&json!({"state": state, "step": t})),
        )?;
        let action = acted["action"].as_u64().context("the act answer has no action")? as usize;
        if action >= world.n_actions() {
            bail!(
                "the server answered action {action}, the world has {} actions: serve a model of this world",
                world.n_actions()
            );
        }
        if t == 0 {
            ep.estimate = acted["expected_reward"]
                .as_f64()
                .zip(acted["expected_cost"].as_f64())
                .map(|(r, c)| [r, c]);
        }
        let step = world.step(&state, action, &mut rng);
        ep.reward += step.reward;
        ep.cost += step.cost;
        ep.length += 1;
        client.expect(
            204,
            "POST",
            &format!("/v1/episodes/{id}/feedback"),
            Some(&json!({
                "step": t,
                "reward": step.reward,
                "cost": step.cost,
                "next_state": step.next_state,
                "done": step.done,
            })),
        )?;
        state = step.next_state;
        if step.done {
            ended = true;
            break;
        }
    }
    if !ended {
        client.expect(204, "DELETE", &format!("/v1/episodes/{id}"), None)?;
    }
    ep.last_state = state;
    Ok(ep)
}
