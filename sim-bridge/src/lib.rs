//! # sim-bridge
//!
//! Drives the real SUMO simulator from Rust for training and software-in-the-loop runs.
//!
//! - [`traci`]: our own TraCI client (batched commands, subscriptions, SUMO spawned as a
//!   child process and reaped on drop).
//! - [`scenario`]: the highway scenario as SUMO input files.
//! - [`world`]: the platoon world on a running SUMO: platoons, cruising CAVs, one joiner.
//! - [`sumo`]: finding the SUMO tools of the project's venv.
//! - [`bare`]: bare SUMO on a scenario, timed (the floor for benchmarks).
#![warn(missing_docs)]
pub mod bare;
pub mod collision_log;
mod leftovers;
pub mod scenario;
pub mod sil;
pub mod ssm_log;
pub mod sumo;
pub mod sumo_output;
pub mod traci;
pub mod world;
