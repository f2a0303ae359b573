//! The replay buffer of DQN and Double DQN: a ring of the last `capacity` transitions,
//! sampled uniformly. Only real transitions go in: simulator-fault steps never do, and a
//! transition is terminal only when its join attempt ended (a truncated one bootstraps).

use controller::OBSERVATION_LEN;
use rand::Rng;

/// One transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The observation acted on.
    pub observation: [f32; OBSERVATION_LEN],
    /// The action index.
    pub action: u8,
    /// The (scaled) reward.
    pub reward: f32,
    /// The state the action led to.
    pub next_observation: [f32; OBSERVATION_LEN],
    /// The attempt ended: the target does not bootstrap.
    pub terminal: bool,
}

/// A fixed-capacity ring of transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    capacity: usize,
    items: Vec<Transition>,
    next: usize,
}

impl Replay {
    /// An empty buffer holding at most `capacity` (at least 1) transitions.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Replay {
            capacity,
            items: Vec::with_capacity(capacity),
            next: 0,
        }
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Adds a transition, replacing the oldest when full.
    pub fn push(&mut self, t: Transition) {
        if self.items.len() < self.capacity {
            self.items.push(t);
        } else if let Some(slot) = self.items.get_mut(self.next) {
            *slot = t;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// `n` transitions drawn uniformly with replacement (empty when the buffer is).
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Vec<Transition> {
        if self.items.is_empty() {
            return Vec::new();
        }
        (0..n)
            .filter_map(|_| self.items.get(rng.gen_range(0..self.items.len())).copied())
            .collect()
    }

    /// The transitions oldest first, and the write position (for checkpoints).
    pub fn parts(&self) -> (&[Transition], usize) {
        (&self.items, self.next)
    }

    /// A buffer from checkpointed parts (`next` is taken modulo the capacity).
    pub fn from_parts(capacity: usize, items: Vec<Transition>, next: usize) -> Self {
        let capacity = capacity.max(1).max(items.len());
        Replay {
            capacity,
            next: next % capacity,
            items,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn t(x: f32) -> Transition {
        Transition {
            observation: [x; OBSERVATION_LEN],
            action: 0,
            reward: x,
            next_observation: [x; OBSERVATION_LEN],
            terminal: false,
        }
    }

    #[test]
    fn keeps_the_last_capacity_transitions() {
        let mut r = Replay::new(3);
        for i in 0..5 {
            r.push(t(i as f32));
        }
        assert_eq!(r.len(), 3);
        let mut held: Vec<f32> = r.parts().0.iter().map(|t| t.reward).collect();
        held.sort_by(f32::total_cmp);
        assert_eq!(held, vec![2.0, 3.0, 4.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = r.sample(100, &mut rng);
        assert_eq!(s.len(), 100);
        assert!(s.iter().all(|t| t.reward >= 2.0));
        let (items, next) = r.parts();
        assert_eq!(Replay::from_parts(3, items.to_vec(), next), r);
    }
}
