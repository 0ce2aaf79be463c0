//! Tile-by-tile reconstruction of a `.tlfr` file gives the in-memory image bit for bit.

#[path = "common/synthetic.rs"]
mod synthetic;

use std::path::Path;
use synthetic::{mixed_scene, Scene};
use tlfr_core::format::native;
use tlfr_core::image::Image;
use tlfr_core::out_of_core::{self, TilePlan};
use tlfr_core::recon::{reconstruct, ReconstructOptions};
use tlfr_core::{PixelWindow, SampleBuffer};

fn silent(_: u64, _: u64) {}

/// The mixed scene (defocus, motion, a surface whose depth changes over the shutter) with
/// motions of a few pixels, so that the guard band is a small part of the image and a tile
/// reads a small part of the samples.
fn scene(width: u32, height: u32) -> Scene {
    let mut scene = mixed_scene(width, height);
    scene.layers[2].motion = [6.0 * 4.0, 2.0 * 4.0, 0.0];
    scene.layers[3].motion = [0.0, -3.0 * 3.0, -0.05];
    scene
}

fn bits(image: &Image) -> Vec<u32> {
    image.pixels.iter().flatten().map(|v| v.to_bits()).collect()
}

/// The image of the file at `path` reconstructed in memory and tile by tile in tiles of
/// `tile_size` pixels, and how many tiles ran.
fn both_ways(path: &Path, tile_size: u32, options: &ReconstructOptions) -> (Image, Image, usize) {
    let whole = native::read(path).unwrap();
    let (in_core, _) = reconstruct(&whole, options, &silent).unwrap();
    let plan = TilePlan::new(path, tile_size).unwrap();
    assert!(
        plan.guard < whole.width / 3,
        "guard band {} of a {}-pixel image",
        plan.guard,
        whole.width
    );
    let (tiled, stats) = out_of_core::reconstruct(path, &plan, options, &silent).unwrap();
    assert_eq!(stats.nominal_spp, 4);
    (in_core, tiled, plan.tiles().len())
}

fn written(dir: &Path, name: &str, buffer: &SampleBuffer) -> std::path::PathBuf {
    let path = dir.join(name);
    native::write_indexed(buffer, &path, 16).unwrap();
    path
}

#[test]
fn tiles_give_the_in_memory_image_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scene(120, 88).buffer(4, 3);
    let path = written(dir.path(), "mixed.tlfr", &buffer);
    for options in [
        ReconstructOptions {
            rps: 16,
            ..Default::default()
        },
        ReconstructOptions {
            rps: 8,
            seed: 5,
            blend_with_box: false,
            ..Default::default()
        },
        ReconstructOptions {
            rps: 4,
            at: Some([0.3, -0.2, 0.7]),
            ..Default::default()
        },
    ] {
        let (in_core, tiled, tiles) = both_ways(&path, 32, &options);
        assert_eq!(tiles, 12, "4 x 3 tiles, the last column and row narrower");
        assert_eq!((tiled.width, tiled.height), (120, 88));
        assert!(
            bits(&in_core) == bits(&tiled),
            "{options:?}: the images differ"
        );
    }
}

#[test]
fn a_display_window_is_cut_into_tiles_from_its_corner() {
    let dir = tempfile::tempdir().unwrap();
    let mut buffer = scene(130, 100).buffer(4, 9);
    buffer.camera.display_window = Some(PixelWindow {
        x: 5,
        y: 3,
        width: 117,
        height: 90,
    });
    let path = written(dir.path(), "window.tlfr", &buffer);
    let options = ReconstructOptions {
        rps: 8,
        ..Default::default()
    };
    let (in_core, tiled, tiles) = both_ways(&path, 16, &options);
    assert_eq!(tiles, 8 * 6);
    assert_eq!((tiled.width, tiled.height), (117, 90));
    assert!(bits(&in_core) == bits(&tiled), "the images differ");
    // A file without the index gives the same image, read a chunk at a time per tile.
    let plain = dir.path().join("plain.tlfr");
    native::write(&native::read(&path).unwrap(), &plain).unwrap();
    let plan = TilePlan::new(&plain, 32).unwrap();
    let (again, _) = out_of_core::reconstruct(&plain, &plan, &options, &silent).unwrap();
    assert!(bits(&again) == bits(&tiled), "the images differ");
}

#[test]
fn the_guard_band_covers_the_blur_and_tiles_read_only_their_part() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scene(128, 96).buffer(4, 1);
    let path = written(dir.path(), "guard.tlfr", &buffer);
    let plan = TilePlan::new(&path, 16).unwrap();
    // The scene's blur reaches several pixels: the band is wider than the gather.
    assert!(plan.guard > 10 && plan.guard < 40, "guard {}", plan.guard);
    let options = ReconstructOptions {
        rps: 2,
        ..Default::default()
    };
    let tile = plan.tiles()[0];
    let part = out_of_core::reconstruct_tile(&path, &plan, tile, &options).unwrap();
    assert!(part.samples_read < buffer.len() as u64 / 2);
    assert_eq!(part.estimates.len(), 16 * 16);
    // Parts must be the plan's tiles, each once.
    let error = out_of_core::assemble(&plan, &[part.clone(), part], &options).unwrap_err();
    assert!(error.to_string().contains("twice"), "{error}");
    let odd = PixelWindow { x: 8, ..tile };
    assert!(out_of_core::reconstruct_tile(&path, &plan, odd, &options).is_err());
    assert!(TilePlan::new(&path, 20).is_err());
}

#[test]
fn a_corrupt_file_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scene(32, 32).buffer(2, 1);
    let path = written(dir.path(), "broken.tlfr", &buffer);
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0xff;
    std::fs::write(&path, bytes).unwrap();
    let error = TilePlan::new(&path, 16).unwrap_err().to_string();
    assert!(error.contains("broken.tlfr"), "{error}");
}

#[test]
fn each_tile_reads_only_as_far_as_the_blur_near_it_reaches() {
    // An in-focus wall, and a strongly defocused disc in the top-left corner.
    let mut scene = mixed_scene(160, 96);
    scene.layers.truncate(2);
    scene.layers[1].depth = 1.0;
    scene.layers[1].disc = Some(([20.0, 20.0], 12.0));
    let buffer = scene.buffer(4, 2);
    let dir = tempfile::tempdir().unwrap();
    let path = written(dir.path(), "corner.tlfr", &buffer);
    let plan = TilePlan::new(&path, 16).unwrap();
    assert!(
        plan.guard > 30,
        "the disc's blur reaches far: guard {}",
        plan.guard
    );
    let far = *plan.tiles().last().unwrap();
    let region = plan.region(far);
    let band = |side: u32| side.saturating_sub(16) / 2;
    assert!(
        band(region.width) < plan.guard / 3 && band(region.height) < plan.guard / 3,
        "a tile far from the disc reads {region:?} (widest guard {})",
        plan.guard
    );
    let near = plan.region(plan.tiles()[0]);
    assert!(
        near.width > region.width + 10,
        "the corner's tile reads {near:?}"
    );
    let options = ReconstructOptions {
        rps: 8,
        ..Default::default()
    };
    let (in_core, _) = reconstruct(&buffer, &options, &silent).unwrap();
    let (tiled, _) = out_of_core::reconstruct(&path, &plan, &options, &silent).unwrap();
    assert!(bits(&in_core) == bits(&tiled), "the images differ");
}

#[test]
fn parts_round_trip_through_bytes_exactly_and_bad_bytes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scene(48, 32).buffer(4, 2);
    let path = written(dir.path(), "bytes.tlfr", &buffer);
    let plan = TilePlan::new(&path, 16).unwrap();
    let options = ReconstructOptions {
        rps: 4,
        ..Default::default()
    };
    let parts: Vec<_> = plan
        .tiles()
        .into_iter()
        .map(|tile| out_of_core::reconstruct_tile(&path, &plan, tile, &options).unwrap())
        .collect();
    let decoded: Vec<_> = parts
        .iter()
        .map(|part| out_of_core::TilePart::from_bytes(&part.to_bytes()).unwrap())
        .collect();
    assert!(decoded == parts, "a part changed through its bytes");
    let (direct, _) = out_of_core::assemble(&plan, &parts, &options).unwrap();
    let (through, _) = out_of_core::assemble(&plan, &decoded, &options).unwrap();
    assert!(bits(&direct) == bits(&through), "the images differ");

    let bytes = parts[0].to_bytes();
    let refused = |bytes: &[u8]| {
        out_of_core::TilePart::from_bytes(bytes)
            .unwrap_err()
            .to_string()
    };
    assert!(refused(&bytes[..bytes.len() - 4]).contains("bytes of pixels"));
    assert!(refused(&bytes[1..]).contains("TLFRPART"));
    let mut nan = bytes.clone();
    let last = nan.len() - 32;
    nan[last..last + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(refused(&nan).contains("not finite"));
}
