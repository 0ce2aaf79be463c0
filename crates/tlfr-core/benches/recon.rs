//! Reconstruction throughput on an analytic scene: hierarchy build, single locations and a
//! dense image.

#[path = "../tests/common/synthetic.rs"]
mod synthetic;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use tlfr_core::recon::gather::Location;
use tlfr_core::recon::location::Scratch;
use tlfr_core::recon::{ReconstructOptions, Reconstructor};
use tlfr_core::sampling::sample;

fn benches(c: &mut Criterion) {
    let scene = synthetic::mixed_scene(128, 72);
    let buffer = scene.buffer(16, 1);

    let mut group = c.benchmark_group("recon");
    group.sample_size(10);
    group.throughput(Throughput::Elements(buffer.len() as u64));
    group.bench_function("hierarchy_128x72_16spp", |b| {
        b.iter(|| Reconstructor::new(&buffer).unwrap())
    });

    let rec = Reconstructor::new(&buffer).unwrap();
    let locations: Vec<Location> = (0..4096)
        .map(|i| {
            let (u, v) = tlfr_core::sampling::square_to_disk(sample(i, 2, 5), sample(i, 3, 5));
            Location {
                x: 128.0 * sample(i, 0, 5),
                y: 72.0 * sample(i, 1, 5),
                u,
                v,
                t: sample(i, 4, 5),
            }
        })
        .collect();
    group.throughput(Throughput::Elements(locations.len() as u64));
    group.bench_function("single_locations", |b| {
        let mut scratch = Scratch::default();
        b.iter(|| {
            locations
                .iter()
                .map(|q| rec.reconstruct_location(q, &mut scratch)[0])
                .sum::<f32>()
        })
    });

    let options = ReconstructOptions {
        rps: 32,
        ..Default::default()
    };
    group.throughput(Throughput::Elements(128 * 72 * 32));
    group.bench_function("dense_128x72_32rps", |b| {
        b.iter(|| rec.reconstruct(&options, &|_, _| {}).unwrap())
    });
    group.finish();
}

criterion_group!(recon, benches);
criterion_main!(recon);
