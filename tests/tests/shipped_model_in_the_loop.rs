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
    // Every event lands behind its target here; the whole maneuver completes less often,
    // since this policy lands slowly and its gap often does not close within the limit
    // (its card: the completed joins and the lane-change successes; 3 of 6 and 6 of 6
    // on this seed).
    let landed = car.counters().landed;
    assert!(
        landed >= 5 && successes >= 2,
        "{successes} of 6 joins, {landed} landings: {:?}",
        car.counters()
    );
    car.close();
}
