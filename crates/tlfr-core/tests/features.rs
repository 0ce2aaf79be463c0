//! Reconstructed features (albedo, normal, depth) against high-rate references of the
//! features, on an analytic scene with defocus and motion, and against the features averaged
//! from each pixel's own samples.

#[path = "common/synthetic.rs"]
mod synthetic;

use synthetic::{mixed_scene, unit};
use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::Image;
use tlfr_core::metrics::{mse, psnr};
use tlfr_core::recon::features::{reconstruct_features, FeatureReconstructor};
use tlfr_core::recon::reconstruct;
use tlfr_core::recon::ReconstructOptions;
use tlfr_core::sampling::{bits_to_unit, hash_words};
use tlfr_core::SampleBuffer;

fn silent(_: u64, _: u64) {}

/// Each pixel's mean of the 3-component channel `name`: what a denoiser gets from the
/// samples without reconstruction.
fn box_channel(buffer: &SampleBuffer, name: &str) -> Image {
    let values = &buffer.channel(name).unwrap().data;
    let mut as_radiance = buffer.clone();
    for (s, v) in as_radiance.samples.iter_mut().zip(values.chunks_exact(3)) {
        s.radiance = [v[0], v[1], v[2]];
    }
    box_integrate(&as_radiance)
}

#[test]
fn reconstructed_features_beat_the_features_of_box_filtering() {
    let scene = mixed_scene(96, 64);
    let [albedo_ref, normal_ref, depth_ref] = scene.render_features(1024, 1);
    let options = ReconstructOptions {
        rps: 64,
        ..Default::default()
    };
    for spp in [1u32, 4] {
        let buffer = scene.buffer_with_features(spp, 7);
        let features = reconstruct_features(&buffer, &options, &silent).unwrap();
        let albedo = features.albedo.unwrap();
        let normal = features.normal.unwrap();
        let box_albedo = box_channel(&buffer, "albedo");
        let mut box_normal = box_channel(&buffer, "normal");
        for n in &mut box_normal.pixels {
            *n = unit(*n);
        }
        let box_depth = box_integrate(&{
            let mut b = buffer.clone();
            for s in &mut b.samples {
                s.radiance = [s.w; 3];
            }
            b
        });
        let pairs = [
            ("albedo", &albedo, &box_albedo, &albedo_ref),
            ("normal", &normal, &box_normal, &normal_ref),
            ("depth", &features.depth, &box_depth, &depth_ref),
        ];
        for (name, tlfr, boxed, reference) in pairs {
            let (r, b) = (
                mse(tlfr, reference).unwrap(),
                mse(boxed, reference).unwrap(),
            );
            eprintln!("{spp} spp {name}: tlfr {r:.3e}, box {b:.3e}");
            // Measured 4 to 150 times lower (4 for the albedo at 4 spp, whose sharp checker
            // edges the samples' stratification resolves and the sharp filter blurs a little).
            assert!(3.0 * r < b, "{spp} spp {name}: tlfr {r:.3e}, box {b:.3e}");
        }
        // Measured 27.9 dB at 1 spp and 34.4 dB at 4 spp.
        let db = psnr(&albedo, &albedo_ref).unwrap();
        let floor = if spp == 1 { 27.0 } else { 33.5 };
        assert!(db > floor, "{spp} spp albedo {db:.2} dB");
    }
}

/// `buffer` with each sample's radiance scaled by `1 + SIGMA z`, `z` of unit variance drawn
/// from `seed`: shading noise of known size on the same geometry.
fn with_noisy_shading(buffer: &SampleBuffer, seed: u32) -> SampleBuffer {
    const SIGMA: f32 = 0.5;
    let mut noisy = buffer.clone();
    for (i, s) in noisy.samples.iter_mut().enumerate() {
        let uniform = bits_to_unit(hash_words(&[i as u32, seed]));
        let k = 1.0 + SIGMA * 3f32.sqrt() * (2.0 * uniform - 1.0);
        s.radiance = s.radiance.map(|c| c * k);
    }
    noisy
}

/// The mean over pixels and channels of an image of variances.
fn mean_variance(image: &Image) -> f64 {
    let sum: f64 = image.pixels.iter().flatten().map(|&v| f64::from(v)).sum();
    sum / (3 * image.pixels.len()) as f64
}

#[test]
fn the_measured_shading_noise_is_the_noise_the_colour_keeps() {
    let scene = mixed_scene(64, 48);
    let clean = scene.buffer_with_features(4, 7);
    let options = ReconstructOptions {
        rps: 32,
        ..Default::default()
    };
    let measured = |buffer: &SampleBuffer| {
        let features = FeatureReconstructor::with_shading_noise(buffer).unwrap();
        let noise = features
            .reconstruct(&options, &silent)
            .unwrap()
            .shading_noise;
        mean_variance(&noise.unwrap().colour)
    };
    // The colour's variance over draws of the shading noise, the geometry held fixed.
    let draws: Vec<Image> = (0..12)
        .map(|seed| reconstruct(&with_noisy_shading(&clean, seed), &options, &silent))
        .map(|result| result.unwrap().0)
        .collect();
    let mut variance = Image::new(clean.width, clean.height);
    for (i, pixel) in variance.pixels.iter_mut().enumerate() {
        for (c, value) in pixel.iter_mut().enumerate() {
            let values: Vec<f64> = draws.iter().map(|d| f64::from(d.pixels[i][c])).collect();
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let spread: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
            *value = (spread / (values.len() - 1) as f64) as f32;
        }
    }
    let (actual, predicted) = (
        mean_variance(&variance),
        measured(&with_noisy_shading(&clean, 0)),
    );
    let noise_free = measured(&clean);
    eprintln!("variance {actual:.3e}, measured {predicted:.3e}, noise-free {noise_free:.3e}");
    // Measured 1.03 times the variance; noise-free, 0.08 times (the texture's wave pattern
    // stands for shading, and varies over a filter's samples).
    assert!(
        (0.7..1.4).contains(&(predicted / actual)),
        "measured {predicted:.3e} for a variance of {actual:.3e}"
    );
    assert!(
        noise_free < 0.15 * predicted,
        "noise-free shading measured {noise_free:.3e}"
    );
}
