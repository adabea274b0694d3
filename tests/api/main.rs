//! The HTTP API (docs/formats.md §4) against a real server: one test binary.

#![allow(clippy::unwrap_used, reason = "a failing test should panic")]

mod helpers;
#[path = "../common/redis.rs"]
mod redis_server;

mod controller;
mod decision_log;
mod determinism;
mod episodes;
mod errors;
mod feedback;
mod floors;
mod golden;
mod lagrange;
mod lifetime;
mod limits;
mod metrics;
mod models;
mod openapi;
mod process;
mod reload;
mod replicas;
mod routes;
mod spec;
mod spec_doc;
