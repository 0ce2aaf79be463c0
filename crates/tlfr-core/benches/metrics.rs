//! Throughput of box integration, image metrics and image file formats.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use tlfr_core::box_filter::{box_integrate, BoxAccumulator};
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::{psnr, ssim};
use tlfr_core::{Camera, Sample, SampleBuffer};

const SIDE: u32 = 512;
const SPP: u32 = 16;

/// A pseudo-random value in [0, 1) from an integer.
fn hash01(i: u64) -> f32 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// `SPP` samples per pixel stored pixel by pixel, as the v1.3 format does.
fn sorted_buffer() -> SampleBuffer {
    let mut buffer = SampleBuffer::new(SIDE, SIDE, Camera::default());
    for y in 0..SIDE {
        for x in 0..SIDE {
            for s in 0..SPP {
                let i = ((y * SIDE + x) * SPP + s) as u64;
                // Offsets kept inside the pixel: x + 0.99999 rounds up to x + 1 in f32.
                buffer.samples.push(Sample {
                    x: x as f32 + 0.01 + 0.98 * hash01(3 * i),
                    y: y as f32 + 0.01 + 0.98 * hash01(3 * i + 1),
                    w: 1.0,
                    radiance: [hash01(3 * i + 2); 3],
                    ..Default::default()
                });
            }
        }
    }
    buffer
}

/// The same samples in a scrambled order (as a streaming renderer might produce them).
fn scattered_buffer(sorted: &SampleBuffer) -> SampleBuffer {
    let mut scattered = sorted.clone();
    let n = scattered.samples.len();
    for i in (1..n).rev() {
        let j = (hash01(i as u64 ^ 0xABCD) * (i + 1) as f32) as usize;
        scattered.samples.swap(i, j.min(i));
    }
    scattered
}

fn noisy_pair() -> (Image, Image) {
    let reference = Image::from_fn(1024, 1024, |x, y| {
        let v = ((x as f32 * 0.02).sin() * (y as f32 * 0.03).cos() + 1.0) * 0.5;
        [v, v * 0.8, 1.0 - v]
    });
    let mut test = reference.clone();
    for (i, p) in test.pixels.iter_mut().enumerate() {
        let n = hash01(i as u64) - 0.5;
        *p = p.map(|v| v + 0.1 * n);
    }
    (test, reference)
}

fn bench_box(c: &mut Criterion) {
    let sorted = sorted_buffer();
    let scattered = scattered_buffer(&sorted);
    let mut group = c.benchmark_group("box");
    group.sample_size(10);
    group.throughput(Throughput::Elements(sorted.samples.len() as u64));
    group.bench_function("integrate_sorted_512x512x16", |b| {
        b.iter(|| box_integrate(black_box(&sorted)))
    });
    group.bench_function("integrate_scattered_512x512x16", |b| {
        b.iter(|| box_integrate(black_box(&scattered)))
    });
    group.bench_function("accumulator_512x512x16", |b| {
        b.iter(|| {
            let mut acc = BoxAccumulator::new(SIDE, SIDE);
            sorted.samples.iter().for_each(|s| acc.add(s));
            acc.into_image()
        })
    });
    group.finish();
}

fn bench_metrics(c: &mut Criterion) {
    let (test, reference) = noisy_pair();
    let mut group = c.benchmark_group("metrics");
    group.sample_size(10);
    group.throughput(Throughput::Elements(test.pixels.len() as u64));
    group.bench_function("psnr_1024x1024", |b| {
        b.iter(|| psnr(black_box(&test), &reference).unwrap())
    });
    group.bench_function("ssim_1024x1024", |b| {
        b.iter(|| ssim(black_box(&test), &reference).unwrap())
    });
    group.finish();
}

fn bench_formats(c: &mut Criterion) {
    let (image, _) = noisy_pair();
    let dir = tempfile::tempdir().unwrap();
    let mut group = c.benchmark_group("formats");
    group.sample_size(10);
    group.throughput(Throughput::Elements(image.pixels.len() as u64));
    for extension in ["exr", "pfm"] {
        let path = dir.path().join(format!("bench.{extension}"));
        group.bench_function(format!("write_{extension}_1024x1024"), |b| {
            b.iter(|| image::write(black_box(&image), &path, &WriteOptions::default()).unwrap())
        });
        group.bench_function(format!("read_{extension}_1024x1024"), |b| {
            b.iter(|| image::read(black_box(&path)).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_box, bench_metrics, bench_formats);
criterion_main!(benches);
