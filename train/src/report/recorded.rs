//! What a `train eval` summary (`summary.json`) records of the world and the shield it
//! ran in: the one reader that the study (is an evaluation its condition's?),
//! `train generalise` (is a cell done?) and `train compare` (what do the headings name?)
//! share.
//!
//! Contract: a field that a summary written before it was recorded lacks reads as the
//! paper's world: no release guard, no floor for the mixed-lane CAVs, the immediate
//! braking model, the world's default coarse steps. A summary that records `null` coarse
//! steps ran the car's runtime, one simulation step per tick.

use serde::Deserialize;

/// The world and shield a summary records.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RecordedWorld {
    /// The shield's mode, rule set and braking model.
    pub shield: RecordedShield,
    /// The world's release guard, s (absent: 0, SUMO's ACC takes a released joiner at once).
    #[serde(default)]
    pub release_guard_s: f32,
    /// Whether the floor for every mixed-lane CAV was on (absent: off).
    #[serde(default)]
    pub mixed_cav_floor: bool,
    /// Most simulation steps per TraCI round trip; `None`: the car's runtime (absent: the
    /// world's default).
    #[serde(default = "default_coarse_steps")]
    pub coarse_steps: Option<u32>,
}

fn default_coarse_steps() -> Option<u32> {
    Some(sim_bridge::world::WorldConfig::DEFAULT_MAX_COARSE_STEPS)
}

/// The shield a summary records.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RecordedShield {
    /// `off`, `veto` or `substitute`.
    pub mode: String,
    /// The rule set (absent in summaries written before it could be chosen).
    #[serde(default)]
    pub rules: Option<String>,
    /// The braking model (absent in summaries written before it could be chosen, which
    /// ran the immediate one; read it with [`RecordedShield::braking`]).
    #[serde(default, rename = "braking")]
    braking_recorded: Option<String>,
}

impl RecordedShield {
    /// A shield as a summary of these settings records it.
    pub fn new(mode: &str, rules: &str, braking: &str) -> RecordedShield {
        RecordedShield {
            mode: mode.to_owned(),
            rules: Some(rules.to_owned()),
            braking_recorded: Some(braking.to_owned()),
        }
    }

    /// The braking model it ran: the recorded one, or the immediate one where none is.
    pub fn braking(&self) -> &str {
        self.braking_recorded
            .as_deref()
            .unwrap_or(controller::shield::BrakingModel::Immediate.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A summary that records nothing of the world reads as the paper's; a recorded field
    /// is read as it is, `null` coarse steps included.
    #[test]
    fn absent_fields_read_as_the_papers_world() {
        let old: RecordedWorld =
            serde_json::from_value(serde_json::json!({"shield": {"mode": "veto"}})).unwrap();
        assert_eq!(old.shield.mode, "veto");
        assert_eq!(old.shield.rules, None);
        assert_eq!(old.shield.braking(), "immediate");
        assert_eq!(old.release_guard_s, 0.0);
        assert!(!old.mixed_cav_floor);
        assert_eq!(old.coarse_steps, default_coarse_steps());

        let recorded: RecordedWorld = serde_json::from_value(serde_json::json!({
            "shield": {"mode": "substitute", "rules": "ttc", "braking": "lagged"},
            "release_guard_s": 10, "mixed_cav_floor": true, "coarse_steps": null,
        }))
        .unwrap();
        assert_eq!(
            recorded.shield,
            RecordedShield::new("substitute", "ttc", "lagged")
        );
        assert_eq!(recorded.release_guard_s, 10.0);
        assert!(recorded.mixed_cav_floor);
        assert_eq!(recorded.coarse_steps, None);
    }
}
