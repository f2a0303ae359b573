//! Tests of `train eval`'s event bookkeeping check.

use super::*;

#[test]
fn bookkeeping_mismatch_is_an_error() {
    let load = LoadPair::new(500, 500);
    let records = vec![EventRecord {
        load,
        outcome: OutcomeKind::Success,
        decision_steps: 3,
        join_distance_m: Some(11.0),
        failure_reason: None,
        veto: None,
        maneuver: None,
        origin: None,
    }];
    let mut counts = EventCounts {
        success: 1,
        ..EventCounts::default()
    };
    check_bookkeeping(load, &records, &counts).unwrap();
    counts.collision = 1;
    assert!(matches!(
        check_bookkeeping(load, &records, &counts),
        Err(RunError::Bookkeeping { .. })
    ));
}
