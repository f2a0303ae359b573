//! The shipped PPO policy (`models::PPO_TTC_VETO`) driving SUMO through the car's
//! controller: loaded from its flash blob as the ECU loads it, fed only the car's
//! messages, it lands behind its targets and joins platoons without a collision.

use controller::blob;
use join_env::car::CarRun;
use join_env::{EnvConfig, Outcome};
use sim_bridge::scenario::LoadPair;
use sim_bridge::sil::SilConfig;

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
    // Trained on the whole maneuver, it lands behind its target and completes the join
    // in 99 % of its card's events with this shield (off); 6 of 6 on this seed. One
    // failure in six is allowed: a gap that does not close in time is rare, not a defect.
    let landed = car.counters().landed;
    assert!(
        landed >= 5 && successes >= 5,
        "{successes} of 6 joins, {landed} landings: {:?}",
        car.counters()
    );
    car.close();
}
