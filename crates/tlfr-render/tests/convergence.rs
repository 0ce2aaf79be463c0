//! Convergence: the error of box-filtered renders falls at least as 1/spp.
//!
//! The error is measured without a reference, whose own noise would be a floor: half the
//! mean squared difference of two renders with independent seeds is the variance of one.

use tlfr_core::image::Image;
use tlfr_render::{load_scene, preset_names, render_image, RenderOptions};

fn mse(a: &Image, b: &Image) -> f64 {
    let sum: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| {
            p.iter()
                .zip(q)
                .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        })
        .sum();
    sum / (3 * a.pixels.len()) as f64
}

#[test]
fn error_falls_as_one_over_spp_on_every_preset() {
    for name in preset_names() {
        let scene = load_scene(name).unwrap();
        let options = |spp, seed| RenderOptions {
            width: 16,
            height: 9,
            spp,
            seed,
            ..RenderOptions::default()
        };
        let render = |spp, seed| render_image(&scene, &options(spp, seed), &|_| {}).unwrap();
        let errors: Vec<(u32, f64)> = [16, 64, 256, 1024]
            .iter()
            .map(|&spp| (spp, 0.5 * mse(&render(spp, 1), &render(spp, 2))))
            .collect();
        let (base_spp, base) = errors[0];
        for &(spp, e) in &errors[1..] {
            // e * spp stays within a factor 2 of the 16-spp level (or falls faster).
            let ratio = e * spp as f64 / (base * base_spp as f64);
            assert!(ratio < 2.0, "{name}: MSE {errors:?}");
        }
        for w in errors.windows(2) {
            assert!(w[1].1 < w[0].1, "{name}: MSE not decreasing {errors:?}");
        }
    }
}
