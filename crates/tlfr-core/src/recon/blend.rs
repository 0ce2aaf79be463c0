//! The last steps of dense reconstruction: each pixel's reconstruction combined with box
//! integration of the same samples, which is noisier but unbiased.
//!
//! First a blend by inverse-variance weights. The two are estimates of the same pixel
//! integral whose errors are nearly independent: the reconstruction's comes mostly from
//! integrating its locations (the pattern, not the samples, at 64 spp and more), box
//! integration's from where the pixel's own samples fell. Their correlation on `chairs` and
//! `butterflies` at 64 spp is 0.1, and a fixed fifth of box lowers the error there by 19%.
//! Each pixel's two variances (of the mean of its locations, of the mean of its samples) are
//! too noisy to weight it alone (with 4 samples a pixel whose samples agree would take its box
//! value whole), so the weights come from their means over a window of pixels around it.
//!
//! Then a correction of the reconstruction's local bias (the filter's, and the choice of the
//! visible surface among layers of similar depth): the mean difference between box and the
//! reconstruction over a few pixels estimates it, with box's noise over that many pixels, and
//! the estimate is kept in the proportion by which it stands out of that noise (James-Stein
//! shrinkage), so where box cannot tell, nothing changes.

use crate::box_filter::BoxMoment;
use crate::image::Image;

/// Half-width in pixels of the window whose mean variances weight a pixel: 17x17 pixels
/// (4 gave nearly the same; per pixel, 4 spp inputs came out 2.6x worse).
pub const WINDOW_RADIUS: usize = 8;

/// Half-width in pixels of the window over which box's difference from the reconstruction
/// estimates the reconstruction's bias: 7x7 pixels (9x9 was within 2%, 5x5 worse at 4 spp).
pub const BIAS_RADIUS: usize = 3;

/// Half-width in pixels of the window over which the bias estimate's size and its noise are
/// compared to decide how much of it to keep: 5x5 pixels.
pub const SHRINK_RADIUS: usize = 2;

/// Combines each pixel of `image` (the reconstruction) with its box estimate `boxes`, given
/// the variance of the reconstruction's mean at each pixel, `variances`: the blend, then the
/// correction of the local bias, both reading one summed-area table of box's variances.
pub fn combine_with_box(image: &mut Image, variances: &[f32], boxes: &[BoxMoment]) {
    let box_variances: Vec<f32> = boxes.iter().map(|b| b.variance).collect();
    let table = SummedArea::new(&box_variances, image.width as usize, image.height as usize);
    drop(box_variances);
    blend_with_box(image, variances, boxes, &table);
    correct_bias(image, boxes, &table);
}

/// Blends each pixel of `image` with its box estimate `boxes` (`box_variances` the table of
/// their variances), given the variance of the reconstruction's mean at each pixel,
/// `variances`: weight
/// `V / (V + B)` for box, with `V` and `B` the means of the reconstruction's and box's
/// variances over the [`WINDOW_RADIUS`] window (box's over the pixels with at least two
/// samples). A pixel of fewer than two samples stays as it is: its box value's variance is
/// unknown, and without samples that value is black.
fn blend_with_box(
    image: &mut Image,
    variances: &[f32],
    boxes: &[BoxMoment],
    box_variances: &SummedArea,
) {
    let (width, height) = (image.width as usize, image.height as usize);
    let recon = local_means(variances, width, height, WINDOW_RADIUS);
    let boxed = box_variances.map_windows(WINDOW_RADIUS, window_mean);
    for (i, pixel) in image.pixels.iter_mut().enumerate() {
        let weight = box_weight(recon[i], boxed[i]);
        if weight > 0.0 && boxes[i].variance.is_finite() {
            let mean = boxes[i].mean;
            *pixel = [0, 1, 2].map(|c| (1.0 - weight) * pixel[c] + weight * mean[c]);
        }
    }
}

/// Adds to each pixel of `image` the part of its estimated bias that stands out of box's
/// noise: `keep * d`, with `d` the mean of `box - image` over the [`BIAS_RADIUS`] window (over
/// the pixels with a box variance), `n` the variance of that mean (their box variances summed,
/// over their count squared) and `keep = max(0, 1 - n / |d|^2)` (`|d|^2` the mean over the
/// channels of `d^2`), `n` and `|d|^2` averaged over the
/// [`SHRINK_RADIUS`] window first (`box_variances` the table of the boxes' variances).
/// Pixels whose windows hold no box variance stay as they are.
fn correct_bias(image: &mut Image, boxes: &[BoxMoment], box_variances: &SummedArea) {
    let (width, height) = (image.width as usize, image.height as usize);
    let bias = local_bias(image, boxes);
    // The variance of each pixel's bias estimate that box's noise alone would give.
    let noise = box_variances.map_windows(BIAS_RADIUS, mean_variance);
    let noise = local_means(&noise, width, height, SHRINK_RADIUS);
    let size: Vec<f32> = (0..image.pixels.len())
        .map(|i| bias.iter().map(|d| d[i] * d[i]).sum::<f32>() / 3.0)
        .collect();
    let size = local_means(&size, width, height, SHRINK_RADIUS);
    for (i, pixel) in image.pixels.iter_mut().enumerate() {
        // The averaged size and noise can be known next to pixels whose own windows hold no
        // box variance; those have no bias estimate.
        let keep = kept_fraction(size[i], noise[i]);
        if keep > 0.0 && bias[0][i].is_finite() {
            for (c, value) in pixel.iter_mut().enumerate() {
                *value += keep * bias[c][i];
            }
        }
    }
}

/// Per channel, the mean of `box - image` over the [`BIAS_RADIUS`] window around each pixel,
/// over the pixels with a box variance (infinite where there are none).
fn local_bias(image: &Image, boxes: &[BoxMoment]) -> [Vec<f32>; 3] {
    let (width, height) = (image.width as usize, image.height as usize);
    [0, 1, 2].map(|c| {
        let differences: Vec<f32> = (image.pixels.iter().zip(boxes))
            .map(|(pixel, b)| {
                if b.variance.is_finite() {
                    b.mean[c] - pixel[c]
                } else {
                    f32::INFINITY
                }
            })
            .collect();
        local_means(&differences, width, height, BIAS_RADIUS)
    })
}

/// The variance of the mean of `count` independent estimates whose variances sum to `sum`;
/// infinite without any.
fn mean_variance(sum: f64, count: u32) -> f32 {
    if count > 0 {
        (sum / (count as f64).powi(2)) as f32
    } else {
        f32::INFINITY
    }
}

/// The James-Stein fraction of an estimate of mean square `size` with noise variance `noise`
/// that is kept: `1 - noise / size`, within [0, 1]; 0 when either is unknown.
fn kept_fraction(size: f32, noise: f32) -> f32 {
    if size.is_finite() && noise.is_finite() && size > 0.0 {
        (1.0 - noise / size).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The inverse-variance weight of box given the two variances; 0 when box's is unknown
/// (infinite) or the reconstruction's is 0.
fn box_weight(recon: f32, boxed: f32) -> f32 {
    if recon > 0.0 && boxed.is_finite() {
        recon / (recon + boxed)
    } else {
        0.0
    }
}

/// The mean of the finite values of `values` (row-major, `width` x `height`) over the
/// `(2 radius + 1)^2` window around each pixel, clipped to the image; infinite where the
/// window holds none.
fn local_means(values: &[f32], width: usize, height: usize, radius: usize) -> Vec<f32> {
    SummedArea::new(values, width, height).map_windows(radius, window_mean)
}

/// The mean of `count` values summing to `sum`; infinite without any.
fn window_mean(sum: f64, count: u32) -> f32 {
    if count > 0 {
        (sum / count as f64) as f32
    } else {
        f32::INFINITY
    }
}

/// Summed-area tables of the finite values of an image and of their count, so that the cost
/// of a window's sum does not depend on its size.
///
/// A window's sum is a difference of sums over much of the image, which rounding leaves a
/// little off: where the values are all 0 (a flat region, every sample of its pixels alike)
/// it can come out just below 0. Windows of a table of non-negative values (variances) are
/// therefore never given a negative sum, which would make a weight `V / (V + B)` leave
/// [0, 1] or divide 0 by 0.
struct SummedArea {
    width: usize,
    height: usize,
    sums: Vec<f64>,
    counts: Vec<u32>,
    nonnegative: bool,
}

impl SummedArea {
    /// The tables of `values`, row-major, `width` x `height`.
    fn new(values: &[f32], width: usize, height: usize) -> SummedArea {
        let stride = width + 1;
        let mut sums = vec![0.0f64; stride * (height + 1)];
        let mut counts = vec![0u32; stride * (height + 1)];
        for y in 0..height {
            let (mut row_sum, mut row_count) = (0.0f64, 0u32);
            for x in 0..width {
                let v = values[y * width + x];
                if v.is_finite() {
                    row_sum += v as f64;
                    row_count += 1;
                }
                let at = (y + 1) * stride + x + 1;
                sums[at] = sums[at - stride] + row_sum;
                counts[at] = counts[at - stride] + row_count;
            }
        }
        SummedArea {
            width,
            height,
            sums,
            counts,
            nonnegative: values.iter().filter(|v| v.is_finite()).all(|v| *v >= 0.0),
        }
    }

    /// `f(sum, count)` of the finite values over the `(2 radius + 1)^2` window around each
    /// pixel, clipped to the image, in row-major order.
    fn map_windows(&self, radius: usize, f: impl Fn(f64, u32) -> f32) -> Vec<f32> {
        let stride = self.width + 1;
        let mut out = Vec::with_capacity(self.width * self.height);
        for y in 0..self.height {
            let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(self.height));
            for x in 0..self.width {
                let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(self.width));
                let (a, b, c, d) = (
                    y0 * stride + x0,
                    y0 * stride + x1,
                    y1 * stride + x0,
                    y1 * stride + x1,
                );
                let sum = self.sums[d] - self.sums[b] - self.sums[c] + self.sums[a];
                let sum = if self.nonnegative { sum.max(0.0) } else { sum };
                let count = self.counts[d] + self.counts[a] - self.counts[b] - self.counts[c];
                out.push(f(sum, count));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{bits_to_unit, hash_words};

    #[test]
    fn local_means_skip_unknown_values() {
        let inf = f32::INFINITY;
        let values = [1.0, 3.0, inf, inf, 5.0, inf];
        assert_eq!(local_means(&values, 3, 2, 0), values.to_vec());
        let wide = local_means(&values, 3, 2, 1);
        assert_eq!(wide, vec![3.0, 3.0, 4.0, 3.0, 3.0, 4.0]);
        assert_eq!(local_means(&[inf; 4], 2, 2, 5), vec![inf; 4]);
    }

    fn table(boxes: &[BoxMoment], width: usize, height: usize) -> SummedArea {
        let variances: Vec<f32> = boxes.iter().map(|b| b.variance).collect();
        SummedArea::new(&variances, width, height)
    }

    fn blend(image: &mut Image, variances: &[f32], boxes: &[BoxMoment]) {
        let box_variances = table(boxes, image.width as usize, image.height as usize);
        blend_with_box(image, variances, boxes, &box_variances);
    }

    fn correct(image: &mut Image, boxes: &[BoxMoment]) {
        let box_variances = table(boxes, image.width as usize, image.height as usize);
        correct_bias(image, boxes, &box_variances);
    }

    #[test]
    fn weights_follow_the_variances() {
        let mut image = Image::new(2, 1);
        image.pixels = vec![[1.0; 3], [1.0; 3]];
        let boxes = [
            BoxMoment {
                mean: [0.0; 3],
                variance: 3.0,
            },
            BoxMoment {
                mean: [0.0; 3],
                variance: 3.0,
            },
        ];
        // Reconstruction variance 1 against box's 3: a quarter of box.
        blend(&mut image, &[1.0, 1.0], &boxes);
        assert_eq!(image.pixels, vec![[0.75; 3], [0.75; 3]]);
    }

    #[test]
    fn pixels_without_a_box_variance_or_any_spread_stay_as_they_are() {
        let mut image = Image::new(2, 1);
        image.pixels = vec![[1.0; 3], [0.5; 3]];
        let single = BoxMoment {
            mean: [0.0; 3],
            variance: f32::INFINITY,
        };
        blend(&mut image, &[1.0, 1.0], &[single, single]);
        assert_eq!(image.pixels, vec![[1.0; 3], [0.5; 3]]);
        let known = BoxMoment {
            mean: [0.0; 3],
            variance: 1.0,
        };
        blend(&mut image, &[0.0, 0.0], &[known, known]);
        assert_eq!(image.pixels, vec![[1.0; 3], [0.5; 3]]);
        // A pixel without samples (black box value) beside one with a known variance.
        let empty = BoxMoment {
            mean: [0.0; 3],
            variance: f32::INFINITY,
        };
        blend(&mut image, &[1.0, 1.0], &[known, empty]);
        assert_eq!(image.pixels[1], [0.5; 3]);
        assert_ne!(image.pixels[0], [1.0; 3]);
    }

    fn uniform_boxes(count: usize, mean: f32, variance: f32) -> Vec<BoxMoment> {
        vec![
            BoxMoment {
                mean: [mean; 3],
                variance,
            };
            count
        ]
    }

    #[test]
    fn a_bias_that_stands_out_of_box_noise_is_corrected() {
        let mut image = Image::new(20, 12);
        image.pixels = vec![[0.5; 3]; 240];
        // Box 0.1 above everywhere, its noise over a 7x7 window 1e-4 / 49: kept nearly whole.
        correct(&mut image, &uniform_boxes(240, 0.6, 1e-4));
        for p in &image.pixels {
            assert!((p[0] - 0.6).abs() < 1e-4, "{p:?}");
        }
    }

    #[test]
    fn a_difference_within_box_noise_changes_nothing() {
        let mut image = Image::new(20, 12);
        image.pixels = vec![[0.5; 3]; 240];
        correct(&mut image, &uniform_boxes(240, 0.6, 49.0));
        assert_eq!(image.pixels, vec![[0.5; 3]; 240]);
        // Without any box variance (one sample per pixel) box's noise is unknown.
        correct(&mut image, &uniform_boxes(240, 0.6, f32::INFINITY));
        assert_eq!(image.pixels, vec![[0.5; 3]; 240]);
    }

    #[test]
    fn pixels_far_from_any_box_variance_keep_their_value_beside_corrected_ones() {
        // Columns 0..12 hold one sample per pixel (no variance), 12..24 a biased box.
        let (width, height) = (24, 8);
        let mut image = Image::new(width, height);
        image.pixels = vec![[0.5; 3]; 192];
        let boxes: Vec<BoxMoment> = (0..192)
            .map(|i| BoxMoment {
                mean: [0.6; 3],
                variance: if i % 24 < 12 { f32::INFINITY } else { 1e-4 },
            })
            .collect();
        correct(&mut image, &boxes);
        for (i, p) in image.pixels.iter().enumerate() {
            assert!(p[0].is_finite(), "pixel {i}");
            if i % 24 < 12 - BIAS_RADIUS {
                assert_eq!(p[0], 0.5, "pixel {i}");
            }
            if i % 24 >= 12 + SHRINK_RADIUS {
                assert!((p[0] - 0.6).abs() < 1e-3, "pixel {i}: {}", p[0]);
            }
        }
    }

    #[test]
    fn window_sums_count_only_finite_values() {
        let inf = f32::INFINITY;
        let table = SummedArea::new(&[1.0, inf, 2.0, 4.0], 2, 2);
        let sums = table.map_windows(1, |sum, count| sum as f32 * 10.0 + count as f32);
        assert_eq!(sums, vec![73.0; 4]);
        assert_eq!(mean_variance(8.0, 2), 2.0);
        assert_eq!(mean_variance(0.0, 0), inf);
        assert_eq!(kept_fraction(4.0, 1.0), 0.75);
        assert_eq!(kept_fraction(1.0, 4.0), 0.0);
        assert_eq!(kept_fraction(inf, 1.0), 0.0);
    }

    /// Variances over a large image, spread over decades where the image is busy and 0 in a
    /// flat region below and right of it (every sample of its pixels alike), as in a
    /// 1920x1080, 64-spp render of a checkered wall. The window sums over the flat region
    /// difference sums over most of the image; unclamped, rounding made some just below 0,
    /// and the blend's weight `V / (V + B)` then left [0, 1] or was 0 / 0, a black pixel.
    #[test]
    fn window_sums_of_variances_are_never_negative() {
        let (width, height) = (1920usize, 1080usize);
        let flat = |x: usize, y: usize| x >= width / 2 && y >= height / 2;
        let variances: Vec<f32> = (0..width * height)
            .map(|i| {
                let random = bits_to_unit(hash_words(&[i as u32]));
                let v = 10f32.powf(-6.0 + 5.0 * random);
                if flat(i % width, i / width) {
                    0.0
                } else {
                    v
                }
            })
            .collect();
        let table = SummedArea::new(&variances, width, height);
        let means = table.map_windows(WINDOW_RADIUS, window_mean);
        let negative = means.iter().filter(|m| **m < 0.0).count();
        assert_eq!(negative, 0, "{negative} window means below 0");
        let weights_outside = means
            .iter()
            .filter(|&&b| !(0.0..=1.0).contains(&box_weight(1e-17, b)))
            .count();
        assert_eq!(weights_outside, 0);
    }
}
