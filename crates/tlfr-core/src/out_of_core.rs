//! Reconstruction of a `.tlfr` buffer of any size, tile by tile, with the same result as the
//! reconstruction of the whole buffer in memory.
//!
//! A [`TilePlan`] comes from one pass over the file in bounded memory: what only the whole
//! buffer tells (its samples per pixel, hence the gather radius; the grouping of every block of
//! locations, from the blur of the samples that fall in it; the samples left out) and, for
//! each cell of 16 x 16 pixels, its *guard band*: the farthest any of its kept samples'
//! trajectories strays from the pixel it was taken in ([`LinearTrajectory`]: defocus over the
//! whole lens, motion over the whole shutter, the model's error) plus the largest gather
//! radius. Each tile, a square of the display window aligned to the blocks of dense
//! reconstruction, is then reconstructed from the samples of the pixels of its
//! [`TilePlan::region`] alone (the tile and the pixels of every cell whose guard band reaches
//! it, read through the file's spatial index with [`native::read_samples_in`]): every sample
//! that can be gathered for a location of the tile is among them, and the locations, their
//! scrambling (seeded by absolute pixel coordinates), the gather radius and the groupings are
//! those of the whole, so each pixel's estimate and box moment are. A strong blur in one part
//! of the image thus widens only the regions of the tiles near it. The per-pixel estimates of
//! all tiles are then combined with box integration over the whole window at once
//! ([`finish_image`]), as in memory: the blend's windows cross tile borders.

use crate::box_filter::BoxMoment;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::format::native;
use crate::image::Image;
use crate::recon::dense::{BlockBlur, Estimate, Grouping, BLOCK};
use crate::recon::lens_integral::{self, LensEstimate};
use crate::recon::preprocess::{coc_limit, LinearTrajectory, Prepared, MAX_RADIANCE};
use crate::recon::{
    dispersion, finish_image, location, DroppedCounts, ReconstructOptions, ReconstructStats,
    Reconstructor, WholeBuffer,
};
use crate::sample::check_image_size;
use serde::{Deserialize, Serialize};
use std::borrow::Borrow;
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
    /// The widest guard band of any cell, in pixels.
    pub guard: u32,
    /// Pixels per side of the cells of [`TilePlan::cell_guards`] (the last column and row
    /// narrower).
    pub cell_size: u32,
    /// For each cell of the image, row-major: how far, in pixels along either axis, from the
    /// pixels of the cell a location may gather one of the cell's samples (0 for a cell
    /// with none). A tile reads a cell's samples when it has pixels that near.
    pub cell_guards: Vec<u32>,
    /// Samples in each cell, row-major.
    pub cell_samples: Vec<u64>,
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
    /// Each pixel's lens integral, `None` where it has none or the options do not ask for
    /// it ([`ReconstructOptions::lens_integral`]).
    pub lens: Vec<Option<LensEstimate>>,
    /// What the tile's reconstruction did.
    pub stats: ReconstructStats,
    /// Samples read for the tile (its own and its guard band's).
    pub samples_read: u64,
}

/// First bytes of [`TilePart::to_bytes`]'s encoding.
const PART_MAGIC: &[u8; 8] = b"TLFRPART";

/// Version of [`TilePart::to_bytes`]'s encoding.
const PART_VERSION: u32 = 2;

/// Little-endian `f32` values per pixel in [`TilePart::to_bytes`]: the estimate's mean,
/// variance and mean of its first half of locations, the box moment's mean and variance, the
/// lens integral's mean and variance (-1 where the pixel has none).
const PART_VALUES_PER_PIXEL: usize = 15;

/// What [`TilePart::to_bytes`] stores before the pixels, as JSON.
#[derive(Serialize, Deserialize)]
struct PartHeader {
    tile: PixelWindow,
    samples_read: u64,
    stats: ReconstructStats,
}

impl TilePart {
    /// The part as bytes, to send to another process: `TLFRPART`, the version (u32), the
    /// length of a JSON header (u32) holding the tile, the samples read and the stats, the
    /// header, then each pixel's estimate (mean, variance, half mean), box moment (mean,
    /// variance) and lens integral (mean, variance, or a variance of -1 for none) as fifteen
    /// little-endian `f32`s, row-major. [`TilePart::from_bytes`] gives the part back
    /// exactly.
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&PartHeader {
            tile: self.tile,
            samples_read: self.samples_read,
            stats: self.stats.clone(),
        })
        .expect("a part's header serialises");
        let pixels = self.estimates.len();
        let mut bytes = Vec::with_capacity(16 + header.len() + pixels * PART_VALUES_PER_PIXEL * 4);
        bytes.extend_from_slice(PART_MAGIC);
        bytes.extend_from_slice(&PART_VERSION.to_le_bytes());
        bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&header);
        for ((e, b), lens) in self.estimates.iter().zip(&self.boxes).zip(&self.lens) {
            let l = lens.unwrap_or(LensEstimate {
                rgb: [0.0; 3],
                variance: -1.0,
            });
            let values = [
                e.rgb[0], e.rgb[1], e.rgb[2], e.variance, e.half[0], e.half[1], e.half[2],
                b.mean[0], b.mean[1], b.mean[2], b.variance, l.rgb[0], l.rgb[1], l.rgb[2],
                l.variance,
            ];
            for v in values {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        bytes
    }

    /// The part [`TilePart::to_bytes`] encoded; an error says what is wrong with bytes that
    /// are not such an encoding (a wrong start or version, a header that does not parse, a
    /// pixel count that does not match the tile, a NaN or an infinite mean).
    pub fn from_bytes(bytes: &[u8]) -> Result<TilePart> {
        let bad = |m: &str| Error::Invalid(format!("not an encoded tile part: {m}"));
        let word = |at: usize| -> Option<u32> {
            let b = bytes.get(at..at + 4)?;
            Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        if bytes.get(..8) != Some(&PART_MAGIC[..]) {
            return Err(bad("it does not start with TLFRPART"));
        }
        match word(8) {
            Some(PART_VERSION) => {}
            Some(v) => return Err(bad(&format!("version {v}, expected {PART_VERSION}"))),
            None => return Err(bad("truncated before its version")),
        }
        let header_len = word(12).ok_or_else(|| bad("truncated before its header"))? as usize;
        let header_end = 16usize
            .checked_add(header_len)
            .filter(|&end| end <= bytes.len())
            .ok_or_else(|| bad("truncated in its header"))?;
        let header: PartHeader = serde_json::from_slice(&bytes[16..header_end])
            .map_err(|e| bad(&format!("header: {e}")))?;
        let t = header.tile;
        let pixels = t.width as usize * t.height as usize;
        let values = &bytes[header_end..];
        if values.len() != pixels * PART_VALUES_PER_PIXEL * 4 {
            return Err(bad(&format!(
                "{} bytes of pixels for a {}x{} tile, expected {}",
                values.len(),
                t.width,
                t.height,
                pixels * PART_VALUES_PER_PIXEL * 4
            )));
        }
        let mut estimates = Vec::with_capacity(pixels);
        let mut boxes = Vec::with_capacity(pixels);
        let mut lens = Vec::with_capacity(pixels);
        for pixel in values.chunks_exact(PART_VALUES_PER_PIXEL * 4) {
            let mut v = [0f32; PART_VALUES_PER_PIXEL];
            for (value, b) in v.iter_mut().zip(pixel.chunks_exact(4)) {
                *value = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
            let means_finite = [&v[..3], &v[4..10], &v[11..14]]
                .iter()
                .all(|m| m.iter().all(|x| x.is_finite()));
            if !means_finite || v[3].is_nan() || v[10].is_nan() || v[14].is_nan() {
                return Err(bad("a pixel's mean is not finite or its variance is NaN"));
            }
            estimates.push(Estimate {
                rgb: [v[0], v[1], v[2]],
                variance: v[3],
                half: [v[4], v[5], v[6]],
            });
            boxes.push(BoxMoment {
                mean: [v[7], v[8], v[9]],
                variance: v[10],
            });
            lens.push((v[14] >= 0.0).then_some(LensEstimate {
                rgb: [v[11], v[12], v[13]],
                variance: v[14],
            }));
        }
        Ok(TilePart {
            tile: t,
            estimates,
            boxes,
            lens,
            stats: header.stats,
            samples_read: header.samples_read,
        })
    }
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
        let mut pass = Pass::new(CellGrid::new(width, height, CELL));
        native::for_each_batch(path, |samples| {
            let mut prepared = Vec::with_capacity(samples.len());
            for s in samples {
                pass.clamped += s.radiance.iter().any(|c| c.abs() > MAX_RADIANCE) as u64;
                match (
                    Prepared::classify(s, &coc, limit),
                    s.pixel_in(width, height),
                ) {
                    (Ok(p), Some(pixel)) => {
                        pass.keep(pixel, reach(&p, &coc));
                        prepared.push(p);
                    }
                    (Ok(_), None) => {}
                    (Err(reason), _) => pass.dropped.add(reason),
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
        let guard_of = |(reach, samples): (&f32, &u64)| {
            let guard = (reach * 1.001 + largest + GUARD_MARGIN).ceil();
            match (samples, guard.is_finite() && guard < whole_image as f32) {
                (0, _) => 0,
                (_, true) => guard as u32,
                (_, false) => whole_image,
            }
        };
        let cell_guards: Vec<u32> = pass.reach.iter().zip(&pass.samples).map(guard_of).collect();
        Ok(TilePlan {
            width,
            height,
            window,
            tile_size,
            guard: cell_guards.iter().copied().max().unwrap_or(0),
            cell_size: CELL,
            cell_guards,
            cell_samples: pass.samples,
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
        self.tiles_of_size(self.tile_size)
    }

    /// The tiles of the window in squares of `t` pixels, row-major.
    fn tiles_of_size(&self, t: u32) -> Vec<PixelWindow> {
        let w = self.window;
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

    /// The pixels whose samples the reconstruction of `tile` reads: the tile and, from
    /// each cell, the pixels within the cell's guard band of the tile.
    pub fn region(&self, tile: PixelWindow) -> PixelWindow {
        let cells = CellGrid::new(self.width, self.height, self.cell_size);
        let (mut x0, mut y0) = (tile.x, tile.y);
        let (mut x1, mut y1) = (tile.x + tile.width, tile.y + tile.height);
        let near = |start: u32, end: u32, count: u32| {
            let first = start.saturating_sub(self.guard) / self.cell_size;
            let last = end.saturating_add(self.guard).div_ceil(self.cell_size);
            first..last.min(count)
        };
        for row in near(tile.y, tile.y + tile.height, cells.rows) {
            for column in near(tile.x, tile.x + tile.width, cells.columns) {
                let i = row as usize * cells.columns as usize + column as usize;
                let guard = self.cell_guards[i];
                let size = self.cell_size;
                let cell_x = (column * size, ((column + 1) * size).min(self.width));
                let cell_y = (row * size, ((row + 1) * size).min(self.height));
                let xs = within_guard(cell_x, (tile.x, tile.x + tile.width), guard);
                let ys = within_guard(cell_y, (tile.y, tile.y + tile.height), guard);
                if self.cell_samples[i] > 0 && xs.0 < xs.1 && ys.0 < ys.1 {
                    (x0, x1) = (x0.min(xs.0), x1.max(xs.1));
                    (y0, y1) = (y0.min(ys.0), y1.max(ys.1));
                }
            }
        }
        PixelWindow {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }

    /// Samples in the cells that `region` touches: at least those of its pixels.
    fn samples_in(&self, region: PixelWindow) -> u64 {
        let size = self.cell_size;
        let columns = self.width.div_ceil(size) as usize;
        let rows = region.y / size..(region.y + region.height).div_ceil(size);
        let cols = region.x / size..(region.x + region.width).div_ceil(size);
        rows.flat_map(|r| cols.clone().map(move |c| r as usize * columns + c as usize))
            .map(|i| self.cell_samples[i])
            .sum()
    }

    /// About how many samples the tiles read in all (each tile's region's cells'): the
    /// buffer's samples and, for each tile, those of its guard band.
    pub fn samples_to_read(&self) -> u64 {
        self.tiles()
            .into_iter()
            .map(|tile| self.samples_in(self.region(tile)))
            .sum()
    }

    /// Bytes of memory the reconstruction of the largest tile of `tile_size` pixels takes,
    /// about: the samples it reads, their pre-processed copies and hierarchy, the per-pixel
    /// tables of the whole image, and the whole window's estimates.
    pub fn tile_bytes(&self, tile_size: u32) -> u64 {
        let pixels = self.width as u64 * self.height as u64;
        let samples = self
            .tiles_of_size(tile_size)
            .into_iter()
            .map(|tile| self.samples_in(self.region(tile)))
            .max()
            .unwrap_or(0);
        samples * (self.record_bytes + IN_CORE_BYTES_PER_SAMPLE) + pixels * PER_PIXEL_BYTES
    }
}

/// Pixels per side of the cells over which the plan records how far samples reach.
const CELL: u32 = BLOCK;

/// What one pass over a file found.
struct Pass {
    kept: u64,
    clamped: u64,
    dropped: DroppedCounts,
    cells: CellGrid,
    /// The largest reach of a kept sample of each cell.
    reach: Vec<f32>,
    samples: Vec<u64>,
}

impl Pass {
    fn new(cells: CellGrid) -> Pass {
        Pass {
            kept: 0,
            clamped: 0,
            dropped: DroppedCounts::default(),
            reach: vec![0.0; cells.count()],
            samples: vec![0; cells.count()],
            cells,
        }
    }

    /// Records a kept sample taken in pixel `(x, y)`, whose trajectory reaches `reach`.
    fn keep(&mut self, (x, y): (u32, u32), reach: f32) {
        let cell = self.cells.of(x, y);
        self.reach[cell] = self.reach[cell].max(reach);
        self.samples[cell] += 1;
    }
}

/// The image cut into squares of `size` pixels, row-major.
#[derive(Clone, Copy)]
struct CellGrid {
    size: u32,
    columns: u32,
    rows: u32,
}

impl CellGrid {
    fn new(width: u32, height: u32, size: u32) -> CellGrid {
        CellGrid {
            size,
            columns: width.div_ceil(size),
            rows: height.div_ceil(size),
        }
    }

    fn count(&self) -> usize {
        self.columns as usize * self.rows as usize
    }

    /// The cell of pixel `(x, y)`.
    fn of(&self, x: u32, y: u32) -> usize {
        (y / self.size) as usize * self.columns as usize + (x / self.size) as usize
    }
}

/// The pixels `[start, end)` along one axis of a cell `[cell_start, cell_end)` that lie
/// within `guard` pixels of `[tile_start, tile_end)`: empty where none do.
fn within_guard(cell: (u32, u32), tile: (u32, u32), guard: u32) -> (u32, u32) {
    let start = cell.0.max(tile.0.saturating_sub(guard));
    let end = cell.1.min(tile.1.saturating_add(guard));
    (start, end.max(start))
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
/// the estimates, box moments and lens integrals of the window, the image.
const PER_PIXEL_BYTES: u64 = 128;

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
    let part = native::read_samples_in(path, tile, plan.region(tile))?;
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
    let lens = match options.integrates_lens() {
        true => reconstructor.lens_integrals(),
        false => vec![None; estimates.len()],
    };
    Ok(TilePart {
        tile,
        estimates,
        boxes: reconstructor.box_moments().to_vec(),
        lens,
        stats,
        samples_read,
    })
}

/// The image of the window from every tile of `plan`, each given once, in any order, and how
/// many of its pixels were not a number ([`finish_image`]).
pub fn assemble<P: Borrow<TilePart>>(
    plan: &TilePlan,
    parts: &[P],
    options: &ReconstructOptions,
) -> Result<(Image, u64)> {
    let w = plan.window;
    let pixels = (w.width * w.height) as usize;
    let mut estimates = vec![Estimate::default(); pixels];
    let mut boxes = vec![BoxMoment::default(); pixels];
    let mut lens = vec![None; pixels];
    let mut seen = vec![false; plan.tiles().len()];
    let tiles = plan.tiles();
    for part in parts {
        let part = part.borrow();
        let slot = tiles.iter().position(|t| *t == part.tile);
        let area = (part.tile.width * part.tile.height) as usize;
        match slot {
            Some(i)
                if !seen[i]
                    && [part.estimates.len(), part.boxes.len(), part.lens.len()] == [area; 3] =>
            {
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
            boxes[at..at + t.width as usize].copy_from_slice(&part.boxes[from.clone()]);
            lens[at..at + t.width as usize].copy_from_slice(&part.lens[from]);
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        let t = tiles[missing];
        return Err(Error::Invalid(format!(
            "tile {}x{} at ({}, {}) is missing",
            t.width, t.height, t.x, t.y
        )));
    }
    let (mut image, nan_pixels) = finish_image((w.width, w.height), &estimates, &boxes, options);
    if options.integrates_lens() {
        lens_integral::apply(&mut image, &estimates, &lens);
    }
    Ok((image, nan_pixels))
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
    let (image, nan_pixels) = assemble(plan, &parts, options)?;
    stats.nan_pixels = nan_pixels;
    stats.reconstruct_seconds = start.elapsed().as_secs_f64() - stats.hierarchy_seconds;
    Ok((image, stats))
}
