//! The 5D reconstruction's criteria on one preset: tlfr from N spp against box integration of
//! N and 16N spp, with the error split by how blurred each pixel is.
//!
//! `cargo run --release -p tlfr-render --example quality_5d -- SCENE WIDTH HEIGHT REF_SPP N[:RPS]...`
//!
//! Each `N[:RPS]` reconstructs from N spp at RPS locations per pixel (default 128).
//!
//! References and box renders are cached as `SCENE_WxH_SPPspp_seedS.pfm` in `$TLFR_CACHE` (default: the temporary
//! directory).

use std::path::PathBuf;
use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::{read, write, Image, WriteOptions};
use tlfr_core::metrics::{mse, tile_mse};
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_core::SampleBuffer;
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions, Scene};

/// Pixel classes by mean blur (|coc| + motion length, pixels) of their samples.
const CLASS_EDGES: [f32; 3] = [0.5, 4.0, 16.0];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 5 {
        return Err("usage: quality_5d SCENE WIDTH HEIGHT REF_SPP N[:RPS]...".into());
    }
    let scene = load_scene(&args[0])?;
    let (width, height, ref_spp): (u32, u32, u32) =
        (args[1].parse()?, args[2].parse()?, args[3].parse()?);
    let options = |spp, seed| RenderOptions {
        width,
        height,
        spp,
        seed,
        ..RenderOptions::default()
    };
    let reference = cached_render(&args[0], &scene, &options(ref_spp, 1000))?;
    for run in &args[4..] {
        let (n, rps) = match run.split_once(':') {
            Some((n, rps)) => (n.parse()?, rps.parse()?),
            None => (run.parse()?, ReconstructOptions::default().rps),
        };
        let buffer = render_samples(&scene, &options(n, 1), &|_| {})?;
        let start = std::time::Instant::now();
        let recon = ReconstructOptions {
            rps,
            ..Default::default()
        };
        let (tlfr, _) = reconstruct(&buffer, &recon, &|_, _| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let box_n = box_integrate(&buffer);
        let box_16n = cached_render(&args[0], &scene, &options(16 * n, 2))?;
        let classes = blur_classes(&buffer);
        println!(
            "{} {n} spp, {rps} rps: tlfr {:.3e} box {:.3e} box16N {:.3e} ratio {:.2} worst tile {:.2} ({seconds:.1} s)",
            args[0],
            mse(&tlfr, &reference)?,
            mse(&box_n, &reference)?,
            mse(&box_16n, &reference)?,
            mse(&tlfr, &reference)? / mse(&box_16n, &reference)?,
            worst_tile(&tlfr, &box_n, &reference)?,
        );
        for class in 0..=CLASS_EDGES.len() {
            let part = |img: &Image| class_sse(img, &reference, &classes, class);
            let pixels = classes.iter().filter(|&&c| c == class).count();
            let total = (width * height) as f64 * 3.0;
            println!(
                "  class {class} ({pixels} px): tlfr {:.3e} box16N {:.3e} boxN {:.3e} (contribution to image MSE)",
                part(&tlfr) / total,
                part(&box_16n) / total,
                part(&box_n) / total
            );
        }
        let dir = std::env::temp_dir();
        write(
            &tlfr,
            &dir.join(format!("q5_{}_{n}_tlfr.pfm", args[0])),
            &WriteOptions::default(),
        )?;
        write(
            &box_16n,
            &dir.join(format!("q5_{}_{n}_box16.pfm", args[0])),
            &WriteOptions::default(),
        )?;
    }
    Ok(())
}

fn cached_render(
    name: &str,
    scene: &Scene,
    options: &RenderOptions,
) -> Result<Image, Box<dyn std::error::Error>> {
    let dir = std::env::var_os("TLFR_CACHE").map_or_else(std::env::temp_dir, PathBuf::from);
    let path = dir.join(format!(
        "{name}_{}x{}_{}spp_seed{}.pfm",
        options.width, options.height, options.spp, options.seed
    ));
    if let Ok(image) = read(&path) {
        return Ok(image);
    }
    let image = render_image(scene, options, &|_| {})?;
    write(&image, &path, &WriteOptions::default())?;
    Ok(image)
}

fn blur_classes(buffer: &SampleBuffer) -> Vec<usize> {
    let coc = buffer.camera.coc;
    let pixels = (buffer.width * buffer.height) as usize;
    let mut blur = vec![(0.0f32, 0u32); pixels];
    for s in &buffer.samples {
        let p = s.y as usize * buffer.width as usize + s.x as usize;
        let motion = (s.motion[0].hypot(s.motion[1])) / s.w.abs().max(1e-6);
        blur[p].0 += coc.coc(s.w).abs() + motion;
        blur[p].1 += 1;
    }
    blur.iter()
        .map(|&(b, n)| {
            let mean = b / n.max(1) as f32;
            CLASS_EDGES.iter().filter(|&&e| mean >= e).count()
        })
        .collect()
}

fn class_sse(image: &Image, reference: &Image, classes: &[usize], class: usize) -> f64 {
    let mut sum = 0.0;
    for y in 0..image.height {
        for x in 0..image.width {
            if classes[(y * image.width + x) as usize] != class {
                continue;
            }
            let (a, b) = (image.get(x, y), reference.get(x, y));
            sum += (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum::<f64>();
        }
    }
    sum
}

fn worst_tile(tlfr: &Image, box_n: &Image, reference: &Image) -> tlfr_core::Result<f64> {
    let t = tile_mse(tlfr, reference, 32)?;
    let b = tile_mse(box_n, reference, 32)?;
    Ok(t.iter()
        .zip(&b)
        .map(|(t, b)| t.mse / b.mse.max(1e-9))
        .fold(0.0, f64::max))
}
