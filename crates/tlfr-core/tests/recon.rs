//! End-to-end reconstruction on analytic scenes: quality against references, determinism
//! across thread counts, agreement of the gather paths, option checks.

#[path = "common/synthetic.rs"]
mod synthetic;

use synthetic::{mixed_scene, Layer, Scene};
use tlfr_core::box_filter::box_integrate;
use tlfr_core::camera::CocCoefficients;
use tlfr_core::image::Image;
use tlfr_core::metrics::{mse, psnr};
use tlfr_core::recon::blend::{BIAS_RADIUS, SHRINK_RADIUS, WINDOW_RADIUS};
use tlfr_core::recon::gather::{gather_point, Candidates, Hit, Location, ModelList};
use tlfr_core::recon::hierarchy::QueryBox;
use tlfr_core::recon::location::Scratch;
use tlfr_core::recon::pattern::Pattern;
use tlfr_core::recon::{reconstruct, ReconstructOptions, Reconstructor};
use tlfr_core::sampling::{hash_words, sample};
use tlfr_core::{PixelWindow, SampleBuffer};

fn silent(_: u64, _: u64) {}

fn options(rps: u32) -> ReconstructOptions {
    ReconstructOptions {
        rps,
        ..Default::default()
    }
}

fn reconstruct_on(buffer: &SampleBuffer, options: &ReconstructOptions, threads: usize) -> Image {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| reconstruct(buffer, options, &silent))
        .unwrap()
        .0
}

#[test]
fn beats_box_filtering_of_the_same_samples() {
    let scene = mixed_scene(96, 64);
    let reference = scene.render(1024, 1);
    for spp in [1u32, 4, 16] {
        let buffer = scene.buffer(spp, 7);
        let (image, stats) = reconstruct(&buffer, &options(64), &silent).unwrap();
        let box_same = box_integrate(&buffer);
        let r = mse(&image, &reference).unwrap();
        let b = mse(&box_same, &reference).unwrap();
        let db = psnr(&image, &reference).unwrap();
        eprintln!("spp {spp}: tlfr {r:.2e} ({db:.2} dB) box {b:.2e} stats {stats:?}");
        assert!(3.0 * r < b, "{spp} spp: tlfr {r:.2e}, box {b:.2e}");
        if spp == 16 {
            assert!(db > 42.0, "{db:.2} dB");
        }
    }
}

#[test]
fn blending_with_box_lowers_the_error_where_the_locations_are_few() {
    let scene = mixed_scene(96, 64);
    let reference = scene.render(1024, 1);
    for (spp, rps, gain) in [(4u32, 64u32, 1.02f64), (64, 32, 0.5)] {
        let buffer = scene.buffer(spp, 7);
        let error = |blend_with_box| {
            let options = ReconstructOptions {
                blend_with_box,
                ..options(rps)
            };
            let image = reconstruct(&buffer, &options, &silent).unwrap().0;
            mse(&image, &reference).unwrap()
        };
        let (blended, alone) = (error(true), error(false));
        eprintln!("{spp} spp, {rps} locations: blended {blended:.3e}, alone {alone:.3e}");
        assert!(
            blended < gain * alone,
            "{spp} spp: {blended:.3e} vs {alone:.3e}"
        );
    }
}

#[test]
fn image_is_identical_for_any_thread_count() {
    let scene = mixed_scene(40, 28);
    let buffer = scene.buffer(4, 3);
    let one = reconstruct_on(&buffer, &options(16), 1);
    for threads in [2, 4] {
        assert_eq!(
            one.pixels,
            reconstruct_on(&buffer, &options(16), threads).pixels
        );
    }
}

#[test]
fn display_window_reconstructs_only_its_pixels_and_the_same_values() {
    let scene = mixed_scene(64, 48);
    let mut buffer = scene.buffer(4, 5);
    let unblended = ReconstructOptions {
        blend_with_box: false,
        ..options(8)
    };
    let full = reconstruct(&buffer, &unblended, &silent).unwrap().0;
    let full_blended = reconstruct(&buffer, &options(8), &silent).unwrap().0;
    let full_box = box_integrate(&buffer);
    let window = PixelWindow {
        x: 5,
        y: 3,
        width: 45,
        height: 33,
    };
    buffer.camera.display_window = Some(window);
    let (image, stats) = reconstruct(&buffer, &unblended, &silent).unwrap();
    assert_eq!((image.width, image.height), (45, 33));
    assert_eq!(stats.queries, 45 * 33 * 8);
    let crop = |img: &Image| img.crop(window.x, window.y, window.width, window.height);
    assert_eq!(image.pixels, crop(&full).pixels);
    assert_eq!(box_integrate(&buffer).pixels, crop(&full_box).pixels);
    // The blend's weights and the bias correction come from the pixels around each one; away
    // from the window's edges they are those of the full image.
    let blended = reconstruct(&buffer, &options(8), &silent).unwrap().0;
    let cropped = crop(&full_blended);
    let margin = (WINDOW_RADIUS + BIAS_RADIUS + SHRINK_RADIUS) as u32;
    for y in margin..window.height - margin {
        for x in margin..window.width - margin {
            let (a, b) = (blended.get(x, y), cropped.get(x, y));
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-6 * b[c].abs().max(1.0),
                    "({x}, {y})"
                );
            }
        }
    }
    buffer.camera.display_window = Some(PixelWindow { x: 20, ..window });
    let error = reconstruct(&buffer, &options(8), &silent).unwrap_err();
    assert!(error.to_string().contains("does not fit"), "{error}");
}

#[test]
fn split_candidate_lists_gather_exactly_what_the_hierarchy_gathers() {
    let scene = mixed_scene(48, 32);
    let buffer = scene.buffer(8, 5);
    let rec = Reconstructor::new(&buffer).unwrap();
    let coc = (buffer.camera.coc.c0 as f32, buffer.camera.coc.c1 as f32);
    let radius = rec.radius();
    let (mut models, mut candidates) = (ModelList::default(), Candidates::default());
    let (mut direct, mut listed) = (Vec::<Hit>::new(), Vec::<Hit>::new());
    let mut total = 0;
    for box_index in 0..50u32 {
        let r = |d: usize| sample(box_index, d, hash_words(&[d as u32, 11]));
        let (x0, y0) = (44.0 * r(0), 28.0 * r(1));
        let (u0, v0, t0) = (1.5 * r(2) - 1.0, 1.5 * r(3) - 1.0, 0.5 * r(4));
        let query = QueryBox {
            u: [u0, u0 + 0.5],
            v: [v0, v0 + 0.5],
            s: [t0 - 0.5, t0],
            x: [x0 - radius - 2e-3, x0 + 2.0 + radius + 2e-3],
            y: [y0 - radius - 2e-3, y0 + 2.0 + radius + 2e-3],
        };
        // The list is split from the walk of a larger box, as dense reconstruction does.
        let larger = QueryBox {
            u: [query.u[0] - 0.25, query.u[1]],
            s: [query.s[0], query.s[1] + 0.25],
            x: [query.x[0] - 3.0, query.x[1]],
            ..query
        };
        models.fill(rec.hierarchy(), &larger);
        candidates.fill(&models, rec.hierarchy(), coc, &query);
        for j in 0..40u32 {
            let r = |d: usize| sample(j, d, hash_words(&[box_index, 12]));
            let q = Location {
                x: x0 + 2.0 * r(0),
                y: y0 + 2.0 * r(1),
                u: u0 + 0.5 * r(2),
                v: v0 + 0.5 * r(3),
                t: t0 + 0.5 * r(4),
            };
            gather_point(rec.hierarchy(), coc, &q, radius, &mut direct);
            candidates.gather(rec.hierarchy(), coc, &q, radius, &mut listed);
            direct.sort_by_key(|h| h.index);
            listed.sort_by_key(|h| h.index);
            assert_eq!(direct, listed);
            total += direct.len();
        }
    }
    assert!(total > 1000, "{total}");
}

#[test]
fn pinhole_image_at_one_lens_point_and_time_is_sharp() {
    let scene = mixed_scene(64, 40);
    let buffer = scene.buffer(16, 2);
    let at = [0.4f32, -0.3, 0.8];
    let (image, _) = reconstruct(
        &buffer,
        &ReconstructOptions {
            rps: 64,
            at: Some(at),
            seed: 1,
            ..Default::default()
        },
        &silent,
    )
    .unwrap();
    let reference = Image::from_fn(scene.width, scene.height, |px, py| {
        let seed = hash_words(&[px, py, 99]);
        let mut sum = [0.0f32; 3];
        for i in 0..256 {
            let (x, y) = (
                px as f32 + sample(i, 0, seed),
                py as f32 + sample(i, 1, seed),
            );
            let value = scene
                .trace(x, y, at[0], at[1], at[2])
                .map_or([0.0; 3], |s| s.0);
            for c in 0..3 {
                sum[c] += value[c] / 256.0;
            }
        }
        sum
    });
    let db = psnr(&image, &reference).unwrap();
    assert!(db > 33.0, "pinhole image: {db:.2} dB");
}

#[test]
fn single_locations_match_the_scene() {
    let scene = mixed_scene(64, 40);
    let buffer = scene.buffer(16, 4);
    let rec = Reconstructor::new(&buffer).unwrap();
    let mut scratch = Scratch::default();
    let (mut close, mut total) = (0, 0);
    for i in 0..400u32 {
        let r = |d: usize| sample(i, d, 77);
        let q = Location {
            x: 64.0 * r(0),
            y: 40.0 * r(1),
            u: 2.0 * r(2) - 1.0,
            v: 2.0 * r(3) - 1.0,
            t: r(4),
        };
        if q.u * q.u + q.v * q.v > 1.0 {
            continue;
        }
        total += 1;
        let truth = scene.trace(q.x, q.y, q.u, q.v, q.t).unwrap().0;
        let value = rec.reconstruct_location(&q, &mut scratch);
        if (0..3).all(|c| (value[c] - truth[c]).abs() < 0.1) {
            close += 1;
        }
    }
    // Texture detail and silhouettes finer than the sampling keep some locations off.
    assert!(close * 100 >= 85 * total, "{close} of {total} within 0.1");
}

#[test]
fn rejects_unusable_options() {
    let buffer = mixed_scene(8, 8).buffer(1, 1);
    for bad in [
        options(0),
        ReconstructOptions {
            at: Some([0.9, 0.9, 0.5]),
            ..Default::default()
        },
        ReconstructOptions {
            at: Some([0.0, 0.0, 1.5]),
            ..Default::default()
        },
    ] {
        assert!(reconstruct(&buffer, &bad, &silent).is_err(), "{bad:?}");
    }
    let empty = SampleBuffer::new(0, 4, buffer.camera.clone());
    assert!(reconstruct(&empty, &options(4), &silent).is_err());
}

#[test]
fn samples_behind_the_camera_are_dropped_and_counted() {
    let mut buffer = mixed_scene(8, 8).buffer(2, 1);
    let n = buffer.len();
    for s in buffer.samples.iter_mut().take(5) {
        s.w = -1.0;
    }
    let (_, stats) = reconstruct(&buffer, &options(4), &silent).unwrap();
    assert_eq!(stats.dropped_behind_camera, 5);
    assert_eq!(stats.queries, 64 * 4);
    assert!(n > 5);
}

#[test]
fn a_buffer_whose_every_sample_is_left_out_is_refused_with_the_reason() {
    let mut behind = mixed_scene(8, 8).buffer(1, 1);
    let n = behind.len();
    for s in &mut behind.samples {
        s.w = -1.0;
        s.motion = [0.0; 3];
    }
    let err = reconstruct(&behind, &options(4), &silent)
        .unwrap_err()
        .to_string();
    let expected = format!("all {n} samples are left out ({n} behind the camera");
    assert!(err.contains(&expected), "{err}");
    // C0 = -7.5e15: circles of confusion of 1e15 px, which made every location scan every
    // sample (29 s for a 460 KB buffer) for a black image.
    let mut absurd = mixed_scene(8, 8).buffer(1, 1);
    absurd.camera.coc.c0 = -7.5e15;
    let err = reconstruct(&absurd, &options(4), &silent)
        .unwrap_err()
        .to_string();
    let expected = format!("{n} with a circle of confusion over 1024 px");
    assert!(err.contains(&expected), "{err}");
    let mut some = mixed_scene(8, 8).buffer(1, 1);
    some.samples[3].w = 1e-4;
    let (_, stats) = reconstruct(&some, &options(4), &silent).unwrap();
    assert_eq!(stats.dropped_out_of_range, 1);
}

#[test]
fn finite_samples_give_a_finite_image_whatever_their_radiance() {
    let mut buffer = mixed_scene(12, 10).buffer(2, 1);
    for (i, s) in buffer.samples.iter_mut().enumerate() {
        s.radiance = match i % 3 {
            0 => [3.0e38, -3.0e38, f32::MAX],
            1 => [f32::MIN, 1.0, 3.0e38],
            _ => s.radiance,
        };
    }
    for blend in [true, false] {
        let options = ReconstructOptions {
            blend_with_box: blend,
            ..options(16)
        };
        let (image, stats) = reconstruct(&buffer, &options, &silent).unwrap();
        let bad = image
            .pixels
            .iter()
            .flatten()
            .filter(|v| !v.is_finite())
            .count();
        assert_eq!(bad, 0, "blend {blend}: {bad} non-finite values");
        let beyond = buffer
            .samples
            .iter()
            .filter(|s| s.radiance.iter().any(|c| c.abs() > 1e15))
            .count();
        assert!(beyond > buffer.len() / 2);
        assert_eq!(stats.clamped_radiance as usize, beyond);
    }
}

/// A defocused plate (depth 2) in front of a textured wall (depth 5, in focus), behind a
/// nearer, even more defocused bar (depth 1.2) that hides the plate from much of the lens:
/// the plate's samples are sparse where the bar hides it from most lens positions.
fn partly_hidden_plate() -> Scene {
    let flat = |depth: f32, disc: Option<([f32; 2], f32)>, colour: [f32; 3]| Layer {
        depth,
        motion: [0.0; 3],
        disc,
        frequency: 0.0,
        colour,
    };
    Scene {
        width: 48,
        height: 32,
        coc: CocCoefficients { c0: -20.0, c1: 4.0 },
        layers: vec![
            Layer {
                frequency: 0.9,
                ..flat(5.0, None, [0.9, 0.9, 0.9])
            },
            flat(2.0, Some(([24.0, 16.0], 12.0)), [0.1, 0.5, 0.1]),
            flat(1.2, Some(([36.0, 16.0], 9.0)), [0.8, 0.1, 0.1]),
        ],
    }
}

#[test]
fn sparse_front_surfaces_are_not_skipped_for_the_surface_behind() {
    let scene = partly_hidden_plate();
    let buffer = scene.buffer(16, 3);
    let rec = Reconstructor::new(&buffer).unwrap();
    let mut scratch = Scratch::default();
    let (mut plate, mut wrong) = (0, 0);
    for i in 0..4000u32 {
        let r = |d: usize| sample(i, d, 91);
        let (u, v) = tlfr_core::sampling::square_to_disk(r(2), r(3));
        let q = Location {
            x: 14.0 + 22.0 * r(0),
            y: 6.0 + 20.0 * r(1),
            u,
            v,
            t: 0.5,
        };
        let Some((_, _, 1)) = scene.trace(q.x, q.y, q.u, q.v, q.t) else {
            continue;
        };
        plate += 1;
        let value = rec.reconstruct_location(&q, &mut scratch);
        // The wall is bright grey, the bar red, the plate dark green.
        if value[0] > 0.3 {
            wrong += 1;
        }
    }
    assert!(plate > 500, "{plate} locations on the plate");
    // Judging the wall at once at the base radius gives 38 of 2390.
    assert!(
        wrong * 100 <= plate,
        "{wrong} of {plate} plate locations took another surface"
    );
}

#[test]
fn payloads_filter_like_the_radiance_and_refuse_non_finite_values() {
    let scene = mixed_scene(32, 24);
    let buffer = scene.buffer(4, 5);
    let (reconstructor, order) = Reconstructor::new_with_order(&buffer).unwrap();
    let same = reconstructor.payload(&order, &buffer).unwrap();
    let mut scratch = Scratch::default();
    for k in 0..200u32 {
        let d = |dim| sample(k, dim, 41);
        let q = Location {
            x: 32.0 * d(0),
            y: 24.0 * d(1),
            u: 2.0 * d(2) - 1.0,
            v: 2.0 * d(3) - 1.0,
            t: d(4),
        };
        let own = reconstructor.reconstruct_location(&q, &mut scratch);
        let covering = reconstructor.cover_location(&q, &mut scratch).unwrap();
        assert_eq!(reconstructor.filter(&covering, &q, &scratch), own);
        assert_eq!(
            reconstructor.filter_payload(&same, &covering, &q, &scratch),
            own
        );
    }
    let mut bad = buffer.clone();
    bad.samples[7].radiance[1] = f32::NAN;
    let err = reconstructor
        .payload(&order, &bad)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("sample 7: field `g` is not finite"), "{err}");
}

#[test]
fn dense_reconstruction_is_the_mean_of_its_locations_reconstructed_one_by_one() {
    // Sparse samples of moving, defocused layers: many locations regather, and the dense
    // path takes its regathers from the bins and lists of its block instead of the hierarchy.
    let scene = mixed_scene(40, 24);
    let buffer = scene.buffer(2, 9);
    let rec = Reconstructor::new(&buffer).unwrap();
    let opts = ReconstructOptions {
        rps: 16,
        at: None,
        seed: 3,
        blend_with_box: false,
        lens_integral: false,
    };
    let (image, stats) = rec.reconstruct(&opts, &silent).unwrap();
    assert!(stats.regathers * 20 > stats.queries, "{stats:?}");
    let pattern = Pattern {
        rps: opts.rps,
        at: opts.at,
        seed: opts.seed,
    };
    let mut scratch = Scratch::default();
    for py in 0..scene.height {
        for px in 0..scene.width {
            let pixel = pattern.pixel(px, py);
            let mut mean = [0.0f32; 3];
            for i in 0..opts.rps {
                let value = rec.reconstruct_location(&pattern.location(&pixel, i), &mut scratch);
                for c in 0..3 {
                    mean[c] += value[c] / opts.rps as f32;
                }
            }
            let dense = image.get(px, py);
            for c in 0..3 {
                // The sums differ only in their order.
                assert!(
                    (dense[c] - mean[c]).abs() <= 1e-5 * (1.0 + mean[c].abs()),
                    "pixel ({px}, {py}): dense {dense:?}, one by one {mean:?}"
                );
            }
        }
    }
}

#[test]
fn nearly_sharp_static_surfaces_with_shading_noise_filter_below_box() {
    // Static and 0.15 px out of focus, where the pixel's own samples and the tent over its
    // neighbours share the weight; each sample's radiance carries 10% noise, as rendered
    // shading does.
    let scene = Scene {
        width: 48,
        height: 32,
        coc: CocCoefficients { c0: -20.0, c1: 4.0 },
        layers: vec![Layer {
            depth: 5.2,
            motion: [0.0; 3],
            disc: None,
            frequency: 0.5,
            colour: [0.9, 0.8, 0.6],
        }],
    };
    let reference = scene.render(1024, 1);
    for spp in [1u32, 4, 16] {
        let mut buffer = scene.buffer(spp, 5);
        for (i, s) in buffer.samples.iter_mut().enumerate() {
            let uniform = sample(0, 0, hash_words(&[i as u32, 77]));
            let factor = 1.0 + 0.1 * 3f32.sqrt() * (2.0 * uniform - 1.0);
            s.radiance = s.radiance.map(|c| c * factor);
        }
        let (image, _) = reconstruct(&buffer, &options(64), &silent).unwrap();
        let r = mse(&image, &reference).unwrap();
        let b = mse(&box_integrate(&buffer), &reference).unwrap();
        // A switch to the pixel's own samples alone gives exactly box's error.
        assert!(r < 0.9 * b, "{spp} spp: tlfr {r:.3e}, box {b:.3e}");
    }
}

#[test]
fn a_tile_with_its_guard_band_holds_every_sample_its_locations_gather() {
    let scene = mixed_scene(48, 32);
    let buffer = scene.buffer(4, 7);
    let rec = Reconstructor::new(&buffer).unwrap();
    let constants = rec.constants();
    let pattern = options(8).pattern();
    let rect = PixelWindow {
        x: 20,
        y: 8,
        width: 6,
        height: 5,
    };
    let tile = rec.tile_work(rect, &pattern);
    let samples = rec.hierarchy().samples();
    let n = tile.slots();
    assert!(n < samples.len(), "the tile holds a part of the samples");
    assert_eq!(tile.samples.len(), 9 * n);
    for (slot, &index) in tile.hierarchy.slots.iter().enumerate() {
        if let Some(p) = samples.get(index as usize) {
            assert_eq!(
                (tile.samples[slot], tile.samples[8 * n + slot]),
                (p.hx, p.rgb[2])
            );
        }
    }
    // The tile, the column and row after it, and the sharp filter's support around them.
    let support = 2 * tlfr_core::recon::sharp::MAX_SUPPORT as usize;
    assert_eq!(tile.sharp.offsets.len(), (7 + support) * (6 + support) + 1);
    let coc = constants.coc;
    let mut direct = Vec::<Hit>::new();
    let mut total = 0;
    for py in rect.y..rect.y + rect.height {
        for px in rect.x..rect.x + rect.width {
            let pixel = pattern.pixel(px, py);
            for i in 0..pattern.rps {
                let q = pattern.location(&pixel, i);
                for radius in [constants.radius, constants.largest_radius()] {
                    gather_point(rec.hierarchy(), coc, &q, radius, &mut direct);
                    let mut listed: Vec<u32> = Vec::new();
                    let point = QueryBox::point(q.x, q.y, q.u, q.v, q.t, radius);
                    tile.hierarchy.for_each_candidate(&point, |slot| {
                        listed.push(tile.hierarchy.slots[slot as usize])
                    });
                    assert!(direct.iter().all(|h| listed.contains(&h.index)));
                    total += direct.len();
                }
            }
        }
    }
    assert!(total > 1000, "{total} hits");
}
