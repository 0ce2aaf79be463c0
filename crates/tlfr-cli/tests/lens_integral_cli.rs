//! `tlfr reconstruct --lens-integral`: it changes the defocused pixels, and the modes it does
//! not serve refuse it naming why.

mod common;

use common::{assert_success, path, tlfr};

#[test]
fn the_lens_integral_changes_defocused_pixels_and_is_refused_where_it_does_not_apply() {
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
    assert_success(&reconstruct(&plain, &[]));
    assert_success(&reconstruct(&lens, &["--lens-integral"]));
    assert!(std::fs::read(&plain).unwrap() != std::fs::read(&lens).unwrap());
    let refused = |extra: &[&str], why: &str| {
        let out = reconstruct(&path(dir.path(), "x.pfm"), extra);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(why), "{stderr}");
    };
    refused(
        &["--lens-integral", "--tile-size", "16"],
        "not tile by tile",
    );
    refused(
        &["--lens-integral", "--at", "0,0,0.5"],
        "not at one lens point",
    );
}
