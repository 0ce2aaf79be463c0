//! Reading speed of the sample-buffer formats on a 16 MiB buffer (262144 samples).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::path::Path;
use tlfr_core::format;
use tlfr_core::{Camera, Sample, SampleBuffer};

const WIDTH: u32 = 256;
const HEIGHT: u32 = 256;
const SPP: u32 = 4;

fn buffer() -> SampleBuffer {
    let mut buffer = SampleBuffer::new(WIDTH, HEIGHT, Camera::default());
    for py in 0..HEIGHT {
        for px in 0..WIDTH {
            for k in 0..SPP {
                let f = (k as f32 + 0.5) / SPP as f32;
                buffer.samples.push(Sample {
                    x: px as f32 + f,
                    y: py as f32 + f,
                    u: 2.0 * f - 1.0,
                    v: 1.0 - 2.0 * f,
                    t: f,
                    w: 1.0 + f,
                    radiance: [f, 0.5, 0.25],
                    motion: [1.0, 0.5, 0.01],
                    dwdx: 0.01,
                    dwdy: 0.0,
                });
            }
        }
    }
    buffer
}

fn bench_read(c: &mut Criterion, dir: &Path, ext: &str) {
    let path = dir.join(format!("bench.{ext}"));
    let buffer = buffer();
    format::save(&buffer, &path).expect("cannot write the benchmark buffer");
    let bytes = std::fs::metadata(&path).expect("benchmark file").len();
    let mut group = c.benchmark_group("read");
    group.throughput(Throughput::Bytes(bytes));
    group.sample_size(20);
    group.bench_function(ext, |b| {
        b.iter(|| format::load(&path).expect("benchmark file reads"))
    });
    group.finish();
}

fn read_formats(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temporary directory");
    for ext in ["bin", "tlfr", "txt"] {
        bench_read(c, dir.path(), ext);
    }
}

criterion_group!(benches, read_formats);
criterion_main!(benches);
