//! No library: this crate holds the workspace's cross-crate tests (`tests/tests/`), which
//! run the car's controller (`controller`) on SUMO (`sim-bridge`) against the RL
//! environment (`train`).
