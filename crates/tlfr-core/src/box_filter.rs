//! Box integration: each pixel is the plain mean of the samples that fall inside it.
//!
//! This is the brute-force Monte Carlo estimate the reconstruction is compared against. Sums
//! are kept in f64 and every pixel adds its samples in storage order, so [`box_integrate`]
//! gives the same bits for any thread count, and a [`BoxAccumulator`] fed the samples in
//! storage order gives the same bits as [`box_integrate`].

use crate::image::Image;
use crate::sample::{Sample, SampleBuffer};
use rayon::prelude::*;

/// The box-filtered image of `buffer`: each pixel is the mean radiance of the samples whose
/// `(floor(x), floor(y))` is that pixel; pixels without samples are black and samples
/// outside the image are ignored.
pub fn box_integrate(buffer: &SampleBuffer) -> Image {
    let (width, height) = (buffer.width, buffer.height);
    let mut image = Image::new(width, height);
    if image.pixels.is_empty() {
        return image;
    }
    let samples = &buffer.samples;
    let rows = image.pixels.par_chunks_mut(width as usize);
    if let Some(row_starts) = row_ranges_if_sorted(samples, width, height) {
        rows.enumerate().for_each(|(y, row)| {
            let range = row_starts[y]..row_starts[y + 1];
            integrate_row(row, samples[range].iter(), width, height);
        });
    } else {
        let (row_starts, order) = bucket_by_row(samples, width, height);
        rows.enumerate().for_each(|(y, row)| {
            let indices = &order[row_starts[y]..row_starts[y + 1]];
            integrate_row(row, indices.iter().map(|&i| &samples[i]), width, height);
        });
    }
    image
}

/// The pixel `(column, row)` a sample at `(x, y)` falls in, or `None` outside the image
/// (NaN included).
fn pixel_of(x: f32, y: f32, width: u32, height: u32) -> Option<(u32, u32)> {
    let inside = x >= 0.0 && y >= 0.0 && x < width as f32 && y < height as f32;
    let (px, py) = (x as u32, y as u32);
    (inside && px < width && py < height).then_some((px, py))
}

/// Row-major pixel index of a sample, `usize::MAX` for samples outside the image, so that
/// sorted storage (row, then column) gives non-decreasing keys.
fn pixel_key(s: &Sample, width: u32, height: u32) -> usize {
    pixel_of(s.x, s.y, width, height).map_or(usize::MAX, |(px, py)| {
        py as usize * width as usize + px as usize
    })
}

/// For samples already stored pixel by pixel (the v1.3 order) with none outside the image:
/// the start of each row's samples, plus the end. `None` otherwise.
fn row_ranges_if_sorted(samples: &[Sample], width: u32, height: u32) -> Option<Vec<usize>> {
    let keys_sorted = samples
        .par_windows(2)
        .all(|pair| pixel_key(&pair[0], width, height) <= pixel_key(&pair[1], width, height));
    let last_inside = samples
        .last()
        .is_none_or(|s| pixel_key(s, width, height) != usize::MAX);
    if !(keys_sorted && last_inside) {
        return None;
    }
    let starts = (0..=height as usize)
        .map(|y| samples.partition_point(|s| pixel_key(s, width, height) < y * width as usize))
        .collect();
    Some(starts)
}

/// Counting sort of sample indices by row, keeping storage order within each row: returns
/// the start of each row in `order` (plus the end) and `order` itself.
fn bucket_by_row(samples: &[Sample], width: u32, height: u32) -> (Vec<usize>, Vec<usize>) {
    let row_of = |s: &Sample| pixel_of(s.x, s.y, width, height).map(|(_, py)| py as usize);
    let mut starts = vec![0usize; height as usize + 1];
    for row in samples.iter().filter_map(row_of) {
        starts[row + 1] += 1;
    }
    for y in 0..height as usize {
        starts[y + 1] += starts[y];
    }
    let mut next = starts.clone();
    let mut order = vec![0usize; starts[height as usize]];
    for (i, row) in samples
        .iter()
        .enumerate()
        .filter_map(|(i, s)| Some((i, row_of(s)?)))
    {
        order[next[row]] = i;
        next[row] += 1;
    }
    (starts, order)
}

/// Box-integrates the samples of one row (given in storage order) into `row`.
fn integrate_row<'a>(
    row: &mut [[f32; 3]],
    samples: impl Iterator<Item = &'a Sample>,
    width: u32,
    height: u32,
) {
    let mut sums = vec![([0.0f64; 3], 0u32); row.len()];
    for s in samples {
        if let Some((px, _)) = pixel_of(s.x, s.y, width, height) {
            add_radiance(&mut sums[px as usize], s.radiance);
        }
    }
    for (pixel, (sum, count)) in row.iter_mut().zip(&sums) {
        *pixel = mean(sum, *count);
    }
}

fn add_radiance(cell: &mut ([f64; 3], u32), radiance: [f32; 3]) {
    for (acc, v) in cell.0.iter_mut().zip(radiance) {
        *acc += v as f64;
    }
    cell.1 += 1;
}

fn mean(sum: &[f64; 3], count: u32) -> [f32; 3] {
    if count == 0 {
        [0.0; 3]
    } else {
        sum.map(|s| (s / count as f64) as f32)
    }
}

/// Streaming box integration for producers that make samples one at a time: memory is
/// constant in the number of samples (one f64 sum and a count per pixel).
///
/// Accumulators filled in parallel can be combined with [`BoxAccumulator::merge`]; merging in
/// a fixed order gives a deterministic image.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxAccumulator {
    width: u32,
    height: u32,
    cells: Vec<([f64; 3], u32)>,
    outside: u64,
}

impl BoxAccumulator {
    /// An empty accumulator for a `width` x `height` image.
    pub fn new(width: u32, height: u32) -> BoxAccumulator {
        BoxAccumulator {
            width,
            height,
            cells: vec![([0.0; 3], 0); width as usize * height as usize],
            outside: 0,
        }
    }

    /// Adds one sample's radiance to the pixel it falls in.
    pub fn add(&mut self, sample: &Sample) {
        self.add_at(sample.x, sample.y, sample.radiance);
    }

    /// Adds `radiance` to the pixel containing `(x, y)`; positions outside the image are
    /// counted (see [`BoxAccumulator::outside_count`]) and otherwise ignored.
    pub fn add_at(&mut self, x: f32, y: f32, radiance: [f32; 3]) {
        match pixel_of(x, y, self.width, self.height) {
            Some((px, py)) => {
                let i = py as usize * self.width as usize + px as usize;
                add_radiance(&mut self.cells[i], radiance);
            }
            None => self.outside += 1,
        }
    }

    /// Adds everything `other` accumulated. Panics if the two image sizes differ, which is
    /// a programming error.
    pub fn merge(&mut self, other: BoxAccumulator) {
        assert_eq!(
            (self.width, self.height),
            (other.width, other.height),
            "merging box accumulators of different sizes"
        );
        for (mine, theirs) in self.cells.iter_mut().zip(&other.cells) {
            for (a, b) in mine.0.iter_mut().zip(theirs.0) {
                *a += b;
            }
            mine.1 += theirs.1;
        }
        self.outside += other.outside;
    }

    /// Number of positions added that fell outside the image.
    pub fn outside_count(&self) -> u64 {
        self.outside
    }

    /// The box-filtered image: the mean of each pixel's samples, black where there are none.
    pub fn into_image(self) -> Image {
        Image {
            width: self.width,
            height: self.height,
            pixels: self
                .cells
                .iter()
                .map(|(sum, count)| mean(sum, *count))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_of_rejects_outside_and_nan() {
        assert_eq!(pixel_of(0.0, 0.0, 2, 2), Some((0, 0)));
        assert_eq!(pixel_of(1.999, 1.5, 2, 2), Some((1, 1)));
        assert_eq!(pixel_of(-0.25, 0.0, 2, 2), None);
        assert_eq!(pixel_of(2.0, 0.0, 2, 2), None);
        assert_eq!(pixel_of(f32::NAN, 0.0, 2, 2), None);
    }

    #[test]
    fn bucketing_keeps_storage_order_within_rows() {
        let at = |x: f32, y: f32| Sample {
            x,
            y,
            ..Default::default()
        };
        let samples = [at(1.5, 1.5), at(0.5, 0.5), at(9.0, 0.0), at(0.5, 1.5)];
        let (starts, order) = bucket_by_row(&samples, 2, 2);
        assert_eq!(starts, [0, 1, 3]);
        assert_eq!(order, [1, 0, 3]);
        assert_eq!(row_ranges_if_sorted(&samples, 2, 2), None);
    }
}
