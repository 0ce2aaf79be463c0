//! Reconstructed features (albedo, normal, depth) against high-rate references of the
//! features, on an analytic scene with defocus and motion, and against the features averaged
//! from each pixel's own samples.

#[path = "common/synthetic.rs"]
mod synthetic;

use synthetic::{mixed_scene, unit};
use tlfr_core::box_filter::box_integrate;
use tlfr_core::image::Image;
use tlfr_core::metrics::{mse, psnr};
use tlfr_core::recon::features::reconstruct_features;
use tlfr_core::recon::ReconstructOptions;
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
