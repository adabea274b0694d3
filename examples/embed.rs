//! A Rust controller that embeds the policy: it loads a model file and
//! decides in-process, with the library alone (no server, no CLI):
//!
//! ```text
//! cargo run --no-default-features --example embed [MODEL] [BUDGET]
//! ```
//!
//! It plays one episode of the paper's 5x5 world with the model (default
//! `models/paper-5x5.bftq`) and a budget (default 0.1), keeping the budget
//! chain with a `Stepper` as the server does for its episodes, and prints
//! every step's decision.

use std::path::PathBuf;
use std::process::ExitCode;

use bftq::env::{Env, World};
use bftq::eval::WORLD_STREAM;
use bftq::model::Model;
use bftq::policy::{Mode, Stepper};
use bftq::rng::Rng;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("embed: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/paper-5x5.bftq"),
        PathBuf::from,
    );
    let budget: f64 = args.next().map_or(Ok(0.1), |b| b.parse())?;
    let model = Model::load(&path)?;
    println!(
        "model {} ({} actions), budget {budget}",
        model.fingerprint()?,
        model.policy.n_actions()
    );

    let world = World::paper_5x5();
    let seed = 7;
    let mut stepper = Stepper::new(budget, seed);
    let mut noise = Rng::stream(seed, WORLD_STREAM);
    let mut state = world.start();
    let (mut reward, mut cost) = (0.0, 0.0);
    for _ in 0..world.horizon() {
        let d = stepper.decide(&model.policy, &state, Mode::Fitted)?;
        println!(
            "step {} at ({:.2}, {:.2}), budget {:.3}: {} (p = {:.2}), passes on {:.3}",
            stepper.step(),
            state[0],
            state[1],
            stepper.budget(),
            d.action_name,
            d.probabilities[d.action],
            d.next_budget
        );
        stepper.advance(&d);
        let out = world.step(&state, d.action, &mut noise);
        reward += out.reward;
        cost += out.cost;
        state = out.next_state;
        if out.done {
            break;
        }
    }
    println!("reward {reward}, cost {cost}");
    Ok(())
}
