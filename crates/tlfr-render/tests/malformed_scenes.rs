//! Scene files the fuzzer found problems with: each is refused with a message naming the
//! fault, at load or before a render hands out samples no reader would accept.

use std::path::{Path, PathBuf};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions};

/// A small valid scene: a textured sphere on a floor under an area light.
const BASE: &str = r#"{
  "camera": {"position": [0, 1, 6], "look_at": [0, 0.5, 0], "fov_y_deg": 35,
             "focus_distance": 5.5, "lens_radius": 0.2},
  "light": {"corner": [-1, 4, -1], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
            "radiance": [4, 4, 4]},
  "materials": [
    {"name": "grey", "albedo": {"type": "constant", "color": [0.5, 0.5, 0.5]}},
    {"name": "cloud", "albedo": {"type": "noise", "a": [0.1, 0.2, 0.3], "b": [0.9, 0.8, 0.7],
                                 "scale": 3, "octaves": 3}}
  ],
  "objects": [
    {"shape": {"type": "sphere", "centre": [0, 0.5, 0], "radius": 0.5}, "material": "cloud"},
    {"shape": {"type": "quad", "corner": [-3, 0, -3], "edge_u": [6, 0, 0],
               "edge_v": [0, 0, 6]}, "material": "grey"}
  ]
}"#;

const FILM: RenderOptions = RenderOptions {
    width: 8,
    height: 6,
    spp: 2,
    seed: 1,
    extra_channels: true,
    overscan: 0,
    sampler: tlfr_render::Sampler::Sobol,
};

/// Writes `BASE` with `from` replaced by `to` as `dir/name.json`.
fn scene_file(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    assert!(
        BASE.contains(from),
        "{name}: `{from}` is not in the base scene"
    );
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, BASE.replacen(from, to, 1)).unwrap();
    path
}

fn load_error(path: &Path) -> String {
    match load_scene(&path.to_string_lossy()) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_base_scene_renders() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&scene_file(dir.path(), "base", "", "").to_string_lossy()).unwrap();
    let buffer = render_samples(&scene, &FILM, &|_| {}).unwrap();
    assert_eq!(buffer.find_invalid_sample(), None);
    let grid = ShadowOptions {
        width: 4,
        height: 4,
        spp: 1,
    };
    assert!(render_shadowed(&scene, &FILM, &grid, &|_| {}).is_ok());
}

#[test]
fn numbers_beyond_f32_are_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    for (name, from, to, pointer) in [
        (
            "huge_colour",
            "[0.5, 0.5, 0.5]",
            "[1e300, 0.5, 0.5]",
            "/materials/0/albedo/color/0",
        ),
        (
            "huge_noise_scale",
            "\"scale\": 3",
            "\"scale\": 1e300",
            "/materials/1/albedo/scale",
        ),
        (
            "huge_negative_radius",
            "\"radius\": 0.5",
            "\"radius\": -1e39",
            "/objects/0/shape/radius",
        ),
    ] {
        let path = scene_file(dir.path(), name, from, to);
        let error = load_error(&path);
        assert!(
            error.starts_with(&path.display().to_string())
                && error.contains(&format!(
                    "at {pointer} is beyond the range of 32-bit floats"
                )),
            "{name}: {error}"
        );
    }
}

#[cfg(unix)]
#[test]
fn referenced_files_must_be_regular_files() {
    let dir = tempfile::tempdir().unwrap();
    let obj = |path: &str| {
        format!(
            "{{\"shape\": {{\"type\": \"obj\", \"path\": \"{path}\"}}, \"material\": \"grey\"}},\n    "
        )
    };
    let texture = "{\"type\": \"image\", \"path\": \"/dev/zero\"}";
    for (name, from, to, expected) in [
        (
            "obj_device",
            "{\"shape\": {\"type\": \"sphere\"",
            obj("/dev/zero") + "{\"shape\": {\"type\": \"sphere\"",
            "/dev/zero: is not a regular file",
        ),
        (
            "obj_directory",
            "{\"shape\": {\"type\": \"sphere\"",
            obj(".") + "{\"shape\": {\"type\": \"sphere\"",
            ": is a directory",
        ),
        (
            "texture_device",
            "{\"type\": \"constant\", \"color\": [0.5, 0.5, 0.5]}",
            texture.to_string(),
            "/dev/zero: is not a regular file",
        ),
    ] {
        let error = load_error(&scene_file(dir.path(), name, from, &to));
        assert!(error.contains(expected), "{name}: {error}");
    }
}

#[test]
fn renders_that_overflow_f32_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A light of 40000 square units near the floor: finite values whose product is not.
    let path = scene_file(
        dir.path(),
        "blinding_light",
        "\"corner\": [-1, 4, -1], \"edge_u\": [2, 0, 0], \"edge_v\": [0, 0, 2],\n            \"radiance\": [4, 4, 4]",
        "\"corner\": [-100, 4, -100], \"edge_u\": [200, 0, 0], \"edge_v\": [0, 0, 200],\n            \"radiance\": [3e38, 4, 4]",
    );
    let scene = load_scene(&path.to_string_lossy()).unwrap();
    let expected = "the scene's light radiance, colours or sizes overflow 32-bit floats";
    let samples = render_samples(&scene, &FILM, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(samples.contains(expected), "{samples}");
    let image = render_image(&scene, &FILM, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(image.contains(expected), "{image}");
}

#[test]
fn shadow_light_fields_need_a_rectangular_light() {
    let dir = tempfile::tempdir().unwrap();
    let path = scene_file(
        dir.path(),
        "slanted_light",
        "\"edge_v\": [0, 0, 2]",
        "\"edge_v\": [1, 0, 2]",
    );
    let scene = load_scene(&path.to_string_lossy()).unwrap();
    let grid = ShadowOptions {
        width: 4,
        height: 4,
        spp: 1,
    };
    let error = render_shadowed(&scene, &FILM, &grid, &|_| {})
        .expect_err("a slanted light was accepted")
        .to_string();
    assert!(
        error.contains("the scene's light cannot cast a shadow light field")
            && error.contains("perpendicular"),
        "{error}"
    );
}
