//! Reconstruction of a `.tlfr` buffer of any size, tile by tile, with the same result as the
//! reconstruction of the whole buffer in memory.
//!
//! A [`TilePlan`] comes from one pass over the file in bounded memory: what only the whole
//! buffer tells (its samples per pixel, hence the gather radius; the grouping of every block of
//! locations, from the blur of the samples that fall in it; the samples left out) and the
//! *guard band*, the farthest any kept sample's trajectory strays from the pixel it was taken
//! in ([`LinearTrajectory`]: defocus over the whole lens, motion over the whole shutter, the
//! model's error) plus the largest gather radius. Each tile, a square of the display window
//! aligned to the blocks of dense reconstruction, is then reconstructed from the samples of
//! its pixels and its guard band alone ([`native::read_region`], through the file's spatial
//! index): every sample that can be gathered for a location of the tile is among them, and the
//! locations, their scrambling (seeded by absolute pixel coordinates), the gather radius and
//! the groupings are those of the whole, so each pixel's estimate and box moment are. The
//! per-pixel estimates of all tiles are then combined with box integration over the whole
//! window at once ([`finish_image`]), as in memory: the blend's windows cross tile borders.

use crate::box_filter::BoxMoment;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::format::native;
use crate::image::Image;
use crate::recon::dense::{BlockBlur, Estimate, Grouping, BLOCK};
use crate::recon::preprocess::{coc_limit, LinearTrajectory, Prepared, MAX_RADIANCE};
use crate::recon::{
    dispersion, finish_image, location, DroppedCounts, ReconstructOptions, ReconstructStats,
    Reconstructor, WholeBuffer,
};
use crate::sample::check_image_size;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// What tile-by-tile reconstruction of one buffer needs from the whole buffer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TilePlan {
    /// Image width of the samples, in pixels.
    pub width: u32,
    /// Image height of the samples, in pixels.
    pub height: u32,
    /// The pixels reconstructed: the display window, or the whole image.
    pub window: PixelWindow,
    /// Pixels per side of a tile: a multiple of [`BLOCK`].
    pub tile_size: u32,
    /// Pixels read around each tile.
    pub guard: u32,
    /// The whole buffer's samples per pixel.
    pub nominal_spp: u32,
    /// The grouping of every block of the window, row-major.
    pub groupings: Vec<Grouping>,
    /// Samples in the file.
    pub sample_count: u64,
    /// Bytes per sample record in the file.
    pub record_bytes: u64,
    /// Samples left out behind the camera.
    pub dropped_behind_camera: u64,
    /// Samples left out with a circle of confusion beyond the limit.
    pub dropped_out_of_range: u64,
    /// Samples whose radiance is clamped.
    pub clamped_radiance: u64,
    /// Seconds the pass over the file took.
    pub plan_seconds: f64,
}

/// One reconstructed tile: its pixels' estimates and box moments, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct TilePart {
    /// The tile.
    pub tile: PixelWindow,
    /// Each pixel's estimate.
    pub estimates: Vec<Estimate>,
    /// Each pixel's box moment.
    pub boxes: Vec<BoxMoment>,
    /// What the tile's reconstruction did.
    pub stats: ReconstructStats,
    /// Samples read for the tile (its own and its guard band's).
    pub samples_read: u64,
}

/// Margin added to the guard band for rounding, in pixels (a location on a pixel's far edge,
/// the sharp-sample lookup of the next pixel).
const GUARD_MARGIN: f32 = 2.0;

impl TilePlan {
    /// The plan for the `.tlfr` file at `path` in tiles of `tile_size` pixels: one pass over
    /// its samples, a batch at a time.
    pub fn new(path: &Path, tile_size: u32) -> Result<TilePlan> {
        if tile_size == 0 || tile_size % BLOCK != 0 {
            return Err(Error::Invalid(format!(
                "tile size {tile_size} is not a positive multiple of {BLOCK} pixels"
            )));
        }
        let start = Instant::now();
        let summary = native::summary(path)?;
        let (width, height) = (summary.width, summary.height);
        let coc = summary.camera.coc;
        let in_file = |m: String| Error::format(path, m);
        if !(coc.c0.is_finite() && coc.c1.is_finite()) {
            return Err(in_file(format!(
                "circle-of-confusion coefficients ({}, {}) are not finite",
                coc.c0, coc.c1
            )));
        }
        check_image_size(width, height, summary.sample_count)
            .map_err(|m| in_file(format!("cannot reconstruct {m}")))?;
        let window = summary
            .camera
            .output_window(width, height)
            .map_err(|e| in_file(e.to_string()))?;
        let limit = coc_limit(width, height);
        let mut blur = BlockBlur::new(window);
        let mut pass = Pass::default();
        native::for_each_batch(path, |samples| {
            let mut prepared = Vec::with_capacity(samples.len());
            for s in samples {
                pass.clamped += s.radiance.iter().any(|c| c.abs() > MAX_RADIANCE) as u64;
                match Prepared::classify(s, &coc, limit) {
                    Ok(p) => {
                        pass.reach = pass.reach.max(reach(&p, &coc));
                        prepared.push(p);
                    }
                    Err(reason) => pass.dropped.add(reason),
                }
            }
            pass.kept += prepared.len() as u64;
            blur.add(&prepared, &coc);
            Ok(())
        })?;
        let dropped = pass.dropped;
        if pass.kept == 0 && summary.sample_count > 0 {
            return Err(in_file(format!(
                "nothing to reconstruct: all {} samples are left out ({})",
                summary.sample_count,
                dropped.reasons(&coc, width, height)
            )));
        }
        let nominal_spp = dispersion::nominal_spp_of(width, height, summary.sample_count);
        let largest =
            dispersion::dispersion(nominal_spp) * (1u32 << location::MAX_DOUBLINGS) as f32;
        let whole_image = width.max(height);
        let guard = (pass.reach * 1.001 + largest + GUARD_MARGIN).ceil();
        let guard = if guard.is_finite() && guard < whole_image as f32 {
            guard as u32
        } else {
            whole_image
        };
        Ok(TilePlan {
            width,
            height,
            window,
            tile_size,
            guard,
            nominal_spp,
            groupings: blur.groupings(),
            sample_count: summary.sample_count,
            record_bytes: summary.record_bytes,
            dropped_behind_camera: dropped.behind_camera,
            dropped_out_of_range: dropped.out_of_range,
            clamped_radiance: pass.clamped,
            plan_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The tiles of the window, row-major: squares of `tile_size` pixels from the window's
    /// corner, the last column and row narrower.
    pub fn tiles(&self) -> Vec<PixelWindow> {
        let w = self.window;
        let t = self.tile_size;
        let mut tiles = Vec::new();
        for y in (0..w.height).step_by(t as usize) {
            for x in (0..w.width).step_by(t as usize) {
                tiles.push(PixelWindow {
                    x: w.x + x,
                    y: w.y + y,
                    width: t.min(w.width - x),
                    height: t.min(w.height - y),
                });
            }
        }
        tiles
    }

    /// The groupings of the blocks of `tile` (one of [`TilePlan::tiles`]), row-major.
    fn groupings_of(&self, tile: PixelWindow) -> Vec<Grouping> {
        let blocks_x = self.window.width.div_ceil(BLOCK) as usize;
        let (bx, by) = (
            ((tile.x - self.window.x) / BLOCK) as usize,
            ((tile.y - self.window.y) / BLOCK) as usize,
        );
        let (bw, bh) = (
            tile.width.div_ceil(BLOCK) as usize,
            tile.height.div_ceil(BLOCK) as usize,
        );
        (by..by + bh)
            .flat_map(|row| self.groupings[row * blocks_x + bx..row * blocks_x + bx + bw].to_vec())
            .collect()
    }

    /// Refuses a tile that is not one of [`TilePlan::tiles`].
    fn check_tile(&self, tile: PixelWindow) -> Result<()> {
        if self.tiles().contains(&tile) {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "{}x{} at ({}, {}) is not a tile of the plan",
                tile.width, tile.height, tile.x, tile.y
            )))
        }
    }

    /// Bytes of memory the reconstruction of one tile of `tile_size` pixels takes, about:
    /// its samples and guard band's at the file's mean density, their pre-processed copies and
    /// hierarchy, the per-pixel tables of the whole image, and the whole window's estimates.
    pub fn tile_bytes(&self, tile_size: u32) -> u64 {
        let side = (tile_size as u64 + 2 * self.guard as u64)
            .min(self.width as u64)
            .max(1);
        let rows = (tile_size as u64 + 2 * self.guard as u64).min(self.height as u64);
        let pixels = self.width as u64 * self.height as u64;
        let density = self.sample_count as f64 / pixels.max(1) as f64;
        let samples = (density * (side * rows) as f64).ceil() as u64;
        samples * (self.record_bytes + IN_CORE_BYTES_PER_SAMPLE) + pixels * PER_PIXEL_BYTES
    }
}

/// What one pass over a file found.
#[derive(Default)]
struct Pass {
    kept: u64,
    clamped: u64,
    reach: f32,
    dropped: DroppedCounts,
}

/// How far, in pixels along either axis, the trajectory of `p` can lead from the position
/// where it was taken: twice its linear model's reach over the lens and shutter (the position
/// is on the trajectory too) plus the model's error; infinite for a trajectory that cannot be
/// bounded, which every gather scans.
fn reach(p: &Prepared, coc: &crate::camera::CocCoefficients) -> f32 {
    match LinearTrajectory::new(p, coc) {
        Some(lin) => {
            let along = |motion: f32| lin.k.abs() + 0.5 * motion.abs() + lin.err;
            2.0 * along(lin.mx).max(along(lin.my))
        }
        None => f32::INFINITY,
    }
}

/// Memory of reconstruction per sample beyond its decoded record: its pre-processed copy and
/// its share of the sharp-sample table, held beside the decoded samples until they are freed,
/// after which the hierarchy takes less (measured: 1280x720 at 16 spp, 14.7 M samples of 56
/// bytes, peaks at 1.44 GB in memory, about 98 bytes per sample with the per-pixel tables).
pub const IN_CORE_BYTES_PER_SAMPLE: u64 = 40;

/// Memory per pixel of the whole image beyond the samples: box sums, the sharp-sample table,
/// the estimates and box moments of the window, the image.
const PER_PIXEL_BYTES: u64 = 96;

/// About how many bytes reconstructing the whole `.tlfr` buffer described by `summary` in
/// memory takes.
pub fn in_core_bytes(summary: &native::Summary) -> u64 {
    let pixels = summary.width as u64 * summary.height as u64;
    summary.sample_count * (summary.record_bytes + IN_CORE_BYTES_PER_SAMPLE)
        + pixels * PER_PIXEL_BYTES
}

/// Reconstructs tile `tile` (one of `plan`'s) of the `.tlfr` file at `path`, reading only the
/// samples of its pixels and guard band.
pub fn reconstruct_tile(
    path: &Path,
    plan: &TilePlan,
    tile: PixelWindow,
    options: &ReconstructOptions,
) -> Result<TilePart> {
    plan.check_tile(tile)?;
    let part = native::read_region(path, tile, plan.guard)?;
    let whole = WholeBuffer {
        nominal_spp: plan.nominal_spp,
        groupings: plan.groupings_of(tile),
    };
    let in_file = |e: Error| match e {
        Error::Invalid(m) => Error::format(path, m),
        other => other,
    };
    let samples_read = part.len() as u64;
    let reconstructor = Reconstructor::for_part(part, &whole).map_err(in_file)?;
    let (estimates, stats) = reconstructor
        .estimates(options, &|_, _| {})
        .map_err(in_file)?;
    Ok(TilePart {
        tile,
        estimates,
        boxes: reconstructor.box_moments().to_vec(),
        stats,
        samples_read,
    })
}

/// The image of the window from every tile of `plan`, each given once, in any order.
pub fn assemble(
    plan: &TilePlan,
    parts: &[TilePart],
    options: &ReconstructOptions,
) -> Result<Image> {
    let w = plan.window;
    let pixels = (w.width * w.height) as usize;
    let mut estimates = vec![Estimate::default(); pixels];
    let mut boxes = vec![BoxMoment::default(); pixels];
    let mut seen = vec![false; plan.tiles().len()];
    let tiles = plan.tiles();
    for part in parts {
        let slot = tiles.iter().position(|t| *t == part.tile);
        let area = (part.tile.width * part.tile.height) as usize;
        match slot {
            Some(i) if !seen[i] && part.estimates.len() == area && part.boxes.len() == area => {
                seen[i] = true
            }
            _ => {
                return Err(Error::Invalid(format!(
                    "tile {}x{} at ({}, {}) is not a tile of the plan, comes twice or has the \
                     wrong number of pixels",
                    part.tile.width, part.tile.height, part.tile.x, part.tile.y
                )))
            }
        }
        let t = part.tile;
        for row in 0..t.height {
            let from = (row * t.width) as usize..((row + 1) * t.width) as usize;
            let at = ((t.y - w.y + row) * w.width + t.x - w.x) as usize;
            estimates[at..at + t.width as usize].copy_from_slice(&part.estimates[from.clone()]);
            boxes[at..at + t.width as usize].copy_from_slice(&part.boxes[from]);
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        let t = tiles[missing];
        return Err(Error::Invalid(format!(
            "tile {}x{} at ({}, {}) is missing",
            t.width, t.height, t.x, t.y
        )));
    }
    Ok(finish_image(
        (w.width, w.height),
        &estimates,
        &boxes,
        options,
    ))
}

/// Reconstructs the `.tlfr` file at `path` tile by tile with `plan` (one tile in memory at a
/// time, each in parallel on the current rayon pool): the image the whole buffer gives in
/// memory, bit for bit. `progress(done, total)` counts tiles.
pub fn reconstruct(
    path: &Path,
    plan: &TilePlan,
    options: &ReconstructOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<(Image, ReconstructStats)> {
    let start = Instant::now();
    let tiles = plan.tiles();
    let mut parts = Vec::with_capacity(tiles.len());
    let mut stats = ReconstructStats {
        dropped_behind_camera: plan.dropped_behind_camera,
        dropped_out_of_range: plan.dropped_out_of_range,
        clamped_radiance: plan.clamped_radiance,
        nominal_spp: plan.nominal_spp,
        radius: dispersion::dispersion(plan.nominal_spp),
        ..Default::default()
    };
    for (done, tile) in tiles.iter().enumerate() {
        let mut part = reconstruct_tile(path, plan, *tile, options)?;
        let s = &part.stats;
        stats.queries += s.queries;
        stats.regathers += s.regathers;
        stats.candidates += s.candidates;
        stats.hits += s.hits;
        stats.uncovered += s.uncovered;
        stats.empty += s.empty;
        stats.hierarchy_seconds += s.hierarchy_seconds;
        stats.unbounded_samples = stats.unbounded_samples.max(s.unbounded_samples);
        stats.hierarchy_bytes = stats.hierarchy_bytes.max(s.hierarchy_bytes);
        part.stats = ReconstructStats::default();
        parts.push(part);
        progress(done as u64 + 1, tiles.len() as u64);
    }
    let image = assemble(plan, &parts, options)?;
    stats.reconstruct_seconds = start.elapsed().as_secs_f64() - stats.hierarchy_seconds;
    Ok((image, stats))
}
