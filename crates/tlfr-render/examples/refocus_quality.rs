//! Refocusing after the fact on the foliage preset: for focus distances between the nearest
//! and farthest layers, the reconstruction of one buffer refocused there against the
//! reconstruction of a buffer rendered there, both against a reference rendered there; then
//! the frame-to-frame stability of a focus pull. `cargo run --release -p tlfr-render
//! --example refocus_quality -- WIDTH HEIGHT SPP REFERENCE_SPP RPS FRAMES OUT_DIR`.
//!
//! `OVERSCAN=N` renders the buffer to be refocused with a guard band of N pixels on each side
//! (the buffers rendered at each focus have none); `FOCI=d1,d2,..` replaces the five distances.

use std::path::PathBuf;
use tlfr_core::camera::focus_pull;
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::psnr;
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_core::refocus::focus_buffer_at;
use tlfr_core::SampleBuffer;
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions, Scene};

/// Nearest leaf layer and the back wall, camera-space depths.
const NEAREST: f64 = 2.5;
const FARTHEST: f64 = 8.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [w, h, spp, reference_spp, rps, frames, out] = &args[..] else {
        return Err("usage: WIDTH HEIGHT SPP REFERENCE_SPP RPS FRAMES OUT_DIR".into());
    };
    let (w, h, spp, reference_spp, rps, frames): (u32, u32, u32, u32, u32, u32) = (
        w.parse()?,
        h.parse()?,
        spp.parse()?,
        reference_spp.parse()?,
        rps.parse()?,
        frames.parse()?,
    );
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out)?;
    let options = |spp, seed| RenderOptions {
        width: w,
        height: h,
        spp,
        seed,
        ..RenderOptions::default()
    };
    let recon = |buffer: &SampleBuffer| -> Result<Image, tlfr_core::Error> {
        let o = ReconstructOptions {
            rps,
            at: None,
            seed: 0,
            ..Default::default()
        };
        Ok(reconstruct(buffer, &o, &|_, _| ())?.0)
    };
    let focused = |focus: f64| -> Result<Scene, tlfr_render::RenderError> {
        let mut scene = load_scene("foliage")?;
        scene.camera.focus_distance = focus as f32;
        Ok(scene)
    };
    let overscan: u32 = std::env::var("OVERSCAN").map_or(Ok(0), |v| v.parse())?;
    let original = render_samples(
        &focused(7.8)?,
        &RenderOptions {
            overscan,
            ..options(spp, 1)
        },
        &|_| (),
    )?;
    if overscan > 0 {
        let rays = |s: u32| (s + 2 * overscan) as f64 / s as f64;
        println!(
            "refocused buffer: {overscan} px of overscan, {:.3}x the camera rays",
            rays(w) * rays(h)
        );
    }
    println!(
        "focus, PSNR refocused (dB), PSNR rendered at focus (dB), difference (dB), same inside \
         a border of M pixels (M, dB, dB, dB)"
    );
    let foci = match std::env::var("FOCI") {
        Ok(list) => list
            .split(',')
            .map(str::parse)
            .collect::<Result<Vec<f64>, _>>()?,
        Err(_) => focus_pull(NEAREST, FARTHEST, 5)?,
    };
    for focus in foci {
        let scene = focused(focus)?;
        let reference = render_image(&scene, &options(reference_spp, 9), &|_| ())?;
        let direct = recon(&render_samples(&scene, &options(spp, 1), &|_| ())?)?;
        let moved = focus_buffer_at(&original, focus, None)?;
        // Rays the original never traced reach the new image within this many pixels of
        // its border: the largest change of circle of confusion over the scene's depths.
        let margin = [NEAREST * 0.7, FARTHEST]
            .iter()
            .map(|&w| (moved.camera.coc.coc(w as f32) - original.camera.coc.coc(w as f32)).abs())
            .fold(0.0f32, f32::max)
            .ceil() as u32;
        let refocused = recon(&moved)?;
        let (a, b) = (psnr(&refocused, &reference)?, psnr(&direct, &reference)?);
        let inner = |img: &Image| {
            img.crop(
                margin,
                margin,
                img.width - 2 * margin,
                img.height - 2 * margin,
            )
        };
        let (ia, ib) = (
            psnr(&inner(&refocused), &inner(&reference))?,
            psnr(&inner(&direct), &inner(&reference))?,
        );
        println!(
            "{focus:.3}, {a:.2}, {b:.2}, {:+.2}, {margin}, {ia:.2}, {ib:.2}, {:+.2}",
            a - b,
            ia - ib
        );
        let name = format!("focus_{focus:.2}");
        image::write(
            &refocused,
            &out.join(format!("{name}_refocused.png")),
            &WriteOptions::default(),
        )?;
        image::write(
            &direct,
            &out.join(format!("{name}_rendered.png")),
            &WriteOptions::default(),
        )?;
        image::write(
            &reference,
            &out.join(format!("{name}_reference.png")),
            &WriteOptions::default(),
        )?;
    }
    let pull: Vec<Image> = focus_pull(NEAREST, FARTHEST, frames)?
        .into_iter()
        .map(|d| recon(&focus_buffer_at(&original, d, None)?))
        .collect::<Result<_, _>>()?;
    for (i, frame) in pull.iter().enumerate() {
        image::write(
            frame,
            &out.join(format!("pull_{i:04}.png")),
            &WriteOptions::default(),
        )?;
    }
    let changes: Vec<f64> = pull
        .windows(2)
        .map(|p| {
            let sum: f64 = p[0]
                .pixels
                .iter()
                .zip(&p[1].pixels)
                .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs() as f64).sum::<f64>())
                .sum();
            sum / (3 * p[0].pixels.len()) as f64
        })
        .collect();
    let mean = changes.iter().sum::<f64>() / changes.len() as f64;
    let second: Vec<f64> = changes
        .windows(2)
        .map(|p| (p[1] - p[0]).abs() / mean)
        .collect();
    let worst = second.iter().copied().fold(0.0, f64::max);
    let rms = (second.iter().map(|s| s * s).sum::<f64>() / second.len() as f64).sqrt();
    println!("focus pull: {frames} frames, per-frame mean abs change {changes:.5?}");
    println!("second difference / mean change: max {worst:.3}, rms {rms:.3}");
    Ok(())
}
