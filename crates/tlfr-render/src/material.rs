//! Lambertian materials.

use crate::texture::{Texture, TextureDesc};
use serde::{Deserialize, Serialize};

/// A named Lambertian material as a scene file describes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    /// Name that objects refer to.
    pub name: String,
    /// Diffuse reflectance.
    pub albedo: TextureDesc,
}

/// A material ready for shading.
#[derive(Clone, Debug)]
pub struct Material {
    /// Diffuse reflectance texture.
    pub albedo: Texture,
}
