//! tlfr-core: sample buffers, their formats, the camera model, reconstruction and metrics.
//!
//! The core never depends on a renderer: reconstruction sees only a [`SampleBuffer`] and the
//! camera constants it carries.

pub mod box_filter;
pub mod camera;
pub mod check;
pub mod error;
pub mod files;
pub mod format;
pub mod image;
pub mod metrics;
pub mod out_of_core;
pub mod recon;
pub mod refocus;
pub mod sample;
pub mod sampling;
pub mod shadow;
pub mod tent_filter;

pub use camera::{Camera, CocCoefficients, MotionModel, PixelWindow, Refocus, ThinLens};
pub use error::{Error, Result};
pub use image::Image;
pub use sample::{Channel, Sample, SampleBuffer};
