//! Load pairs as people write them: `M,P` (mixed-lane and platoon-lane veh/h), several as
//! `M,P;M,P`, or `all` for the 16 pairs of the evaluation grid (docs/MDP.md, Road and
//! traffic). One parser for the command line and the learning configuration.

use sim_bridge::scenario::{LoadPair, LoadParseError};

/// The load pairs of one evaluation, in the order given, without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadSelection(pub Vec<LoadPair>);

/// A `--loads` value is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LoadsError {
    /// A pair does not parse.
    #[error(transparent)]
    Parse(#[from] LoadParseError),
    /// A lane has no traffic.
    #[error("load pair {0} has a lane with 0 veh/h; both loads must be positive")]
    Zero(LoadPair),
    /// The same pair twice.
    #[error("load pair {0} is listed twice")]
    Repeated(LoadPair),
    /// Nothing given.
    #[error("no load pair given; use `all` or M,P such as 500,2000")]
    Empty,
    /// The road cannot carry the pair (the scenario's own check, with its limit).
    #[error("load pair {load}: {reason}")]
    OverCapacity {
        /// The pair refused.
        load: LoadPair,
        /// What the scenario says, naming the limit.
        reason: String,
    },
}

/// Parses one `M,P` with positive loads.
pub fn parse_load(text: &str) -> Result<LoadPair, LoadsError> {
    let load: LoadPair = text.parse()?;
    if load.mixed_veh_per_h == 0 || load.platoon_veh_per_h == 0 {
        return Err(LoadsError::Zero(load));
    }
    // The default scenario is the one every command runs; its check names the lane's limit.
    let scenario = sim_bridge::scenario::ScenarioConfig {
        load,
        ..sim_bridge::scenario::ScenarioConfig::default()
    };
    scenario.validate().map_err(|e| LoadsError::OverCapacity {
        load,
        reason: e.to_string(),
    })?;
    Ok(load)
}

/// Parses `all` or `M,P[;M,P...]`.
pub fn parse_loads(text: &str) -> Result<LoadSelection, LoadsError> {
    if text.trim().eq_ignore_ascii_case("all") {
        return Ok(LoadSelection(LoadPair::grid()));
    }
    let mut loads = Vec::new();
    for part in text.split(';').filter(|p| !p.trim().is_empty()) {
        let load = parse_load(part)?;
        if loads.contains(&load) {
            return Err(LoadsError::Repeated(load));
        }
        loads.push(load);
    }
    if loads.is_empty() {
        return Err(LoadsError::Empty);
    }
    Ok(LoadSelection(loads))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_parse() {
        assert_eq!(parse_loads("all").unwrap().0.len(), 16);
        assert_eq!(
            parse_loads("500,2000").unwrap().0,
            vec![LoadPair::new(500, 2000)]
        );
        assert_eq!(
            parse_loads("500,2000; 1000,1000").unwrap().0,
            vec![LoadPair::new(500, 2000), LoadPair::new(1000, 1000)]
        );
        assert_eq!(
            parse_loads("500,0"),
            Err(LoadsError::Zero(LoadPair::new(500, 0)))
        );
        assert_eq!(
            parse_loads("500,2000;500,2000"),
            Err(LoadsError::Repeated(LoadPair::new(500, 2000)))
        );
        assert_eq!(parse_loads(" ; "), Err(LoadsError::Empty));
        assert!(matches!(parse_loads("500"), Err(LoadsError::Parse(_))));
        assert!(parse_loads("fast").unwrap_err().to_string().contains("M,P"));
        let over = parse_loads("99999999,1").unwrap_err().to_string();
        assert!(
            over.contains("mixed-lane load 99999999 veh/h exceeds"),
            "{over}"
        );
        let over = parse_loads("500,99999").unwrap_err().to_string();
        assert!(
            over.contains("platoon-lane load 99999 veh/h exceeds"),
            "{over}"
        );
    }
}
