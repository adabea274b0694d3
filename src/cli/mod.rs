//! The `bftq` command line (docs/formats.md §3): one binary, one subcommand per job.
//!
//! Every command prints `--help`, exits non-zero with a one-line cause on bad
//! input, and never panics on what a user typed.

/// `println!` that ends quietly when stdout is closed (`bftq eval | head`).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(&format!($($arg)*))
    };
}

mod args;
mod commands;
mod experiment;
mod logs;
mod play;
mod progress;

pub use args::{Cli, Command};

use std::process::ExitCode;

use clap::Parser;

/// Parses the process arguments, runs the command, reports errors on one line.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(cli.verbose);
    match commands::run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bftq: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line. A cause that a message already
/// quotes (`cannot read X: {source}`) is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
    }
    line
}

/// Writes a line to stdout; a closed pipe ends the process quietly with
/// success, as `head` and friends expect.
pub(crate) fn write_stdout(line: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{line}").and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("bftq: error: cannot write to stdout: {e}");
        std::process::exit(1);
    }
}

/// The world of `--world`, or the built-in 5x5 world.
pub(crate) fn load_world(path: Option<&std::path::Path>) -> anyhow::Result<crate::env::World> {
    Ok(match path {
        Some(p) => crate::env::World::load(p)?,
        None => crate::env::World::paper_5x5(),
    })
}

fn init_tracing(verbose: bool) {
    let default = if verbose { "bftq=debug,info" } else { "bftq=info,warn" };
    let filter = tracing_subscriber::EnvFilter::try_from_env("BFTQ_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}
