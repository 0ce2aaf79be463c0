//! Box integration: each pixel is the plain mean of the samples that fall inside it.
//!
//! This is the brute-force Monte Carlo estimate the reconstruction is compared against. Sums
//! are kept in f64 and every pixel adds its samples in storage order, so [`box_integrate`]
//! gives the same bits for any thread count, and a [`BoxAccumulator`] fed the samples in
//! storage order gives the same bits as [`box_integrate`].

use crate::camera::PixelWindow;
use crate::image::Image;
use crate::recon::preprocess::clamp_radiance;
use crate::sample::{pixel_of, Sample, SampleBuffer};
use rayon::prelude::*;

/// The box-filtered image of `buffer`: each pixel is the mean radiance of the samples whose
/// `(floor(x), floor(y))` is that pixel; pixels without samples are black and samples
/// outside the image are ignored. With a display window (overscan) the image is that window;
/// a window that does not fit the image, which no reader accepts, is ignored.
pub fn box_integrate(buffer: &SampleBuffer) -> Image {
    let (width, height) = (buffer.width, buffer.height);
    let mut image = Image::new(width, height);
    if image.pixels.is_empty() {
        return image;
    }
    if !integrate_if_sorted(&mut image, &buffer.samples) {
        integrate_bucketed(&mut image, &buffer.samples);
    }
    let window = integrated_window(buffer);
    if window == PixelWindow::full(width, height) {
        image
    } else {
        image.crop(window.x, window.y, window.width, window.height)
    }
}

/// The pixels box integration outputs: the display window when it fits the image, else the
/// whole image.
pub(crate) fn integrated_window(buffer: &SampleBuffer) -> PixelWindow {
    let (width, height) = (buffer.width, buffer.height);
    match buffer.camera.display_window {
        Some(w) if w.fits(width, height) => w,
        _ => PixelWindow::full(width, height),
    }
}

/// Row-major pixel index of a sample, `usize::MAX` for samples outside the image, so that
/// sorted storage (row, then column) gives non-decreasing keys.
fn pixel_key(s: &Sample, width: u32, height: u32) -> usize {
    pixel_of(s.x, s.y, width, height).map_or(usize::MAX, |(px, py)| {
        py as usize * width as usize + px as usize
    })
}

/// Fast path for samples stored row by row and pixel by pixel (the v1.3 order), with none
/// outside the image: each row's samples are one contiguous run, found by binary search and
/// checked while integrating, so the samples are read once. Returns `false` when the storage
/// is not in that order; `image` then holds partial results and must be recomputed.
fn integrate_if_sorted(image: &mut Image, samples: &[Sample]) -> bool {
    let (width, height) = (image.width, image.height);
    let row_starts: Vec<usize> = (0..=height as usize)
        .map(|y| samples.partition_point(|s| pixel_key(s, width, height) < y * width as usize))
        .collect();
    let contiguous = row_starts.windows(2).all(|w| w[0] <= w[1]);
    if !contiguous || row_starts[height as usize] != samples.len() {
        return false;
    }
    image
        .pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .all(|(y, row)| {
            let run = &samples[row_starts[y]..row_starts[y + 1]];
            integrate_sorted_row(row, run, y as u32, height)
        })
}

/// Integrates the samples of row `y`, which must all lie in that row with non-decreasing
/// columns; returns `false` at the first that does not. Pixels without samples are left as
/// they are (black).
fn integrate_sorted_row(row: &mut [[f32; 3]], run: &[Sample], y: u32, height: u32) -> bool {
    let width = row.len() as u32;
    // The pixel being summed: its column and its running sum.
    let mut current: Option<(u32, ([f64; 3], u32))> = None;
    for s in run {
        let in_row = pixel_of(s.x, s.y, width, height).filter(|&(_, py)| py == y);
        let Some((px, _)) = in_row else {
            return false;
        };
        match &mut current {
            Some((column, cell)) if *column == px => add_radiance(cell, s.radiance),
            Some((column, _)) if *column > px => return false,
            _ => {
                store_mean(row, current);
                let mut cell = ([0.0; 3], 0);
                add_radiance(&mut cell, s.radiance);
                current = Some((px, cell));
            }
        }
    }
    store_mean(row, current);
    true
}

fn store_mean(row: &mut [[f32; 3]], pixel: Option<(u32, ([f64; 3], u32))>) {
    if let Some((column, (sum, count))) = pixel {
        row[column as usize] = mean(&sum, count);
    }
}

/// Samples per bucketing chunk: fixed (not derived from the thread count) so that results
/// are the same on any machine, and small enough for 16-bit indices.
const BUCKET_CHUNK: usize = 1 << 16;

/// General path: each fixed-size chunk of the samples is bucketed by row in parallel; each
/// row then visits its buckets chunk by chunk, so every pixel still adds its samples in
/// storage order.
fn integrate_bucketed(image: &mut Image, samples: &[Sample]) {
    let (width, height) = (image.width, image.height);
    let buckets: Vec<RowBuckets> = samples
        .par_chunks(BUCKET_CHUNK)
        .map(|chunk| RowBuckets::new(chunk, width, height))
        .collect();
    image
        .pixels
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let in_row = samples
                .chunks(BUCKET_CHUNK)
                .zip(&buckets)
                .flat_map(|(chunk, b)| b.row(y).iter().map(|&i| &chunk[i as usize]));
            integrate_row(row, in_row, width, height);
        });
}

/// The indices of one chunk's samples sorted by row (a counting sort, stable, so storage
/// order is kept within each row); samples outside the image are left out.
#[derive(Debug, PartialEq)]
struct RowBuckets {
    /// Start of each row in `order`, plus the end.
    starts: Vec<u32>,
    /// Indices into the chunk.
    order: Vec<u16>,
}

impl RowBuckets {
    fn new(chunk: &[Sample], width: u32, height: u32) -> RowBuckets {
        debug_assert!(chunk.len() <= BUCKET_CHUNK);
        let row_of = |s: &Sample| pixel_of(s.x, s.y, width, height).map(|(_, py)| py as usize);
        let mut starts = vec![0u32; height as usize + 1];
        for row in chunk.iter().filter_map(row_of) {
            starts[row + 1] += 1;
        }
        for y in 0..height as usize {
            starts[y + 1] += starts[y];
        }
        let mut next = starts.clone();
        let mut order = vec![0u16; starts[height as usize] as usize];
        for (i, s) in chunk.iter().enumerate() {
            if let Some(row) = row_of(s) {
                order[next[row] as usize] = i as u16;
                next[row] += 1;
            }
        }
        RowBuckets { starts, order }
    }

    fn row(&self, y: usize) -> &[u16] {
        &self.order[self.starts[y] as usize..self.starts[y + 1] as usize]
    }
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

/// A pixel's box estimate and how uncertain it is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BoxMoment {
    /// Mean radiance of the pixel's samples (black without samples).
    pub mean: [f32; 3],
    /// Variance of that mean, averaged over the channels: the samples' variance over their
    /// count (infinite below two samples).
    pub variance: f32,
}

/// Each pixel's [`BoxMoment`], over the same pixels and samples as [`box_integrate`] (the
/// display window when there is one), in row-major order, of the radiance as reconstruction
/// takes it ([`crate::recon::preprocess::clamp_radiance`]). Sums in f64, in storage order.
pub fn box_moments(buffer: &SampleBuffer) -> Vec<BoxMoment> {
    let (width, height) = (buffer.width, buffer.height);
    // Per pixel: sums of the radiance, of its squares over the channels, and the count.
    let mut sums = vec![([0.0f64; 3], 0.0f64, 0u32); width as usize * height as usize];
    for s in &buffer.samples {
        if let Some((px, py)) = pixel_of(s.x, s.y, width, height) {
            let (sum, squares, count) = &mut sums[py as usize * width as usize + px as usize];
            for (total, value) in sum.iter_mut().zip(clamp_radiance(s.radiance)) {
                *total += value as f64;
                *squares += (value as f64).powi(2);
            }
            *count += 1;
        }
    }
    let w = integrated_window(buffer);
    (w.y..w.y + w.height)
        .flat_map(|y| (w.x..w.x + w.width).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (sum, squares, count) = sums[y as usize * width as usize + x as usize];
            moment(sum, squares, count)
        })
        .collect()
}

/// The moment of a pixel whose samples' radiance sums to `sum`, whose squares sum to
/// `squares` over all channels, and that holds `count` samples.
fn moment(sum: [f64; 3], squares: f64, count: u32) -> BoxMoment {
    let n = count as f64;
    let mean = sum.map(|s| s / n.max(1.0));
    let variance = if count >= 2 {
        let spread = squares - n * mean.iter().map(|m| m * m).sum::<f64>();
        (spread.max(0.0) / (3.0 * n * (n - 1.0))) as f32
    } else {
        f32::INFINITY
    };
    BoxMoment {
        mean: mean.map(|m| m as f32),
        variance,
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
        assert_eq!(pixel_of(2.0, 0.0, 2, 2), Some((1, 0)));
        assert_eq!(pixel_of(2.001, 0.0, 2, 2), None);
        assert_eq!(pixel_of(f32::NAN, 0.0, 2, 2), None);
    }

    fn at(x: f32, y: f32) -> Sample {
        Sample {
            x,
            y,
            radiance: [x; 3],
            ..Default::default()
        }
    }

    #[test]
    fn fast_path_takes_only_pixel_ordered_storage() {
        let sorted = [at(0.5, 0.5), at(0.75, 0.1), at(1.5, 0.5), at(1.25, 1.9)];
        let mut image = Image::new(2, 2);
        assert!(integrate_if_sorted(&mut image, &sorted));
        assert_eq!(image.get(0, 0), [0.625; 3]);
        assert_eq!(image.get(1, 1), [1.25; 3]);
        assert_eq!(image.get(0, 1), [0.0; 3]);
        let unordered: [&[Sample]; 4] = [
            &[at(1.5, 0.5), at(0.5, 0.5)],
            &[at(0.5, 1.5), at(0.5, 0.5)],
            &[at(0.5, 0.5), at(5.0, 0.5), at(1.5, 1.5)],
            &[at(0.5, 0.5), at(-1.0, 0.5)],
        ];
        for samples in unordered {
            assert!(!integrate_if_sorted(&mut Image::new(2, 2), samples));
        }
    }

    #[test]
    fn bucketing_keeps_storage_order_within_rows() {
        let samples = [at(1.5, 1.5), at(0.5, 0.5), at(9.0, 0.0), at(0.5, 1.5)];
        let buckets = RowBuckets::new(&samples, 2, 2);
        assert_eq!(buckets.starts, [0, 1, 3]);
        assert_eq!(buckets.order, [1, 0, 3]);
        assert_eq!(buckets.row(1), [0, 3]);
    }

    #[test]
    fn moments_give_the_box_mean_and_the_variance_of_it() {
        let mut buffer = SampleBuffer::new(2, 1, crate::camera::Camera::default());
        // Pixel 0: radiance 0.25 and 0.75 (variance 0.125, of the mean 0.0625); pixel 1: one
        // sample; a sample outside the image is ignored.
        buffer.samples = vec![at(0.25, 0.5), at(0.75, 0.5), at(1.5, 0.5), at(2.5, 0.5)];
        let moments = box_moments(&buffer);
        let image = box_integrate(&buffer);
        assert_eq!(moments.len(), 2);
        assert_eq!(moments[0].mean, image.get(0, 0));
        assert!((moments[0].variance - 0.0625).abs() < 1e-7);
        assert_eq!(moments[1].mean, [1.5; 3]);
        assert_eq!(moments[1].variance, f32::INFINITY);
    }
}
