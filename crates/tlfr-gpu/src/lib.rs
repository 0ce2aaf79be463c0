//! Temporal light field reconstruction on the GPU.
//!
//! The CPU back end of [`tlfr_core`] and this one read one description of the work
//! ([`tlfr_core::recon::work`]): the part of the hierarchy a tile of pixels can reach,
//! flattened, the samples in structure-of-arrays planes, the sharp samples of its pixels and
//! the constants. This crate uploads those arrays and reconstructs every location of the tile
//! in a wgpu compute shader (`recon.wgsl`, WGSL), one location per invocation, with the
//! per-location query of [`tlfr_core::recon::location`] (gather through the hierarchy,
//! apparent surfaces, coverage, filter) in the same arithmetic, so that a location finds the
//! same samples as on the CPU and the images agree. Each pixel's locations are summed in a
//! fixed order (no floating-point atomics), so the image does not depend on the GPU's
//! scheduling; the blend with box integration runs on the CPU, as for the CPU back end
//! ([`tlfr_core::recon::Reconstructor::finish`]).
//!
//! A location's hits live in the invocation's private memory; the rare one with more hits
//! than fit is queued and reconstructed on the CPU, so every location's value is the
//! method's whatever its number of hits. Images larger than the
//! device's buffers are reconstructed in tiles, each with the samples of a guard band of the
//! largest gather radius around it.
//!
//! [`Gpu::open`] picks the device ([`DeviceChoice`]); [`Gpu::reconstruct`] and
//! [`Gpu::reconstruct_shadowed`] reconstruct.

pub mod device;
pub mod recon;
pub mod shadow;

pub use device::{DeviceChoice, Gpu};
pub use recon::{GpuSettings, GpuStats};

/// Why a GPU reconstruction could not run.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter fit for compute shaders was found.
    #[error(
        "no GPU adapter found: looked through wgpu's {backends} backends{}; adapters found: {}",
        if *software { "" } else { " for a hardware GPU (CPU software rasterisers are used only with --device gpu)" },
        if found.is_empty() { "none (is a Vulkan driver installed? e.g. Debian's mesa-vulkan-drivers)".to_string() } else { found.join(", ") }
    )]
    NoAdapter {
        /// The backends looked through.
        backends: String,
        /// The adapters found, usable or not.
        found: Vec<String>,
        /// Whether software rasterisers were acceptable.
        software: bool,
    },
    /// The device failed or refused the work.
    #[error("GPU device error: {0}")]
    Device(String),
    /// The work does not fit the device.
    #[error("the reconstruction does not fit the GPU: {0}")]
    TooLarge(String),
    /// The input or the options are invalid.
    #[error(transparent)]
    Core(#[from] tlfr_core::Error),
}
