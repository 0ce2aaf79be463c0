//! Wavefront OBJ meshes (through `tobj`).

use crate::error::RenderError;
use crate::geometry::MeshData;
use crate::math::Vec3;
use std::path::Path;

/// Loads every model of an OBJ file into one mesh (triangulated, texture coordinates kept
/// where present).
pub fn load_obj(path: &Path) -> Result<MeshData, RenderError> {
    tlfr_core::files::check_input(path)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(path, &options).map_err(|e| RenderError::Parse {
        path: path.to_path_buf(),
        message: format!("cannot read OBJ: {e}"),
    })?;
    let mut mesh = MeshData::default();
    for model in models {
        let m = &model.mesh;
        let base = mesh.positions.len() as u32;
        for (i, p) in m.positions.chunks_exact(3).enumerate() {
            let uv = if m.texcoords.len() >= 2 * (i + 1) {
                [m.texcoords[2 * i], m.texcoords[2 * i + 1]]
            } else {
                [0.0, 0.0]
            };
            mesh.vertex(Vec3::new(p[0], p[1], p[2]), uv);
        }
        for t in m.indices.chunks_exact(3) {
            mesh.triangle(base + t[0], base + t[1], base + t[2]);
        }
    }
    mesh.validate().map_err(|message| RenderError::Parse {
        path: path.to_path_buf(),
        message,
    })?;
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_a_quad_and_rejects_bad_indices() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("quad.obj");
        std::fs::write(&good, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let mesh = load_obj(&good).unwrap();
        assert_eq!(mesh.indices.len(), 2);
        assert_eq!(mesh.positions.len(), 4);
        let bad = dir.path().join("bad.obj");
        std::fs::write(&bad, "v 0 0 0\nf 1 2 9\n").unwrap();
        let err = load_obj(&bad).unwrap_err().to_string();
        assert!(err.contains("bad.obj"), "{err}");
    }
}
