//! `tlfr reconstruct` tile by tile: under a memory limit, or in tiles asked for, the image is
//! the one the whole buffer gives in memory.

mod common;

use common::{assert_success, path, tlfr};

#[test]
fn tiles_and_a_small_memory_limit_give_the_in_memory_image() {
    let dir = tempfile::tempdir().unwrap();
    let samples = path(dir.path(), "chairs.tlfr");
    assert_success(&tlfr(&[
        "render", "chairs", "--spp", "2", "--width", "256", "--height", "160", "-o", &samples,
        "--quiet",
    ]));
    let reconstruct = |output: &str, extra: &[&str]| {
        let mut args = vec!["reconstruct", &samples, "-o", output, "--rps", "4"];
        args.extend_from_slice(extra);
        let out = tlfr(&args);
        assert_success(&out);
        (
            std::fs::read(output).unwrap(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let whole = path(dir.path(), "whole.pfm");
    let (in_core, log) = reconstruct(&whole, &["--memory-limit", "8G"]);
    assert!(!log.contains("tile by tile"), "{log}");
    let tiles = path(dir.path(), "tiles.pfm");
    let (tiled, log) = reconstruct(&tiles, &["--tile-size", "48"]);
    assert!(log.contains("tile by tile: 24 tiles of 48 px"), "{log}");
    assert!(in_core == tiled, "the tiled image differs");
    let limited = path(dir.path(), "limited.pfm");
    // The whole buffer needs about 12 MB, a tile of 16 pixels with its guard band about 9.
    let (small, log) = reconstruct(&limited, &["--memory-limit", "10M"]);
    assert!(log.contains("tile by tile"), "{log}");
    assert!(in_core == small, "the image under a memory limit differs");
}

#[test]
fn bad_sizes_and_inputs_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = path(dir.path(), "x.pfm");
    let bad = tlfr(&[
        "reconstruct",
        "in.tlfr",
        "-o",
        &out,
        "--memory-limit",
        "lots",
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not a memory size"));
    let missing = path(dir.path(), "missing.tlfr");
    let bad = tlfr(&["reconstruct", &missing, "-o", &out, "--tile-size", "32"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.tlfr"));
    let samples = path(dir.path(), "s.tlfr");
    assert_success(&tlfr(&[
        "render", "chairs", "--spp", "2", "--width", "32", "--height", "32", "-o", &samples,
        "--quiet",
    ]));
    let bad = tlfr(&["reconstruct", &samples, "-o", &out, "--tile-size", "20"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("multiple of 16"));
}
