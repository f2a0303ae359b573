//! # train
//!
//! The platoon-joining environment on real SUMO, the scripted baseline and evaluation.
#![warn(missing_docs)]

pub mod bench;
pub mod env;
pub mod report;
pub mod reward;
