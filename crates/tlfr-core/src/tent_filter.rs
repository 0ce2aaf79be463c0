//! Tent filtering: each pixel is the weighted mean of the samples near its centre, weight
//! `1 - d / radius` at a distance of `d` pixels.
//!
//! A brute-force baseline beside box integration that borrows from neighbouring pixels: at
//! one sample per pixel, a tent of [`DEFAULT_RADIUS`] px is what the original method's pixel
//! filter amounts to on static, in-focus surfaces (its gather radius at that rate). Sums are
//! kept in f64 in a fixed order (neighbouring pixels row by row, each pixel's samples in
//! storage order), so the image is the same for any thread count.

use crate::box_filter::integrated_window;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::image::Image;
use crate::sample::pixel_of;
use crate::sample::{Sample, SampleBuffer};
use rayon::prelude::*;

/// The radius `tlfr reconstruct --method tent` uses unless told otherwise, in pixels.
pub const DEFAULT_RADIUS: f32 = 2.0;

/// Largest radius accepted, in pixels: wider tents blur any image beyond use, and the cost
/// grows with the square of the radius.
pub const MAX_RADIUS: f32 = 64.0;

/// The tent-filtered image of `buffer`: each pixel is the mean radiance of the samples within
/// `radius` pixels of its centre, weighted by `1 - d / radius`; pixels that no sample reaches
/// are black and samples outside the image are ignored. With a display window (overscan) the
/// image is that window, and the band's samples reach its border pixels.
pub fn tent_filter(buffer: &SampleBuffer, radius: f32) -> Result<Image> {
    check_radius(radius)?;
    let (width, height) = (buffer.width, buffer.height);
    let mut image = Image::new(width, height);
    if image.pixels.is_empty() {
        return Ok(image);
    }
    let by_pixel = PixelIndex::new(&buffer.samples, width, height);
    image
        .pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, pixel) in row.iter_mut().enumerate() {
                *pixel = tent_pixel(&buffer.samples, &by_pixel, x as u32, y as u32, radius);
            }
        });
    let window = integrated_window(buffer);
    Ok(if window == PixelWindow::full(width, height) {
        image
    } else {
        image.crop(window.x, window.y, window.width, window.height)
    })
}

/// Fails unless `radius` is a usable tent radius: a number of pixels in (0, [`MAX_RADIUS`]].
pub fn check_radius(radius: f32) -> Result<()> {
    if radius > 0.0 && radius <= MAX_RADIUS {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "tent radius {radius}: expected a number of pixels in (0, {MAX_RADIUS}]"
        )))
    }
}

/// The weighted mean of the samples around pixel `(x, y)`.
fn tent_pixel(samples: &[Sample], by_pixel: &PixelIndex, x: u32, y: u32, radius: f32) -> [f32; 3] {
    let reach = (radius + 0.5).ceil() as i64;
    let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
    let (mut sum, mut total) = ([0.0f64; 3], 0.0f64);
    let rows = (y as i64 - reach).max(0)..=(y as i64 + reach).min(by_pixel.height as i64 - 1);
    for qy in rows {
        let columns = (x as i64 - reach).max(0)..=(x as i64 + reach).min(by_pixel.width as i64 - 1);
        for qx in columns {
            for &i in by_pixel.samples_of(qx as u32, qy as u32) {
                let s = &samples[i];
                let weight = 1.0 - (s.x - cx).hypot(s.y - cy) / radius;
                if weight <= 0.0 {
                    continue;
                }
                for (acc, v) in sum.iter_mut().zip(s.radiance) {
                    *acc += weight as f64 * v as f64;
                }
                total += weight as f64;
            }
        }
    }
    if total > 0.0 {
        sum.map(|s| (s / total) as f32)
    } else {
        [0.0; 3]
    }
}

/// The indices of the samples of each pixel, in storage order (a stable counting sort).
struct PixelIndex {
    width: u32,
    height: u32,
    /// Start of each pixel's run in `order`, row-major, plus the end.
    starts: Vec<usize>,
    /// Sample indices, grouped by pixel.
    order: Vec<usize>,
}

impl PixelIndex {
    fn new(samples: &[Sample], width: u32, height: u32) -> PixelIndex {
        let key = |s: &Sample| {
            pixel_of(s.x, s.y, width, height)
                .map(|(px, py)| py as usize * width as usize + px as usize)
        };
        let pixels = width as usize * height as usize;
        let mut starts = vec![0usize; pixels + 1];
        for k in samples.iter().filter_map(key) {
            starts[k + 1] += 1;
        }
        for k in 0..pixels {
            starts[k + 1] += starts[k];
        }
        let mut next = starts.clone();
        let mut order = vec![0usize; starts[pixels]];
        for (i, s) in samples.iter().enumerate() {
            if let Some(k) = key(s) {
                order[next[k]] = i;
                next[k] += 1;
            }
        }
        PixelIndex {
            width,
            height,
            starts,
            order,
        }
    }

    fn samples_of(&self, x: u32, y: u32) -> &[usize] {
        let k = y as usize * self.width as usize + x as usize;
        &self.order[self.starts[k]..self.starts[k + 1]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;

    fn sample(x: f32, y: f32, value: f32) -> Sample {
        Sample {
            x,
            y,
            radiance: [value; 3],
            ..Default::default()
        }
    }

    #[test]
    fn weights_fall_linearly_with_distance_from_the_pixel_centre() {
        let mut buffer = SampleBuffer::new(3, 1, Camera::default());
        // Pixel 1's centre is (1.5, 0.5): its own sample at distance 0 (weight 1), one at
        // distance 1 (weight 1/2); the third lies outside the image and is ignored.
        buffer.samples = vec![
            sample(0.5, 0.5, 4.0),
            sample(1.5, 0.5, 1.0),
            sample(4.0, 0.5, 9.0),
        ];
        let image = tent_filter(&buffer, 2.0).unwrap();
        assert!((image.get(1, 0)[0] - (1.0 + 0.5 * 4.0) / 1.5).abs() < 1e-6);
        // Pixel 0 sees its own sample (weight 1) and pixel 1's at distance 1 (weight 1/2).
        assert!((image.get(0, 0)[0] - (4.0 + 0.5) / 1.5).abs() < 1e-6);
        // Pixel 2 sees pixel 1's sample (weight 1/2) and pixel 0's is 2 px away (weight 0).
        assert_eq!(image.get(2, 0), [1.0; 3]);
    }

    #[test]
    fn unreached_pixels_are_black_and_the_display_window_is_cropped() {
        let mut buffer = SampleBuffer::new(8, 2, Camera::default());
        buffer.samples = vec![sample(0.5, 0.5, 2.0)];
        buffer.camera.display_window = Some(PixelWindow {
            x: 1,
            y: 0,
            width: 6,
            height: 2,
        });
        let image = tent_filter(&buffer, 1.0).unwrap();
        assert_eq!((image.width, image.height), (6, 2));
        // The band's sample reaches the window's first pixel (distance 1: weight 0), its
        // diagonal neighbour not at all.
        assert_eq!(image.get(0, 0), [0.0; 3]);
        let image = tent_filter(&buffer, 1.5).unwrap();
        assert_eq!(image.get(0, 0), [2.0; 3]);
        assert_eq!(image.get(5, 1), [0.0; 3]);
    }

    #[test]
    fn rejects_unusable_radii() {
        let buffer = SampleBuffer::new(2, 2, Camera::default());
        for radius in [0.0, -1.0, f32::NAN, f32::INFINITY, MAX_RADIUS * 2.0] {
            let err = tent_filter(&buffer, radius).unwrap_err().to_string();
            assert!(err.contains("tent radius"), "{err}");
        }
        assert!(tent_filter(&buffer, MAX_RADIUS).is_ok());
    }
}
