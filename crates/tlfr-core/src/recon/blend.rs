//! The last step of dense reconstruction: each pixel's reconstruction blended with box
//! integration of the same samples, by inverse-variance weights.
//!
//! The two are estimates of the same pixel integral whose errors are nearly independent: the
//! reconstruction's comes mostly from integrating its locations (the pattern, not the
//! samples, at 64 spp and more), box integration's from where the pixel's own samples fell.
//! Their correlation on `chairs` and `butterflies` at 64 spp is 0.1, and a fixed fifth of box
//! lowers the error there by 19%. Each pixel's two variances (of the mean of its locations,
//! of the mean of its samples) are too noisy to weight it alone (with 4 samples a pixel whose
//! samples agree would take its box value whole), so the weights come from their means over
//! a window of pixels around it.

use crate::box_filter::BoxMoment;
use crate::image::Image;

/// Half-width in pixels of the window whose mean variances weight a pixel: 17x17 pixels
/// (4 gave nearly the same; per pixel, 4 spp inputs came out 2.6x worse).
pub const WINDOW_RADIUS: usize = 8;

/// Blends each pixel of `image` (the reconstruction) with its box estimate `boxes`, given the
/// variance of the reconstruction's mean at each pixel, `variances`: weight
/// `V / (V + B)` for box, with `V` and `B` the means of the reconstruction's and box's
/// variances over the [`WINDOW_RADIUS`] window (box's over the pixels with at least two
/// samples; none at all leaves the pixel as it is).
pub fn blend_with_box(image: &mut Image, variances: &[f32], boxes: &[BoxMoment]) {
    let (width, height) = (image.width as usize, image.height as usize);
    let box_variances: Vec<f32> = boxes.iter().map(|b| b.variance).collect();
    let recon = local_means(variances, width, height, WINDOW_RADIUS);
    let boxed = local_means(&box_variances, width, height, WINDOW_RADIUS);
    for (i, pixel) in image.pixels.iter_mut().enumerate() {
        let weight = box_weight(recon[i], boxed[i]);
        if weight > 0.0 {
            let mean = boxes[i].mean;
            *pixel = [0, 1, 2].map(|c| (1.0 - weight) * pixel[c] + weight * mean[c]);
        }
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
/// window holds none. Summed-area tables, so the cost does not depend on the radius.
fn local_means(values: &[f32], width: usize, height: usize, radius: usize) -> Vec<f32> {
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
    let mut means = Vec::with_capacity(values.len());
    for y in 0..height {
        let (y0, y1) = (y.saturating_sub(radius), (y + radius + 1).min(height));
        for x in 0..width {
            let (x0, x1) = (x.saturating_sub(radius), (x + radius + 1).min(width));
            let corner = |table: &[f64]| {
                table[y1 * stride + x1] - table[y0 * stride + x1] - table[y1 * stride + x0]
                    + table[y0 * stride + x0]
            };
            let count = counts[y1 * stride + x1] + counts[y0 * stride + x0]
                - counts[y0 * stride + x1]
                - counts[y1 * stride + x0];
            means.push(if count > 0 {
                (corner(&sums) / count as f64) as f32
            } else {
                f32::INFINITY
            });
        }
    }
    means
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_means_skip_unknown_values() {
        let inf = f32::INFINITY;
        let values = [1.0, 3.0, inf, inf, 5.0, inf];
        assert_eq!(local_means(&values, 3, 2, 0), values.to_vec());
        let wide = local_means(&values, 3, 2, 1);
        assert_eq!(wide, vec![3.0, 3.0, 4.0, 3.0, 3.0, 4.0]);
        assert_eq!(local_means(&[inf; 4], 2, 2, 5), vec![inf; 4]);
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
        blend_with_box(&mut image, &[1.0, 1.0], &boxes);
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
        blend_with_box(&mut image, &[1.0, 1.0], &[single, single]);
        assert_eq!(image.pixels, vec![[1.0; 3], [0.5; 3]]);
        let known = BoxMoment {
            mean: [0.0; 3],
            variance: 1.0,
        };
        blend_with_box(&mut image, &[0.0, 0.0], &[known, known]);
        assert_eq!(image.pixels, vec![[1.0; 3], [0.5; 3]]);
    }
}
