//! Soft-shadow quality at equal ray budgets: box integration of brute-force samples (camera
//! plus shadow rays) against the 7D reconstruction (camera plus light-space rays), measured
//! against a high-rate reference. `cargo run --release -p tlfr-render --example shadow_quality
//! -- SCENE WIDTH HEIGHT SPP REFERENCE_SPP RPS OUT_DIR`.
//!
//! `LIGHT_SPP` sets the light-space rays per grid cell (default: SPP, the equal budget) and
//! `SHADOW_GRID` (`WIDTHxHEIGHT`) the grid of the light field (default: the image size);
//! `CHECK_VISIBILITY` also compares reconstructed visibility with traced shadow rays and
//! `EXACT_SHADING=N` reconstructs in 5D the camera samples shaded by N traced shadow rays each
//! (what the camera side reaches with exact visibility). A
//! previous run's `OUT_DIR/reference_REFERENCE_SPP.exr` is reused.

use std::path::PathBuf;
use std::time::Instant;
use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::mse;
use tlfr_core::recon::shadow::reconstruct_shadowed;
use tlfr_core::recon::ReconstructOptions;
use tlfr_render::shadow_field::{render_shadowed, visibility_agreement, ShadowOptions};
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene_name, width, height, spp, reference_spp, rps, out] = &args[..] else {
        return Err("usage: SCENE WIDTH HEIGHT SPP REFERENCE_SPP RPS OUT_DIR".into());
    };
    let (width, height): (u32, u32) = (width.parse()?, height.parse()?);
    let (spp, reference_spp, rps): (u32, u32, u32) =
        (spp.parse()?, reference_spp.parse()?, rps.parse()?);
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out)?;
    let scene = load_scene(scene_name)?;
    let options = |spp, seed| RenderOptions {
        width,
        height,
        spp,
        seed,
        ..RenderOptions::default()
    };
    let save = |img: &Image, name: &str| -> Result<(), Box<dyn std::error::Error>> {
        image::write(
            img,
            &out.join(format!("{name}.exr")),
            &WriteOptions::default(),
        )?;
        image::write(
            img,
            &out.join(format!("{name}.png")),
            &WriteOptions::default(),
        )?;
        Ok(())
    };
    let start = Instant::now();
    // The reference is deterministic: a previous run's is reused.
    let cached = out.join(format!("reference_{reference_spp}.exr"));
    let reference = if cached.is_file() {
        image::read(&cached)?
    } else {
        let reference = render_image(&scene, &options(reference_spp, 77), &|_| ())?;
        eprintln!(
            "reference {reference_spp} spp: {:.1} s",
            start.elapsed().as_secs_f64()
        );
        image::write(&reference, &cached, &WriteOptions::default())?;
        reference
    };
    save(&reference, "reference")?;
    // 7D: camera rays + light-space rays, as many light-space rays as camera rays.
    let start = Instant::now();
    let light_spp = std::env::var("LIGHT_SPP").map_or(Ok(spp), |s| s.parse())?;
    let (grid_width, grid_height) = match std::env::var("SHADOW_GRID") {
        Ok(grid) => {
            let (w, h) = grid.split_once('x').ok_or("SHADOW_GRID is WIDTHxHEIGHT")?;
            (w.parse()?, h.parse()?)
        }
        Err(_) => (width, height),
    };
    let shadow = ShadowOptions {
        width: grid_width,
        height: grid_height,
        spp: light_spp,
    };
    let (shadowed, rays) = render_shadowed(&scene, &options(spp, 1), &shadow, &|_| ())?;
    let render_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let recon_options = ReconstructOptions {
        rps,
        at: None,
        seed: 0,
        ..Default::default()
    };
    let (tlfr, _) = reconstruct_shadowed(&shadowed, &recon_options, &|_, _| ())?;
    let recon_s = start.elapsed().as_secs_f64();
    if let Ok(rays) = std::env::var("EXACT_SHADING") {
        let exact = exactly_shaded(&scene, &shadowed, rays.parse()?)?;
        let (img, _) = tlfr_core::recon::reconstruct(&exact, &recon_options, &|_, _| ())?;
        println!(
            "5D tlfr of the camera samples shaded by {rays} shadow rays each: MSE {:.3e}",
            mse(&img, &reference)?
        );
    }
    if std::env::var("CHECK_VISIBILITY").is_ok() {
        let v = visibility_agreement(&scene, &shadowed, 7)?;
        println!(
            "visibility: {} tests, {} truly shadowed, {} wrongly lit, {} wrongly shadowed",
            v.tests, v.shadowed, v.wrongly_lit, v.wrongly_shadowed
        );
    }
    save(&tlfr, "tlfr")?;
    let pixels = (width * height) as f64;
    let budget = (rays.camera + rays.light) as f64 / pixels;
    println!(
        "tlfr: {spp} camera spp + {light_spp} light-space spp = {budget:.1} rays/pixel, MSE {:.3e} (render {render_s:.1} s, reconstruction {recon_s:.1} s)",
        mse(&tlfr, &reference)?
    );
    // Brute force: every camera sample traces one shadow ray, 2 rays per sample.
    for factor in [1u32, 4, 16] {
        let box_spp = spp * factor;
        let buffer = render_samples(&scene, &options(box_spp, 2), &|_| ())?;
        if factor == 1 {
            let (img, _) = tlfr_core::recon::reconstruct(&buffer, &recon_options, &|_, _| ())?;
            save(&img, "tlfr_5d")?;
            println!(
                "5D tlfr of the brute-force {box_spp} spp buffer (shadow rays in the samples): MSE {:.3e}",
                mse(&img, &reference)?
            );
        }
        let img = box_integrate(&buffer);
        save(&img, &format!("box_{box_spp}"))?;
        println!(
            "box: {box_spp} spp = {} rays/pixel ({factor}x budget), MSE {:.3e}",
            2 * box_spp,
            mse(&img, &reference)?
        );
    }
    let box_equal = image::read(&out.join(format!("box_{spp}.exr")))?;
    let box_16 = image::read(&out.join(format!("box_{}.exr", spp * 16)))?;
    let unshadowed = box_integrate(&shadowed.camera);
    report_umbra(
        &reference,
        &unshadowed,
        &[("tlfr", &tlfr), ("box at 16x the rays", &box_16)],
    );
    let strip = side_by_side(&[&reference, &tlfr, &box_equal, &box_16], 2);
    image::write(
        &strip,
        &out.join("side_by_side.png"),
        &WriteOptions::default(),
    )?;
    let diff = difference(&tlfr, &reference, 8.0);
    image::write(
        &side_by_side(&[&diff], 3),
        &out.join("tlfr_error.png"),
        &WriteOptions::default(),
    )?;
    Ok(())
}

/// The camera samples of `shadowed` with their radiance shaded exactly: indirect light plus
/// the direct light times the light-weighted fraction of `rays` traced shadow rays that
/// reach the light (the floor the camera side sets under any light-side reconstruction).
fn exactly_shaded(
    scene: &tlfr_render::Scene,
    shadowed: &tlfr_core::shadow::ShadowedBuffer,
    rays: u32,
) -> Result<tlfr_core::SampleBuffer, Box<dyn std::error::Error>> {
    use tlfr_render::math::Vec3;
    let light = scene.light.ok_or("the scene has no area light")?;
    let camera = &shadowed.camera;
    let channel = |name: &str| camera.channel(name).ok_or(format!("no `{name}` channel"));
    let (position, normal) = (channel("position")?, channel("normal")?);
    let (direct, indirect) = (channel("direct")?, channel("indirect")?);
    let velocity = camera.channel("velocity");
    let vec3 = |v: &[f32]| Vec3::new(v[0], v[1], v[2]);
    let mut exact = camera.clone();
    for (i, sample) in exact.samples.iter_mut().enumerate() {
        // The position is the hit point's at mid-shutter; the ray leaves it at the sample's time.
        let motion = velocity.map_or(Vec3::new(0.0, 0.0, 0.0), |v| vec3(v.get(i)));
        let p = vec3(position.get(i)) + motion * (sample.t - 0.5);
        let n = vec3(normal.get(i));
        let (mut reached, mut total) = (0.0f64, 0.0f64);
        for k in 0..rays {
            let a = tlfr_core::sampling::sample(k, 0, i as u32);
            let b = tlfr_core::sampling::sample(k, 1, i as u32);
            let q = light.point(a, b);
            let weight = light.contribution(p, n, q).x as f64;
            if weight <= 0.0 {
                continue;
            }
            total += weight;
            if !tlfr_render::integrator::shadowed(scene, &p, n, q, sample.t) {
                reached += weight;
            }
        }
        let lit = if total > 0.0 {
            (reached / total) as f32
        } else {
            0.0
        };
        let (d, e) = (direct.get(i), indirect.get(i));
        sample.radiance = [0, 1, 2].map(|c| e[c] + lit * d[c]);
    }
    Ok(exact)
}

/// How dark the umbrae come out: over the pixels where the reference is under half the
/// camera samples' unshadowed image (box of their radiance), the mean of each image against
/// the reference's.
fn report_umbra(reference: &Image, unshadowed: &Image, images: &[(&str, &Image)]) {
    let sum = |p: [f32; 3]| p[0] + p[1] + p[2];
    let umbra: Vec<usize> = (0..reference.pixels.len())
        .filter(|&i| sum(reference.pixels[i]) < 0.5 * sum(unshadowed.pixels[i]))
        .collect();
    let mean = |img: &Image| {
        umbra
            .iter()
            .map(|&i| sum(img.pixels[i]) as f64)
            .sum::<f64>()
            / umbra.len().max(1) as f64
    };
    let reference_mean = mean(reference);
    for (name, img) in images {
        println!(
            "umbra ({} pixels under half their unshadowed value): {name} / reference = {:.3}",
            umbra.len(),
            mean(img) / reference_mean
        );
    }
}

/// Images left to right, each magnified `zoom` times (nearest neighbour).
fn side_by_side(images: &[&Image], zoom: u32) -> Image {
    let (w, h) = (images[0].width, images[0].height);
    let mut out = Image::new(w * zoom * images.len() as u32, h * zoom);
    for (i, img) in images.iter().enumerate() {
        for y in 0..h * zoom {
            for x in 0..w * zoom {
                let value = img.pixels[((y / zoom) * w + x / zoom) as usize];
                let ox = i as u32 * w * zoom + x;
                out.pixels[(y * out.width + ox) as usize] = value;
            }
        }
    }
    out
}

/// `gain * |a - b|`, per channel.
fn difference(a: &Image, b: &Image, gain: f32) -> Image {
    let mut out = a.clone();
    for (o, r) in out.pixels.iter_mut().zip(&b.pixels) {
        for c in 0..3 {
            o[c] = gain * (o[c] - r[c]).abs();
        }
    }
    out
}
