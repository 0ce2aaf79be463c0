//! Quality of the temporal light field reconstruction on the built-in scenes, against
//! high-spp references, at a resolution CI can afford. docs/QUALITY.md has the full-size
//! table and the criteria that are not met.

use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::Image;
use tlfr_core::metrics::{mse, psnr_from_mse, tile_mse};
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions, Scene};

const WIDTH: u32 = 160;
const HEIGHT: u32 = 96;
const REFERENCE_SPP: u32 = 512;

fn options(spp: u32, seed: u32) -> RenderOptions {
    RenderOptions {
        width: WIDTH,
        height: HEIGHT,
        spp,
        seed,
        ..RenderOptions::default()
    }
}

struct Measured {
    tlfr: Image,
    tlfr_mse: f64,
    box_image: Image,
    box_mse: f64,
}

fn measure(scene: &Scene, reference: &Image, spp: u32) -> Measured {
    let buffer = render_samples(scene, &options(spp, 1), &|_| {}).unwrap();
    let (tlfr, _) = reconstruct(&buffer, &ReconstructOptions::default(), &|_, _| {}).unwrap();
    let box_image = box_integrate(&buffer);
    Measured {
        tlfr_mse: mse(&tlfr, reference).unwrap(),
        box_mse: mse(&box_image, reference).unwrap(),
        tlfr,
        box_image,
    }
}

/// Checks, for one scene: reconstruction beats box filtering of the same samples at 1, 4 and
/// 16 spp; its error falls at least 2x from 4 to 16 spp; at 16 spp no 32x32 tile (border
/// tiles included) is more than 1.1x worse than box filtering (tiles with negligible error
/// aside). Returns the 1-spp PSNR.
fn check_scene(name: &str) -> f64 {
    let scene = load_scene(name).unwrap();
    let reference = render_image(&scene, &options(REFERENCE_SPP, 1000), &|_| {}).unwrap();
    let runs: Vec<(u32, Measured)> = [1, 4, 16]
        .map(|spp| (spp, measure(&scene, &reference, spp)))
        .into();
    for (spp, m) in &runs {
        eprintln!(
            "{name} {spp} spp: tlfr {:.3e} ({:.2} dB), box {:.3e}",
            m.tlfr_mse,
            psnr_from_mse(m.tlfr_mse),
            m.box_mse
        );
        assert!(
            m.tlfr_mse < m.box_mse,
            "{name} {spp} spp: not better than box"
        );
    }
    assert!(
        runs[1].1.tlfr_mse >= 2.0 * runs[2].1.tlfr_mse,
        "{name}: error does not fall 2x from 4 to 16 spp"
    );
    let at16 = &runs[2].1;
    let tlfr_tiles = tile_mse(&at16.tlfr, &reference, 32).unwrap();
    let box_tiles = tile_mse(&at16.box_image, &reference, 32).unwrap();
    for (t, b) in tlfr_tiles.iter().zip(&box_tiles) {
        // Tiles whose error is below the reference's own noise are not comparable.
        let floor = 1e-6;
        assert!(
            t.mse <= 1.1 * b.mse.max(floor),
            "{name}: tile at ({}, {}): {:.3e} vs box {:.3e}",
            t.x0,
            t.y0,
            t.mse,
            b.mse
        );
    }
    psnr_from_mse(runs[0].1.tlfr_mse)
}

#[test]
fn butterflies() {
    let one_spp_db = check_scene("butterflies");
    assert!(one_spp_db >= 30.0, "1 spp: {one_spp_db:.2} dB");
}

#[test]
fn chairs() {
    check_scene("chairs");
}

#[test]
fn foliage() {
    check_scene("foliage");
}

#[test]
fn samples_rendered_with_the_reconstructions_seed_still_gain_from_box() {
    let scene = load_scene("chairs").unwrap();
    let sized = |spp, seed| RenderOptions {
        width: 96,
        height: 64,
        ..options(spp, seed)
    };
    let reference = render_image(&scene, &sized(256, 1000), &|_| {}).unwrap();
    let defaults = ReconstructOptions::default();
    let buffer = render_samples(&scene, &sized(4, defaults.seed), &|_| {}).unwrap();
    let error = |blend_with_box| {
        let options = ReconstructOptions {
            rps: 8,
            blend_with_box,
            ..defaults.clone()
        };
        let image = reconstruct(&buffer, &options, &|_, _| {}).unwrap().0;
        mse(&image, &reference).unwrap()
    };
    let (combined, alone) = (error(true), error(false));
    eprintln!("chairs 4 spp, 8 locations: combined {combined:.3e}, alone {alone:.3e}");
    assert!(combined < 0.95 * alone, "{combined:.3e} vs {alone:.3e}");
}

/// The small in-focus spheres of `defocus_spheres` before their defocused wall keep sharp
/// silhouettes: from 4 spp the reconstruction beats box filtering at 16 spp (with the
/// published surface separation it did not: 1.2 times box's error; now 0.55).
#[test]
fn in_focus_silhouettes_over_defocus_beat_box_at_four_times_the_samples() {
    let scene = load_scene("defocus_spheres").unwrap();
    let reference = render_image(&scene, &options(256, 1000), &|_| {}).unwrap();
    let tlfr = measure(&scene, &reference, 4).tlfr_mse;
    let box_16 = measure(&scene, &reference, 16).box_mse;
    eprintln!("defocus_spheres: tlfr at 4 spp {tlfr:.3e}, box at 16 spp {box_16:.3e}");
    assert!(tlfr < 0.85 * box_16, "{tlfr:.3e} vs {box_16:.3e}");
}
