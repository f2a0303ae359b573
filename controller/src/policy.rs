//! The policy interface: anything that maps an observation to one of the six actions.
//!
//! The MLP (trained weights from a flash blob) and the rule-based baseline both
//! implement [`Policy`], so the [`crate::Controller`], training and evaluation can run
//! either one unchanged.

use crate::action::{Action, ACTION_COUNT};
use crate::observation::Observation;

/// What a policy decided, and the raw scores it decided from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The chosen action.
    pub action: Action,
    /// The six raw outputs in action order (Q-values or logits for the MLP; a rule-based
    /// policy gives 1.0 for its choice and 0.0 elsewhere).
    pub outputs: [f32; ACTION_COUNT],
}

/// A decision maker over the 15-value observation. Implementations must not panic on any
/// observation, NaN included.
pub trait Policy {
    /// Decides one action for this observation.
    fn decide(&self, observation: &Observation) -> Decision;
}

/// A shared reference decides like the policy it points to, so one network can serve
/// several controllers or environments without a copy of its weights.
impl<P: Policy + ?Sized> Policy for &P {
    fn decide(&self, observation: &Observation) -> Decision {
        (**self).decide(observation)
    }
}

/// The index of the largest value, ties to the lowest index; NaN entries are never
/// chosen unless every entry is NaN (then index 0).
pub fn argmax(values: &[f32; ACTION_COUNT]) -> usize {
    let mut best = 0;
    let mut best_value = f32::NEG_INFINITY;
    let mut found = false;
    for (i, &v) in values.iter().enumerate() {
        if !v.is_nan() && (!found || v > best_value) {
            best = i;
            best_value = v;
            found = true;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_ties_to_lowest_and_skips_nan() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 0.0, -1.0, 2.0]), 1);
        assert_eq!(argmax(&[f32::NAN, -5.0, -5.0, -6.0, -7.0, -8.0]), 1);
        assert_eq!(argmax(&[f32::NAN; 6]), 0);
        assert_eq!(argmax(&[f32::NEG_INFINITY; 6]), 0);
    }
}
