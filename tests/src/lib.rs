//! No library: this crate holds the workspace's cross-crate tests (`tests/tests/`), which
//! run the car's controller (`controller`) on SUMO (`sim-bridge`) against the RL
//! environment (`train`), and check the docs' links and quoted `train` commands against
//! the files and the CLI (`tests/docs.rs`).

// The root README's Rust examples, compiled and run as doctests of this crate
// (`cargo test -p platoon-tests --doc`), so the front page cannot drift from the code.
#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
mod readme {}
