//! How events end, and the counts of them.

use crate::judge::ConflictCounts;

/// Why a join failed (docs/MDP.md, Events).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FailureReason {
    /// On the platoon lane behind a vehicle other than the target.
    BehindOtherVehicle,
    /// On the platoon lane ahead of the target.
    AheadOfTarget,
    /// The joiner left the network before joining.
    JoinerLeft,
    /// The target left the network (or was removed after a collision of others).
    TargetLost,
    /// No lane change within the maximum number of decision steps.
    Timeout,
    /// Landed behind the target, but the gap did not close within the gap-closing limit.
    GapNotClosed,
}

impl serde::Serialize for FailureReason {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl FailureReason {
    /// All reasons, in the order of [`EventCounts::failure_by_reason`].
    pub const ALL: [FailureReason; 6] = [
        FailureReason::BehindOtherVehicle,
        FailureReason::AheadOfTarget,
        FailureReason::JoinerLeft,
        FailureReason::TargetLost,
        FailureReason::Timeout,
        FailureReason::GapNotClosed,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            FailureReason::BehindOtherVehicle => "behind-other",
            FailureReason::AheadOfTarget => "ahead-of-target",
            FailureReason::JoinerLeft => "joiner-left",
            FailureReason::TargetLost => "target-lost",
            FailureReason::Timeout => "timeout",
            FailureReason::GapNotClosed => "gap-not-closed",
        }
    }
}

/// How an event ended: exactly one per event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// The joiner drives in the platoon behind the target (docs/MDP.md, Events); head
    /// distance joiner to target right after the lane change, m.
    Success {
        /// `d` of the reward's `r_u(d)`.
        join_distance: f32,
    },
    /// The join failed.
    Failure(FailureReason),
    /// The joiner collided.
    Collision,
    /// Veto mode: the shield refused the action and the attempt was given up.
    Abandoned,
    /// The simulator failed during the event.
    Fault,
}

/// Counts over the life of an environment; `started = finished() + running`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EventCounts {
    /// Events begun.
    pub started: u64,
    /// Successes.
    pub success: u64,
    /// Failures, all reasons.
    pub failure: u64,
    /// Failures by [`FailureReason::ALL`] order.
    pub failure_by_reason: [u64; 6],
    /// Collisions of the joiner.
    pub collision: u64,
    /// Abandonments (shield veto).
    pub abandoned: u64,
    /// Events ended by a simulator fault.
    pub fault: u64,
    /// Events cut off by the end of an episode.
    pub interrupted: u64,
    /// Collisions not involving the joiner.
    pub other_collisions: u64,
    /// SUMO/TraCI failures outside any event (the episode was truncated).
    pub sumo_failures: u64,
    /// Decision steps taken.
    pub decision_steps: u64,
    /// Decision steps on which the shield refused the requested action.
    pub shield_refusals: u64,
    /// Commands SUMO refused in its answers (see `World::refused_commands`).
    pub refused_commands: u64,
    /// Error lines in SUMO's logs (see `World::sumo_error_lines`); counted when a world
    /// closes (episode end, [`Env::close`](super::Env::close)).
    pub sumo_error_lines: u64,
    /// The most the joiner's speed was seen above its limit, m/s (a maximum, not a sum).
    pub joiner_overspeed_max_mps: f32,
    /// Episodes begun.
    pub episodes: u64,
    /// Sum of the join distances of the successes, m.
    pub join_distance_sum: f64,
    /// Events whose joiner landed behind the target (the paper's success, whatever came
    /// after).
    pub landed: u64,
    /// Collisions of other vehicles within the communication radius of the joiner during
    /// an event ("near the maneuver"), by the world's count.
    pub near_collisions: u64,
    /// SUMO's own record (`--collision-output`) of the closed worlds: collisions the
    /// joiner of an event was in during it.
    pub sumo_joiner_collisions: u64,
    /// SUMO's record: other collisions within the communication radius of an event's
    /// joiner during the event.
    pub sumo_near_collisions: u64,
    /// SUMO's record: collisions an event's joiner was in within
    /// [`AFTERMATH_S`](crate::judge::AFTERMATH_S) after its event ended.
    pub sumo_after_collisions: u64,
    /// SUMO's record: every collision.
    pub sumo_collisions: u64,
    /// SUMO's SSM device (with [`EnvConfig::ssm`](crate::EnvConfig::ssm)) of the closed
    /// worlds: the conflicts of the events' joiners.
    pub ssm: ConflictCounts,
    /// Times the world's floor took a mixed-lane CAV over from SUMO's ACC (with
    /// [`EnvConfig::mixed_cav_floor`](crate::EnvConfig::mixed_cav_floor); see
    /// `World::floor_takeovers`).
    pub floor_takeovers: u64,
}

impl EventCounts {
    /// Events that ended (any outcome) or were interrupted.
    pub fn finished(&self) -> u64 {
        self.success
            + self.failure
            + self.collision
            + self.abandoned
            + self.fault
            + self.interrupted
    }

    /// Adds another set of counts (for [`VecEnv`](super::VecEnv)): counts and sums add
    /// up, the overspeed is the larger.
    pub fn add(&mut self, o: &EventCounts) {
        // Destructured without `..`: a new field does not compile until it is added here.
        let EventCounts {
            started,
            success,
            failure,
            failure_by_reason,
            collision,
            abandoned,
            fault,
            interrupted,
            other_collisions,
            sumo_failures,
            decision_steps,
            shield_refusals,
            refused_commands,
            sumo_error_lines,
            joiner_overspeed_max_mps,
            episodes,
            join_distance_sum,
            landed,
            near_collisions,
            sumo_joiner_collisions,
            sumo_near_collisions,
            sumo_after_collisions,
            sumo_collisions,
            ssm,
            floor_takeovers,
        } = *o;
        for (a, b) in self.failure_by_reason.iter_mut().zip(failure_by_reason) {
            *a += b;
        }
        self.joiner_overspeed_max_mps = self.joiner_overspeed_max_mps.max(joiner_overspeed_max_mps);
        self.join_distance_sum += join_distance_sum;
        self.started += started;
        self.success += success;
        self.failure += failure;
        self.collision += collision;
        self.abandoned += abandoned;
        self.fault += fault;
        self.interrupted += interrupted;
        self.other_collisions += other_collisions;
        self.sumo_failures += sumo_failures;
        self.decision_steps += decision_steps;
        self.shield_refusals += shield_refusals;
        self.refused_commands += refused_commands;
        self.sumo_error_lines += sumo_error_lines;
        self.episodes += episodes;
        self.landed += landed;
        self.near_collisions += near_collisions;
        self.sumo_joiner_collisions += sumo_joiner_collisions;
        self.sumo_near_collisions += sumo_near_collisions;
        self.sumo_after_collisions += sumo_after_collisions;
        self.sumo_collisions += sumo_collisions;
        self.ssm.add(&ssm);
        self.floor_takeovers += floor_takeovers;
    }

    pub(crate) fn record(&mut self, outcome: &Outcome) {
        match *outcome {
            Outcome::Success { join_distance } => {
                self.success += 1;
                self.join_distance_sum += f64::from(join_distance);
            }
            Outcome::Failure(reason) => {
                self.failure += 1;
                if let Some(n) = self.failure_by_reason.get_mut(reason.index()) {
                    *n += 1;
                }
            }
            Outcome::Collision => self.collision += 1,
            Outcome::Abandoned => self.abandoned += 1,
            Outcome::Fault => self.fault += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_failure_reason_is_counted_in_its_own_place() {
        let mut c = EventCounts::default();
        for (i, reason) in FailureReason::ALL.into_iter().enumerate() {
            for _ in 0..=i {
                c.record(&Outcome::Failure(reason));
            }
        }
        assert_eq!(c.failure_by_reason, [1, 2, 3, 4, 5, 6]);
        assert_eq!(c.failure, 21);
        c.record(&Outcome::Success {
            join_distance: 12.5,
        });
        c.record(&Outcome::Collision);
        c.record(&Outcome::Abandoned);
        c.record(&Outcome::Abandoned);
        c.record(&Outcome::Fault);
        assert_eq!((c.success, c.collision, c.abandoned, c.fault), (1, 1, 2, 1));
        assert_eq!(c.join_distance_sum, 12.5);
        assert_eq!(c.finished(), 26);
    }

    #[test]
    fn counts_add_field_by_field_and_the_overspeed_is_the_larger() {
        let a = EventCounts {
            started: 1,
            success: 2,
            failure: 3,
            failure_by_reason: [1, 0, 2, 0, 0, 3],
            collision: 4,
            abandoned: 5,
            fault: 6,
            interrupted: 7,
            other_collisions: 8,
            sumo_failures: 9,
            decision_steps: 10,
            shield_refusals: 11,
            refused_commands: 12,
            sumo_error_lines: 13,
            joiner_overspeed_max_mps: 0.5,
            episodes: 14,
            join_distance_sum: 15.0,
            landed: 16,
            near_collisions: 17,
            sumo_joiner_collisions: 18,
            sumo_near_collisions: 19,
            sumo_after_collisions: 21,
            sumo_collisions: 20,
            ssm: ConflictCounts {
                joiner: 22,
                after: 23,
                min_ttc_s: Some(0.7),
                max_drac_mps2: 4.5,
            },
            floor_takeovers: 24,
        };
        let mut sum = a;
        sum.add(&a);
        let doubled = EventCounts {
            failure_by_reason: [2, 0, 4, 0, 0, 6],
            joiner_overspeed_max_mps: 0.5,
            join_distance_sum: 30.0,
            // Counts add up, the SSM extremes stay the extremes.
            ssm: ConflictCounts {
                joiner: 44,
                after: 46,
                min_ttc_s: Some(0.7),
                max_drac_mps2: 4.5,
            },
            ..EventCounts {
                started: 2,
                success: 4,
                failure: 6,
                collision: 8,
                abandoned: 10,
                fault: 12,
                interrupted: 14,
                other_collisions: 16,
                sumo_failures: 18,
                decision_steps: 20,
                shield_refusals: 22,
                refused_commands: 24,
                sumo_error_lines: 26,
                episodes: 28,
                landed: 32,
                near_collisions: 34,
                sumo_joiner_collisions: 36,
                sumo_near_collisions: 38,
                sumo_after_collisions: 42,
                floor_takeovers: 48,
                sumo_collisions: 40,
                ..EventCounts::default()
            }
        };
        assert_eq!(sum, doubled);
        let mut faster = EventCounts::default();
        faster.add(&a);
        assert_eq!(faster, a, "adding to zero gives the other");
        let mut lower = a;
        lower.ssm.min_ttc_s = Some(0.2);
        lower.ssm.max_drac_mps2 = 1.0;
        faster.add(&lower);
        assert_eq!(
            (faster.ssm.min_ttc_s, faster.ssm.max_drac_mps2),
            (Some(0.2), 4.5)
        );
    }
}
