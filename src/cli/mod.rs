//! The `bftq` command line (CONTRACTS §3): one binary, one subcommand per job.
//!
//! Every command prints `--help`, exits non-zero with a one-line cause on bad
//! input, and never panics on what a user typed.

mod args;
mod commands;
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
            eprintln!("bftq: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_tracing(verbose: bool) {
    let default = if verbose { "bftq=debug,info" } else { "bftq=info,warn" };
    let filter = tracing_subscriber::EnvFilter::try_from_env("BFTQ_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}
