//! Reconstruction at one lens point and time against a render through that lens point: the
//! error of the reconstruction of single locations, without the lens and shutter integral.
//!
//! `cargo run --release -p tlfr-render --example pinhole_check -- SCENE WIDTH HEIGHT SPP U V T`
//!
//! Writes `pinhole_reference.pfm` and `pinhole_tlfr.pfm` to the temporary directory.

use rayon::prelude::*;
use tlfr_core::image::{write, Image, WriteOptions};
use tlfr_core::metrics::mse;
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_render::camera::RenderCamera;
use tlfr_render::integrator::{sample_point, shade};
use tlfr_render::{load_scene, render_samples, RenderOptions};

/// Samples per pixel of the render through the lens point.
const REFERENCE_SPP: u32 = 256;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 7 {
        return Err("usage: pinhole_check SCENE WIDTH HEIGHT SPP U V T".into());
    }
    let scene = load_scene(&args[0])?;
    let (width, height, spp): (u32, u32, u32) =
        (args[1].parse()?, args[2].parse()?, args[3].parse()?);
    let at: [f32; 3] = [args[4].parse()?, args[5].parse()?, args[6].parse()?];
    let camera = RenderCamera::new(&scene.camera, width, height)?;
    let pixels: Vec<[f32; 3]> = (0..width * height)
        .into_par_iter()
        .map(|p| {
            let (x, y) = (p % width, p / width);
            let mut sum = [0.0f64; 3];
            for i in 0..REFERENCE_SPP {
                let mut point = sample_point(x, y, i, 1000);
                (point.u, point.v, point.t) = (at[0], at[1], at[2]);
                let s = shade(&scene, &camera, &point, None);
                for (a, b) in sum.iter_mut().zip(s.radiance) {
                    *a += b as f64;
                }
            }
            sum.map(|v| (v / REFERENCE_SPP as f64) as f32)
        })
        .collect();
    let reference = Image {
        width,
        height,
        pixels,
    };
    let options = RenderOptions {
        width,
        height,
        spp,
        seed: 1,
        ..RenderOptions::default()
    };
    let buffer = render_samples(&scene, &options, &|_| {})?;
    let recon = ReconstructOptions {
        at: Some(at),
        ..Default::default()
    };
    let (tlfr, _) = reconstruct(&buffer, &recon, &|_, _| {})?;
    println!("pinhole MSE at {at:?}: {:.3e}", mse(&tlfr, &reference)?);
    let dir = std::env::temp_dir();
    write(
        &reference,
        &dir.join("pinhole_reference.pfm"),
        &WriteOptions::default(),
    )?;
    write(
        &tlfr,
        &dir.join("pinhole_tlfr.pfm"),
        &WriteOptions::default(),
    )?;
    Ok(())
}
