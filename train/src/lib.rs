//! # train
//!
//! The platoon-joining environment on real SUMO, the scripted baseline, evaluation, and
//! (behind the `training` feature, with libtorch) the learners.
#![warn(missing_docs)]

pub mod bench;
pub mod cli;
pub mod compare;
pub mod figure;
pub mod learn;
pub mod machine;
pub mod output;
pub mod progress;
pub mod quantise;
pub mod report;
pub mod show;
pub mod study;
