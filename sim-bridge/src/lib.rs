//! # sim-bridge
//!
//! Drives the real SUMO simulator from Rust for training and software-in-the-loop runs.
//!
//! - [`traci`]: our own TraCI client (batched commands, subscriptions, SUMO spawned as a
//!   child process and reaped on drop).
#![warn(missing_docs)]
pub mod scenario;
pub mod sumo;
pub mod traci;
pub mod world;
