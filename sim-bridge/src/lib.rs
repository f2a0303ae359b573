//! # sim-bridge
//!
//! Drives the real SUMO simulator from Rust for training and software-in-the-loop runs.
#![warn(missing_docs)]
pub mod scenario;
pub mod sumo;
