//! The GPU back end against the CPU one on small renders of every preset: the same images
//! (PSNR of one against the other at least 60 dB) in 5D, 7D and refocused, the same image
//! twice, and the same image in tiles as whole. Runs on any adapter, the CPU software
//! rasteriser (lavapipe) included.

use tlfr_core::image::Image;
use tlfr_core::metrics::psnr;
use tlfr_core::recon::shadow::ShadowReconstructor;
use tlfr_core::recon::{ReconstructOptions, Reconstructor};
use tlfr_core::refocus::refocus_buffer;
use tlfr_core::{Refocus, SampleBuffer};
use tlfr_gpu::{DeviceChoice, Gpu, GpuSettings};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::{load_scene, render_samples, RenderOptions};

/// Image size of the renders: small, since a software rasteriser runs the shaders on the CPU.
const WIDTH: u32 = 64;
const HEIGHT: u32 = 36;

/// Agreement asked of the two back ends, in dB.
const AGREEMENT: f64 = 60.0;

fn gpu() -> Gpu {
    match Gpu::open(DeviceChoice::Gpu) {
        Ok(Some(gpu)) => gpu,
        Ok(None) => unreachable!("`gpu` never answers with the CPU"),
        Err(e) => panic!("the GPU tests need an adapter (lavapipe serves): {e}"),
    }
}

fn render(scene: &str, spp: u32, overscan: u32) -> SampleBuffer {
    let scene = load_scene(scene).unwrap();
    let options = RenderOptions {
        width: WIDTH,
        height: HEIGHT,
        spp,
        seed: 1,
        overscan,
        ..RenderOptions::default()
    };
    render_samples(&scene, &options, &|_| {}).unwrap()
}

fn options(rps: u32) -> ReconstructOptions {
    ReconstructOptions {
        rps,
        ..Default::default()
    }
}

fn cpu_image(buffer: &SampleBuffer, options: &ReconstructOptions) -> Image {
    Reconstructor::new(buffer)
        .unwrap()
        .reconstruct(options, &|_, _| {})
        .unwrap()
        .0
}

fn gpu_image(
    gpu: &Gpu,
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
    settings: &GpuSettings,
) -> Image {
    let reconstructor = Reconstructor::new(buffer).unwrap();
    gpu.reconstruct(&reconstructor, options, settings)
        .unwrap()
        .0
}

fn assert_agrees(gpu: &Image, cpu: &Image, what: &str) {
    let db = psnr(gpu, cpu).unwrap();
    eprintln!("{what}: GPU against CPU {db:.1} dB");
    assert!(db >= AGREEMENT, "{what}: {db:.1} dB");
    assert!(gpu.pixels.iter().flatten().all(|v| v.is_finite()), "{what}");
}

#[test]
fn every_preset_agrees_with_the_cpu_at_several_sample_rates() {
    let gpu = gpu();
    for scene in tlfr_render::preset_names() {
        for spp in [1, 4, 16] {
            let buffer = render(scene, spp, 0);
            let opts = options(16);
            let cpu = cpu_image(&buffer, &opts);
            let image = gpu_image(&gpu, &buffer, &opts, &GpuSettings::default());
            assert_agrees(&image, &cpu, &format!("{scene} {spp} spp"));
        }
    }
}

#[test]
fn pinhole_images_and_unblended_means_agree_with_the_cpu() {
    let gpu = gpu();
    let buffer = render("chairs", 4, 0);
    for opts in [
        ReconstructOptions {
            at: Some([0.3, -0.4, 0.7]),
            ..options(8)
        },
        ReconstructOptions {
            blend_with_box: false,
            seed: 5,
            ..options(8)
        },
    ] {
        let cpu = cpu_image(&buffer, &opts);
        let image = gpu_image(&gpu, &buffer, &opts, &GpuSettings::default());
        assert_agrees(&image, &cpu, &format!("{opts:?}"));
    }
}

#[test]
fn refocused_buffers_agree_with_the_cpu() {
    let gpu = gpu();
    let buffer = render("chairs", 4, 4);
    for focus in [
        Refocus::Scale {
            focus_scale: 1.4,
            aperture_scale: 1.0,
        },
        Refocus::Scale {
            focus_scale: 1.0,
            aperture_scale: 0.5,
        },
    ] {
        let refocused = refocus_buffer(&buffer, focus).unwrap();
        let opts = options(8);
        let cpu = cpu_image(&refocused, &opts);
        let image = gpu_image(&gpu, &refocused, &opts, &GpuSettings::default());
        assert_agrees(&image, &cpu, &format!("{focus:?}"));
    }
}

#[test]
fn soft_shadows_agree_with_the_cpu() {
    let gpu = gpu();
    let scene = load_scene("shadows").unwrap();
    let render = RenderOptions {
        width: 48,
        height: 32,
        spp: 4,
        seed: 1,
        ..RenderOptions::default()
    };
    let shadow = ShadowOptions {
        width: 48,
        height: 32,
        spp: 4,
    };
    let (shadowed, _) = render_shadowed(&scene, &render, &shadow, &|_| ()).unwrap();
    let reconstructor = ShadowReconstructor::new(&shadowed).unwrap();
    let opts = options(8);
    let (cpu, _) = reconstructor.reconstruct(&opts, &|_, _| {}).unwrap();
    let (image, stats) = gpu
        .reconstruct_shadowed(&reconstructor, &opts, &GpuSettings::default())
        .unwrap();
    assert_eq!(stats.queries, 48 * 32 * 8);
    assert_agrees(&image, &cpu, "soft shadows");
}

#[test]
fn the_same_seed_gives_the_same_image_twice_and_tiles_give_the_whole() {
    let gpu = gpu();
    let buffer = render("butterflies", 4, 0);
    let opts = options(8);
    let whole = gpu_image(&gpu, &buffer, &opts, &GpuSettings::default());
    let again = gpu_image(&gpu, &buffer, &opts, &GpuSettings::default());
    assert_eq!(whole.pixels, again.pixels);
    let reconstructor = Reconstructor::new(&buffer).unwrap();
    for max_tile_pixels in [100, 333] {
        let settings = GpuSettings {
            max_tile_pixels: Some(max_tile_pixels),
        };
        let (tiled, _, stats) = gpu.reconstruct(&reconstructor, &opts, &settings).unwrap();
        assert!(stats.tiles as u64 >= (WIDTH * HEIGHT) as u64 / max_tile_pixels as u64);
        assert_eq!(
            tiled.pixels, whole.pixels,
            "{max_tile_pixels} pixels per tile"
        );
    }
    let other = gpu_image(
        &gpu,
        &buffer,
        &ReconstructOptions { seed: 9, ..opts },
        &GpuSettings::default(),
    );
    assert_ne!(other.pixels, whole.pixels);
}

#[test]
fn invalid_options_are_refused_before_any_work() {
    let gpu = gpu();
    let buffer = render("chairs", 1, 0);
    let reconstructor = Reconstructor::new(&buffer).unwrap();
    let error = gpu
        .reconstruct(&reconstructor, &options(0), &GpuSettings::default())
        .unwrap_err();
    assert!(error.to_string().contains("locations per pixel"), "{error}");
}

#[test]
fn the_shader_gathers_exactly_the_samples_the_cpu_gathers() {
    use tlfr_core::recon::gather::{gather_point, Location};
    use tlfr_core::sampling::{hash_words, sample};
    let gpu = gpu();
    let mut compared = 0;
    for scene in ["chairs", "butterflies", "excavator"] {
        let buffer = render(scene, 8, 0);
        let reconstructor = Reconstructor::new(&buffer).unwrap();
        let constants = reconstructor.constants();
        let rect = tlfr_core::PixelWindow {
            x: 8,
            y: 4,
            width: 48,
            height: 28,
        };
        let queries: Vec<(Location, f32)> = (0..3000u32)
            .map(|i| {
                let r = |d: usize| sample(i, d, hash_words(&[i, 7]));
                let (u, v) = tlfr_core::sampling::square_to_disk(r(2), r(3));
                let q = Location {
                    x: rect.x as f32 + rect.width as f32 * r(0),
                    y: rect.y as f32 + rect.height as f32 * r(1),
                    u,
                    v,
                    t: r(4),
                };
                (q, constants.radius * (1 << (i % 4)) as f32)
            })
            .collect();
        let found = gpu.gather_slots(&reconstructor, rect, &queries).unwrap();
        let mut hits = Vec::new();
        let (mut missed, mut extra) = (0, 0);
        for ((q, radius), gpu_hits) in queries.iter().zip(found) {
            let Some(mut gpu_hits) = gpu_hits else {
                continue;
            };
            gather_point(
                reconstructor.hierarchy(),
                constants.coc,
                q,
                *radius,
                &mut hits,
            );
            let mut cpu: Vec<u32> = hits.iter().map(|h| h.index).collect();
            cpu.sort_unstable();
            gpu_hits.sort_unstable();
            missed += cpu
                .iter()
                .filter(|i| gpu_hits.binary_search(i).is_err())
                .count();
            extra += gpu_hits
                .iter()
                .filter(|i| cpu.binary_search(i).is_err())
                .count();
            compared += cpu.len();
        }
        eprintln!("{scene}: {missed} missed, {extra} extra of {compared}");
        assert!(
            missed + extra <= compared / 10_000,
            "{scene}: {missed} missed, {extra} extra"
        );
    }
    assert!(compared > 10_000, "{compared} hits compared");
}
