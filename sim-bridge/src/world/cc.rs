//! The settings of Plexe's CC car-following model that the world uses, as SUMO takes them:
//! vehicle parameters `carFollowModel.<key>` with string values (docs/MDP.md, SUMO's CC model
//! as used).
//! This file is the only place that spells a key or formats a value; the world queues
//! [`CcSetting`]s.
//!
//! SUMO ignores an unknown key without a word, so the SUMO tests read the keys back.

use crate::traci::Batch;

/// Which of CC's controllers drives the vehicle (`ccac`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ActiveController {
    /// ACC: CC towards the desired speed, or the gap law behind the vehicle in front.
    Acc,
    /// CACC: the platoon law on the leader's and the front vehicle's data.
    Cacc,
}

/// One CC setting for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum CcSetting<'a> {
    /// `ccac`: the active controller.
    Controller(ActiveController),
    /// `ccds`: CC's desired speed, m/s.
    DesiredSpeed(f64),
    /// `ccsp`: CACC spacing (bumper to bumper), m.
    CaccSpacing(f64),
    /// `ccfa`: impose this acceleration (m/s², before the engine lag), or `None` to
    /// release it.
    FixedAcceleration(Option<f32>),
    /// `ccaf`: SUMO feeds CACC from these vehicles (leader, front) itself, or `None` for
    /// no auto-feed.
    AutoFeed(Option<(&'a str, &'a str)>),
}

impl CcSetting<'_> {
    /// The parameter key SUMO expects.
    pub(crate) fn key(&self) -> &'static str {
        match self {
            CcSetting::Controller(_) => "carFollowModel.ccac",
            CcSetting::DesiredSpeed(_) => "carFollowModel.ccds",
            CcSetting::CaccSpacing(_) => "carFollowModel.ccsp",
            CcSetting::FixedAcceleration(_) => "carFollowModel.ccfa",
            CcSetting::AutoFeed(_) => "carFollowModel.ccaf",
        }
    }

    /// The value as SUMO parses it.
    pub(crate) fn value(&self) -> String {
        match *self {
            CcSetting::Controller(ActiveController::Acc) => "1".into(),
            CcSetting::Controller(ActiveController::Cacc) => "2".into(),
            CcSetting::DesiredSpeed(v) | CcSetting::CaccSpacing(v) => v.to_string(),
            CcSetting::FixedAcceleration(Some(a)) => format!("1:{a}"),
            CcSetting::FixedAcceleration(None) => "0:0".into(),
            CcSetting::AutoFeed(Some((leader, front))) => format!("1:{leader}:{front}"),
            CcSetting::AutoFeed(None) => "0".into(),
        }
    }

    /// Queues the setting for vehicle `id` in `batch`.
    pub(crate) fn queue(&self, batch: &mut Batch, id: &str) {
        batch.set_vehicle_parameter(id, self.key(), &self.value());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_spell_keys_and_values_as_sumo_expects() {
        let cases = [
            (
                CcSetting::Controller(ActiveController::Acc),
                "carFollowModel.ccac",
                "1",
            ),
            (
                CcSetting::Controller(ActiveController::Cacc),
                "carFollowModel.ccac",
                "2",
            ),
            (CcSetting::DesiredSpeed(33.5), "carFollowModel.ccds", "33.5"),
            (CcSetting::CaccSpacing(5.0), "carFollowModel.ccsp", "5"),
            (
                CcSetting::FixedAcceleration(Some(-2.0)),
                "carFollowModel.ccfa",
                "1:-2",
            ),
            (
                CcSetting::FixedAcceleration(None),
                "carFollowModel.ccfa",
                "0:0",
            ),
            (
                CcSetting::AutoFeed(Some(("platoon3.0", "platoon3.1"))),
                "carFollowModel.ccaf",
                "1:platoon3.0:platoon3.1",
            ),
            (CcSetting::AutoFeed(None), "carFollowModel.ccaf", "0"),
        ];
        for (setting, key, value) in cases {
            assert_eq!((setting.key(), setting.value().as_str()), (key, value));
        }
    }
}
