//! Soft shadows (7D) and refocusing after the fact, end to end at small resolutions: the
//! quality claims of docs/QUALITY.md ("Soft shadows and refocusing") in miniature, and the
//! `.tlfr` shadow section.

use tlfr_core::box_filter::box_integrate;
use tlfr_core::camera::focus_pull;
use tlfr_core::format::native;
use tlfr_core::image::Image;
use tlfr_core::metrics::{mse, psnr};
use tlfr_core::recon::dispersion::dispersion;
use tlfr_core::recon::light_footprint::{queried_rate, query_counts};
use tlfr_core::recon::shadow::{lit_fraction, reconstruct_shadowed, ShadowReconstructor};
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_core::refocus::focus_buffer_at;
use tlfr_core::shadow::{ShadowedBuffer, SHADOW_SECTION};
use tlfr_core::SampleBuffer;
use tlfr_render::shadow_field::{render_shadowed, visibility_agreement, RayCount, ShadowOptions};
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions, Scene};

fn options(width: u32, height: u32, spp: u32, seed: u32) -> RenderOptions {
    RenderOptions {
        width,
        height,
        spp,
        seed,
        ..RenderOptions::default()
    }
}

fn recon(buffer: &SampleBuffer, rps: u32) -> Image {
    let options = ReconstructOptions {
        rps,
        at: None,
        seed: 0,
        ..Default::default()
    };
    reconstruct(buffer, &options, &|_, _| ()).unwrap().0
}

fn focused(name: &str, focus: f32) -> Scene {
    let mut scene = load_scene(name).unwrap();
    scene.camera.focus_distance = focus;
    scene
}

#[test]
fn refocused_reconstruction_matches_one_rendered_at_that_focus() {
    let (w, h) = (64, 36);
    // With the guard band a nearer focus needs (what it supplies: the next test).
    let guarded = RenderOptions {
        overscan: 6,
        ..options(w, h, 8, 1)
    };
    let original = render_samples(&focused("foliage", 7.8), &guarded, &|_| ()).unwrap();
    for focus in [2.5f32, 4.5] {
        let scene = focused("foliage", focus);
        let reference = render_image(&scene, &options(w, h, 256, 9), &|_| ()).unwrap();
        let direct = render_samples(&scene, &options(w, h, 8, 1), &|_| ()).unwrap();
        let refocused = focus_buffer_at(&original, focus as f64, None).unwrap();
        let coc = refocused.camera.coc;
        assert!(coc.coc(focus).abs() < 1e-4, "not in focus at {focus}");
        let psnr_refocused = psnr(&recon(&refocused, 16), &reference).unwrap();
        let psnr_direct = psnr(&recon(&direct, 16), &reference).unwrap();
        assert!(
            psnr_refocused > psnr_direct - 1.0,
            "focus {focus}: refocused {psnr_refocused:.2} dB, rendered there {psnr_direct:.2} dB"
        );
        // Replacing the camera without moving the samples is measurably wrong.
        let mut wrong = original.clone();
        wrong.camera = refocused.camera.clone();
        let psnr_wrong = psnr(&recon(&wrong, 16), &reference).unwrap();
        assert!(psnr_wrong < psnr_refocused - 1.0, "{psnr_wrong:.2} dB");
    }
}

#[test]
fn overscan_supplies_the_rays_a_nearer_focus_brings_into_the_image() {
    let (w, h) = (64, 36);
    let render = |overscan| {
        let o = RenderOptions {
            overscan,
            ..options(w, h, 8, 1)
        };
        render_samples(&focused("foliage", 7.8), &o, &|_| ()).unwrap()
    };
    let (plain, wide) = (render(0), render(6));
    assert_eq!((wide.width, wide.height), (w + 12, h + 12));
    let scene = focused("foliage", 2.5);
    let reference = render_image(&scene, &options(w, h, 256, 9), &|_| ()).unwrap();
    // 64 locations: at 16 the border band's error moves by 20% with the locations' seed.
    let refocus = |buffer: &SampleBuffer| {
        let image = recon(&focus_buffer_at(buffer, 2.5, None).unwrap(), 64);
        assert_eq!((image.width, image.height), (w, h));
        image
    };
    // Only the border band differs: compare it alone.
    let border = |img: &Image| -> f64 {
        let inner = 4;
        let (sum, n) = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| x < inner || y < inner || x >= w - inner || y >= h - inner)
            .fold((0.0, 0), |(sum, n), (x, y)| {
                let (a, b) = (img.get(x, y), reference.get(x, y));
                let e: f64 = (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum();
                (sum + e / 3.0, n + 1)
            });
        sum / n as f64
    };
    let (without, with) = (border(&refocus(&plain)), border(&refocus(&wide)));
    let direct = render_samples(&scene, &options(w, h, 8, 1), &|_| ()).unwrap();
    let rendered = border(&recon(&direct, 64));
    eprintln!(
        "border MSE: without overscan {without:.3e}, with {with:.3e}, rendered there \
         {rendered:.3e}"
    );
    // Without the band the edges lack rays; with it they are as good as a render there.
    assert!(without > 1.3 * rendered, "without {without:.3e}");
    assert!(with < 1.1 * rendered, "with {with:.3e}");
}

/// Per-frame mean absolute change between consecutive frames.
fn frame_changes(frames: &[Image]) -> Vec<f64> {
    frames
        .windows(2)
        .map(|pair| {
            let (a, b) = (&pair[0], &pair[1]);
            let sum: f64 = a
                .pixels
                .iter()
                .zip(&b.pixels)
                .map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).abs() as f64).sum::<f64>())
                .sum();
            sum / (3 * a.pixels.len()) as f64
        })
        .collect()
}

#[test]
fn focus_pull_changes_smoothly_from_frame_to_frame() {
    let buffer = render_samples(&focused("foliage", 7.8), &options(48, 27, 8, 3), &|_| ()).unwrap();
    let frames: Vec<Image> = focus_pull(2.5, 8.0, 8)
        .unwrap()
        .into_iter()
        .map(|d| recon(&focus_buffer_at(&buffer, d, None).unwrap(), 8))
        .collect();
    let changes = frame_changes(&frames);
    let mean = changes.iter().sum::<f64>() / changes.len() as f64;
    assert!(mean > 0.0, "the focus pull changes nothing");
    // Second difference of the per-frame change, relative to the mean change.
    let worst = changes
        .windows(2)
        .map(|p| (p[1] - p[0]).abs() / mean)
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "changes {changes:?}");
}

fn shadowed(name: &str, w: u32, h: u32, spp: u32) -> (ShadowedBuffer, RayCount) {
    let scene = load_scene(name).unwrap();
    let shadow = ShadowOptions {
        width: w,
        height: h,
        spp,
    };
    render_shadowed(&scene, &options(w, h, spp, 1), &shadow, &|_| ()).unwrap()
}

#[test]
fn light_space_rays_follow_the_camera_queries() {
    let (w, h, spp) = (64, 36, 4);
    let (buffer, rays) = shadowed("shadows", w, h, spp);
    assert_eq!(rays.light, (w * h * spp) as u64);
    let projection = &buffer.shadow.projection;
    let queries = query_counts(projection, &buffer.camera, w, h);
    let rays_per_cell = buffer.shadow.samples.samples_per_pixel();
    // Rays per cell as the queries meet them, and in the cells no query lands in.
    let pairs = queries.iter().zip(&rays_per_cell);
    let met = pairs
        .clone()
        .map(|(&q, &r)| q as f64 * r as f64)
        .sum::<f64>();
    let met = met / queries.iter().sum::<u32>() as f64;
    let unqueried: Vec<u32> = pairs.filter(|(&q, _)| q == 0).map(|(_, &r)| r).collect();
    let unqueried = unqueried.iter().sum::<u32>() as f64 / unqueried.len() as f64;
    assert!(
        met > 2.0 * spp as f64 && unqueried < spp as f64,
        "queries meet {met} rays per cell, the other cells hold {unqueried}"
    );
    // The light side gathers with the radius of the rate its queries meet.
    let rate = queried_rate(projection, &buffer.camera, &buffer.shadow.samples).unwrap();
    assert!(rate > spp);
    let reconstructor = ShadowReconstructor::new(&buffer).unwrap();
    assert_eq!(reconstructor.light().radius(), dispersion(rate));
}

#[test]
fn shadow_section_round_trips_and_old_readers_skip_it() {
    let (buffer, rays) = shadowed("shadows", 24, 16, 2);
    assert_eq!(rays.camera, 24 * 16 * 2);
    assert_eq!(rays.light, 24 * 16 * 2);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.tlfr");
    native::write_with_shadow(&buffer.camera, Some(&buffer.shadow), &path).unwrap();
    let (camera, shadow) = native::read_with_shadow(&path).unwrap();
    assert_eq!(camera, buffer.camera);
    assert_eq!(shadow.as_ref(), Some(&buffer.shadow));
    assert_eq!(native::read(&path).unwrap(), buffer.camera);
    assert_eq!(
        native::section_names(&path).unwrap(),
        vec!["camera".to_string(), SHADOW_SECTION.to_string()]
    );
    // A file without the section has no shadow light field.
    let plain = dir.path().join("p.tlfr");
    native::write(&buffer.camera, &plain).unwrap();
    assert!(native::read_with_shadow(&plain).unwrap().1.is_none());
    // Corrupting the shadow data is caught by its checksum.
    let mut bytes = std::fs::read(&path).unwrap();
    let last = bytes.len() - 3;
    bytes[last] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();
    let error = native::read_with_shadow(&path).unwrap_err().to_string();
    assert!(error.contains("checksum"), "{error}");
}

#[test]
fn lit_fraction_splits_mixtures_of_receiver_and_occluder() {
    assert_eq!(lit_fraction(4.0, [4.0, 16.0]), 1.0);
    assert_eq!(lit_fraction(4.0, [2.0, 4.0]), 0.0);
    // A quarter of the samples at depth 2, the rest on the receiver at depth 4.
    let (mean, square) = (0.25 * 2.0 + 0.75 * 4.0, 0.25 * 4.0 + 0.75 * 16.0);
    assert!((lit_fraction(4.0, [mean, square]) - 0.75).abs() < 1e-5);
}

#[test]
fn reconstructed_visibility_finds_the_shadows_traced_rays_find() {
    let scene = load_scene("shadows").unwrap();
    let (buffer, _) = shadowed("shadows", 96, 54, 4);
    let v = visibility_agreement(&scene, &buffer, 7).unwrap();
    assert!(v.shadowed > 100, "{v:?}");
    // Most misses lie where an occluder meets its receiver.
    assert!(3 * v.wrongly_lit < v.shadowed, "{v:?}");
    assert!(100 * v.wrongly_shadowed < v.tests - v.shadowed, "{v:?}");
}

/// MSE of the 7D reconstruction and of box integration of brute-force samples (one shadow
/// ray per camera sample) at the same number of traced rays.
fn equal_budget_errors(name: &str, w: u32, h: u32, spp: u32) -> (f64, f64) {
    let scene = load_scene(name).unwrap();
    let reference = render_image(&scene, &options(w, h, 256, 9), &|_| ()).unwrap();
    let (buffer, rays) = shadowed(name, w, h, spp);
    let options_7d = ReconstructOptions {
        rps: 16,
        at: None,
        seed: 0,
        ..Default::default()
    };
    let (tlfr, _) = reconstruct_shadowed(&buffer, &options_7d, &|_, _| ()).unwrap();
    let box_samples = render_samples(&scene, &options(w, h, spp, 2), &|_| ()).unwrap();
    // Brute force traces a camera ray and a shadow ray per sample.
    assert_eq!(2 * box_samples.len() as u64, rays.camera + rays.light);
    let boxed = box_integrate(&box_samples);
    (
        mse(&tlfr, &reference).unwrap(),
        mse(&boxed, &reference).unwrap(),
    )
}

#[test]
fn soft_shadows_beat_brute_force_at_equal_rays() {
    let (tlfr, boxed) = equal_budget_errors("shadows", 96, 54, 4);
    assert!(tlfr < boxed, "7D MSE {tlfr:.3e}, box {boxed:.3e}");
}

#[test]
fn soft_shadows_with_motion_and_defocus_beat_brute_force_at_equal_rays() {
    let (tlfr, boxed) = equal_budget_errors("excavator", 96, 54, 4);
    assert!(tlfr < boxed, "7D MSE {tlfr:.3e}, box {boxed:.3e}");
}

#[test]
fn soft_shadows_are_independent_of_the_thread_count_and_need_their_channels() {
    let (buffer, _) = shadowed("excavator", 24, 16, 2);
    let options_7d = ReconstructOptions {
        rps: 4,
        at: None,
        seed: 3,
        ..Default::default()
    };
    let on = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            reconstruct_shadowed(&buffer, &options_7d, &|_, _| ())
                .unwrap()
                .0
        })
    };
    assert_eq!(on(1), on(2));
    let mut missing = buffer.clone();
    missing.camera.channels.retain(|c| c.name != "position");
    let error = reconstruct_shadowed(&missing, &options_7d, &|_, _| ()).unwrap_err();
    assert!(error.to_string().contains("position"), "{error}");
}
