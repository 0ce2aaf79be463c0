//! The lens integral of `tlfr reconstruct`: it changes the defocused pixels unless
//! `--no-lens-integral`, tile by tile as in memory.

mod common;

use common::{assert_success, path, tlfr};

#[test]
fn the_lens_integral_changes_defocused_pixels_tile_by_tile_as_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let samples = path(dir.path(), "pebbles.tlfr");
    assert_success(&tlfr(&[
        "render",
        "defocus_pebbles",
        "--spp",
        "2",
        "--width",
        "64",
        "--height",
        "36",
        "-o",
        &samples,
        "--quiet",
    ]));
    let reconstruct = |output: &str, extra: &[&str]| {
        let mut args = vec![
            "reconstruct",
            &samples,
            "-o",
            output,
            "--rps",
            "8",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        tlfr(&args)
    };
    let (plain, lens) = (path(dir.path(), "plain.pfm"), path(dir.path(), "lens.pfm"));
    assert_success(&reconstruct(&plain, &["--no-lens-integral"]));
    assert_success(&reconstruct(&lens, &[]));
    assert!(std::fs::read(&plain).unwrap() != std::fs::read(&lens).unwrap());
    let tiled = path(dir.path(), "tiled.pfm");
    assert_success(&reconstruct(&tiled, &["--tile-size", "16"]));
    assert_eq!(
        std::fs::read(&tiled).unwrap(),
        std::fs::read(&lens).unwrap()
    );
    // At one lens point there is no circle to integrate: the option is left unused.
    let (at, at_plain) = (path(dir.path(), "at.pfm"), path(dir.path(), "at_plain.pfm"));
    assert_success(&reconstruct(&at, &["--at", "0,0,0.5"]));
    assert_success(&reconstruct(
        &at_plain,
        &["--at", "0,0,0.5", "--no-lens-integral"],
    ));
    assert_eq!(
        std::fs::read(&at).unwrap(),
        std::fs::read(&at_plain).unwrap()
    );
}
