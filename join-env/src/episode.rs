//! What the RL environment and the car's runtime share of running episodes: where a run
//! is in its episodes ([`Episodes`]) and how the next joiner is found between events
//! ([`find_joiner`]), so both start, count and end episodes alike.

use sim_bridge::world::{JoinEnd, World, WorldError};

/// Where a run is in its episodes: the next episode's index, and the decisions and
/// events of the running one.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Episodes {
    next: u64,
    decisions: u32,
    events: u32,
}

impl Episodes {
    /// A new episode begins; its index (0, 1, ...).
    pub(crate) fn begin(&mut self) -> u64 {
        let index = self.next;
        self.next += 1;
        self.decisions = 0;
        self.events = 0;
        index
    }

    /// One decision in the running episode.
    pub(crate) fn decided(&mut self) {
        self.decisions = self.decisions.saturating_add(1);
    }

    /// One event started in the running episode.
    pub(crate) fn event_started(&mut self) {
        self.events = self.events.saturating_add(1);
    }

    /// Whether the running episode has had an event (an episode whose traffic runs out of
    /// candidates after events ends; a fresh one without any is an error).
    pub(crate) fn had_events(&self) -> bool {
        self.events > 0
    }

    /// Whether the running episode has used up `budget` decisions (`None`: never).
    pub(crate) fn over(&self, budget: Option<u32>) -> bool {
        budget.is_some_and(|b| self.decisions >= b)
    }
}

/// Why no event could start.
#[derive(Debug)]
pub(crate) enum NoEvent {
    /// No usable joiner in this many simulation steps.
    NoJoiner(u32),
    /// The simulation failed.
    World(WorldError),
}

impl From<WorldError> for NoEvent {
    fn from(e: WorldError) -> Self {
        NoEvent::World(e)
    }
}

/// Runs `world` until it has chosen a joiner that `usable` accepts, and returns what
/// `usable` made of it (a joiner it refuses with `None` is released and the search goes
/// on). Candidates are looked for every `interval` steps,
/// the first time before any step when `look_now` (false after an event that ended
/// without simulated time, so the same joiner is not chosen again at the same instant);
/// each look is a TraCI round trip. `coarse`: the steps up to the next look in one round
/// trip where the world can, else one step per round trip. After `max_idle` steps
/// without one, [`NoEvent::NoJoiner`].
pub(crate) fn find_joiner<T>(
    world: &mut World,
    interval: u32,
    max_idle: u32,
    look_now: bool,
    coarse: bool,
    mut usable: impl FnMut(&World) -> Option<T>,
) -> Result<T, NoEvent> {
    let interval = interval.max(1);
    let mut idle = 0;
    loop {
        let look = idle % interval == 0 && (look_now || idle > 0);
        if look && world.start_join()?.is_some() {
            if let Some(found) = usable(world) {
                return Ok(found);
            }
            world.finish_join(JoinEnd::Released);
        }
        if idle >= max_idle {
            return Err(NoEvent::NoJoiner(max_idle));
        }
        idle += if coarse {
            world.advance(steps_to_next_look(idle, interval))?.steps
        } else {
            world.step()?;
            1
        };
    }
}

/// Simulation steps from `idle` steps without a joiner to the next look for one, which
/// comes every `interval` steps (a window cut short leaves the rest for the next).
pub(crate) fn steps_to_next_look(idle: u32, interval: u32) -> u32 {
    interval - idle % interval
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_counts_its_decisions_and_events_from_zero() {
        let mut e = Episodes::default();
        assert_eq!(e.begin(), 0);
        assert!(!e.had_events() && !e.over(Some(2)) && !e.over(None));
        e.event_started();
        e.decided();
        e.decided();
        assert!(e.had_events() && e.over(Some(2)) && !e.over(Some(3)) && !e.over(None));
        assert_eq!(e.begin(), 1);
        assert!(!e.had_events() && !e.over(Some(1)));
    }

    #[test]
    fn looks_come_every_interval_whatever_the_windows() {
        assert_eq!(steps_to_next_look(0, 5), 5);
        assert_eq!(steps_to_next_look(3, 5), 2);
        assert_eq!(steps_to_next_look(5, 5), 5);
        assert_eq!(steps_to_next_look(9, 5), 1);
        assert_eq!(steps_to_next_look(7, 1), 1);
    }
}
