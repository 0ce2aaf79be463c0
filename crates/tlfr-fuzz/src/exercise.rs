//! What a successful read of a small input goes on to: the work `tlfr info`, `reconstruct`,
//! `refocus` and `compare` do with it, each stage under a time limit, with the invariants
//! every accepted input must keep. A broken invariant panics with a line saying which, so
//! that the engines record it as a finding.

use crate::watchdog::stage;
use std::path::Path;
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::recon::shadow::reconstruct_shadowed;
use tlfr_core::recon::{self, ReconstructOptions};
use tlfr_core::shadow::{ShadowBuffer, ShadowedBuffer};
use tlfr_core::{box_filter, format, metrics, refocus, PixelWindow, Refocus, SampleBuffer};

/// Buffers of at most this many pixels go on past the read.
pub const SMALL_PIXELS: u64 = 32 * 32;
/// Buffers of at most this many samples (camera or light) go on past the read.
pub const SMALL_SAMPLES: usize = 1 << 12;
/// Images of at most this many pixels go on past the read.
pub const SMALL_IMAGE_PIXELS: u64 = 1 << 16;

/// Locations per pixel of the 5D reconstructions (few: small inputs, many executions).
const RPS: u32 = 16;
/// Locations per pixel of the reconstructions at one lens point and time, refocused, and 7D.
const FEW_RPS: u32 = 4;

fn no_progress(_: u64, _: u64) {}

/// Whether `buffer` is small enough to reconstruct within the stage limits.
pub fn is_small(buffer: &SampleBuffer) -> bool {
    buffer.width as u64 * buffer.height as u64 <= SMALL_PIXELS && buffer.len() <= SMALL_SAMPLES
}

/// Panics when `image` holds a non-finite value: an accepted input never yields one.
pub fn assert_finite(what: &str, image: &Image) {
    if let Some((i, pixel)) = image
        .pixels
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
    {
        panic!("{what}: pixel {i} is {pixel:?}, not finite, from an accepted input");
    }
}

/// The largest radiance magnitude of `buffer`'s samples.
fn brightest(buffer: &SampleBuffer) -> f32 {
    buffer
        .samples
        .iter()
        .flat_map(|s| s.radiance)
        .fold(0.0, |m, v| m.max(v.abs()))
}

/// Box integration, 5D reconstruction (integrated and at one lens point and time),
/// refocusing and, with a shadow light field, 7D reconstruction of a small accepted buffer.
/// A non-finite pixel's message gives the brightest sample's radiance.
pub fn sample_buffer(buffer: &SampleBuffer, shadow: Option<&ShadowBuffer>) {
    if !is_small(buffer) {
        return;
    }
    let brightest = brightest(buffer);
    let check = |what: &str, image: &Image| {
        assert_finite(
            &format!("{what} (brightest sample radiance {brightest:e})"),
            image,
        );
    };
    stage("info", || {
        let _ = buffer.spp_range();
        let _ = buffer.behind_camera_count();
        let _ = refocus::guard_band(buffer);
    });
    stage("box integration", || {
        check("box integration", &box_filter::box_integrate(buffer));
    });
    let integrated = ReconstructOptions {
        rps: RPS,
        ..Default::default()
    };
    stage("5D reconstruction", || {
        reconstruct_5d("5D reconstruction", buffer, &integrated, &check);
    });
    let pinhole = ReconstructOptions {
        rps: FEW_RPS,
        at: Some([0.25, -0.5, 0.75]),
        seed: 3,
        blend_with_box: false,
        lens_integral: false,
    };
    stage("5D reconstruction at one lens point", || {
        reconstruct_5d(
            "5D reconstruction at (0.25, -0.5, 0.75)",
            buffer,
            &pinhole,
            &check,
        );
    });
    let lens = ReconstructOptions {
        rps: FEW_RPS,
        lens_integral: true,
        ..Default::default()
    };
    stage("5D reconstruction with the lens integral", || {
        reconstruct_5d(
            "5D reconstruction with the lens integral",
            buffer,
            &lens,
            &check,
        );
    });
    stage("refocus", || refocus_and_reconstruct(buffer, &check));
    if let Some(shadow) = shadow.filter(|s| s.samples.len() <= SMALL_SAMPLES) {
        stage("7D reconstruction", || {
            let shadowed = ShadowedBuffer {
                camera: buffer.clone(),
                shadow: shadow.clone(),
            };
            let options = ReconstructOptions {
                rps: FEW_RPS,
                ..Default::default()
            };
            if let Ok((image, _)) = reconstruct_shadowed(&shadowed, &options, &no_progress) {
                check("7D reconstruction", &image);
            }
        });
    }
}

/// A 5D reconstruction: a refusal is fine, an accepted one must pass `check`.
fn reconstruct_5d(
    what: &str,
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
    check: &dyn Fn(&str, &Image),
) {
    if let Ok((image, _)) = recon::reconstruct(buffer, options, &no_progress) {
        check(what, &image);
    }
}

/// Refocuses nearer with a wider lens (thin-lens buffers) or by scaling the CoC constants,
/// then reconstructs the moved samples.
fn refocus_and_reconstruct(buffer: &SampleBuffer, check: &dyn Fn(&str, &Image)) {
    let refocused = match buffer.camera.thin_lens {
        Some(lens) => refocus::focus_buffer_at(
            buffer,
            lens.focus_distance * 0.5,
            Some(lens.lens_radius * 2.0),
        ),
        None => refocus::refocus_buffer(
            buffer,
            Refocus::Scale {
                focus_scale: 0.5,
                aperture_scale: 2.0,
            },
        ),
    };
    if let Ok(moved) = refocused {
        let options = ReconstructOptions {
            rps: FEW_RPS,
            blend_with_box: false,
            ..Default::default()
        };
        reconstruct_5d("refocused 5D reconstruction", &moved, &options, check);
    }
}

/// Writes an accepted buffer back in its own format (`path`'s extension) and reads it again:
/// the samples, camera and channels must survive bit for bit. A native buffer must always
/// write; v1.3 may refuse one it cannot store (uneven samples per pixel), and stores samples
/// sorted by pixel, so only buffers already in pixel order are compared.
pub fn round_trip(buffer: &SampleBuffer, shadow: Option<&ShadowBuffer>, path: &Path) {
    if !is_small(buffer) {
        return;
    }
    stage("round trip", || {
        if path.extension().is_some_and(|e| e == "tlfr") {
            native_round_trip(buffer, shadow, path);
        } else if format::save(buffer, path).is_ok() && in_pixel_order(buffer) {
            let again = format::load(path)
                .unwrap_or_else(|e| panic!("a written buffer cannot be read back: {e}"));
            assert_same_buffer(buffer, &again, "the round trip");
        }
    });
}

fn native_round_trip(buffer: &SampleBuffer, shadow: Option<&ShadowBuffer>, path: &Path) {
    if let Err(e) = format::native::write_with_shadow(buffer, shadow, path) {
        panic!("an accepted buffer cannot be written back: {e}");
    }
    let (again, shadow_again) = format::native::read_with_shadow(path)
        .unwrap_or_else(|e| panic!("a written buffer cannot be read back: {e}"));
    assert_same_buffer(buffer, &again, "the round trip");
    match (shadow, shadow_again.as_ref()) {
        (Some(a), Some(b)) => {
            assert_same_buffer(
                &a.samples,
                &b.samples,
                "the shadow light field's round trip",
            );
            assert_eq!(a.projection, b.projection, "the light projection changed");
        }
        (None, None) => indexed_round_trip(buffer, path),
        _ => panic!("the round trip lost or invented a shadow light field"),
    }
}

/// Index tiles of the indexed round trip: small, so that even tiny buffers have several.
const FUZZ_INDEX_TILE: u32 = 3;

/// Writes an accepted buffer with a spatial index: it must read back sorted by tile, and a
/// region read through the index must hold the same samples as the whole file.
fn indexed_round_trip(buffer: &SampleBuffer, path: &Path) {
    let native = format::native::write_indexed(buffer, path, FUZZ_INDEX_TILE);
    native.unwrap_or_else(|e| panic!("an accepted buffer cannot be written indexed: {e}"));
    let again = format::native::read(path)
        .unwrap_or_else(|e| panic!("an indexed buffer cannot be read back: {e}"));
    let sorted = format::native::sorted_by_tile(buffer, FUZZ_INDEX_TILE)
        .unwrap_or_else(|e| panic!("an accepted buffer cannot be sorted by tile: {e}"));
    assert_same_buffer(&sorted, &again, "the indexed round trip");
    let whole = PixelWindow::full(buffer.width, buffer.height);
    let mut region = format::native::read_region(path, whole, 0)
        .unwrap_or_else(|e| panic!("an indexed buffer's region cannot be read: {e}"));
    assert_eq!(
        region.camera.display_window,
        Some(whole),
        "the region's window"
    );
    region.camera.display_window = sorted.camera.display_window;
    assert_same_buffer(&sorted, &region, "the region of the whole image");
}

fn in_pixel_order(buffer: &SampleBuffer) -> bool {
    let index = |s: &tlfr_core::Sample| {
        let (x, y) = s.pixel_in(buffer.width, buffer.height).unwrap_or((0, 0));
        y as u64 * buffer.width as u64 + x as u64
    };
    buffer
        .samples
        .windows(2)
        .all(|p| index(&p[0]) <= index(&p[1]))
}

/// Panics unless `a` and `b` hold the same samples bit for bit, camera and channels.
fn assert_same_buffer(a: &SampleBuffer, b: &SampleBuffer, what: &str) {
    assert_eq!(
        (a.width, a.height),
        (b.width, b.height),
        "{what} changed the size"
    );
    assert_eq!(a.camera, b.camera, "{what} changed the camera");
    assert_eq!(a.len(), b.len(), "{what} changed the sample count");
    for (i, (s, t)) in a.samples.iter().zip(&b.samples).enumerate() {
        let bits = |s: &tlfr_core::Sample| {
            let v = [
                s.x,
                s.y,
                s.u,
                s.v,
                s.t,
                s.w,
                s.radiance[0],
                s.radiance[1],
                s.radiance[2],
                s.motion[0],
                s.motion[1],
                s.motion[2],
                s.dwdx,
                s.dwdy,
            ];
            v.map(f32::to_bits)
        };
        assert_eq!(bits(s), bits(t), "{what} changed sample {i}");
    }
    let names = |c: &[tlfr_core::Channel]| -> Vec<(String, u32)> {
        c.iter().map(|c| (c.name.clone(), c.components)).collect()
    };
    assert_eq!(
        names(&a.channels),
        names(&b.channels),
        "{what} changed the channels"
    );
    for (c, d) in a.channels.iter().zip(&b.channels) {
        let same = c
            .data
            .iter()
            .map(|v| v.to_bits())
            .eq(d.data.iter().map(|v| v.to_bits()));
        assert!(same, "{what} changed channel `{}`", c.name);
    }
}

/// The metrics of `tlfr compare` on an accepted image, and its round trip through `path`
/// (the same format) and a PNG preview.
pub fn image(decoded: &Image, path: &Path) {
    let pixels = decoded.width as u64 * decoded.height as u64;
    if pixels == 0 || pixels > SMALL_IMAGE_PIXELS {
        return;
    }
    stage("compare", || {
        let grey = Image::from_fn(decoded.width, decoded.height, |_, _| [0.5; 3]);
        for reference in [decoded, &grey] {
            let _ = metrics::psnr(decoded, reference);
            let _ = metrics::relmse(decoded, reference);
            let _ = metrics::ssim(decoded, reference);
        }
    });
    stage("image round trip", || {
        let options = WriteOptions { exposure: 1.0 };
        if let Err(e) = image::write(decoded, path, &options) {
            panic!("an accepted image cannot be written back: {e}");
        }
        let again =
            image::read(path).unwrap_or_else(|e| panic!("a written image cannot be read: {e}"));
        assert_eq!(
            (again.width, again.height),
            (decoded.width, decoded.height),
            "the image round trip changed the size"
        );
        let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        let equal = decoded
            .pixels
            .iter()
            .flatten()
            .zip(again.pixels.iter().flatten())
            .all(|(&a, &b)| same(a, b));
        assert!(equal, "the image round trip changed pixel values");
        let preview = path.with_extension("png");
        if let Err(e) = image::write(decoded, &preview, &options) {
            panic!("an accepted image has no PNG preview: {e}");
        }
    });
}
