//! Our forward pass next to the same network in `nalgebra`'s static matrices, on the
//! host, and whether the outputs are the same bits. Run:
//! `cargo bench -p controller --features nalgebra --bench nalgebra`.

use controller::mlp::nalgebra::NalgebraMlp;
use controller::mlp::{Mlp, MULTIPLY_ADDS};
use controller::OBSERVATION_LEN;
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

/// Inputs spread over a few units, as normalised observations are.
fn inputs(n: usize) -> Vec<[f32; OBSERVATION_LEN]> {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    (0..n)
        .map(|_| {
            let mut x = [0.0; OBSERVATION_LEN];
            for v in x.iter_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *v = (state >> 40) as f32 / (1u64 << 24) as f32 * 6.0 - 3.0;
            }
            x
        })
        .collect()
}

fn compare(c: &mut Criterion) {
    let mlp = Mlp::seeded(7);
    let other = NalgebraMlp::of(&mlp);
    let xs = inputs(1000);
    let differing = xs
        .iter()
        .filter(|x| {
            let (a, b) = (mlp.forward(x), other.forward(x));
            a.iter()
                .zip(b.iter())
                .any(|(p, q)| p.to_bits() != q.to_bits())
        })
        .count();
    println!(
        "nalgebra vs ours: outputs differ in some bit on {differing} of {} inputs",
        xs.len()
    );
    let x = xs.first().copied().unwrap_or_default();
    let mut group = c.benchmark_group("forward");
    group.throughput(Throughput::Elements(MULTIPLY_ADDS as u64));
    group.bench_function("ours", |b| b.iter(|| mlp.forward(black_box(&x))));
    group.bench_function("nalgebra", |b| b.iter(|| other.forward(black_box(&x))));
    group.finish();
}

criterion_group!(benches, compare);
criterion_main!(benches);
