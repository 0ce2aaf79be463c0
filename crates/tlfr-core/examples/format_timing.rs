//! Writes a large synthetic sample buffer or times reading one, for measuring the readers.
//!
//! `format_timing write PATH WIDTH HEIGHT SPP` writes a buffer in the format of PATH's
//! extension; `format_timing read PATH` loads PATH and prints the time taken;
//! `format_timing convert FROM TO` converts between formats.

use std::path::Path;
use std::time::Instant;
use tlfr_core::format;
use tlfr_core::{Camera, Sample, SampleBuffer};

fn synthetic(width: u32, height: u32, spp: u32) -> SampleBuffer {
    let mut buffer = SampleBuffer::new(width, height, Camera::default());
    buffer.samples.reserve((width * height * spp) as usize);
    for py in 0..height {
        for px in 0..width {
            for k in 0..spp {
                let f = (k as f32 + 0.5) / spp as f32;
                buffer.samples.push(Sample {
                    x: px as f32 + f,
                    y: py as f32 + 1.0 - f,
                    u: 2.0 * f - 1.0,
                    v: 1.0 - 2.0 * f,
                    t: f,
                    w: 1.0 + (px + py) as f32 * 0.01,
                    radiance: [f, 0.5, px as f32 / width as f32],
                    motion: [1.0, 0.5, 0.01],
                    dwdx: 0.01,
                    dwdy: 0.01,
                });
            }
        }
    }
    buffer
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.as_slice() {
        [cmd, path, w, h, spp] if cmd == "write" => {
            let buffer = synthetic(w.parse()?, h.parse()?, spp.parse()?);
            format::save(&buffer, Path::new(path))?;
            println!("wrote {} samples to {path}", buffer.len());
        }
        [cmd, path] if cmd == "read" => {
            let start = Instant::now();
            let buffer = format::load(Path::new(path))?;
            let seconds = start.elapsed().as_secs_f64();
            println!(
                "read {} samples ({} optional channels) from {path} in {seconds:.3} s",
                buffer.len(),
                buffer.channels.len()
            );
        }
        [cmd, from, to] if cmd == "convert" => {
            format::save(&format::load(Path::new(from))?, Path::new(to))?;
        }
        _ => {
            let usage =
                "usage: format_timing write PATH WIDTH HEIGHT SPP | read PATH | convert FROM TO";
            return Err(usage.into());
        }
    }
    Ok(())
}
