//! Forward pass of the 15-32-64-64-32-6 policy MLP (8,864 multiply-adds), and loading
//! it from a flash blob. Run: `cargo bench -p controller --bench forward`.

use controller::blob;
use controller::mlp::{Mlp, Normalisation, MULTIPLY_ADDS};
use controller::policy::Policy;
use controller::{Observation, OBSERVATION_LEN};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

fn observation() -> [f32; OBSERVATION_LEN] {
    [
        25.0, 26.0, 24.0, 33.0, 32.5, 33.3, 33.0, 40.0, 35.0, 20.0, 15.0, -30.0, 60.0, 0.0, 1.0,
    ]
}

fn normalised(mlp: Mlp) -> Mlp {
    let mean = [
        27.0, 27.0, 27.0, 33.0, 33.0, 33.0, 33.0, 100.0, 100.0, 100.0, 100.0, 0.0, 100.0, 0.5, 1.0,
    ];
    let std = [
        5.0, 5.0, 5.0, 3.0, 3.0, 3.0, 3.0, 60.0, 60.0, 60.0, 60.0, 80.0, 60.0, 0.5, 1.0,
    ];
    let norm = Normalisation::new(mean, std).ok();
    mlp.with_normalisation(norm)
}

fn forward(c: &mut Criterion) {
    let mlp = Mlp::seeded(7);
    let norm_mlp = normalised(Mlp::seeded(7));
    let x = observation();
    let mut group = c.benchmark_group("mlp");
    group.throughput(Throughput::Elements(MULTIPLY_ADDS as u64));
    group.bench_function("forward", |b| b.iter(|| mlp.forward(black_box(&x))));
    group.bench_function("forward_normalised", |b| {
        b.iter(|| norm_mlp.forward(black_box(&x)))
    });
    group.bench_function("decide", |b| {
        b.iter(|| mlp.decide(black_box(&Observation(x))))
    });
    group.finish();
}

fn blob_load(c: &mut Criterion) {
    let mlp = normalised(Mlp::seeded(7));
    let info = blob::ModelInfo {
        kind: blob::ModelKind::Ddqn,
        name: blob::ModelName::try_from("bench").unwrap_or_default(),
        training: blob::TrainingMetadata::default(),
    };
    let mut bytes = vec![0u8; blob::MAX_BLOB_LEN];
    let n = blob::write(&mlp, &info, &mut bytes).unwrap_or(0);
    bytes.truncate(n);
    let mut target = Mlp::zeroed();
    c.bench_function("blob/load_into", |b| {
        b.iter(|| blob::load_into(black_box(&bytes), &mut target))
    });
}

criterion_group!(benches, forward, blob_load);
criterion_main!(benches);
