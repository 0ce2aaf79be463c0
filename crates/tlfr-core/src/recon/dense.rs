//! Dense reconstruction: many locations per pixel, averaged.
//!
//! Work is split into square blocks of pixels, reconstructed in parallel and independently
//! (so the image does not depend on the thread count). Inside a block, pixels are grouped in
//! small tiles, and the tile's locations are bucketed by cells of (u, v, t). The hierarchy is
//! walked once per block and time cell (the whole lens) and each (tile, cell) group of
//! locations gathers from that walk's candidates ([`gather::cell`](super::gather::cell)).

use super::gather::cell::{TimeCellLists, LIST_REACH};
use super::gather::Location;
use super::hierarchy::QueryBox;
use super::location::{reconstruct_with, Context, Scratch};
use super::pattern::Pattern;
use super::preprocess::Prepared;
use crate::camera::{CocCoefficients, PixelWindow};

/// Pixels per side of a parallel work block.
pub const BLOCK: u32 = 16;

/// How locations are grouped for candidate gathering.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Grouping {
    /// Pixels per side of a tile sharing candidate lists.
    pub tile: u32,
    /// Cells per lens axis.
    pub lens_cells: u32,
    /// Cells along time.
    pub time_cells: u32,
}

impl Default for Grouping {
    fn default() -> Self {
        Grouping {
            tile: 2,
            lens_cells: 2,
            time_cells: 2,
        }
    }
}

/// Screen distance, in pixels, that a sample of the block's mean defocus should sweep across
/// one lens cell: finer cells keep candidate lists short where the blur is wide, at the cost
/// of more hierarchy walks (measured on butterflies at 320x180 to 1280x720).
const CELL_SWEEP: f32 = 6.0;

/// Most cells per lens axis or along time.
const MAX_CELLS: u32 = 8;

impl Grouping {
    /// The grouping for a block whose samples have a mean circle-of-confusion radius of
    /// `coc` pixels and a mean screen motion over the shutter of `motion` pixels: the default
    /// up to 6 px of sweep per cell, then more lens or time cells (and 4x4-pixel tiles, so
    /// that each list still serves many locations) as the blur widens.
    pub fn for_blur(coc: f32, motion: f32) -> Grouping {
        let cells = |extent: f32| ((extent / CELL_SWEEP).ceil() as u32).clamp(2, MAX_CELLS);
        let (lens_cells, time_cells) = (cells(2.0 * coc), cells(motion));
        Grouping {
            tile: if lens_cells > 2 || time_cells > 2 {
                4
            } else {
                2
            },
            lens_cells,
            time_cells,
        }
    }
}

/// The grouping of every block of `window` (row-major, blocks of [`BLOCK`] pixels from the
/// window's corner), from the mean circle of confusion of the samples whose lens-centre
/// position falls in the block (samples outside the window count for the nearest block).
pub fn block_groupings(
    samples: &[Prepared],
    coc: &CocCoefficients,
    window: PixelWindow,
) -> Vec<Grouping> {
    let mut blur = BlockBlur::new(window);
    blur.add(samples, coc);
    blur.groupings()
}

/// The sums behind [`block_groupings`], which samples can be added to a batch at a time (in
/// the buffer's order, for the same sums), so that the groupings of a buffer too large for
/// memory come from one pass over its file.
#[derive(Clone, Debug)]
pub struct BlockBlur {
    window: PixelWindow,
    /// Per block: sums of the samples' CoC radii and motions, and their count.
    sums: Vec<(f64, f64, u64)>,
}

impl BlockBlur {
    /// No samples yet over the blocks of `window`.
    pub fn new(window: PixelWindow) -> BlockBlur {
        let blocks = window.width.div_ceil(BLOCK) as usize * window.height.div_ceil(BLOCK) as usize;
        BlockBlur {
            window,
            sums: vec![(0.0, 0.0, 0); blocks],
        }
    }

    /// Adds `samples`, whose CoC coefficients are `coc`.
    pub fn add(&mut self, samples: &[Prepared], coc: &CocCoefficients) {
        let window = self.window;
        let blocks_x = window.width.div_ceil(BLOCK) as usize;
        let blocks_y = window.height.div_ceil(BLOCK) as usize;
        for p in samples {
            if p.hw <= 0.0 {
                continue;
            }
            let block = |h: f32, origin: u32, blocks: usize| {
                let offset = (h / p.hw - origin as f32) / BLOCK as f32;
                (offset.max(0.0) as usize).min(blocks - 1)
            };
            let b = block(p.hx, window.x, blocks_x) + blocks_x * block(p.hy, window.y, blocks_y);
            let radius = coc.coc(p.hw).abs();
            let motion = p.motion[0].hypot(p.motion[1]) / p.hw;
            if radius.is_finite() && motion.is_finite() {
                self.sums[b].0 += radius as f64;
                self.sums[b].1 += motion as f64;
                self.sums[b].2 += 1;
            }
        }
    }

    /// The grouping of every block.
    pub fn groupings(&self) -> Vec<Grouping> {
        self.sums
            .iter()
            .map(|&(radius, motion, n)| {
                if n == 0 {
                    Grouping::default()
                } else {
                    let mean = |sum: f64| (sum / n as f64) as f32;
                    Grouping::for_blur(mean(radius), mean(motion))
                }
            })
            .collect()
    }
}

/// Per-thread working memory of dense reconstruction.
#[derive(Default)]
pub struct DenseScratch {
    /// Location reconstruction scratch.
    pub location: Scratch,
    lists: TimeCellLists,
    tiles: Vec<TileLocations>,
}

/// The locations of one tile, bucketed by cell.
#[derive(Default)]
struct TileLocations {
    /// Left column, top row, width and height in pixels.
    rect: (u32, u32, u32, u32),
    /// Each location and its pixel (row-major over the tile).
    queries: Vec<(Location, u16)>,
    /// Location indices, cell by cell, in index order within a cell.
    order: Vec<u32>,
    /// Start of each cell's run in `order`, and the end of the last.
    cell_start: Vec<u32>,
    /// Where the next location of each cell goes in `order` while sorting.
    cursor: Vec<u32>,
    /// The extent of each cell's locations.
    extents: Vec<Extent>,
    /// Each location's reconstructed value.
    values: Vec<[f32; 3]>,
    /// Sum of each pixel's values.
    sums: Vec<[f32; 3]>,
    /// Sum of each pixel's values at the first half of its location indices.
    half_sums: Vec<[f32; 3]>,
    /// Sum over each pixel's values and channels of the squared deviation from its mean.
    spreads: Vec<f32>,
}

/// How a tile's locations are bucketed: cells of (u, v, t).
#[derive(Clone, Copy)]
struct Cells {
    lens: u32,
    time: u32,
}

impl Cells {
    fn new(pattern: &Pattern, grouping: &Grouping) -> Cells {
        match pattern.at {
            Some(_) => Cells { lens: 1, time: 1 },
            None => Cells {
                lens: grouping.lens_cells,
                time: grouping.time_cells,
            },
        }
    }

    fn count(&self) -> usize {
        (self.lens * self.lens * self.time) as usize
    }

    /// The cells of time cell `ct`: every lens cell.
    fn at_time(&self, ct: u32) -> std::ops::Range<usize> {
        self.index(0, 0, ct)..self.index(0, 0, ct + 1)
    }

    fn index(&self, cu: u32, cv: u32, ct: u32) -> usize {
        (cu + self.lens * (cv + self.lens * ct)) as usize
    }

    fn of(&self, q: &Location) -> usize {
        let axis = |value: f32, cells: u32| ((value * cells as f32) as u32).min(cells - 1);
        let cu = axis(0.5 * (q.u + 1.0), self.lens);
        let cv = axis(0.5 * (q.v + 1.0), self.lens);
        self.index(cu, cv, axis(q.t, self.time))
    }
}

impl TileLocations {
    /// Generates the locations of the tile `rect` and buckets them by cell.
    fn fill(&mut self, pattern: &Pattern, cells: &Cells, rect: (u32, u32, u32, u32)) {
        let (x0, y0, width, height) = rect;
        self.rect = rect;
        self.queries.clear();
        for py in y0..y0 + height {
            for px in x0..x0 + width {
                let pixel = ((py - y0) * width + px - x0) as u16;
                let scrambling = pattern.pixel(px, py);
                pattern.locations(&scrambling, |q| self.queries.push((q, pixel)));
            }
        }
        // Counting sort of the locations by cell, stable, so the order is fixed.
        let count = cells.count();
        self.cell_start.clear();
        self.cell_start.resize(count + 1, 0);
        self.extents.clear();
        self.extents.resize(count, Extent::EMPTY);
        for (q, _) in &self.queries {
            let c = cells.of(q);
            self.cell_start[c + 1] += 1;
            self.extents[c].include(q);
        }
        for c in 0..count {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.order.clear();
        self.order.resize(self.queries.len(), 0);
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.cell_start[..count]);
        for (i, (q, _)) in self.queries.iter().enumerate() {
            let c = cells.of(q);
            self.order[self.cursor[c] as usize] = i as u32;
            self.cursor[c] += 1;
        }
        self.values.clear();
        self.values.resize(self.queries.len(), [0.0; 3]);
    }

    /// Sums each pixel's values into `sums`, cell by cell, so that the sums do not depend on
    /// the order in which the cells were reconstructed.
    fn sum(&mut self, rps: u32) {
        let (_, _, width, height) = self.rect;
        self.sums.clear();
        self.sums.resize((width * height) as usize, [0.0; 3]);
        self.half_sums.clear();
        self.half_sums.resize((width * height) as usize, [0.0; 3]);
        let half = half_count(rps);
        for &m in &self.order {
            let (value, pixel) = (self.values[m as usize], self.queries[m as usize].1);
            let sum = &mut self.sums[pixel as usize];
            for k in 0..3 {
                sum[k] += value[k];
            }
            // Each pixel's locations follow one another in index order.
            if m % rps < half {
                let sum = &mut self.half_sums[pixel as usize];
                for k in 0..3 {
                    sum[k] += value[k];
                }
            }
        }
        self.spreads.clear();
        self.spreads.resize((width * height) as usize, 0.0);
        for &m in &self.order {
            let (value, pixel) = (self.values[m as usize], self.queries[m as usize].1);
            let mean = self.sums[pixel as usize].map(|s| s / rps as f32);
            self.spreads[pixel as usize] +=
                (0..3).map(|k| (value[k] - mean[k]).powi(2)).sum::<f32>();
        }
    }
}

/// A pixel's value and the variance of its locations' mean.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimate {
    /// Mean of the pixel's location values.
    pub rgb: [f32; 3],
    /// Variance of that mean, averaged over the channels: the values' spread over
    /// `rps (rps - 1)` (0 for a single location).
    pub variance: f32,
    /// Mean of the values of the first [`half_count`] location indices: how far it lies
    /// from `rgb` tracks the error of the stratified pattern's mean.
    pub half: [f32; 3],
}

/// How many of `rps` locations per pixel make the first half of them (at least one).
pub fn half_count(rps: u32) -> u32 {
    (rps / 2).max(1)
}

/// Reconstructs the block whose top-left pixel is `(bx, by)`, clipped to the columns and rows
/// before `end`, into `out` (row-major over the clipped block).
#[allow(clippy::too_many_arguments)]
pub fn reconstruct_block(
    ctx: &Context,
    pattern: &Pattern,
    grouping: &Grouping,
    end: (u32, u32),
    (bx, by): (u32, u32),
    scratch: &mut DenseScratch,
    out: &mut Vec<Estimate>,
) {
    let bw = BLOCK.min(end.0 - bx);
    let bh = BLOCK.min(end.1 - by);
    out.clear();
    out.resize((bw * bh) as usize, Estimate::default());
    let t = grouping.tile;
    let cells = Cells::new(pattern, grouping);
    let mut used = 0;
    for ty in (0..bh).step_by(t as usize) {
        for tx in (0..bw).step_by(t as usize) {
            if scratch.tiles.len() == used {
                scratch.tiles.push(TileLocations::default());
            }
            let rect = (bx + tx, by + ty, t.min(bw - tx), t.min(bh - ty));
            scratch.tiles[used].fill(pattern, &cells, rect);
            used += 1;
        }
    }
    reconstruct_tiles(ctx, &cells, used, scratch);
    for tile in &mut scratch.tiles[..used] {
        tile.sum(pattern.rps);
        let (x0, y0, tw, th) = tile.rect;
        let n = pattern.rps as f32;
        for j in 0..th {
            for i in 0..tw {
                let p = (j * tw + i) as usize;
                let at = ((y0 - by + j) * bw + x0 - bx + i) as usize;
                let variance = if pattern.rps > 1 {
                    tile.spreads[p] / (3.0 * n * (n - 1.0))
                } else {
                    0.0
                };
                let half = half_count(pattern.rps) as f32;
                out[at] = Estimate {
                    rgb: tile.sums[p].map(|s| s / n),
                    variance,
                    half: tile.half_sums[p].map(|s| s / half),
                };
            }
        }
    }
}

/// Reconstructs every location of the first `used` tiles of the scratch, which make one
/// block: one hierarchy walk per time cell, over the whole lens, whose candidates serve the
/// locations of every (tile, cell) group of that time cell. (The bins serve a location the
/// few square pixels around it whatever the box's size, so the larger the box, the fewer
/// walks and binnings: at 1280x720 this is faster than walks for 8x8 pixels and a quarter of
/// the lens, or for the whole shutter.)
fn reconstruct_tiles(ctx: &Context, cells: &Cells, used: usize, scratch: &mut DenseScratch) {
    let DenseScratch {
        location,
        lists,
        tiles,
    } = scratch;
    let tiles = &mut tiles[..used];
    for ct in 0..cells.time {
        let group = cells.at_time(ct);
        let mut extent = Extent::EMPTY;
        for tile in tiles.iter() {
            for c in group.clone() {
                extent.union(&tile.extents[c]);
            }
        }
        let Some(reach) = extent.query(LIST_REACH * ctx.params.radius) else {
            continue;
        };
        lists.fill(ctx.hierarchy, &reach);
        for tile in tiles.iter_mut() {
            for c in group.clone() {
                reconstruct_cell(ctx, tile, c, lists, location);
            }
        }
    }
}

/// Reconstructs the locations of `tile` in `cell` from its time cell's `lists`.
///
/// Where the processor has AVX2 and FMA, the whole per-location query (gather, surfaces,
/// coverage, filter, inlined into [`reconstruct_cell_avx2`]) is compiled for them, not only
/// its hand-written vector kernels. The arithmetic is the same (Rust does not contract
/// multiplies and adds into fused ones), so the image is too.
fn reconstruct_cell(
    ctx: &Context,
    tile: &mut TileLocations,
    cell: usize,
    lists: &mut TimeCellLists,
    location: &mut Scratch,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor has AVX2 and FMA.
        return unsafe { reconstruct_cell_avx2(ctx, tile, cell, lists, location) };
    }
    reconstruct_cell_on(ctx, tile, cell, lists, location)
}

/// [`reconstruct_cell_on`] compiled for AVX2 and FMA.
///
/// # Safety
/// The processor must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn reconstruct_cell_avx2(
    ctx: &Context,
    tile: &mut TileLocations,
    cell: usize,
    lists: &mut TimeCellLists,
    location: &mut Scratch,
) {
    reconstruct_cell_on(ctx, tile, cell, lists, location)
}

/// The body of [`reconstruct_cell`], inlined into each instruction set's version with the
/// per-location query beneath it (marked `#[inline(always)]` down to the gathers).
#[inline(always)]
fn reconstruct_cell_on(
    ctx: &Context,
    tile: &mut TileLocations,
    cell: usize,
    lists: &mut TimeCellLists,
    location: &mut Scratch,
) {
    let params = ctx.params;
    let range = tile.cell_start[cell] as usize..tile.cell_start[cell + 1] as usize;
    if range.is_empty() {
        return;
    }
    let members = &tile.order[range];
    let extent = tile.extents[cell];
    let cell_reach = |radius: f32| extent.query(radius).expect("the cell has locations");
    let mut gather = lists.cell(
        ctx.hierarchy,
        params.coc,
        params.radius,
        &cell_reach(params.radius),
        cell_reach(LIST_REACH * params.radius),
    );
    location.counters.candidates += (gather.listed() * members.len()) as u64;
    for &m in members {
        let q = tile.queries[m as usize].0;
        tile.values[m as usize] = reconstruct_with(ctx, &q, location, &mut gather);
        location.counters.candidates += gather.take_scanned();
    }
}

/// The extent of a group of locations in (u, v, t - 0.5, x, y).
#[derive(Clone, Copy, Debug)]
struct Extent {
    lo: [f32; 5],
    hi: [f32; 5],
}

impl Extent {
    /// The extent of no location.
    const EMPTY: Extent = Extent {
        lo: [f32::INFINITY; 5],
        hi: [f32::NEG_INFINITY; 5],
    };

    /// Grows the extent to include `q`.
    fn include(&mut self, q: &Location) {
        let point = [q.u, q.v, q.t - 0.5, q.x, q.y];
        self.union(&Extent {
            lo: point,
            hi: point,
        });
    }

    /// Grows the extent to include `other`.
    fn union(&mut self, other: &Extent) {
        self.lo = std::array::from_fn(|d| self.lo[d].min(other.lo[d]));
        self.hi = std::array::from_fn(|d| self.hi[d].max(other.hi[d]));
    }

    /// The hierarchy query covering every location of the extent with the given gather
    /// radius, or `None` when the extent is empty.
    fn query(&self, radius: f32) -> Option<QueryBox> {
        // The margin covers the candidate scan's own rounding.
        let reach = radius + 2e-3;
        let (lo, hi) = (self.lo, self.hi);
        (lo[0] <= hi[0]).then_some(QueryBox {
            u: [lo[0], hi[0]],
            v: [lo[1], hi[1]],
            s: [lo[2], hi[2]],
            x: [lo[3] - reach, hi[3] + reach],
            y: [lo[4] - reach, hi[4] + reach],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_blur_gets_finer_cells_and_larger_tiles() {
        assert_eq!(Grouping::for_blur(3.0, 0.0), Grouping::default());
        assert_eq!(Grouping::for_blur(f32::NAN, 1.0), Grouping::default());
        let defocused = Grouping::for_blur(14.0, 0.0);
        assert_eq!(
            (defocused.tile, defocused.lens_cells, defocused.time_cells),
            (4, 5, 2)
        );
        let moving = Grouping::for_blur(1.0, 20.0);
        assert_eq!(
            (moving.tile, moving.lens_cells, moving.time_cells),
            (4, 2, 4)
        );
        assert_eq!(Grouping::for_blur(1e9, 1e9).lens_cells, MAX_CELLS);
    }

    #[test]
    fn each_block_is_grouped_by_the_blur_of_its_own_samples() {
        let coc = CocCoefficients {
            c0: -40.0,
            c1: 10.0,
        };
        // In focus at depth 4; at depth 1 the circle of confusion is 30 px.
        let at = |x: f32, w: f32| Prepared {
            hx: x * w,
            hy: 5.0 * w,
            hw: w,
            motion: [0.0; 3],
            rgb: [0.0; 3],
        };
        let samples = [at(3.0, 4.0), at(20.0, 1.0), at(-50.0, 1.0), at(40.0, 4.0)];
        let window = PixelWindow::full(48, 16);
        let groupings = block_groupings(&samples, &coc, window);
        assert_eq!(groupings.len(), 3);
        // The sample left of the window counts for the first block.
        assert_eq!(groupings[0].lens_cells, 5);
        assert_eq!(groupings[1].lens_cells, MAX_CELLS);
        assert_eq!(groupings[2], Grouping::default());
    }
}
