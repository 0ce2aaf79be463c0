//! Rendering loops: sample buffers, streamed sample files and box-filtered images.
//!
//! Rows are rendered in parallel and assembled in pixel order (row y, column x, sample
//! index), and every sample depends only on its pixel, its index and the seed, so results are
//! identical for any thread count.

use crate::camera::RenderCamera;
use crate::error::RenderError;
use crate::integrator::{sample_point_from, shade, Sampler, EXTRA_CHANNELS, EXTRA_VALUES};
use crate::scene::Scene;
use rayon::prelude::*;
use std::path::Path;
use tlfr_core::format::native::NativeWriter;
use tlfr_core::format::tile_index::DEFAULT_TILE_SIZE;
use tlfr_core::image::Image;
use tlfr_core::sample::validate_sample;
use tlfr_core::{Channel, Sample, SampleBuffer};

/// What to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderOptions {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Global seed of the sampling patterns.
    pub seed: u32,
    /// Whether to store the albedo, normal, direct and indirect channels.
    pub extra_channels: bool,
    /// Guard band rendered around the image, in pixels on each side, for sample buffers:
    /// the buffer covers `width + 2 overscan` x `height + 2 overscan` pixels and records the
    /// image as its display window, so that refocusing and reconstruction near the image
    /// edges find the samples that a new lens or a strong blur brings in from outside.
    pub overscan: u32,
    /// How the samples are placed in each pixel.
    pub sampler: Sampler,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 320,
            height: 180,
            spp: 16,
            seed: 0,
            extra_channels: false,
            overscan: 0,
            sampler: Sampler::Sobol,
        }
    }
}

/// Most samples an in-memory buffer may hold (64 bytes each): 2^28, 16 GiB.
pub const MAX_BUFFER_SAMPLES: u64 = 1 << 28;

/// Largest image side accepted.
pub const MAX_SIDE: u32 = 1 << 16;

/// Largest number of samples per pixel accepted.
pub const MAX_SPP: u32 = 1 << 20;

/// Samples rendered per batch when streaming to a file (memory bound of the writer path).
const STREAM_BATCH_SAMPLES: u64 = 1 << 22;

/// Camera samples the pilot of [`pilot_rate`] traces.
const PILOT_SAMPLES: u32 = 2048;

/// Camera samples per second that one thread renders of `scene` as `options` describe it,
/// measured on a pilot of a few thousand samples spread over the film (shading included, so
/// the area light's shadow rays count).
pub fn pilot_rate(scene: &Scene, options: &RenderOptions) -> Result<f64, RenderError> {
    let (camera, film) = prepare(scene, options)?;
    let pixels = film.width as u64 * film.height as u64;
    let start = std::time::Instant::now();
    for k in 0..PILOT_SAMPLES {
        let pixel = (tlfr_core::sampling::hash_u32(k) as u64 * pixels) >> 32;
        let (x, y) = (pixel % film.width as u64, pixel / film.width as u64);
        let p = sample_point_from(film.sampler, x as u32, y as u32, k % film.spp, film.seed);
        std::hint::black_box(shade(scene, &camera, &p, None));
    }
    Ok(PILOT_SAMPLES as f64 / start.elapsed().as_secs_f64().max(1e-9))
}

/// Checks `options` and prepares the camera; the options returned describe the whole film
/// (the image and its guard band), which is what the render loops cover.
pub(crate) fn prepare(
    scene: &Scene,
    options: &RenderOptions,
) -> Result<(RenderCamera, RenderOptions), RenderError> {
    let sides = 1..=MAX_SIDE;
    let film = |side: u32| side as u64 + 2 * options.overscan as u64;
    if !sides.contains(&options.width)
        || !sides.contains(&options.height)
        || film(options.width.max(options.height)) > MAX_SIDE as u64
        || !(1..=MAX_SPP).contains(&options.spp)
    {
        return Err(RenderError::Invalid(format!(
            "cannot render {}x{} pixels with {} pixels of overscan at {} samples per pixel \
             (film sides 1..={MAX_SIDE}, 1..={MAX_SPP} samples per pixel)",
            options.width, options.height, options.overscan, options.spp
        )));
    }
    let camera = RenderCamera::with_overscan(
        &scene.camera,
        options.width,
        options.height,
        options.overscan,
    )?;
    let (width, height) = camera.film_size();
    let film_options = RenderOptions {
        width,
        height,
        overscan: 0,
        ..*options
    };
    Ok((camera, film_options))
}

/// The pixels of a `width` x `height` image tile by tile: rows of tiles from the top, their
/// tiles from the left, each tile's pixels row by row.
struct TileOrder {
    width: u32,
    height: u32,
    tile: u32,
}

impl TileOrder {
    fn new(width: u32, height: u32, tile: u32) -> TileOrder {
        TileOrder {
            width,
            height,
            tile,
        }
    }

    /// The `k`-th pixel.
    fn pixel(&self, k: u64) -> (u32, u32) {
        let (width, tile) = (self.width as u64, self.tile as u64);
        let row_of_tiles = k / (width * tile);
        let in_row = k - row_of_tiles * width * tile;
        let rows = tile.min(self.height as u64 - row_of_tiles * tile);
        let column_of_tiles = in_row / (tile * rows);
        let in_tile = in_row - column_of_tiles * tile * rows;
        let columns = tile.min(width - column_of_tiles * tile);
        let x = column_of_tiles * tile + in_tile % columns;
        let y = row_of_tiles * tile + in_tile / columns;
        (x as u32, y as u32)
    }
}

/// The samples of pixels `first..end` (row-major pixel indices), in order, and, when asked,
/// their extra-channel values.
fn render_pixels(
    scene: &Scene,
    camera: &RenderCamera,
    options: &RenderOptions,
    first: u64,
    end: u64,
) -> (Vec<Sample>, Vec<f32>) {
    let width = options.width as u64;
    let pixels = (first..end).map(|p| ((p % width) as u32, (p / width) as u32));
    render_pixel_list(scene, camera, options, pixels, end - first)
}

/// The samples of the `count` pixels `pixels` yields, in order, and, when asked, their
/// extra-channel values.
fn render_pixel_list(
    scene: &Scene,
    camera: &RenderCamera,
    options: &RenderOptions,
    pixels: impl Iterator<Item = (u32, u32)>,
    count: u64,
) -> (Vec<Sample>, Vec<f32>) {
    let n = (count * options.spp as u64) as usize;
    let extra_len = if options.extra_channels {
        n * EXTRA_VALUES
    } else {
        0
    };
    let mut samples = Vec::with_capacity(n);
    let mut extra = vec![0.0; extra_len];
    let mut chunks = extra.chunks_exact_mut(EXTRA_VALUES);
    for (x, y) in pixels {
        for i in 0..options.spp {
            let p = sample_point_from(options.sampler, x, y, i, options.seed);
            samples.push(shade(scene, camera, &p, chunks.next()));
        }
    }
    (samples, extra)
}

/// One row's samples and extra-channel values.
fn render_row(
    scene: &Scene,
    camera: &RenderCamera,
    options: &RenderOptions,
    y: u32,
) -> (Vec<Sample>, Vec<f32>) {
    let first = y as u64 * options.width as u64;
    render_pixels(scene, camera, options, first, first + options.width as u64)
}

/// Renders a sample buffer: `spp` samples in every pixel, with the camera constants.
///
/// `progress` receives the number of samples finished, in increments (one row at a time).
pub fn render_samples(
    scene: &Scene,
    options: &RenderOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SampleBuffer, RenderError> {
    let (camera, options) = &prepare(scene, options)?;
    let total = options.width as u64 * options.height as u64 * options.spp as u64;
    if total > MAX_BUFFER_SAMPLES {
        return Err(RenderError::Invalid(format!(
            "{total} samples do not fit in memory; render to a .tlfr file or an image instead"
        )));
    }
    let rows: Vec<(Vec<Sample>, Vec<f32>)> = (0..options.height)
        .into_par_iter()
        .map(|y| {
            let row = render_row(scene, camera, options, y);
            progress(row.0.len() as u64);
            row
        })
        .collect();
    let mut buffer = SampleBuffer::new(options.width, options.height, camera.core_camera());
    buffer.samples.reserve(total as usize);
    let mut extra = Vec::new();
    for (samples, values) in rows {
        buffer.samples.extend(samples);
        extra.extend(values);
    }
    if options.extra_channels {
        buffer.channels = split_channels(&EXTRA_CHANNELS, &extra);
    }
    check_rendered_buffer(&buffer)?;
    Ok(buffer)
}

/// Splits interleaved per-sample values into one [`Channel`] per entry of `layout`
/// (name, components); each sample's record holds the entries' components in that order.
pub(crate) fn split_channels(layout: &[(&str, u32)], interleaved: &[f32]) -> Vec<Channel> {
    let record: usize = layout.iter().map(|&(_, c)| c as usize).sum();
    let mut offset = 0;
    layout
        .iter()
        .map(|&(name, components)| {
            let c = components as usize;
            let data = interleaved
                .chunks_exact(record)
                .flat_map(|v| v[offset..offset + c].iter().copied())
                .collect();
            offset += c;
            Channel {
                name: name.to_string(),
                components,
                data,
            }
        })
        .collect()
}

/// Refuses a rendered sample that no reader would accept (a non-finite value or one out of
/// range), with its extra-channel values: the scene's values overflowed 32-bit floats.
pub(crate) fn check_rendered(
    sample: &Sample,
    extra: &[f32],
    width: u32,
    height: u32,
) -> Result<(), RenderError> {
    let problem = validate_sample(sample, width, height).or_else(|| {
        extra
            .iter()
            .position(|v| !v.is_finite())
            .map(|i| ("extra channel", format!("value {i} is not finite")))
    });
    match problem {
        None => Ok(()),
        Some((field, problem)) => Err(overflow_error(
            (sample.x.max(0.0) as u32, sample.y.max(0.0) as u32),
            &format!("field `{field}` {problem}"),
        )),
    }
}

/// The error for a render whose values at `pixel` are unusable.
pub(crate) fn overflow_error((x, y): (u32, u32), what: &str) -> RenderError {
    RenderError::Invalid(format!(
        "the render of pixel ({x}, {y}) gave a sample whose {what}: the scene's light \
         radiance, colours or sizes overflow 32-bit floats"
    ))
}

/// Checks every sample of a rendered buffer with [`check_rendered`].
pub(crate) fn check_rendered_buffer(buffer: &SampleBuffer) -> Result<(), RenderError> {
    let mut extra = Vec::new();
    for (index, sample) in buffer.samples.iter().enumerate() {
        extra.clear();
        for channel in &buffer.channels {
            extra.extend_from_slice(channel.get(index));
        }
        check_rendered(sample, &extra, buffer.width, buffer.height)?;
    }
    Ok(())
}

/// Renders straight into a `.tlfr` file, a batch of pixels at a time, so buffers larger
/// than memory can be written.
pub fn render_to_native(
    scene: &Scene,
    options: &RenderOptions,
    path: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), RenderError> {
    let (camera, options) = &prepare(scene, options)?;
    let channels: &[(&str, u32)] = if options.extra_channels {
        &EXTRA_CHANNELS
    } else {
        &[]
    };
    let mut writer = NativeWriter::create_indexed(
        path,
        options.width,
        options.height,
        &camera.core_camera(),
        channels,
        DEFAULT_TILE_SIZE,
    )?;
    let pixels = options.width as u64 * options.height as u64;
    let batch = (STREAM_BATCH_SAMPLES / options.spp as u64).max(1);
    // Several pixels per task keep the per-task overhead small.
    let per_task = (batch / (8 * rayon::current_num_threads() as u64)).max(1);
    // In the index's tile order, the writer puts each record straight into place.
    let order = TileOrder::new(options.width, options.height, DEFAULT_TILE_SIZE);
    for start in (0..pixels).step_by(batch as usize) {
        let end = (start + batch).min(pixels);
        let firsts: Vec<u64> = (start..end).step_by(per_task as usize).collect();
        let tasks: Vec<(Vec<Sample>, Vec<f32>)> = firsts
            .into_par_iter()
            .map(|first| {
                let last = (first + per_task).min(end);
                let pixels = (first..last).map(|k| order.pixel(k));
                render_pixel_list(scene, camera, options, pixels, last - first)
            })
            .collect();
        for (samples, extra) in tasks {
            let mut values = extra.chunks_exact(EXTRA_VALUES);
            for s in &samples {
                let extra = values.next().unwrap_or(&[]);
                check_rendered(s, extra, options.width, options.height)?;
                writer.push(s, extra)?;
            }
            progress(samples.len() as u64);
        }
    }
    writer.finish()?;
    Ok(())
}

/// Renders a box-filtered image (the mean of each pixel's samples) without keeping samples:
/// memory stays constant in `spp`, for high-spp references.
pub fn render_image(
    scene: &Scene,
    options: &RenderOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Image, RenderError> {
    if options.overscan > 0 {
        return Err(RenderError::Invalid(
            "overscan applies to sample buffers; an image is rendered without a guard band".into(),
        ));
    }
    let (camera, _) = prepare(scene, options)?;
    let rows: Vec<Vec<[f32; 3]>> = (0..options.height)
        .into_par_iter()
        .map(|y| {
            let row = (0..options.width)
                .map(|x| {
                    let mut sum = [0.0f64; 3];
                    for i in 0..options.spp {
                        let p = sample_point_from(options.sampler, x, y, i, options.seed);
                        let s = shade(scene, &camera, &p, None);
                        for (a, b) in sum.iter_mut().zip(s.radiance) {
                            *a += b as f64;
                        }
                    }
                    sum.map(|v| (v / options.spp as f64) as f32)
                })
                .collect();
            progress(options.width as u64 * options.spp as u64);
            row
        })
        .collect();
    let image = Image {
        width: options.width,
        height: options.height,
        pixels: rows.into_iter().flatten().collect(),
    };
    if let Some(i) = image
        .pixels
        .iter()
        .position(|p| p.iter().any(|v| !v.is_finite()))
    {
        let pixel = ((i as u32) % options.width, (i as u32) / options.width);
        return Err(overflow_error(pixel, "mean radiance is not finite"));
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_order_visits_every_pixel_once_a_tile_at_a_time() {
        let (width, height, tile) = (21, 10, 8);
        let order = TileOrder::new(width, height, tile);
        let pixels: Vec<(u32, u32)> = (0..(width * height) as u64)
            .map(|k| order.pixel(k))
            .collect();
        let mut seen = vec![false; (width * height) as usize];
        for &(x, y) in &pixels {
            assert!(x < width && y < height && !seen[(y * width + x) as usize]);
            seen[(y * width + x) as usize] = true;
        }
        let tiles: Vec<u32> = pixels
            .iter()
            .map(|(x, y)| (y / tile) * 3 + x / tile)
            .collect();
        assert!(tiles.windows(2).all(|t| t[0] <= t[1]), "{tiles:?}");
        assert_eq!(&pixels[..3], &[(0, 0), (1, 0), (2, 0)]);
        assert_eq!(pixels[8], (0, 1));
        assert_eq!(pixels[64], (8, 0));
    }

    #[test]
    fn pilot_rate_is_positive_and_checks_options() {
        let scene = crate::load_scene("shadows").unwrap();
        let options = RenderOptions {
            width: 64,
            height: 36,
            spp: 4,
            ..RenderOptions::default()
        };
        let rate = pilot_rate(&scene, &options).unwrap();
        assert!(rate.is_finite() && rate > 0.0, "{rate}");
        let bad = RenderOptions { spp: 0, ..options };
        assert!(pilot_rate(&scene, &bad).is_err());
    }
}
