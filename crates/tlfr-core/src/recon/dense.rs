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
