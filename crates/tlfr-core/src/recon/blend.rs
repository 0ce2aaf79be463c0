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
//! the estimate is kept in the proportion by which it stands out of [`BIAS_NOISE_MARGIN`]
//! times that noise (James-Stein shrinkage), so where box cannot tell, nothing changes.
//!
//! Both variances are estimates, and each errs in a known direction. The spread of a pixel's
//! locations over `rps (rps - 1)` is the variance of their mean for independent locations;
//! the stratified pattern's mean is closer, so the blend takes [`RECON_VARIANCE_SHARE`] of it.
//! The spread of box's samples overstates box's noise where the renderer stratified them;
//! the mean square difference between box and the reconstruction over a window is box's noise
//! plus the reconstruction's error, so box's noise in the bias test is at most that.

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

/// Share of the spread of a pixel's locations over `rps (rps - 1)` that the blend takes as
/// the variance of their mean. The pattern is stratified, so its mean is closer than that of
/// independent locations: where the error is all the locations' integration (strong defocus
/// over fine texture, no bias), it was 0.36 to 0.42 of the full figure.
pub const RECON_VARIANCE_SHARE: f32 = 0.5;

/// How many times its noise a bias estimate's mean square must exceed before any of it is
/// kept. The mean square is itself estimated over few independent windows (the
/// [`SHRINK_RADIUS`] window of [`BIAS_RADIUS`] windows spans about 2.5 of them), so with a
/// margin of 1 pure noise was often taken for a bias: over a finely textured, strongly
/// defocused wall, where box's predicted noise was right within 3% and the true bias 6% of it,
/// the correction cost 1.7 dB at 4 spp.
pub const BIAS_NOISE_MARGIN: f32 = 3.0;

/// Combines each pixel of `image` (the reconstruction) with its box estimate `boxes`, given
/// the variance of the reconstruction's mean at each pixel, `variances`: the blend, by box's
/// variances as its samples give them, then the correction of the local bias, by box's
/// variances bounded by their mean square difference from the reconstruction.
pub fn combine_with_box(image: &mut Image, variances: &[f32], boxes: &[BoxMoment]) {
    let (width, height) = (image.width as usize, image.height as usize);
    let box_variances: Vec<f32> = boxes.iter().map(|b| b.variance).collect();
    let box_means = local_means(&box_variances, width, height, WINDOW_RADIUS);
    drop(box_variances);
    let bounded = bounded_box_variances(image, boxes, &box_means);
    blend_with_box(image, variances, boxes, &box_means);
    drop(box_means);
    correct_bias(image, boxes, &SummedArea::new(&bounded, width, height));
}

/// Each pixel's box variance, scaled down where box's mean square difference from the
/// reconstruction `image` over the [`WINDOW_RADIUS`] window is below the window's mean box
/// variance (`box_means`, over the pixels with a box variance): that difference is box's
/// noise plus the reconstruction's error, so box's noise is at most it. Unknown variances stay
/// unknown.
fn bounded_box_variances(image: &Image, boxes: &[BoxMoment], box_means: &[f32]) -> Vec<f32> {
    let (width, height) = (image.width as usize, image.height as usize);
    let squares: Vec<f32> = (image.pixels.iter().zip(boxes))
        .map(|(pixel, b)| {
            if b.variance.is_finite() {
                (0..3).map(|c| (b.mean[c] - pixel[c]).powi(2)).sum::<f32>() / 3.0
            } else {
                f32::INFINITY
            }
        })
        .collect();
    let observed = local_means(&squares, width, height, WINDOW_RADIUS);
    boxes
        .iter()
        .zip(observed.iter().zip(box_means))
        .map(|(b, (observed, predicted))| {
            if b.variance.is_finite() {
                // 0 / 0 over a flat window is NaN, and min keeps the 1.
                b.variance * (observed / predicted).min(1.0)
            } else {
                b.variance
            }
        })
        .collect()
}

/// Blends each pixel of `image` with its box estimate `boxes` (`box_means` the means of their
/// variances over the [`WINDOW_RADIUS`] window), given the variance of the reconstruction's
/// mean at each pixel, `variances`: weight `V / (V + B)` for box, with `V` [`RECON_VARIANCE_SHARE`] of the mean of the
/// reconstruction's variances over the [`WINDOW_RADIUS`] window and `B` the mean of box's
/// there (over the pixels with at least two samples). A pixel of fewer than two samples stays
/// as it is: its box value's variance is unknown, and without samples that value is black.
fn blend_with_box(image: &mut Image, variances: &[f32], boxes: &[BoxMoment], box_means: &[f32]) {
    let (width, height) = (image.width as usize, image.height as usize);
    let recon = local_means(variances, width, height, WINDOW_RADIUS);
    for (i, pixel) in image.pixels.iter_mut().enumerate() {
        let weight = box_weight(RECON_VARIANCE_SHARE * recon[i], box_means[i]);
        if weight > 0.0 && boxes[i].variance.is_finite() {
            let mean = boxes[i].mean;
            *pixel = [0, 1, 2].map(|c| (1.0 - weight) * pixel[c] + weight * mean[c]);
        }
    }
}

/// Adds to each pixel of `image` the part of its estimated bias that stands out of box's
/// noise: `keep * d`, with `d` the mean of `box - image` over the [`BIAS_RADIUS`] window (over
/// the pixels with a box variance), `n` the variance of that mean (their box variances summed,
/// over their count squared) and `keep = max(0, 1 - m n / |d|^2)` (`|d|^2` the mean over the
/// channels of `d^2`, `m` the [`BIAS_NOISE_MARGIN`]), `n` and `|d|^2` averaged over the
/// [`SHRINK_RADIUS`] window first (`box_variances` the table of the boxes' variances, bounded
/// as [`bounded_box_variances`] does).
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
        let keep = kept_fraction(size[i], BIAS_NOISE_MARGIN * noise[i]);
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
pub fn local_means(values: &[f32], width: usize, height: usize, radius: usize) -> Vec<f32> {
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

    fn window_means(boxes: &[BoxMoment], width: usize, height: usize) -> Vec<f32> {
        let variances: Vec<f32> = boxes.iter().map(|b| b.variance).collect();
        local_means(&variances, width, height, WINDOW_RADIUS)
    }

    fn blend(image: &mut Image, variances: &[f32], boxes: &[BoxMoment]) {
        let box_means = window_means(boxes, image.width as usize, image.height as usize);
        blend_with_box(image, variances, boxes, &box_means);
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
        // Reconstruction variance 2, of which the blend takes 1, against box's 3: a quarter
        // of box.
        blend(&mut image, &[2.0, 2.0], &boxes);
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

    /// A 20x12 image of 0.5 everywhere.
    fn flat_image() -> Image {
        let mut image = Image::new(20, 12);
        image.pixels = vec![[0.5; 3]; 240];
        image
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
        let mut image = flat_image();
        // Box 0.1 above everywhere, its noise over a 7x7 window 1e-4 / 49 (more at the
        // borders, whose windows are clipped): kept nearly whole.
        correct(&mut image, &uniform_boxes(240, 0.6, 1e-4));
        for p in &image.pixels {
            assert!((p[0] - 0.6).abs() < 3e-4, "{p:?}");
        }
    }

    #[test]
    fn a_difference_within_box_noise_changes_nothing() {
        let mut image = flat_image();
        correct(&mut image, &uniform_boxes(240, 0.6, 49.0));
        assert_eq!(image.pixels, vec![[0.5; 3]; 240]);
        // Without any box variance (one sample per pixel) box's noise is unknown.
        correct(&mut image, &uniform_boxes(240, 0.6, f32::INFINITY));
        assert_eq!(image.pixels, vec![[0.5; 3]; 240]);
    }

    #[test]
    fn a_bias_within_the_margin_of_its_noise_changes_nothing() {
        let mut image = flat_image();
        // A difference of 0.1 (mean square 0.01) against a noise of 0.245 / 49 = 0.005 over
        // the 7x7 window: twice the noise, within the margin.
        correct(&mut image, &uniform_boxes(240, 0.6, 0.245));
        assert_eq!(image.pixels, vec![[0.5; 3]; 240]);
    }

    #[test]
    fn box_noise_is_at_most_its_mean_square_difference_from_the_reconstruction() {
        let (width, height) = (20, 12);
        let image = flat_image();
        let mut boxes = uniform_boxes(240, 0.51, 1.0);
        boxes[7].variance = f32::INFINITY;
        let box_means = window_means(&boxes, width as usize, height as usize);
        let bounded = bounded_box_variances(&image, &boxes, &box_means);
        for (i, v) in bounded.iter().enumerate() {
            if i == 7 {
                assert_eq!(*v, f32::INFINITY);
            } else {
                assert!((v - 1e-4).abs() < 1e-7, "pixel {i}: {v}");
            }
        }
        // Where box differs more than its variance says, its variance stands.
        let boxes = uniform_boxes(240, 2.5, 1.0);
        let box_means = window_means(&boxes, width as usize, height as usize);
        assert_eq!(
            bounded_box_variances(&image, &boxes, &box_means),
            vec![1.0; 240]
        );
    }

    #[test]
    fn box_noise_alone_leaves_an_accurate_reconstruction_nearly_unchanged() {
        // The reconstruction's error 0.01 (RMS) everywhere, box's 11 times that: its noise
        // over a 7x7 window is still 2.5 times the reconstruction's error (as over a finely
        // textured, strongly defocused wall at 4 spp), and the combination must not add error
        // by taking that noise for a bias.
        let (width, height) = (96, 96);
        let truth = 0.5;
        let uniform = |i: usize, stream: u32| bits_to_unit(hash_words(&[i as u32, stream])) - 0.5;
        let mut image = Image::new(width, height);
        let count = (width * height) as usize;
        let recon_error = 0.01 * 12f32.sqrt();
        let box_deviation = (0.01225f32 * 12.0).sqrt();
        image.pixels = (0..count)
            .map(|i| [truth + recon_error * uniform(i, 1); 3])
            .collect();
        let boxes: Vec<BoxMoment> = (0..count)
            .map(|i| BoxMoment {
                mean: [truth + box_deviation * uniform(i, 2); 3],
                variance: 0.01225,
            })
            .collect();
        let error = |image: &Image| {
            image
                .pixels
                .iter()
                .map(|p| (p[0] - truth).powi(2))
                .sum::<f32>()
                / count as f32
        };
        let before = error(&image);
        combine_with_box(&mut image, &vec![1e-4; count], &boxes);
        let after = error(&image);
        assert!(after < 1.1 * before, "error {before} became {after}");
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
