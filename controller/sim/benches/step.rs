//! Simulated seconds per wall second at 1 kHz substeps: one simulated second of a
//! hovering x500 in light gusty wind, stepped as the demo does (20 ms calls).
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vehicle_sim::{WindConfig, World, WorldConfig};

fn one_second(c: &mut Criterion) {
    let config = WorldConfig {
        wind: WindConfig::light(),
        ..WorldConfig::default()
    };
    let world = World::new(config).expect("default config is valid");
    c.bench_function("simulate 1 s (1000 substeps)", |b| {
        b.iter(|| {
            let mut w = world.clone();
            for _ in 0..50 {
                w.step(black_box(0.02));
            }
            black_box(w.camera_in_target())
        })
    });
}

criterion_group!(benches, one_second);
criterion_main!(benches);
