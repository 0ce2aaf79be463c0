//! One description of the work of a dense reconstruction, for every back end.
//!
//! A back end reconstructs the pixels of a rectangle of the image from:
//!
//! * the part of the hierarchy that the rectangle's locations can reach, flattened
//!   ([`FlatHierarchy`]): the rectangle grown by a guard band of the largest gather radius
//!   (the base radius doubled
//!   [`MAX_DOUBLINGS`](super::location::MAX_DOUBLINGS) times), over the lens and shutter the
//!   locations span; the bounds tests are monotonic in the box, so every location inside
//!   finds exactly the candidates it finds in the whole hierarchy;
//! * the samples of those leaves, in structure-of-arrays layout ([`TileWork::samples`]:
//!   [`SAMPLE_PLANES`] planes of one value per sample slot);
//! * the sharp samples of the rectangle's pixels ([`FlatSharp`]);
//! * the constants ([`Constants`]): gather radius, lens, neighbourhood of the surface
//!   separation, image size, the limits of coverage and the filter;
//! * the locations' pattern ([`Pattern`]), generated where they are reconstructed from
//!   [`pattern::reversed_sobol_tables`](super::pattern::reversed_sobol_tables).
//!
//! The per-location query is [`location`](super::location)'s (gather, surface separation,
//! coverage, filter); each pixel's result is an [`Estimate`] (mean and variance of its
//! locations), and [`Reconstructor::finish`](super::Reconstructor::finish) assembles the
//! image and combines it with box integration ([`blend`](super::blend)) for every back end.
//! The CPU back end ([`dense`](super::dense)) reads the same hierarchy, samples and sharp
//! index in place; the GPU back end uploads these arrays.

use super::hierarchy::{FlatHierarchy, QueryBox};
use super::pattern::Pattern;
use super::sharp::FlatSharp;
use super::surfaces::Neighbourhood;
use crate::camera::PixelWindow;

pub use super::dense::Estimate;

/// Planes of [`TileWork::samples`]: `hx, hy, hw` (homogeneous pinhole position at
/// mid-shutter, see [`Prepared`](super::preprocess::Prepared)), `vx, vy, vw` (its motion over
/// the shutter) and the radiance `r, g, b`.
pub const SAMPLE_PLANES: usize = 9;

/// The constants of a reconstruction, the same for every pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constants {
    /// Base gather radius in pixels.
    pub radius: f32,
    /// Circle-of-confusion coefficients `(c0, c1)`.
    pub coc: (f32, f32),
    /// Neighbourhood of the surface-separation test.
    pub neighbourhood: Neighbourhood,
    /// Image size in pixels (of the whole buffer, whose edges fill the quadrants beyond).
    pub size: (f32, f32),
    /// The pixels reconstructed (the display window, or the whole buffer).
    pub window: PixelWindow,
    /// Regathers at doubled radii before the back-most surface is taken.
    pub max_doublings: u32,
    /// Surfaces of fewer samples merge into the next one back after a regather.
    pub min_surface_samples: u32,
}

impl Constants {
    /// The largest radius a gather reaches.
    pub fn largest_radius(&self) -> f32 {
        self.radius * (1u32 << self.max_doublings) as f32
    }
}

/// Everything a back end reads to reconstruct the pixels of one rectangle.
#[derive(Clone, Debug, PartialEq)]
pub struct TileWork {
    /// The pixels reconstructed.
    pub rect: PixelWindow,
    /// The part of the hierarchy the rectangle's locations can reach.
    pub hierarchy: FlatHierarchy,
    /// [`SAMPLE_PLANES`] planes of `hierarchy.slots.len()` values each (NaN in unused slots).
    pub samples: Vec<f32>,
    /// The sharp samples of the rectangle's pixels.
    pub sharp: FlatSharp,
}

impl TileWork {
    /// Number of sample slots.
    pub fn slots(&self) -> usize {
        self.hierarchy.slots.len()
    }

    /// Bytes a back end uploads for this rectangle.
    pub fn bytes(&self) -> usize {
        4 * (self.hierarchy.nodes.len() + self.hierarchy.leaves.len() + self.samples.len())
            + 4 * self.sharp.offsets.len()
            + 16 * self.sharp.entries.len()
    }
}

/// The hierarchy query covering every gather of every location of `rect` (with `pattern`'s
/// lens points and times) up to `largest_radius`: the rectangle grown by that guard band
/// and the scan's rounding margin.
pub fn tile_reach(rect: PixelWindow, pattern: &Pattern, largest_radius: f32) -> QueryBox {
    let band = largest_radius + 2e-3;
    let (u, v, s) = match pattern.at {
        Some([u, v, t]) => ([u, u], [v, v], [t - 0.5, t - 0.5]),
        None => ([-1.0, 1.0], [-1.0, 1.0], [-0.5, 0.5]),
    };
    QueryBox {
        u,
        v,
        s,
        x: [rect.x as f32 - band, (rect.x + rect.width) as f32 + band],
        y: [rect.y as f32 - band, (rect.y + rect.height) as f32 + band],
    }
}
