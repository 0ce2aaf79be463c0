//! Dense reconstruction: many locations per pixel, averaged.
//!
//! Work is split into square blocks of pixels, reconstructed in parallel and independently
//! (so the image does not depend on the thread count). Inside a block, pixels are grouped in
//! small tiles; the tile's locations are bucketed by cells of (u, v, t), and the hierarchy is
//! asked once per (tile, cell) for a conservative candidate list, which each location of the
//! bucket then scans with a few vector operations per candidate.

use super::gather::{Candidates, Location};
use super::hierarchy::QueryBox;
use super::location::{resolve, Context, Scratch};
use super::preprocess::Prepared;
use crate::camera::{CocCoefficients, PixelWindow};
use crate::sampling::{
    bits_to_unit, hash_u32, hash_words, owen_scramble, sobol_bits, square_to_disk,
};
use std::sync::LazyLock;

/// Pixels per side of a parallel work block.
pub const BLOCK: u32 = 16;

/// How locations are grouped for candidate gathering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    let blocks_x = window.width.div_ceil(BLOCK) as usize;
    let blocks_y = window.height.div_ceil(BLOCK) as usize;
    let mut sums = vec![(0.0f64, 0.0f64, 0u64); blocks_x * blocks_y];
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
            sums[b].0 += radius as f64;
            sums[b].1 += motion as f64;
            sums[b].2 += 1;
        }
    }
    sums.iter()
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

/// Where the locations of a pixel lie.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pattern {
    /// Locations per pixel.
    pub rps: u32,
    /// Fixed (u, v, t) for a pinhole image at one lens point and time.
    pub at: Option<[f32; 3]>,
    /// Seed of the per-pixel scrambling.
    pub seed: u32,
}

/// Dimensions of a location: x, y, u, v, t.
const DIMENSIONS: usize = 5;

/// `sobol_bits` by bytes: the Sobol matrix is linear over GF(2), so the point of an index
/// is the XOR of the points of its four bytes.
static SOBOL_BYTES: LazyLock<Vec<[[u32; 256]; 4]>> = LazyLock::new(|| {
    (0..DIMENSIONS)
        .map(|dim| {
            let mut table = [[0u32; 256]; 4];
            for (position, entries) in table.iter_mut().enumerate() {
                for (byte, entry) in entries.iter_mut().enumerate() {
                    *entry = sobol_bits((byte as u32) << (8 * position), dim);
                }
            }
            table
        })
        .collect()
});

#[inline]
fn sobol_by_bytes(index: u32, dim: usize) -> u32 {
    let table = &SOBOL_BYTES[dim];
    let b = index.to_le_bytes();
    table[0][b[0] as usize]
        ^ table[1][b[1] as usize]
        ^ table[2][b[2] as usize]
        ^ table[3][b[3] as usize]
}

/// The scrambling seeds of one pixel's pattern: the same values `sampling::sample` derives
/// on every call, computed once per pixel.
#[derive(Clone, Copy, Debug)]
pub struct PixelPattern {
    px: u32,
    py: u32,
    shuffle: u32,
    scramble: [u32; DIMENSIONS],
}

impl Pattern {
    /// The scrambling of pixel `(px, py)`: seed `hash(px, py, options.seed)`.
    pub fn pixel(&self, px: u32, py: u32) -> PixelPattern {
        let seed = hash_words(&[px, py, self.seed]);
        PixelPattern {
            px,
            py,
            shuffle: hash_u32(seed),
            scramble: std::array::from_fn(|dim| hash_words(&[seed, dim as u32])),
        }
    }

    /// Location `index` of a pixel: Owen-scrambled Sobol over (x, y, u, v, t) exactly as
    /// `sampling::sample(index, dim, hash(px, py, seed))`, the lens coordinates mapped to the
    /// unit disk.
    #[inline]
    pub fn location(&self, pixel: &PixelPattern, index: u32) -> Location {
        let shuffled = owen_scramble(index, pixel.shuffle);
        let coordinate = |dim: usize| {
            bits_to_unit(owen_scramble(
                sobol_by_bytes(shuffled, dim),
                pixel.scramble[dim],
            ))
        };
        let x = pixel.px as f32 + coordinate(0);
        let y = pixel.py as f32 + coordinate(1);
        let (u, v, t) = match self.at {
            Some([u, v, t]) => (u, v, t),
            None => {
                let (u, v) = square_to_disk(coordinate(2), coordinate(3));
                (u, v, coordinate(4))
            }
        };
        Location { x, y, u, v, t }
    }
}

/// Per-thread working memory of dense reconstruction.
#[derive(Default)]
pub struct DenseScratch {
    /// Location reconstruction scratch.
    pub location: Scratch,
    candidates: Candidates,
    queries: Vec<(Location, u16)>,
    order: Vec<u32>,
    cell_start: Vec<u32>,
    cursor: Vec<u32>,
    sums: Vec<[f32; 3]>,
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
    out: &mut Vec<[f32; 3]>,
) {
    let bw = BLOCK.min(end.0 - bx);
    let bh = BLOCK.min(end.1 - by);
    out.clear();
    out.resize((bw * bh) as usize, [0.0; 3]);
    let t = grouping.tile;
    for ty in (0..bh).step_by(t as usize) {
        for tx in (0..bw).step_by(t as usize) {
            let tw = t.min(bw - tx);
            let th = t.min(bh - ty);
            reconstruct_tile(ctx, pattern, grouping, (bx + tx, by + ty, tw, th), scratch);
            for j in 0..th {
                for i in 0..tw {
                    let sum = scratch.sums[(j * tw + i) as usize];
                    out[((ty + j) * bw + tx + i) as usize] = sum.map(|s| s / pattern.rps as f32);
                }
            }
        }
    }
}

/// Reconstructs every location of the tile `(x0, y0, width, height)`, summing each pixel's
/// values into `scratch.sums` (row-major over the tile).
fn reconstruct_tile(
    ctx: &Context,
    pattern: &Pattern,
    grouping: &Grouping,
    (x0, y0, width, height): (u32, u32, u32, u32),
    scratch: &mut DenseScratch,
) {
    let (hierarchy, params) = (ctx.hierarchy, ctx.params);
    let cells_per_lens_axis = if pattern.at.is_some() {
        1
    } else {
        grouping.lens_cells
    };
    let time_cells = if pattern.at.is_some() {
        1
    } else {
        grouping.time_cells
    };
    let cell_count = (cells_per_lens_axis * cells_per_lens_axis * time_cells) as usize;
    let cell_of = |q: &Location| {
        let axis = |value: f32, cells: u32| ((value * cells as f32) as u32).min(cells - 1);
        let cu = axis(0.5 * (q.u + 1.0), cells_per_lens_axis);
        let cv = axis(0.5 * (q.v + 1.0), cells_per_lens_axis);
        let ct = axis(q.t, time_cells);
        (cu + cells_per_lens_axis * (cv + cells_per_lens_axis * ct)) as usize
    };

    let DenseScratch {
        location,
        candidates,
        queries,
        order,
        cell_start,
        cursor,
        sums,
    } = scratch;
    queries.clear();
    for py in y0..y0 + height {
        for px in x0..x0 + width {
            let pixel = ((py - y0) * width + px - x0) as u16;
            let scrambling = pattern.pixel(px, py);
            queries.extend((0..pattern.rps).map(|i| (pattern.location(&scrambling, i), pixel)));
        }
    }
    // Counting sort of the locations by cell, stable, so the order is fixed.
    cell_start.clear();
    cell_start.resize(cell_count + 1, 0);
    for (q, _) in queries.iter() {
        cell_start[cell_of(q) + 1] += 1;
    }
    for c in 0..cell_count {
        cell_start[c + 1] += cell_start[c];
    }
    order.clear();
    order.resize(queries.len(), 0);
    cursor.clear();
    cursor.extend_from_slice(&cell_start[..cell_count]);
    for (i, (q, _)) in queries.iter().enumerate() {
        let c = cell_of(q);
        order[cursor[c] as usize] = i as u32;
        cursor[c] += 1;
    }

    sums.clear();
    sums.resize((width * height) as usize, [0.0; 3]);
    for c in 0..cell_count {
        let members = &order[cell_start[c] as usize..cell_start[c + 1] as usize];
        if members.is_empty() {
            continue;
        }
        candidates.fill(
            hierarchy,
            params.coc,
            &bounding_query(queries, members, params.radius),
        );
        location.counters.candidates += (candidates.len() * members.len()) as u64;
        for &m in members {
            let (q, pixel) = queries[m as usize];
            candidates.gather(hierarchy, params.coc, &q, params.radius, &mut location.hits);
            let value = resolve(ctx, &q, location);
            let sum = &mut sums[pixel as usize];
            for k in 0..3 {
                sum[k] += value[k];
            }
        }
    }
}

/// The hierarchy query covering every location of `members` with the given gather radius.
fn bounding_query(queries: &[(Location, u16)], members: &[u32], radius: f32) -> QueryBox {
    let mut b = QueryBox {
        u: [f32::INFINITY, f32::NEG_INFINITY],
        v: [f32::INFINITY, f32::NEG_INFINITY],
        s: [f32::INFINITY, f32::NEG_INFINITY],
        x: [f32::INFINITY, f32::NEG_INFINITY],
        y: [f32::INFINITY, f32::NEG_INFINITY],
    };
    let grow = |r: &mut [f32; 2], value: f32| {
        r[0] = r[0].min(value);
        r[1] = r[1].max(value);
    };
    for &m in members {
        let q = &queries[m as usize].0;
        grow(&mut b.u, q.u);
        grow(&mut b.v, q.v);
        grow(&mut b.s, q.t - 0.5);
        grow(&mut b.x, q.x);
        grow(&mut b.y, q.y);
    }
    // The margin covers the candidate scan's own rounding.
    let reach = radius + 2e-3;
    b.x = [b.x[0] - reach, b.x[1] + reach];
    b.y = [b.y[0] - reach, b.y[1] + reach];
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::sample;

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

    #[test]
    fn locations_are_the_shared_sobol_pattern() {
        let pattern = Pattern {
            rps: 64,
            at: None,
            seed: 9,
        };
        for (px, py) in [(0, 0), (17, 3), (1279, 719)] {
            let pixel = pattern.pixel(px, py);
            let seed = hash_words(&[px, py, 9]);
            for i in 0..64 {
                let q = pattern.location(&pixel, i);
                assert_eq!(q.x, px as f32 + sample(i, 0, seed));
                assert_eq!(q.y, py as f32 + sample(i, 1, seed));
                let (u, v) = square_to_disk(sample(i, 2, seed), sample(i, 3, seed));
                assert_eq!((q.u, q.v, q.t), (u, v, sample(i, 4, seed)));
            }
        }
    }
}
