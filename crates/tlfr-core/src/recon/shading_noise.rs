//! The shading noise a reconstructed image keeps: each pixel's variance from the noise of
//! its samples' own shading (path tracing, stochastic light sampling), and from how its
//! locations integrate shading (which surface, lit or not, each one sees), not from texture.
//!
//! Reconstruction removes the noise of the distribution effects; a sample's shading noise
//! reaches the pixel as a weighted mean of the samples its locations filter, `sum a_i c_i`.
//! For samples of one surface with independent shading noise of variance `s^2`, that mean's
//! variance is `s^2 sum a_i^2`, and both factors are measured where the colour is filtered
//! (the shading's variance is brought back to the colour's units by the pixel's albedo,
//! which takes the surface's albedo as even around the pixel):
//!
//! - `s^2` is the spread of the samples' *shading* (colour over albedo, so that texture does
//!   not count as noise) over each location's covering surface, with the colour's weights:
//!   a spread over normalised weights `b_i` expects `s^2 (1 - sum b_i^2)`, and each location
//!   adds that factor to the count that divides the pixel's sum;
//! - `sum a_i^2` is the square of the pixel's mean of random signs, one per sample and
//!   channel, filtered like the colour: its expectation is exactly `sum a_i^2`, and its noise
//!   is averaged away over the channels and a few pixels ([`NOISE_WINDOW_RADIUS`]).
//!
//! The locations' part is the variance of the mean of the pixel's locations, as the blend
//! with box estimates it, of the colour over the albedo at each location: where the lens
//! integrates fine texture it stays small, where it integrates a defocused light's edge it
//! does not.
//!
//! A denoiser run after reconstruction may then be kept from changing a pixel by much more
//! than that noise, and one sample's variance `s^2` over the sample count tells how much of
//! box integration's noise is shading noise (`tlfr.reconstruct(..., denoise="oidn")`). On the
//! analytic scene of `tests/features.rs` with shading noise of known size, the measured
//! variance is 1.03 times the variance of the reconstructed colour over 12 draws of the
//! noise (over the whole image).
//!
//! The variances describe the plain mean of the locations, before the blend with box and
//! the lens integral, and the colour of the camera samples: for a buffer with a shadow light
//! field, the unshadowed colour, not the noise of the reconstructed shadows.

use super::blend::{local_means, RECON_VARIANCE_SHARE};
use super::location::Scratch;
use super::shadow::with_radiance;
use super::{Covering, Payload, Reconstructor};
use crate::error::Result;
use crate::image::Image;
use crate::sample::SampleBuffer;
use crate::sampling::hash_words;

/// Albedo below which a sample's shading is taken as its colour over this value, and a
/// pixel's shading variance is brought back to its colour's units by this value: dark
/// surfaces (and emitters without a reflectance, of albedo 0) are not divided into huge
/// shading values, nor is their noise multiplied away.
pub const ALBEDO_FLOOR: f32 = 0.05;

/// Half-width in pixels of the window over which each pixel's variance is averaged: 5x5
/// pixels, so that the relative spread of the random signs' estimate (3 draws per pixel)
/// falls 5-fold.
pub const NOISE_WINDOW_RADIUS: usize = 2;

/// The per-sample quantities the shading noise is filtered from, in the hierarchy's order.
pub struct NoisePayloads {
    shading: Payload,
    squares: Payload,
    signs: Payload,
}

/// What a pixel's locations add up towards its shading noise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseSum {
    /// Sum over locations of the shading's weighted spread, per channel.
    spread: [f64; 3],
    /// Sum over locations of `1 - sum b_i^2`: the multiple of `s^2` the spreads expect.
    spread_scale: f64,
    /// Sum over locations of the filtered random signs, per channel.
    signs: [f64; 3],
    /// Sum over locations of the location's shading (its colour over its albedo), per
    /// channel.
    location_shading: [f64; 3],
    /// Sum over locations of its square, per channel.
    location_shading_squares: [f64; 3],
}

impl NoisePayloads {
    /// Prepares the shading (colour over albedo), its square and the random signs of
    /// `buffer`'s samples for filtering by `colour` (built from `buffer` with `order`).
    pub fn new(
        colour: &Reconstructor,
        order: &[u32],
        buffer: &SampleBuffer,
        albedo: &[f32],
    ) -> Result<NoisePayloads> {
        let shading: Vec<f32> = buffer
            .samples
            .iter()
            .zip(albedo.chunks_exact(3))
            .flat_map(|(s, a)| (0..3).map(move |c| s.radiance[c] / a[c].max(ALBEDO_FLOOR)))
            .collect();
        let squares: Vec<f32> = shading.iter().map(|v| v * v).collect();
        let signs: Vec<f32> = (0..buffer.len() as u32)
            .flat_map(|i| (0..3u32).map(move |c| random_sign(i, c)))
            .collect();
        let payload = |values: &[f32]| colour.payload(order, &with_radiance(buffer, values, None));
        Ok(NoisePayloads {
            shading: payload(&shading)?,
            squares: payload(&squares)?,
            signs: payload(&signs)?,
        })
    }

    /// What location `q`, covered by `covering`, of filtered albedo `albedo`, adds to its
    /// pixel's [`NoiseSum`].
    pub fn location(
        &self,
        colour: &Reconstructor,
        covering: &Covering,
        q: &super::gather::Location,
        scratch: &Scratch,
        albedo: [f64; 3],
    ) -> NoiseSum {
        let filter = |payload: &Payload| colour.filter_payload(payload, covering, q, scratch);
        let (mean, square, signs) = (
            filter(&self.shading),
            filter(&self.squares),
            filter(&self.signs),
        );
        let weight_squares = signs.iter().map(|s| s * s).sum::<f32>() / 3.0;
        let rgb = colour.filter(covering, q, scratch);
        let floor = f64::from(ALBEDO_FLOOR);
        let shading = [0, 1, 2].map(|c| f64::from(rgb[c]) / albedo[c].max(floor));
        NoiseSum {
            spread: [0, 1, 2].map(|c| f64::from((square[c] - mean[c] * mean[c]).max(0.0))),
            spread_scale: f64::from((1.0 - weight_squares).max(0.0)),
            signs: signs.map(f64::from),
            location_shading: shading,
            location_shading_squares: shading.map(|v| v * v),
        }
    }
}

impl NoiseSum {
    /// Adds another location's (or pixel's) sums.
    pub fn add(&mut self, other: &NoiseSum) {
        for c in 0..3 {
            self.spread[c] += other.spread[c];
            self.signs[c] += other.signs[c];
            self.location_shading[c] += other.location_shading[c];
            self.location_shading_squares[c] += other.location_shading_squares[c];
        }
        self.spread_scale += other.spread_scale;
    }

    /// The variance per channel of one sample's shading noise around the pixel, in the
    /// units of its colour, given the pixel's `albedo`.
    fn sample_variance(&self, albedo: [f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|c| {
            let shading = if self.spread_scale > 0.0 {
                self.spread[c] / self.spread_scale
            } else {
                0.0
            };
            let a = f64::from(albedo[c].max(ALBEDO_FLOOR));
            (a * a * shading) as f32
        })
    }

    /// The variance of the mean of the shading of the pixel's `rps` locations, per channel:
    /// their spread over `rps (rps - 1)` (0 for a single location).
    fn locations_variance(&self, rps: u32) -> [f32; 3] {
        if rps < 2 {
            return [0.0; 3];
        }
        let n = f64::from(rps);
        [0, 1, 2].map(|c| {
            let mean = self.location_shading[c] / n;
            let spread = (self.location_shading_squares[c] - n * mean * mean).max(0.0);
            (spread / (n * (n - 1.0))) as f32
        })
    }

    /// `sum a_i^2` over the samples the pixel's `rps` locations filter.
    fn weight_squares(&self, rps: u32) -> f32 {
        let n = f64::from(rps);
        (self.signs.iter().map(|s| (s / n) * (s / n)).sum::<f64>() / 3.0) as f32
    }
}

/// The shading noise around each pixel of an image, per channel, averaged over the
/// [`NOISE_WINDOW_RADIUS`] window.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadingNoise {
    /// Variance of one sample's shading noise, in the units of the colour.
    pub sample: Image,
    /// Variance the reconstructed colour keeps from it.
    pub colour: Image,
    /// Variance of each pixel's mean over its locations of the colour's shading (colour over
    /// albedo, then times the square of the pixel's albedo), in the share
    /// [`RECON_VARIANCE_SHARE`] the blend with box takes. It overlaps [`ShadingNoise::colour`]
    /// a little: locations that filter different samples also differ by their noise.
    pub locations: Image,
}

/// The shading noise of each pixel, from its locations' sums (row-major), its reconstructed
/// `albedo` and `rps`.
pub fn shading_noise(sums: &[NoiseSum], albedo: &Image, rps: u32) -> ShadingNoise {
    let samples: Vec<[f32; 3]> = sums
        .iter()
        .zip(&albedo.pixels)
        .map(|(sum, &a)| sum.sample_variance(a))
        .collect();
    let colours: Vec<[f32; 3]> = sums
        .iter()
        .zip(&samples)
        .map(|(sum, sample)| {
            let weight_squares = sum.weight_squares(rps);
            sample.map(|v| v * weight_squares)
        })
        .collect();
    let locations: Vec<[f32; 3]> = sums
        .iter()
        .zip(&albedo.pixels)
        .map(|(sum, a)| {
            let v = sum.locations_variance(rps);
            [0, 1, 2].map(|c| RECON_VARIANCE_SHARE * v[c] * a[c].max(ALBEDO_FLOOR).powi(2))
        })
        .collect();
    ShadingNoise {
        sample: window_means(&samples, albedo.width, albedo.height),
        colour: window_means(&colours, albedo.width, albedo.height),
        locations: window_means(&locations, albedo.width, albedo.height),
    }
}

/// The image of `variances` (row-major) averaged over the [`NOISE_WINDOW_RADIUS`] window.
fn window_means(variances: &[[f32; 3]], width: u32, height: u32) -> Image {
    let mut image = Image::new(width, height);
    for c in 0..3 {
        let channel: Vec<f32> = variances.iter().map(|v| v[c]).collect();
        let means = local_means(
            &channel,
            width as usize,
            height as usize,
            NOISE_WINDOW_RADIUS,
        );
        for (pixel, mean) in image.pixels.iter_mut().zip(means) {
            pixel[c] = if mean.is_finite() { mean } else { 0.0 };
        }
    }
    image
}

/// Sample `index`'s random sign (+1 or -1) in `channel`.
fn random_sign(index: u32, channel: u32) -> f32 {
    if hash_words(&[index, channel, 0x5167]) & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_signs_are_balanced_and_independent_across_channels() {
        let n = 100_000u32;
        let sum: f32 = (0..n).map(|i| random_sign(i, 0)).sum();
        let product: f32 = (0..n).map(|i| random_sign(i, 0) * random_sign(i, 1)).sum();
        // Both sums of n independent signs: about sqrt(n) = 316.
        assert!(sum.abs() < 1500.0, "{sum}");
        assert!(product.abs() < 1500.0, "{product}");
    }

    #[test]
    fn a_location_of_one_sample_adds_nothing_to_the_spread() {
        // Two locations: one filters 4 equally weighted samples (s^2 0.04, so a spread of
        // 0.04 (1 - 1/4) = 0.03), the other a single sample (no spread, nothing to count).
        let mut sum = NoiseSum::default();
        sum.add(&NoiseSum {
            spread: [0.03; 3],
            spread_scale: 0.75,
            signs: [0.5; 3],
            ..Default::default()
        });
        sum.add(&NoiseSum {
            spread: [0.0; 3],
            spread_scale: 0.0,
            signs: [1.0; 3],
            ..Default::default()
        });
        // s^2 = 0.03 / 0.75 = 0.04, times albedo^2 0.25; sum a^2 from the signs' mean 0.75.
        assert!((sum.sample_variance([0.5; 3])[0] - 0.01).abs() < 1e-8);
        // A dark pixel's shading was divided by the floor, and is brought back by it.
        let floor = ALBEDO_FLOOR * ALBEDO_FLOOR;
        assert!((sum.sample_variance([0.01; 3])[0] - 0.04 * floor).abs() < 1e-9);
        assert!((sum.weight_squares(2) - 0.5625).abs() < 1e-7);
    }

    #[test]
    fn the_locations_variance_is_their_spread_over_n_n_minus_1() {
        let mut sum = NoiseSum::default();
        for value in [1.0, 1.0, 3.0, 3.0] {
            sum.add(&NoiseSum {
                location_shading: [value; 3],
                location_shading_squares: [value * value; 3],
                ..Default::default()
            });
        }
        // Spread 4 over 4 x 3.
        assert!((sum.locations_variance(4)[0] - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(NoiseSum::default().locations_variance(1), [0.0; 3]);
    }

    #[test]
    fn no_spread_means_no_noise() {
        let sum = NoiseSum {
            spread: [0.0; 3],
            spread_scale: 10.0,
            signs: [3.0; 3],
            ..Default::default()
        };
        assert_eq!(sum.sample_variance([1.0; 3]), [0.0; 3]);
        assert_eq!(NoiseSum::default().sample_variance([1.0; 3]), [0.0; 3]);
    }
}
