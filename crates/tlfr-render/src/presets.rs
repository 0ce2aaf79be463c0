//! Built-in scenes, each stressing one part of the method, and scene loading by name or path.
//!
//! | preset | stresses |
//! |---|---|
//! | `butterflies` | small in-focus flapping, moving objects before a defocused, finely textured background with foliage |
//! | `chairs` | objects translating and rotating across the frame at several depths, strong defocus |
//! | `foliage` | many thin overlapping leaves, heavily defocused foreground over a sharp background |
//! | `shadows` | static objects casting soft shadows from a large area light on textured ground |
//! | `excavator` | a moving arm on an out-of-focus machine under an area light |

use crate::error::RenderError;
use crate::scene::{parse_scene, Scene};
use std::path::Path;

const PRESETS: [(&str, &str); 5] = [
    ("butterflies", include_str!("../scenes/butterflies.json")),
    ("chairs", include_str!("../scenes/chairs.json")),
    ("foliage", include_str!("../scenes/foliage.json")),
    ("shadows", include_str!("../scenes/shadows.json")),
    ("excavator", include_str!("../scenes/excavator.json")),
];

const NAMES: [&str; 5] = ["butterflies", "chairs", "foliage", "shadows", "excavator"];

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
    if let Some(text) = preset_text(name_or_path) {
        let desc = parse_scene(text, Path::new(name_or_path))?;
        return Scene::build(&desc, Path::new("."));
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
    Scene::build(&desc, path.parent().unwrap_or(Path::new(".")))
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
