//! # train
//!
//! Everything around the environment (`join-env`): evaluation and every report and
//! figure ([`report`]), studies ([`study`]), quantisation ([`quantise`]), the `train` CLI's
//! arguments ([`cli`]) and, behind the `training` feature (libtorch), the learners
//! ([`learn`]).
#![warn(missing_docs)]

pub mod cli;
pub mod learn;
pub mod machine;
pub mod progress;
pub mod quantise;
pub mod report;
pub mod revision;
pub mod study;
