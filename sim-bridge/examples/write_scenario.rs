//! Writes the SUMO files of a scenario into a folder, to run or inspect them by hand:
//! `cargo run -p sim-bridge --example write_scenario -- OUT_DIR [M,P] [SEED]`.
use sim_bridge::scenario::{LoadPair, ScenarioConfig, ScenarioFiles};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(
        args.next()
            .ok_or("usage: write_scenario OUT_DIR [M,P] [SEED]")?,
    );
    let mut config = ScenarioConfig::default();
    if let Some(load) = args.next() {
        config.load = load.parse::<LoadPair>()?;
    }
    if let Some(seed) = args.next() {
        config.seed = seed.parse()?;
    }
    let files = ScenarioFiles::write(&config, &dir)?;
    println!("{}", files.sumocfg.display());
    Ok(())
}
