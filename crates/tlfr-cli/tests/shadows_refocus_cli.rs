//! End-to-end tests of `tlfr refocus`, `tlfr render --shadow-spp` and the shadow section in
//! `tlfr info`.

mod common;

use common::{assert_success, path_str, tlfr};

use std::path::Path;

#[test]
fn refocus_writes_one_exr_and_png_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = dir.path().join("f.tlfr");
    let render = [
        "render", "foliage", "--spp", "2", "--width", "24", "--height", "16",
    ];
    assert_success(&tlfr(
        &[&render[..], &["-q", "-o", path_str(&buffer)]].concat(),
    ));
    let frames = dir.path().join("frames");
    let args = [
        "refocus",
        path_str(&buffer),
        "--from",
        "2.5",
        "--to",
        "8",
        "--frames",
        "3",
    ];
    let rest = ["--rps", "2", "-q", "-o", path_str(&frames)];
    assert_success(&tlfr(&[&args[..], &rest[..]].concat()));
    for i in 0..3 {
        for ext in ["exr", "png"] {
            assert!(frames.join(format!("frame_{i:04}.{ext}")).is_file());
        }
    }
    let bad = tlfr(&[
        "refocus",
        path_str(&buffer),
        "--from",
        "0",
        "--to",
        "8",
        "-o",
        path_str(&frames),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("focus distance"));
}

#[test]
fn shadowed_render_stores_a_shadow_section_that_info_shows() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = dir.path().join("s.tlfr");
    let render = [
        "render", "shadows", "--spp", "2", "--width", "24", "--height", "16",
    ];
    let shadow = [
        "--shadow-spp",
        "2",
        "--shadow-grid",
        "20x10",
        "-q",
        "-o",
        path_str(&buffer),
    ];
    assert_success(&tlfr(&[&render[..], &shadow[..]].concat()));
    let info = tlfr(&["info", path_str(&buffer)]);
    assert_success(&info);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("camera, shadow"), "{text}");
    assert!(text.contains("20 x 10 grid"), "{text}");
    let bin = dir.path().join("s.bin");
    let refused = tlfr(&[&render[..], &["--shadow-spp", "2", "-o", path_str(&bin)]].concat());
    assert!(!refused.status.success());
}

#[test]
fn reconstruct_uses_the_shadow_field_and_takes_focus_options() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = dir.path().join("s.tlfr");
    let render = [
        "render", "shadows", "--spp", "2", "--width", "24", "--height", "16",
    ];
    let shadow = ["--shadow-spp", "2", "-q", "-o", path_str(&buffer)];
    assert_success(&tlfr(&[&render[..], &shadow[..]].concat()));
    let out = dir.path().join("o.png");
    let base = [
        "reconstruct",
        path_str(&buffer),
        "--rps",
        "2",
        "-q",
        "-o",
        path_str(&out),
    ];
    assert_success(&tlfr(&base));
    // Box integration of samples without shadow rays is refused unless asked for.
    let boxed = tlfr(&[&base[..], &["--method", "box"]].concat());
    assert_eq!(boxed.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&boxed.stderr).contains("--no-shadows"));
    assert_success(&tlfr(
        &[&base[..], &["--method", "box", "--no-shadows"]].concat(),
    ));
    let focus = ["--focus-distance", "3", "--aperture", "0.05"];
    assert_success(&tlfr(&[&base[..], &focus[..]].concat()));
    assert_success(&tlfr(
        &[&base[..], &["--focus-scale", "0.5", "--no-shadows"]].concat(),
    ));
    let bad = tlfr(&[&base[..], &["--aperture-scale", "nan"]].concat());
    assert_eq!(bad.status.code(), Some(1));
}

/// Width and height of a binary PFM image.
fn pfm_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap();
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(64)]).into_owned();
    let mut lines = text.lines().skip(1);
    let mut size = lines.next().unwrap().split_whitespace();
    let mut next = || size.next().unwrap().parse().unwrap();
    (next(), next())
}

#[test]
fn overscan_renders_a_guard_band_and_outputs_only_the_image() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = dir.path().join("wide.tlfr");
    let render = [
        "render", "foliage", "--spp", "2", "--width", "24", "--height", "16",
    ];
    let wide = [
        &render[..],
        &["--overscan", "3", "-q", "-o", path_str(&buffer)],
    ]
    .concat();
    assert_success(&tlfr(&wide));
    let info = tlfr(&["info", path_str(&buffer)]);
    assert_success(&info);
    let text = String::from_utf8_lossy(&info.stdout).into_owned();
    assert!(text.contains("30 x 22 pixels"), "{text}");
    assert!(
        text.contains("display window  24 x 16 pixels at (3, 3)"),
        "{text}"
    );
    let runs: [(&str, &[&str]); 2] = [("tlfr", &["--focus-distance", "3"]), ("box", &[])];
    for (method, focus) in runs {
        let image = dir.path().join(format!("{method}.pfm"));
        let args = [
            "reconstruct",
            path_str(&buffer),
            "--method",
            method,
            "--rps",
            "2",
        ];
        let out = ["-q", "-o", path_str(&image)];
        assert_success(&tlfr(&[&args[..], focus, &out[..]].concat()));
        assert_eq!(pfm_size(&image), (24, 16), "{method}");
    }
    let v13 = dir.path().join("wide.bin");
    let refused = tlfr(&["convert", path_str(&buffer), path_str(&v13)]);
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("display window"));
    let image = dir.path().join("image.exr");
    let refused = tlfr(
        &[
            &render[..],
            &["--overscan", "3", "--image", path_str(&image)],
        ]
        .concat(),
    );
    assert!(!refused.status.success() && !image.exists());
}

#[test]
fn refocusing_past_the_guard_band_prints_the_band_it_needs() {
    let dir = tempfile::tempdir().unwrap();
    let render = [
        "render", "foliage", "--spp", "1", "--width", "64", "--height", "36", "-q",
    ];
    let note_for = |overscan: &str| {
        let buffer = dir.path().join(format!("f{overscan}.tlfr"));
        let args = ["--overscan", overscan, "-o", path_str(&buffer)];
        assert_success(&tlfr(&[&render[..], &args[..]].concat()));
        let image = dir.path().join(format!("f{overscan}.pfm"));
        let run = tlfr(&[
            "reconstruct",
            path_str(&buffer),
            "--focus-distance",
            "2.5",
            "--rps",
            "1",
            "-o",
            path_str(&image),
        ]);
        assert_success(&run);
        let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
        stderr
            .lines()
            .find(|l| l.contains("guard band"))
            .map(str::to_owned)
    };
    let note = note_for("0").expect("a pull to 2.5 moves foliage's samples by pixels");
    assert!(
        note.contains("guard band is 0 px") && note.contains("--overscan"),
        "{note}"
    );
    assert_eq!(note_for("8"), None);
}
