//! The shipped PPO policy (`models::PPO_TTC_VETO`) driving SUMO through the car's
//! controller: loaded from its flash blob as the ECU loads it, fed only the car's
//! messages, it joins platoons without a collision.

use controller::blob;
use sim_bridge::scenario::LoadPair;
use sim_bridge::sil::SilConfig;
use train::env::{EnvConfig, Outcome};
use train::sil::CarRun;

#[test]
fn the_shipped_policy_joins_through_the_cars_controller() {
    let (mlp, info) = blob::load(models::PPO_TTC_VETO.blob).unwrap();
    assert_eq!(info.name, models::PPO_TTC_VETO.name);
    let config = EnvConfig {
        loads: LoadPair::new(1500, 1500),
        seed: 20_261_215,
        prefetch_episode: false,
        ..EnvConfig::default()
    };
    let mut car = CarRun::new(config, SilConfig::DEFAULT, mlp);
    let mut successes = 0;
    for i in 0..6 {
        let event = car.next_event().unwrap();
        let outcome = event.outcome.expect("no episode ends this early");
        assert_ne!(outcome, Outcome::Collision, "event {i}");
        assert_ne!(outcome, Outcome::Fault, "event {i}");
        assert!(!event.decisions.is_empty());
        if matches!(outcome, Outcome::Success { .. }) {
            successes += 1;
        }
    }
    // On its card this policy joins 98.7 % of the time; 6 events of which at least 4
    // succeed leave plenty of room for noise.
    assert!(
        successes >= 4,
        "{successes} of 6 joins: {:?}",
        car.counters()
    );
    car.close();
}
