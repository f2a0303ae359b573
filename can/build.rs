// A build script fails loudly: a missing DBC or OUT_DIR ends the build with its message.
#![allow(clippy::expect_used)]

//! Generates the frame codec from `dbc/platoon.dbc`, the one definition of every frame.

use std::path::PathBuf;

use dbc_codegen::{Config, FeatureConfig};

fn main() {
    let dbc_path = "dbc/platoon.dbc";
    println!("cargo:rerun-if-changed={dbc_path}");
    let dbc = std::fs::read_to_string(dbc_path).expect("dbc/platoon.dbc is readable");
    let out =
        PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("frames.rs");
    Config::builder()
        .dbc_name("platoon.dbc")
        .dbc_content(&dbc)
        .impl_debug(FeatureConfig::Always)
        .impl_error(FeatureConfig::Gated("std"))
        .check_ranges(FeatureConfig::Always)
        .build()
        .write_to_file(&out)
        .expect("dbc/platoon.dbc generates");
}
