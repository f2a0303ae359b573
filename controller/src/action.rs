//! The six discrete actions of the policy (docs/MDP.md, Actions).

/// One decision, taken every decision interval (0.5 s by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum Action {
    /// Change to the platoon lane, keeping the current speed.
    ChangeLane = 0,
    /// Stay in lane, accelerate at +2 m/s².
    Accelerate2 = 1,
    /// Stay in lane, accelerate at +1 m/s².
    Accelerate1 = 2,
    /// Stay in lane, hold the current speed (0 m/s²).
    Hold = 3,
    /// Stay in lane, brake at -1 m/s².
    Brake1 = 4,
    /// Stay in lane, brake at -2 m/s².
    Brake2 = 5,
}

/// Number of actions; the width of the policy's output layer.
pub const ACTION_COUNT: usize = 6;

impl Action {
    /// All actions in index order.
    pub const ALL: [Action; ACTION_COUNT] = [
        Action::ChangeLane,
        Action::Accelerate2,
        Action::Accelerate1,
        Action::Hold,
        Action::Brake1,
        Action::Brake2,
    ];

    /// The action with this index, or `None` when the index is not 0..=5.
    pub const fn from_index(index: usize) -> Option<Action> {
        match index {
            0 => Some(Action::ChangeLane),
            1 => Some(Action::Accelerate2),
            2 => Some(Action::Accelerate1),
            3 => Some(Action::Hold),
            4 => Some(Action::Brake1),
            5 => Some(Action::Brake2),
            _ => None,
        }
    }

    /// The index of this action (0..=5), as the policy's output layer numbers them.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The imposed longitudinal acceleration of a lane-keeping action, in m/s²;
    /// `None` for [`Action::ChangeLane`], which keeps the current speed while changing.
    pub const fn acceleration(self) -> Option<f32> {
        match self {
            Action::ChangeLane => None,
            Action::Accelerate2 => Some(2.0),
            Action::Accelerate1 => Some(1.0),
            Action::Hold => Some(0.0),
            Action::Brake1 => Some(-1.0),
            Action::Brake2 => Some(-2.0),
        }
    }

    /// True for the five lane-keeping actions.
    pub const fn keeps_lane(self) -> bool {
        !matches!(self, Action::ChangeLane)
    }

    /// The strongest deceleration any action imposes, m/s² (positive): all the joiner
    /// can count on, while a policy drives it, to stay behind the vehicle ahead.
    pub fn strongest_braking() -> f32 {
        -Action::ALL
            .iter()
            .filter_map(|a| a.acceleration())
            .fold(0.0, f32::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strongest_braking_is_the_brake2_action() {
        assert_eq!(Action::strongest_braking(), 2.0);
    }

    #[test]
    fn index_round_trips_and_out_of_range_is_none() {
        for (i, a) in Action::ALL.iter().enumerate() {
            assert_eq!(a.index(), i);
            assert_eq!(Action::from_index(i), Some(*a));
        }
        assert_eq!(Action::from_index(6), None);
        assert_eq!(Action::from_index(usize::MAX), None);
    }

    #[test]
    fn accelerations_match_spec() {
        let acc: [Option<f32>; 6] = Action::ALL.map(Action::acceleration);
        assert_eq!(
            acc,
            [
                None,
                Some(2.0),
                Some(1.0),
                Some(0.0),
                Some(-1.0),
                Some(-2.0)
            ]
        );
    }
}
