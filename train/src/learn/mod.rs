//! Learning: DQN, Double DQN and PPO on the platoon-joining environment.
//!
//! The configuration, GAE and the replay buffer are plain Rust and always built; the
//! networks and learners need libtorch and exist only with the `training` feature.
//! Acting always goes through the vehicle's own forward pass: after every update the
//! learner copies its weights into a `controller::Mlp`, and the environments' actions come
//! from that, so what is trained is exactly what the car will run.

pub mod config;
pub mod gae;
pub mod replay;

#[cfg(feature = "training")]
pub mod adam;
#[cfg(feature = "training")]
pub mod dqn;
#[cfg(feature = "training")]
pub mod envs;
#[cfg(feature = "training")]
pub mod error;
#[cfg(feature = "training")]
pub mod evaluation;
pub mod metrics;
#[cfg(feature = "training")]
pub mod net;
#[cfg(feature = "training")]
pub mod plot;
#[cfg(feature = "training")]
pub mod ppo;
#[cfg(feature = "training")]
pub mod run_dir;
#[cfg(feature = "training")]
pub mod trainer;

pub use config::{Algo, ConfigError, LearnConfig};
