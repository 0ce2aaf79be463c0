//! Soft-shadow quality at equal ray budgets: box integration of brute-force samples (camera
//! plus shadow rays) against the 7D reconstruction (camera plus light-space rays), measured
//! against a high-rate reference. `cargo run --release -p tlfr-render --example shadow_quality
//! -- SCENE WIDTH HEIGHT SPP REFERENCE_SPP RPS OUT_DIR`.
//!
//! `LIGHT_SPP` sets the light-space rays per grid cell (default: SPP, the equal budget) and
//! `SHADOW_GRID` (`WIDTHxHEIGHT`) the grid of the light field (default: the image size);
//! `CHECK_VISIBILITY` also compares reconstructed visibility with traced shadow rays. A
//! previous run's `OUT_DIR/reference_REFERENCE_SPP.exr` is reused.

use std::path::PathBuf;
use std::time::Instant;
use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::mse;
use tlfr_core::recon::shadow::reconstruct_shadowed;
use tlfr_core::recon::ReconstructOptions;
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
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
    if std::env::var("CHECK_VISIBILITY").is_ok() {
        check_visibility(&scene, &shadowed);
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

/// With `CHECK_VISIBILITY` set: compares reconstructed visibility (lit fraction > 0.5) with
/// traced shadow rays, for every 7th lit camera sample and a light point facing it.
fn check_visibility(scene: &tlfr_render::Scene, shadowed: &tlfr_core::shadow::ShadowedBuffer) {
    use tlfr_core::recon::shadow::ShadowReconstructor;
    let rec = ShadowReconstructor::new(shadowed).unwrap();
    let pos = shadowed.camera.channel("position").unwrap();
    let dir = shadowed.camera.channel("direct").unwrap();
    let light = scene.light.unwrap();
    let mut scratch = Default::default();
    let (mut n, mut false_lit, mut false_dark, mut dark) = (0, 0, 0, 0);
    for i in (0..shadowed.camera.len()).step_by(7) {
        if dir.get(i).iter().all(|&d| d <= 0.0) {
            continue;
        }
        let p = pos.get(i);
        let p = [p[0], p[1], p[2]];
        let a = tlfr_core::sampling::sample(i as u32, 0, 99);
        let b = tlfr_core::sampling::sample(i as u32, 1, 99);
        let q = light.point(a, b);
        let x = tlfr_render::math::Vec3::new(p[0], p[1], p[2]);
        let d = q - x;
        let ray = tlfr_render::math::Ray {
            origin: x + d * 1e-3,
            dir: d,
            time: 0.5,
        };
        let nrm = shadowed.camera.channel("normal").unwrap().get(i);
        let nrm = tlfr_render::math::Vec3::new(nrm[0], nrm[1], nrm[2]);
        if light.contribution(x, nrm, q).x <= 0.0 {
            continue;
        }
        let truth = !scene.occluded(&ray, 0.0, 1.0 - 1e-3);
        let mine = rec.visibility(p, 2.0 * a - 1.0, 2.0 * b - 1.0, 0.5, &mut scratch) > 0.5;
        n += 1;
        dark += (!truth) as u32;
        false_lit += (mine && !truth) as u32;
        false_dark += (!mine && truth) as u32;
    }
    println!("visibility: {n} tests, {dark} truly shadowed, {false_lit} wrongly lit, {false_dark} wrongly shadowed");
}
