//! Lens integral: the value of a pixel that sees one still surface through the whole lens,
//! integrated over that surface's circle of confusion from all of its samples.
//!
//! A pixel's reconstruction averages its locations, each a point of the lens. Where a pixel
//! sees one unoccluded, still surface far out of focus, the pixel value is the surface's
//! radiance averaged over the disk its circle of confusion spans: every sample whose pinhole
//! position lies in that disk saw it. This module estimates that integral directly:
//!
//! * the pixel qualifies when the samples whose circle of confusion (grown by half a pixel)
//!   covers its centre all lie in one depth layer, none of them moves, and the layer's circle
//!   of confusion exceeds [`MIN_COC`] pixels;
//! * the layer's radiance is first averaged over a small window around each point of a fine
//!   grid of pinhole positions, which undoes the uneven density of the layer's samples (rays
//!   that other geometry stopped elsewhere in the image), then integrated over the pixel's
//!   coverage by the circle of confusion centred on each grid point;
//! * its variance follows from the spread of the samples in each window.
//!
//! [`combine`] then weighs it against the locations' value by the two estimates' errors.

use super::hierarchy::{Hierarchy, QueryBox};
use super::preprocess::Prepared;
use crate::image::Image;

/// Smallest circle-of-confusion radius, in pixels, of a layer whose pixels are integrated:
/// below it the locations already sample the lens densely.
pub const MIN_COC: f32 = 2.0;

/// Largest relative standard deviation of the depths of one layer's samples.
const LAYER_SPREAD: f32 = 0.02;

/// Samples within this relative depth of the covering samples' mean belong to their layer.
const LAYER_BAND: f32 = 0.03;

/// Side of a cell of the grid of pinhole positions, in pixels.
const CELL: f32 = 0.5;

/// Half side, in cells, of the window over which the layer's radiance is averaged at each
/// cell (3x3 cells: 1.5 px square).
const WINDOW: usize = 1;

/// Most samples a pixel's integral reads, and most cells per axis of its grid: pixels whose
/// circle of confusion holds more (blur of tens of pixels at high rates) are left to the
/// locations, so that each pixel takes bounded time and memory.
const MAX_SAMPLES: usize = 1 << 17;
const MAX_SIDE: usize = 128;

/// Points per axis at which a cell's coverage of the pixel is tested.
const COVERAGE_STEPS: usize = 4;

/// The lens-integrated value of a pixel and its variance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LensEstimate {
    /// The pixel's radiance.
    pub rgb: [f32; 3],
    /// Variance of that estimate, averaged over the channels.
    pub variance: f32,
}

/// Per-thread working memory of [`lens_integral`].
#[derive(Default)]
pub struct LensScratch {
    /// Per cell: samples, radiance sums, sums of the channel-mean squares.
    cells: Vec<CellSums>,
    /// Summed-area table of `cells`.
    table: Vec<CellSums>,
}

#[derive(Clone, Copy, Default)]
struct CellSums {
    count: f64,
    rgb: [f64; 3],
    square: f64,
}

impl CellSums {
    fn add(&mut self, other: &CellSums, sign: f64) {
        self.count += sign * other.count;
        for c in 0..3 {
            self.rgb[c] += sign * other.rgb[c];
        }
        self.square += sign * other.square;
    }
}

/// The pinhole position and circle-of-confusion radius of a still sample in front of the
/// camera, or `None`.
fn still(p: &Prepared, coc: (f32, f32)) -> Option<([f32; 2], f32)> {
    (p.motion == [0.0; 3] && p.hw > 0.0)
        .then(|| ([p.hx / p.hw, p.hy / p.hw], (coc.0 / p.hw + coc.1).abs()))
}

/// The depth layer seen from every lens point of pixel `(px, py)`: the mean depth of the
/// samples whose circle of confusion covers the pixel centre, when they are all still and
/// within [`LAYER_SPREAD`] of it.
fn covering_layer(hierarchy: &Hierarchy, coc: (f32, f32), centre: [f32; 2]) -> Option<f32> {
    let samples = hierarchy.samples();
    let query = QueryBox {
        u: [-1.0, 1.0],
        v: [-1.0, 1.0],
        s: [-0.5, 0.5],
        x: [centre[0] - 0.5, centre[0] + 0.5],
        y: [centre[1] - 0.5, centre[1] + 0.5],
    };
    let (mut count, mut sum, mut square, mut moving) = (0u32, 0.0f64, 0.0f64, false);
    let mut candidates = 0;
    hierarchy.for_each_candidate(&query, |i| {
        candidates += 1;
        if candidates > MAX_SAMPLES || moving {
            return;
        }
        let p = &samples[i as usize];
        let Some((pin, radius)) = still(p, coc) else {
            moving = true;
            return;
        };
        let (dx, dy) = (pin[0] - centre[0], pin[1] - centre[1]);
        if dx * dx + dy * dy <= (radius + 0.5) * (radius + 0.5) {
            count += 1;
            sum += p.hw as f64;
            square += (p.hw as f64).powi(2);
        }
    });
    if moving || count == 0 || candidates > MAX_SAMPLES {
        return None;
    }
    let mean = sum / count as f64;
    let spread = (square / count as f64 - mean * mean).max(0.0).sqrt();
    (spread < LAYER_SPREAD as f64 * mean).then_some(mean as f32)
}

/// The lens integral of pixel `(px, py)`, or `None` when the pixel does not see one still
/// layer far enough out of focus (see the module's doc).
pub fn lens_integral(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    (px, py): (u32, u32),
    scratch: &mut LensScratch,
) -> Option<LensEstimate> {
    let centre = [px as f32 + 0.5, py as f32 + 0.5];
    let depth = covering_layer(hierarchy, coc, centre)?;
    let radius = (coc.0 / depth + coc.1).abs();
    if radius.is_nan() || radius <= MIN_COC {
        return None;
    }
    let reach = radius + 1.0 + WINDOW as f32 * CELL;
    let side = (2.0 * reach / CELL).ceil() as usize + 1;
    if side > MAX_SIDE {
        return None;
    }
    let origin = [centre[0] - reach, centre[1] - reach];
    bin_layer(hierarchy, coc, depth, origin, side, scratch)?;
    integrate(scratch, origin, side, centre, radius)
}

/// Bins the still samples of the layer at `depth` by pinhole position into `scratch.cells`
/// (`side` x `side` cells from `origin`), then builds their summed-area table; `None` when
/// the cells would hold more than [`MAX_SAMPLES`] candidates.
fn bin_layer(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    depth: f32,
    origin: [f32; 2],
    side: usize,
    scratch: &mut LensScratch,
) -> Option<()> {
    let samples = hierarchy.samples();
    let extent = side as f32 * CELL;
    let query = QueryBox {
        u: [0.0, 0.0],
        v: [0.0, 0.0],
        s: [0.0, 0.0],
        x: [origin[0], origin[0] + extent],
        y: [origin[1], origin[1] + extent],
    };
    scratch.cells.clear();
    scratch.cells.resize(side * side, CellSums::default());
    let cells = &mut scratch.cells;
    let band = [depth * (-LAYER_BAND).exp(), depth * LAYER_BAND.exp()];
    let mut candidates = 0;
    hierarchy.for_each_candidate(&query, |i| {
        candidates += 1;
        let p = &samples[i as usize];
        if candidates > MAX_SAMPLES || !(band[0]..=band[1]).contains(&p.hw) {
            return;
        }
        let Some((pin, _)) = still(p, coc) else {
            return;
        };
        let cx = (pin[0] - origin[0]) / CELL;
        let cy = (pin[1] - origin[1]) / CELL;
        if !(cx >= 0.0 && cy >= 0.0 && cx < side as f32 && cy < side as f32) {
            return;
        }
        let cell = &mut cells[cx as usize + side * cy as usize];
        let rgb = p.rgb.map(|c| c as f64);
        cell.count += 1.0;
        for (sum, value) in cell.rgb.iter_mut().zip(rgb) {
            *sum += value;
        }
        cell.square += rgb.iter().map(|c| c * c).sum::<f64>() / 3.0;
    });
    if candidates > MAX_SAMPLES {
        return None;
    }
    summed_area(&scratch.cells, side, &mut scratch.table);
    Some(())
}

/// `table[(x + 1) + (side + 1) (y + 1)]`: the sum of the cells before column x + 1 and row
/// y + 1.
fn summed_area(cells: &[CellSums], side: usize, table: &mut Vec<CellSums>) {
    let stride = side + 1;
    table.clear();
    table.resize(stride * stride, CellSums::default());
    for y in 0..side {
        let mut row = CellSums::default();
        for x in 0..side {
            row.add(&cells[x + side * y], 1.0);
            let mut above = table[(x + 1) + stride * y];
            above.add(&row, 1.0);
            table[(x + 1) + stride * (y + 1)] = above;
        }
    }
}

/// The sums of the cells `x0..x1` by `y0..y1`.
fn window_sums(
    table: &[CellSums],
    side: usize,
    (x0, x1): (usize, usize),
    (y0, y1): (usize, usize),
) -> CellSums {
    let stride = side + 1;
    let mut sums = table[x1 + stride * y1];
    sums.add(&table[x0 + stride * y1], -1.0);
    sums.add(&table[x1 + stride * y0], -1.0);
    sums.add(&table[x0 + stride * y0], 1.0);
    sums
}

/// Integrates the layer binned in `scratch` over the pixel at `centre`: each cell's
/// window-averaged radiance weighted by the part of the pixel that the circle of confusion
/// of `radius` around the cell covers, over the cells whose window holds a sample.
fn integrate(
    scratch: &LensScratch,
    origin: [f32; 2],
    side: usize,
    centre: [f32; 2],
    radius: f32,
) -> Option<LensEstimate> {
    let (mut weight, mut value, mut variance) = (0.0f64, [0.0f64; 3], 0.0f64);
    let window_cells = ((2 * WINDOW + 1) * (2 * WINDOW + 1)) as f64;
    for y in WINDOW..side - WINDOW {
        for x in WINDOW..side - WINDOW {
            let at = [
                origin[0] + (x as f32 + 0.5) * CELL,
                origin[1] + (y as f32 + 0.5) * CELL,
            ];
            let cover = coverage(at, centre, radius);
            if cover == 0.0 {
                continue;
            }
            let sums = window_sums(
                &scratch.table,
                side,
                (x - WINDOW, x + WINDOW + 1),
                (y - WINDOW, y + WINDOW + 1),
            );
            if sums.count < 0.5 {
                continue;
            }
            let mean = sums.rgb.map(|c| c / sums.count);
            let grey = (mean[0] + mean[1] + mean[2]) / 3.0;
            let spread = (sums.square / sums.count - grey * grey).max(0.0);
            weight += cover;
            for c in 0..3 {
                value[c] += cover * mean[c];
            }
            variance += cover * cover * spread / sums.count;
        }
    }
    (weight > 0.0).then(|| LensEstimate {
        rgb: value.map(|v| (v / weight) as f32),
        // Neighbouring cells' windows share samples: each sample counts in as many cells.
        variance: (variance * window_cells / (weight * weight)) as f32,
    })
}

/// The fraction of the pixel box at `centre` within `radius` of `at`.
fn coverage(at: [f32; 2], centre: [f32; 2], radius: f32) -> f64 {
    let (dx, dy) = ((at[0] - centre[0]).abs(), (at[1] - centre[1]).abs());
    let far = radius + std::f32::consts::FRAC_1_SQRT_2;
    if dx * dx + dy * dy > far * far {
        return 0.0;
    }
    // Every point of the box lies within the radius when its farthest corner does.
    if (dx + 0.5).powi(2) + (dy + 0.5).powi(2) <= radius * radius {
        return 1.0;
    }
    let step = 1.0 / COVERAGE_STEPS as f32;
    let mut inside = 0;
    for i in 0..COVERAGE_STEPS {
        for j in 0..COVERAGE_STEPS {
            let qx = centre[0] - 0.5 + (i as f32 + 0.5) * step - at[0];
            let qy = centre[1] - 0.5 + (j as f32 + 0.5) * step - at[1];
            inside += (qx * qx + qy * qy <= radius * radius) as u32;
        }
    }
    inside as f64 / (COVERAGE_STEPS * COVERAGE_STEPS) as f64
}

/// Errors of the locations' estimate, per pixel of a `width` x `height` image: the 3x3 mean
/// of the squared difference, averaged over the channels, between the mean of all of a
/// pixel's locations (`full`) and of the first half of them (`half`), both without the
/// blend with box. The difference of the two tracks the error of the stratified pattern's
/// mean, where the spread of the locations overstates it many times over smooth surfaces.
pub fn location_errors(
    full: &[[f32; 3]],
    half: &[[f32; 3]],
    width: usize,
    height: usize,
) -> Vec<f32> {
    let squared: Vec<f32> = full
        .iter()
        .zip(half)
        .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>() / 3.0)
        .collect();
    let mut errors = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
            let mut sum = 0.0;
            for dy in -1..=1isize {
                for dx in -1..=1isize {
                    sum += squared
                        [clamp(x as isize + dx, width) + width * clamp(y as isize + dy, height)];
                }
            }
            errors[x + width * y] = sum / 9.0;
        }
    }
    errors
}

/// How much more the lens integral's variance counts than the locations' error: its window
/// averages blur the radiance a little, a bias the variance does not show.
const LENS_VARIANCE_WEIGHT: f32 = 3.0;

/// Blends each pixel of `image` that has a lens integral towards it, by the weight
/// `e / (e + 3 v)` of the locations' error `e` ([`location_errors`]) against the integral's
/// variance `v`.
pub fn combine(image: &mut Image, lens: &[Option<LensEstimate>], errors: &[f32]) {
    for ((pixel, estimate), &error) in image.pixels.iter_mut().zip(lens).zip(errors) {
        let Some(estimate) = estimate else {
            continue;
        };
        let w = error / (error + LENS_VARIANCE_WEIGHT * estimate.variance + 1e-30);
        if w.is_finite() {
            for (value, integral) in pixel.iter_mut().zip(estimate.rgb) {
                *value = w * integral + (1.0 - w) * *value;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, CocCoefficients};
    use crate::recon::{ReconstructOptions, Reconstructor};
    use crate::sample::{Sample, SampleBuffer};
    use crate::sampling::{hash_words, sample, square_to_disk};

    const WIDTH: u32 = 24;
    const HEIGHT: u32 = 16;
    /// Circle-of-confusion radius of the textured plane, in pixels.
    const PLANE_COC: f32 = 6.0;

    /// A stripe texture of period 2.5 px over pinhole positions.
    fn texture(p: [f32; 2]) -> f32 {
        0.5 + 0.4 * (std::f32::consts::TAU * (p[0] + 0.3 * p[1]) / 2.5).sin()
    }

    /// A still plane at depth 4 whose circle of confusion is `PLANE_COC` px, `spp` samples per
    /// pixel; with `near`, a second still plane at depth 1 (circle of confusion -3 px) over
    /// the left quarter of the image.
    fn plane(spp: u32, near: bool) -> SampleBuffer {
        // coc(w) = c0 / w + c1: 6 px at depth 4, -3 px at depth 1.
        let coc = CocCoefficients { c0: -12.0, c1: 9.0 };
        let mut buffer = SampleBuffer::new(
            WIDTH,
            HEIGHT,
            Camera {
                coc,
                ..Default::default()
            },
        );
        for py in 0..HEIGHT {
            for px in 0..WIDTH {
                let seed = hash_words(&[px, py, 7]);
                for i in 0..spp {
                    let x = px as f32 + sample(i, 0, seed);
                    let y = py as f32 + sample(i, 1, seed);
                    let (u, v) = square_to_disk(sample(i, 2, seed), sample(i, 3, seed));
                    let (w, c) = match near && x - (-3.0 * u) < WIDTH as f32 / 4.0 {
                        true => (1.0, -3.0),
                        false => (4.0, PLANE_COC),
                    };
                    let t = texture([x - c * u, y - c * v]);
                    buffer.samples.push(Sample {
                        x,
                        y,
                        u,
                        v,
                        t: sample(i, 4, seed),
                        w,
                        radiance: if w == 1.0 { [0.1; 3] } else { [t; 3] },
                        ..Default::default()
                    });
                }
            }
        }
        buffer
    }

    /// The plane's pixel value: the texture averaged over the pixel and the lens.
    fn plane_pixel(px: u32, py: u32) -> f32 {
        let n = 48;
        let mut sum = 0.0;
        for i in 0..n * n {
            let (a, b) = ((i % n) as f32 + 0.5, (i / n) as f32 + 0.5);
            let (u, v) = square_to_disk(a / n as f32, b / n as f32);
            let (sx, sy) = ((i * 7 % 4) as f32 + 0.5, (i * 3 % 4) as f32 + 0.5);
            let (x, y) = (px as f32 + sx / 4.0, py as f32 + sy / 4.0);
            sum += texture([x - PLANE_COC * u, y - PLANE_COC * v]);
        }
        sum / (n * n) as f32
    }

    #[test]
    fn a_defocused_texture_is_integrated_closer_than_the_locations_do() {
        let buffer = plane(4, false);
        let reconstructor = Reconstructor::new(&buffer).unwrap();
        let options = |lens_integral| ReconstructOptions {
            rps: 32,
            lens_integral,
            ..Default::default()
        };
        let (plain, _) = reconstructor
            .reconstruct(&options(false), &|_, _| {})
            .unwrap();
        let (lens, _) = reconstructor
            .reconstruct(&options(true), &|_, _| {})
            .unwrap();
        let mse = |image: &Image| {
            let mut sum = 0.0;
            for py in 0..HEIGHT {
                for px in 0..WIDTH {
                    let d = image.get(px, py)[0] - plane_pixel(px, py);
                    sum += d * d;
                }
            }
            sum / (WIDTH * HEIGHT) as f32
        };
        let (plain, lens) = (mse(&plain), mse(&lens));
        assert!(
            lens < 0.5 * plain,
            "lens integral {lens:.3e}, locations {plain:.3e}"
        );
    }

    #[test]
    fn only_pixels_seeing_one_still_layer_are_integrated() {
        let buffer = plane(4, true);
        let reconstructor = Reconstructor::new(&buffer).unwrap();
        let coc = reconstructor.params.coc;
        let mut scratch = LensScratch::default();
        let mut at = |px| lens_integral(&reconstructor.hierarchy, coc, (px, 8), &mut scratch);
        // The near plane's blur reaches the pixels up to 3 px right of its edge at x = 6.
        assert!(at(3).is_none() && at(8).is_none());
        let far = at(16).expect("only the far plane covers x = 16");
        assert!((far.rgb[0] - plane_pixel(16, 8)).abs() < 0.05, "{far:?}");
        assert!(far.variance > 0.0 && far.variance < 1e-2, "{far:?}");
        let mut moving = plane(4, false);
        moving.samples[WIDTH as usize * 8 * 4 + 16 * 4].motion = [0.5, 0.0, 0.0];
        let moving = Reconstructor::new(&moving).unwrap();
        assert!(lens_integral(&moving.hierarchy, coc, (16, 8), &mut scratch).is_none());
    }

    #[test]
    fn pixels_move_towards_the_integral_by_the_errors() {
        let mut image = Image::new(2, 1);
        image.pixels = vec![[1.0; 3], [1.0; 3]];
        let lens = [
            Some(LensEstimate {
                rgb: [0.0; 3],
                variance: 1.0,
            }),
            None,
        ];
        combine(&mut image, &lens, &[3.0, 3.0]);
        assert_eq!(image.pixels, vec![[0.5; 3], [1.0; 3]]);
        let errors = location_errors(&[[1.0; 3], [0.0; 3]], &[[0.0; 3], [0.0; 3]], 2, 1);
        // 3x3 windows clamped at the edges: each pixel sees the first pixel's 1 six times.
        assert_eq!(errors, vec![6.0 / 9.0, 3.0 / 9.0]);
    }
}
