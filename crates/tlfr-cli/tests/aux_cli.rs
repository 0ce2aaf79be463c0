//! `tlfr reconstruct --aux`: the features as EXR layers or PFM files beside the image, and
//! the errors for buffers without the channels and outputs that cannot hold them.

mod common;

use common::{assert_clean_error, assert_success, path_str, stderr, tlfr};

use std::path::Path;
use std::process::Output;
use tlfr_core::image::{self, Image};

/// Renders a small defocused, textured preset to `path`, with the extra channels if asked.
fn render(path: &Path, extra_channels: bool) {
    let mut args = vec![
        "render",
        "defocus_spheres",
        "--spp",
        "2",
        "--width",
        "48",
        "--height",
        "32",
        "-q",
        "-o",
        path_str(path),
    ];
    if extra_channels {
        args.push("--extra-channels");
    }
    assert_success(&tlfr(&args));
}

fn reconstruct(input: &Path, output: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "reconstruct",
        path_str(input),
        "-o",
        path_str(output),
        "--rps",
        "8",
        "-q",
    ];
    args.extend_from_slice(extra);
    tlfr(&args)
}

#[test]
fn features_go_into_exr_layers_or_pfm_files_beside_the_image() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.tlfr");
    render(&input, true);
    let plain = dir.path().join("plain.exr");
    assert_success(&reconstruct(&input, &plain, &[]));
    let exr = dir.path().join("out.exr");
    assert_success(&reconstruct(&input, &exr, &["--aux"]));
    // The colour is the one written without features.
    assert_eq!(image::read(&exr).unwrap(), image::read(&plain).unwrap());
    let layer = |name, channels: &[&str]| image::read_exr_layer(&exr, name, channels).unwrap();
    let albedo = layer("albedo", &["R", "G", "B"]);
    let normal = layer("normal", &["X", "Y", "Z"]);
    let depth = layer("depth", &["Z"]);
    assert!(albedo
        .pixels
        .iter()
        .flatten()
        .all(|&c| (0.0..=1.0).contains(&c)));
    assert!(albedo.pixels.iter().flatten().any(|&c| c > 0.05));
    for n in &normal.pixels {
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!(length == 0.0 || (length - 1.0).abs() < 1e-4, "{n:?}");
    }
    assert!(depth.pixels.iter().all(|d| d[0] > 0.0));

    let pfm = dir.path().join("out.pfm");
    assert_success(&reconstruct(&input, &pfm, &["--aux"]));
    let beside = |name: &str| image::read(&dir.path().join(format!("out.{name}.pfm"))).unwrap();
    assert_eq!(image::read(&pfm).unwrap(), image::read(&plain).unwrap());
    assert_eq!(beside("albedo"), albedo);
    assert_eq!(beside("normal"), normal);
    let grey = |image: &Image| image.pixels.iter().map(|p| p[0]).collect::<Vec<_>>();
    assert_eq!(grey(&beside("depth")), grey(&depth));
}

#[test]
fn a_buffer_without_the_channels_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.tlfr");
    render(&input, false);
    let output = dir.path().join("out.exr");
    let result = reconstruct(&input, &output, &["--aux"]);
    assert_clean_error(&result, "has no `albedo` or `normal` channel");
    assert!(stderr(&result).contains("--extra-channels"));
    assert!(!output.exists());
}

#[test]
fn outputs_that_cannot_hold_the_features_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    // Never read: every check comes first.
    let input = dir.path().join("missing.tlfr");
    let png = dir.path().join("out.png");
    assert_clean_error(&reconstruct(&input, &png, &["--aux"]), "a .png holds only");
    let exr = dir.path().join("out.exr");
    assert_clean_error(
        &reconstruct(&input, &exr, &["--aux", "--method", "box"]),
        "--aux needs --method tlfr",
    );
    std::fs::create_dir(dir.path().join("out.normal.pfm")).unwrap();
    let pfm = dir.path().join("out.pfm");
    assert_clean_error(&reconstruct(&input, &pfm, &["--aux"]), "is a directory");
    assert!(!pfm.exists());
}
