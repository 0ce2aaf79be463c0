//! Camera samples per second of each preset (shading and shadow rays included), one thread.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use tlfr_render::{load_scene, preset_names, render_image, RenderOptions};

fn presets(c: &mut Criterion) {
    let options = RenderOptions {
        width: 64,
        height: 36,
        spp: 16,
        seed: 0,
        ..RenderOptions::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut group = c.benchmark_group("render_image_64x36_16spp");
    group.sample_size(10);
    group.throughput(Throughput::Elements(
        options.width as u64 * options.height as u64 * options.spp as u64,
    ));
    for name in preset_names() {
        let scene = load_scene(name).unwrap();
        group.bench_function(*name, |b| {
            b.iter(|| pool.install(|| render_image(&scene, &options, &|_| {}).unwrap()))
        });
    }
    group.finish();
}

fn scene_build(c: &mut Criterion) {
    c.bench_function("load_and_build_butterflies", |b| {
        b.iter(|| load_scene("butterflies").unwrap())
    });
}

criterion_group!(benches, presets, scene_build);
criterion_main!(benches);
