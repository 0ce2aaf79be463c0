//! `tlfr render --frames`: an animation, one file per frame, whose static regions the
//! reconstruction gives identically in every frame.

mod common;

use common::{assert_success, path, tlfr};
use std::path::Path;
use tlfr_core::image::{self, Image};

/// A static backdrop and a sphere moving right in the right half of the image.
const SCENE: &str = r#"{
    "camera": {"position": [0, 0, 6], "look_at": [0, 0, 0], "fov_y_deg": 40,
               "focus_distance": 6, "lens_radius": 0.05},
    "materials": [
        {"name": "wall", "albedo": {"type": "checker", "a": [0.9, 0.9, 0.9],
                                    "b": [0.1, 0.2, 0.6], "scale": 2}},
        {"name": "ball", "albedo": {"type": "constant", "color": [0.9, 0.4, 0.1]}}
    ],
    "objects": [
        {"shape": {"type": "quad", "corner": [-6, -4, -1], "edge_u": [12, 0, 0],
                   "edge_v": [0, 8, 0]}, "material": "wall"},
        {"shape": {"type": "sphere", "centre": [1.6, 0, 0], "radius": 0.4}, "material": "ball",
         "motion": {"translate": [0.25, 0, 0]}}
    ]
}"#;

fn read(path: &str) -> Image {
    image::read(Path::new(path)).unwrap()
}

/// Columns `columns` of every row of `image`.
fn columns(image: &Image, columns: std::ops::Range<u32>) -> Vec<[f32; 3]> {
    (0..image.height)
        .flat_map(|y| columns.clone().map(move |x| (x, y)))
        .map(|(x, y)| image.get(x, y))
        .collect()
}

#[test]
fn frames_follow_the_motion_and_static_regions_stay_identical() {
    let dir = tempfile::tempdir().unwrap();
    let scene = path(dir.path(), "scene.json");
    std::fs::write(&scene, SCENE).unwrap();
    let pattern = path(dir.path(), "f_{frame:02}.tlfr");
    assert_success(&tlfr(&[
        "render", &scene, "--spp", "4", "--width", "64", "--height", "36", "--frames", "3", "-o",
        &pattern, "--quiet",
    ]));
    let single = path(dir.path(), "single.tlfr");
    assert_success(&tlfr(&[
        "render",
        &scene,
        "--spp",
        "4",
        "--width",
        "64",
        "--height",
        "36",
        "--first-frame",
        "2",
        "-o",
        &single,
        "--quiet",
    ]));
    let last = path(dir.path(), "f_02.tlfr");
    assert_eq!(
        std::fs::read(&single).unwrap(),
        std::fs::read(&last).unwrap()
    );
    let images: Vec<Image> = (0..3)
        .map(|k| {
            let (input, output) = (
                path(dir.path(), &format!("f_{k:02}.tlfr")),
                path(dir.path(), &format!("f_{k:02}.pfm")),
            );
            assert_success(&tlfr(&[
                "reconstruct",
                &input,
                "-o",
                &output,
                "--rps",
                "8",
                "--quiet",
            ]));
            read(&output)
        })
        .collect();
    for pair in images.windows(2) {
        // The sphere stays in the right half; the left half is the same wall in every frame.
        assert!(columns(&pair[0], 0..24) == columns(&pair[1], 0..24));
        assert!(columns(&pair[0], 40..64) != columns(&pair[1], 40..64));
    }
}

#[test]
fn several_frames_need_a_placeholder_and_well_formed_names() {
    let dir = tempfile::tempdir().unwrap();
    let args = |output: &str| {
        tlfr(&[
            "render", "chairs", "--spp", "1", "--width", "8", "--height", "8", "--frames", "2",
            "-o", output,
        ])
    };
    let plain = args(&path(dir.path(), "out.tlfr"));
    assert_eq!(plain.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&plain.stderr).contains("put `{frame}`"));
    let malformed = args(&path(dir.path(), "out_{frame:4}.tlfr"));
    assert_eq!(malformed.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&malformed.stderr).contains("{frame:0N}"));
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}
