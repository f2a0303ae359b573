//! The trained policies this project ships: each one a flash blob in the controller's
//! format (`controller::blob`), embedded with `include_bytes!` so firmware and tools get
//! the bytes without a file system, next to its model card (how it was trained and its
//! evaluation over the 16 load pairs).
//!
//! ```
//! for model in models::ALL {
//!     let (mlp, info) = controller::blob::load(model.blob).expect("a shipped blob loads");
//!     assert_eq!(info.name.as_str(), model.name);
//!     let _ = mlp;
//! }
//! ```
//!
//! Every shipped model also records its greedy decision on [`probe_observations`]
//! (`<name>.decisions`, one action index per line); the tests check that the blob still
//! decides exactly so.
#![no_std]

use controller::{Observation, Policy, OBSERVATION_LEN};

/// One shipped model.
#[derive(Debug, Clone, Copy)]
pub struct ShippedModel {
    /// Its name (also the name inside the blob).
    pub name: &'static str,
    /// The flash blob.
    pub blob: &'static [u8],
    /// The model card (markdown).
    pub card: &'static str,
    /// The recorded greedy action on each of [`probe_observations`], one index per line.
    pub decisions: &'static str,
}

/// PPO with the TTC penalty (see its card, `ppo-ttc.md`).
pub const PPO_TTC: ShippedModel = ShippedModel {
    name: "ppo-ttc",
    blob: include_bytes!("../ppo-ttc.blob"),
    card: include_str!("../ppo-ttc.md"),
    decisions: include_str!("../ppo-ttc.decisions"),
};

/// PPO with the TTC penalty, trained under the veto shield (see its card,
/// `ppo-ttc-veto.md`).
pub const PPO_TTC_VETO: ShippedModel = ShippedModel {
    name: "ppo-ttc-veto",
    blob: include_bytes!("../ppo-ttc-veto.blob"),
    card: include_str!("../ppo-ttc-veto.md"),
    decisions: include_str!("../ppo-ttc-veto.decisions"),
};

/// Double DQN with the TTC penalty (see its card, `ddqn-ttc.md`).
pub const DDQN_TTC: ShippedModel = ShippedModel {
    name: "ddqn-ttc",
    blob: include_bytes!("../ddqn-ttc.blob"),
    card: include_str!("../ddqn-ttc.md"),
    decisions: include_str!("../ddqn-ttc.decisions"),
};

/// DQN with the TTC penalty (see its card, `dqn-ttc.md`).
pub const DQN_TTC: ShippedModel = ShippedModel {
    name: "dqn-ttc",
    blob: include_bytes!("../dqn-ttc.blob"),
    card: include_str!("../dqn-ttc.md"),
    decisions: include_str!("../dqn-ttc.decisions"),
};

/// Every shipped model.
pub const ALL: &[ShippedModel] = &[PPO_TTC_VETO, PPO_TTC, DDQN_TTC, DQN_TTC];

/// `ppo-ttc-veto` quantised to the int8 policy (`controller::quant`; see its card,
/// `ppo-ttc-veto-int8.md`). Its blob loads with `controller::quant::load`.
pub const PPO_TTC_VETO_INT8: ShippedModel = ShippedModel {
    name: "ppo-ttc-veto-int8",
    blob: include_bytes!("../ppo-ttc-veto-int8.blob"),
    card: include_str!("../ppo-ttc-veto-int8.md"),
    decisions: include_str!("../ppo-ttc-veto-int8.decisions"),
};

/// Every shipped int8 model.
pub const INT8: &[ShippedModel] = &[PPO_TTC_VETO_INT8];

/// How many probe observations there are.
pub const PROBES: usize = 64;

/// A fixed set of observations spread over the physical ranges of the 15 values (speeds
/// 15-40 m/s, distances 0-200 m, `d_target` -150..20 m, lanes 0/1), from a fixed
/// xorshift stream: the inputs the shipped models' recorded decisions are checked on.
pub fn probe_observations() -> [Observation; PROBES] {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut out = [Observation([0.0; OBSERVATION_LEN]); PROBES];
    for obs in out.iter_mut() {
        for (i, x) in obs.0.iter_mut().enumerate() {
            let u = next();
            *x = match i {
                0..=6 => 15.0 + 25.0 * u,
                11 => -150.0 + 170.0 * u,
                7..=12 => 200.0 * u,
                13 => 0.0,
                _ => 1.0,
            };
        }
    }
    out
}

/// Writes `policy`'s greedy action on each of [`probe_observations`], one index per
/// line: the `<name>.decisions` file of a shipped model.
pub fn write_probe_decisions<P: Policy>(
    policy: &P,
    out: &mut impl core::fmt::Write,
) -> core::fmt::Result {
    for obs in probe_observations() {
        writeln!(out, "{}", policy.decide(&obs).action.index())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probes_are_fixed_and_in_range() {
        let a = probe_observations();
        let b = probe_observations();
        assert_eq!(a, b);
        for o in &a {
            let v = o.as_array();
            assert!(v[..7].iter().all(|s| (15.0..=40.0).contains(s)));
            assert!((-150.0..=20.0).contains(&v[11]));
            assert_eq!((v[13], v[14]), (0.0, 1.0));
        }
        // Not all alike.
        assert_ne!(a[0], a[1]);
    }
}
