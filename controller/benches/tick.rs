//! One full controller tick with a policy decision (observation, MLP forward pass,
//! shield, command), plus a tick between decisions and the shield alone.
//! Run: `cargo bench -p controller --bench tick`.

use controller::policy::Policy;
use controller::shield::{RuleSet, Shield, ShieldConfig, ShieldMode};
use controller::{
    Action, Baseline, Controller, ControllerConfig, JoinState, Message, Mlp, Perception,
    PlatoonInfo, Role, SensorRole, VehicleState,
};
use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};

/// A controller in Joining, fed a full scene at t = 0, whose next tick decides.
/// `follower_mixed` is the position of `fm` (28 m/s), the one input the variants change.
fn ready_to_decide<P: Policy + Clone>(
    policy: P,
    config: ControllerConfig,
    follower_mixed: f32,
) -> Controller<P> {
    let mut c = Controller::new(config, policy);
    let ego = VehicleState::car(1000.0, 28.0, 0);
    let sensors = [
        Some(VehicleState::car(1040.0, 27.0, 0)),
        Some(VehicleState::car(follower_mixed, 28.0, 0)),
        Some(VehicleState::car(1012.0, 31.0, 1)),
        Some(VehicleState::car(975.0, 31.5, 1)),
    ];
    let info = |platoon_id, index, size| PlatoonInfo {
        platoon_id,
        index,
        size,
    };
    let beacons = [
        (10, VehicleState::car(1032.0, 31.0, 1), info(7, 0, 3)),
        (11, VehicleState::car(1022.0, 31.0, 1), info(7, 1, 3)),
        (12, VehicleState::car(1012.0, 31.0, 1), info(7, 2, 3)),
        (20, VehicleState::car(975.0, 31.5, 1), info(8, 0, 4)),
    ];
    let feed = |c: &mut Controller<P>, t: u64| {
        let _ = c.receive(Message::EgoState {
            time_ms: t,
            state: ego,
        });
        for (role, state) in SensorRole::ALL.into_iter().zip(sensors) {
            let _ = c.receive(Message::Sensor {
                time_ms: t,
                role,
                state,
            });
        }
        for (vehicle_id, state, platoon) in beacons {
            let _ = c.receive(Message::V2v {
                time_ms: t,
                vehicle_id,
                state,
                platoon,
            });
        }
    };
    feed(&mut c, 0);
    let _ = c.receive(Message::JoinRequest {
        time_ms: 0,
        platoon_id: 7,
    });
    c
}

fn tick(c: &mut Criterion) {
    let config = ControllerConfig::DEFAULT;
    let mut group = c.benchmark_group("controller");

    // The controller borrows the network: cloning the controller for each sample then
    // copies its 1.5 KB of state, not the 35 KB of weights, which stay warm in cache.
    let network = Mlp::seeded(7);
    let mlp = ready_to_decide(&network, config, 970.0);
    // Make sure the benchmarked tick really is a decision.
    let first = mlp.clone().tick(0);
    assert!(matches!(
        first.state,
        JoinState::Joining | JoinState::ChangingLane
    ));
    eprintln!("tick_decision_mlp decides: {}", first.reason);
    group.bench_function("tick_decision_mlp", |b| {
        b.iter_batched_ref(
            || mlp.clone(),
            |c| c.tick(black_box(0)),
            BatchSize::SmallInput,
        )
    });

    let substitute = ControllerConfig {
        shield: ShieldConfig {
            mode: ShieldMode::Substitute,
            rules: RuleSet::Both,
            ..ShieldConfig::DEFAULT
        },
        ..config
    };
    // fm 11 m behind (RSS wants 23.3 m): every lane-keeping action is refused now, so
    // the tick runs the full substitution search.
    let mlp_both = ready_to_decide(&network, substitute, 985.0);
    eprintln!(
        "tick_decision_mlp_substitute_both_rules decides: {}",
        mlp_both.clone().tick(0).reason
    );
    group.bench_function("tick_decision_mlp_substitute_both_rules", |b| {
        b.iter_batched_ref(
            || mlp_both.clone(),
            |c| c.tick(black_box(0)),
            BatchSize::SmallInput,
        )
    });

    let baseline = ready_to_decide(Baseline::default(), config, 970.0);
    group.bench_function("tick_decision_baseline", |b| {
        b.iter_batched_ref(
            || baseline.clone(),
            |c| c.tick(black_box(0)),
            BatchSize::SmallInput,
        )
    });

    // Between decisions: the tick after a decision holds the action.
    let mut holding = ready_to_decide(Baseline::default(), config, 970.0);
    let _ = holding.tick(0);
    group.bench_function("tick_holding", |b| {
        b.iter_batched_ref(
            || holding.clone(),
            |c| c.tick(black_box(100)),
            BatchSize::SmallInput,
        )
    });

    let mut p = Perception::alone(VehicleState::car(1000.0, 28.0, 0));
    p.set(Role::Target, Some(VehicleState::car(1012.0, 31.0, 1)));
    p.set(
        Role::FollowingLeader,
        Some(VehicleState::car(975.0, 35.0, 1)),
    );
    p.set(Role::FollowerMixed, Some(VehicleState::car(990.0, 33.0, 0)));
    // Just behind the target: the landing neighbours pp and fp are the target and lf.
    p.set(Role::PredecessorPlatoon, p.get(Role::Target).copied());
    p.set(Role::FollowerPlatoon, p.get(Role::FollowingLeader).copied());
    let veto = Shield::new(
        ShieldConfig::DEFAULT,
        ControllerConfig::DEFAULT.decision_interval_s(),
    );
    group.bench_function("shield_filter_ttc", |b| {
        b.iter(|| veto.filter(black_box(&p), black_box(Action::ChangeLane)))
    });
    let paper = Shield::new(
        ShieldConfig {
            rules: RuleSet::PaperTtc,
            ..ShieldConfig::DEFAULT
        },
        ControllerConfig::DEFAULT.decision_interval_s(),
    );
    group.bench_function("shield_filter_paper_ttc", |b| {
        b.iter(|| paper.filter(black_box(&p), black_box(Action::ChangeLane)))
    });
    let sub = Shield::new(substitute.shield, substitute.decision_interval_s());
    group.bench_function("shield_filter_substitute_both", |b| {
        b.iter(|| sub.filter(black_box(&p), black_box(Action::Brake1)))
    });
    group.finish();
}

criterion_group!(benches, tick);
criterion_main!(benches);
