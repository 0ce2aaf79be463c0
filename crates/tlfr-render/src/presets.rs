//! Built-in scenes, each stressing one part of the method, and scene loading by name or path.
//!
//! | preset | stresses |
//! |---|---|
//! | `butterflies` | small in-focus flapping, moving objects before a defocused, finely textured background with foliage |
//! | `chairs` | objects translating and rotating across the frame at several depths, strong defocus |
//! | `foliage` | many thin overlapping leaves, heavily defocused foreground over a sharp background |
//! | `shadows` | static objects casting soft shadows from a large area light on textured ground |
//! | `excavator` | a moving arm on an out-of-focus machine under an area light |
//! | `defocus_spheres` | small in-focus spheres over a far, finely textured wall 10 px out of focus, with strongly defocused spheres nearer and farther |
//! | `defocus_pebbles` | two rows of small in-focus spheres over a fine checker 12 px out of focus, with defocused spheres in front and behind |
//! | `texture_checker` | pinhole camera, fast-moving objects over a static 8 px checkerboard and a ground of wavy stripes |
//! | `texture_waves` | pinhole camera, chairs and a ball moving fast over a ground of wavy stripes, a checkered block |
//! | `dof_motion_toys` | moderate defocus and motion together: toys moving and turning on a checkered floor |
//!
//! More scenes of the kinds of the last five, kept apart to check that what was tuned on the
//! presets holds elsewhere, are scene files under `scenes/held_out/` (not built in).

use crate::error::RenderError;
use crate::scene::{parse_scene, Scene};
use std::path::Path;

const PRESETS: [(&str, &str); 10] = [
    ("butterflies", include_str!("../scenes/butterflies.json")),
    ("chairs", include_str!("../scenes/chairs.json")),
    ("foliage", include_str!("../scenes/foliage.json")),
    ("shadows", include_str!("../scenes/shadows.json")),
    ("excavator", include_str!("../scenes/excavator.json")),
    (
        "defocus_spheres",
        include_str!("../scenes/defocus_spheres.json"),
    ),
    (
        "defocus_pebbles",
        include_str!("../scenes/defocus_pebbles.json"),
    ),
    (
        "texture_checker",
        include_str!("../scenes/texture_checker.json"),
    ),
    (
        "texture_waves",
        include_str!("../scenes/texture_waves.json"),
    ),
    (
        "dof_motion_toys",
        include_str!("../scenes/dof_motion_toys.json"),
    ),
];

const NAMES: [&str; 10] = [
    "butterflies",
    "chairs",
    "foliage",
    "shadows",
    "excavator",
    "defocus_spheres",
    "defocus_pebbles",
    "texture_checker",
    "texture_waves",
    "dof_motion_toys",
];

/// Names of the built-in scenes.
pub fn preset_names() -> &'static [&'static str] {
    &NAMES
}

/// The JSON text of a built-in scene.
pub fn preset_text(name: &str) -> Option<&'static str> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// Loads a built-in scene by name, or else a JSON scene file by path.
pub fn load_scene(name_or_path: &str) -> Result<Scene, RenderError> {
    load_scene_frame(name_or_path, 0)
}

/// Loads frame `frame` of a built-in scene or scene file's animation (see
/// [`Scene::build_frame`]).
pub fn load_scene_frame(name_or_path: &str, frame: u32) -> Result<Scene, RenderError> {
    if let Some(text) = preset_text(name_or_path) {
        let desc = parse_scene(text, Path::new(name_or_path))?;
        return Scene::build_frame(&desc, Path::new("."), frame);
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        return Err(RenderError::UnknownScene(
            name_or_path.to_string(),
            NAMES.join(", "),
        ));
    }
    tlfr_core::files::check_input(path)?;
    let text = std::fs::read_to_string(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let desc = parse_scene(&text, path)?;
    Scene::build_frame(&desc, path.parent().unwrap_or(Path::new(".")), frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_loads() {
        for name in preset_names() {
            let scene = load_scene(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(scene.triangle_count() + scene.sphere_count() > 0);
        }
    }

    #[test]
    fn scene_files_load_obj_meshes_relative_to_themselves() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("tri.obj"),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        )
        .unwrap();
        let text = r#"{
            "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y_deg": 40,
                       "focus_distance": 5},
            "materials": [{"name": "m", "albedo": {"type": "constant", "color": [1, 1, 1]}}],
            "objects": [{"shape": {"type": "obj", "path": "tri.obj", "scale": 2},
                         "material": "m"}]
        }"#;
        let path = dir.path().join("scene.json");
        std::fs::write(&path, text).unwrap();
        let scene = load_scene(path.to_str().unwrap()).unwrap();
        assert_eq!(scene.triangle_count(), 1);
        std::fs::write(&path, text.replace("tri.obj", "missing.obj")).unwrap();
        let err = load_scene(path.to_str().unwrap()).unwrap_err().to_string();
        assert!(
            err.contains("object 0") && err.contains("missing.obj"),
            "{err}"
        );
    }

    #[test]
    fn unknown_names_list_the_presets() {
        let err = load_scene("no-such-scene").unwrap_err().to_string();
        assert!(err.contains("butterflies"), "{err}");
    }
}
