//! Image error metrics: MSE, PSNR, relMSE, SSIM and per-tile MSE.
//!
//! Every metric takes `(test, reference)`, refuses images of different or zero size, and
//! accumulates in f64 in a fixed order, so results do not depend on the thread count.

use crate::error::{Error, Result};
use crate::image::Image;
use rayon::prelude::*;

/// Mean of the squared differences over all pixels and channels, on unclipped values.
pub fn mse(test: &Image, reference: &Image) -> Result<f64> {
    check_sizes(test, reference)?;
    Ok(mean_over_channels(test, reference, |a, b| {
        (a - b) * (a - b)
    }))
}

/// Peak signal-to-noise ratio in dB: values clipped to [0, 1], peak 1, MSE over all
/// channels. Identical images (after clipping) give `f64::INFINITY`.
pub fn psnr(test: &Image, reference: &Image) -> Result<f64> {
    check_sizes(test, reference)?;
    let clipped_mse = mean_over_channels(test, reference, |a, b| {
        let d = clip01(a) - clip01(b);
        d * d
    });
    Ok(psnr_from_mse(clipped_mse))
}

/// PSNR in dB for a peak of 1 from an MSE; zero error gives `f64::INFINITY`.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse == 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Relative MSE: the mean of `(a - b)^2 / (b^2 + 0.01)` over all pixels and channels, with
/// `a` the test and `b` the reference value, unclipped. The 0.01 keeps dark pixels from
/// dominating.
pub fn relmse(test: &Image, reference: &Image) -> Result<f64> {
    check_sizes(test, reference)?;
    Ok(mean_over_channels(test, reference, |a, b| {
        (a - b) * (a - b) / (b * b + 0.01)
    }))
}

/// Side of the SSIM window in pixels.
pub const SSIM_WINDOW: u32 = 11;
const SSIM_SIGMA: f64 = 1.5;
const SSIM_C1: f64 = 0.01 * 0.01;
const SSIM_C2: f64 = 0.03 * 0.03;
/// Output rows of the SSIM map computed together by one task.
const SSIM_BAND_ROWS: usize = 32;

/// Structural similarity (Wang et al. 2004): 11x11 Gaussian window with sigma 1.5, K1 0.01,
/// K2 0.03, dynamic range 1, on values clipped to [0, 1]. The SSIM map is evaluated where the
/// window fits inside the image (no padding, as in the authors' reference code), averaged per
/// channel, and the three channel means are averaged. Images smaller than the window are
/// refused.
pub fn ssim(test: &Image, reference: &Image) -> Result<f64> {
    check_sizes(test, reference)?;
    if test.width < SSIM_WINDOW || test.height < SSIM_WINDOW {
        return Err(Error::Invalid(format!(
            "SSIM needs images of at least {SSIM_WINDOW}x{SSIM_WINDOW} pixels, got {}x{}",
            test.width, test.height
        )));
    }
    let weights = gaussian_weights();
    let total: f64 = (0..3)
        .map(|c| {
            let (a, b) = (channel(test, c), channel(reference, c));
            ssim_channel(&a, &b, test.width as usize, test.height as usize, &weights)
        })
        .sum();
    Ok(total / 3.0)
}

/// One tile of a [`tile_mse`] partition.
#[derive(Clone, Debug, PartialEq)]
pub struct TileError {
    /// Left column of the tile.
    pub x0: u32,
    /// Top row of the tile.
    pub y0: u32,
    /// Tile width (smaller than the tile size at the right edge).
    pub width: u32,
    /// Tile height (smaller than the tile size at the bottom edge).
    pub height: u32,
    /// Unclipped MSE over the tile's pixels and channels.
    pub mse: f64,
}

/// MSE of each `tile` x `tile` square of the image, row-major from the top-left; tiles at
/// the right and bottom edges are partial. Shows where the error of an image lies.
pub fn tile_mse(test: &Image, reference: &Image, tile: u32) -> Result<Vec<TileError>> {
    check_sizes(test, reference)?;
    if tile == 0 {
        return Err(Error::Invalid("tile size must be positive".into()));
    }
    let origins: Vec<(u32, u32)> = (0..test.height)
        .step_by(tile as usize)
        .flat_map(|y0| {
            (0..test.width)
                .step_by(tile as usize)
                .map(move |x0| (x0, y0))
        })
        .collect();
    Ok(origins
        .into_par_iter()
        .map(|(x0, y0)| {
            let width = tile.min(test.width - x0);
            let height = tile.min(test.height - y0);
            let a = test.crop(x0, y0, width, height);
            let b = reference.crop(x0, y0, width, height);
            TileError {
                x0,
                y0,
                width,
                height,
                mse: mean_over_channels(&a, &b, |a, b| (a - b) * (a - b)),
            }
        })
        .collect())
}

fn check_sizes(test: &Image, reference: &Image) -> Result<()> {
    if (test.width, test.height) != (reference.width, reference.height) {
        return Err(Error::Invalid(format!(
            "image sizes differ: test is {}x{}, reference is {}x{}",
            test.width, test.height, reference.width, reference.height
        )));
    }
    if test.pixels.is_empty() {
        return Err(Error::Invalid("cannot compare empty images".into()));
    }
    Ok(())
}

fn clip01(v: f64) -> f64 {
    v.clamp(0.0, 1.0)
}

/// Mean of `f(test, reference)` over every channel value, summed row by row in order.
fn mean_over_channels(test: &Image, reference: &Image, f: impl Fn(f64, f64) -> f64 + Sync) -> f64 {
    let width = test.width as usize;
    let row_sums: Vec<f64> = test
        .pixels
        .par_chunks(width)
        .zip(reference.pixels.par_chunks(width))
        .map(|(a, b)| {
            a.iter()
                .flatten()
                .zip(b.iter().flatten())
                .map(|(&a, &b)| f(a as f64, b as f64))
                .sum()
        })
        .collect();
    row_sums.iter().sum::<f64>() / (test.pixels.len() * 3) as f64
}

fn gaussian_weights() -> [f64; SSIM_WINDOW as usize] {
    let radius = (SSIM_WINDOW / 2) as f64;
    let mut weights = [0.0; SSIM_WINDOW as usize];
    for (i, w) in weights.iter_mut().enumerate() {
        let d = i as f64 - radius;
        *w = (-d * d / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp();
    }
    let sum: f64 = weights.iter().sum();
    weights.map(|w| w / sum)
}

/// One channel of an image, clipped to [0, 1].
fn channel(image: &Image, c: usize) -> Vec<f64> {
    image.pixels.iter().map(|p| clip01(p[c] as f64)).collect()
}

/// The five windowed moments SSIM needs: E[a], E[b], E[a^2], E[b^2], E[ab].
type Moments = [f64; 5];

/// Mean SSIM of one `width` x `height` channel. The map is computed in bands of
/// rows; band sums are added in order so the result does not depend on scheduling.
fn ssim_channel(a: &[f64], b: &[f64], width: usize, height: usize, weights: &[f64]) -> f64 {
    let window = weights.len();
    let out_width = width - window + 1;
    let out_height = height - window + 1;
    let bands: Vec<f64> = (0..out_height)
        .step_by(SSIM_BAND_ROWS)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|first| {
            let rows = SSIM_BAND_ROWS.min(out_height - first);
            // Horizontal pass over the input rows this band's windows touch.
            let filtered: Vec<Moments> = (first..first + rows + window - 1)
                .flat_map(|y| {
                    let a = &a[y * width..][..width];
                    let b = &b[y * width..][..width];
                    (0..out_width).map(move |x| windowed_moments(a, b, x, weights))
                })
                .collect();
            (0..rows)
                .map(|r| {
                    (0..out_width)
                        .map(|x| {
                            let mut m = [0.0; 5];
                            for (k, w) in weights.iter().enumerate() {
                                let row = &filtered[(r + k) * out_width + x];
                                for (acc, v) in m.iter_mut().zip(row) {
                                    *acc += w * v;
                                }
                            }
                            ssim_from_moments(&m)
                        })
                        .sum::<f64>()
                })
                .sum::<f64>()
        })
        .collect();
    bands.iter().sum::<f64>() / (out_width * out_height) as f64
}

fn windowed_moments(a: &[f64], b: &[f64], x: usize, weights: &[f64]) -> Moments {
    let mut m = [0.0; 5];
    for (k, w) in weights.iter().enumerate() {
        let (p, q) = (a[x + k], b[x + k]);
        m[0] += w * p;
        m[1] += w * q;
        m[2] += w * p * p;
        m[3] += w * q * q;
        m[4] += w * p * q;
    }
    m
}

fn ssim_from_moments(m: &Moments) -> f64 {
    let (mu_a, mu_b) = (m[0], m[1]);
    let var_a = m[2] - mu_a * mu_a;
    let var_b = m[3] - mu_b * mu_b;
    let cov = m[4] - mu_a * mu_b;
    ((2.0 * mu_a * mu_b + SSIM_C1) * (2.0 * cov + SSIM_C2))
        / ((mu_a * mu_a + mu_b * mu_b + SSIM_C1) * (var_a + var_b + SSIM_C2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_weights_are_normalised_and_symmetric() {
        let w = gaussian_weights();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(w.iter().eq(w.iter().rev()));
        assert!(w[5] > w[4] && w[4] > w[0]);
    }

    #[test]
    fn psnr_from_zero_mse_is_infinite() {
        assert_eq!(psnr_from_mse(0.0), f64::INFINITY);
        assert!((psnr_from_mse(0.01) - 20.0).abs() < 1e-12);
    }
}
