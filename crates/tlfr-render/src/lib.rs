//! Built-in distribution ray tracer producing tlfr sample buffers and high-spp references.
//!
//! Scenes (JSON files or built-in presets) hold a static thin-lens camera, Lambertian
//! surfaces with procedural or image textures, one rectangular area light plus ambient sky,
//! and geometry moving linearly over the shutter. Every camera sample stores what the
//! reconstruction needs: depth `w`, lens and time coordinates, the homogeneous pixel-space
//! motion vector and the depth gradient, under the conventions of `tlfr_core` (see
//! [`camera`] for the projection and lens conventions).
//!
//! ```no_run
//! use tlfr_render::{load_scene, render_samples, RenderOptions};
//! let scene = load_scene("butterflies").unwrap();
//! let options = RenderOptions { spp: 16, ..Default::default() };
//! let buffer = render_samples(&scene, &options, &|_| {}).unwrap();
//! assert_eq!(buffer.len(), 320 * 180 * 16);
//! ```

pub mod bvh;
pub mod camera;
pub mod error;
pub mod generators;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod material;
pub mod math;
pub mod obj;
pub mod presets;
pub mod render;
pub mod scene;
pub mod shadow_field;
pub mod texture;

pub use error::RenderError;
pub use integrator::Sampler;
pub use presets::{load_scene, load_scene_frame, preset_names};
pub use render::{pilot_rate, render_image, render_samples, render_to_native, RenderOptions};
pub use scene::{Scene, SceneDesc};
