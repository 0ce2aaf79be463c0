//! Lens integral: the value of a pixel that sees one still surface through the whole lens,
//! integrated over that surface's circle of confusion from all of its samples.
//!
//! A pixel's reconstruction averages its locations, each a point of the lens. Where a pixel
//! sees one unoccluded, still surface far out of focus, the pixel value is the surface's
//! radiance averaged over the disk its circle of confusion spans: every sample whose pinhole
//! position lies in that disk saw it. This module estimates that integral directly, in
//! square tiles of [`TILE`] pixels that share one list of the samples near them:
//!
//! * a region of the tile qualifies when the still samples seen from its pixel centres
//!   (within their circle of confusion grown by half a pixel, and at least [`SPARSE_REACH`])
//!   lie within [`LAYER_RANGE`] of one depth and no moving sample can reach it; a region that
//!   does not is split in four, down to single pixels, where the test is exact;
//! * the depth of each pixel of a region is a plane fitted to the region's samples (their
//!   mean for a single pixel), and gives the pixel's circle of confusion, which must exceed
//!   [`MIN_COC`] pixels;
//! * the layer's radiance is first averaged over a small window around each point of a fine
//!   grid of pinhole positions, which undoes the uneven density of the layer's samples (rays
//!   that other geometry stopped elsewhere in the image), then integrated over the pixel's
//!   coverage by the circle of confusion centred on each grid point;
//! * its variance follows from the spread of the samples in each window.
//!
//! Every test reads the samples alone, and every sum is exact or runs over them in one order
//! of the samples alone, so a pixel's integral does not depend on which other samples a
//! hierarchy holds or the order of its walk: the part of a buffer read for one tile gives
//! the whole buffer's integral there.
//!
//! [`combine`] then weighs it against the locations' value by the two estimates' errors.

use std::ops::ControlFlow;

use rayon::prelude::*;

use super::dense::Estimate;
use super::hierarchy::{Hierarchy, QueryBox};
use super::preprocess::Prepared;
use crate::camera::PixelWindow;
use crate::image::Image;

/// Smallest circle-of-confusion radius, in pixels, of a layer whose pixels are integrated:
/// below it the locations already sample the lens densely.
pub const MIN_COC: f32 = 2.0;

/// Largest circle-of-confusion radius, in pixels, integrated: wider blur is left to the
/// locations, so that each tile takes bounded time and memory.
const MAX_COC: f32 = 30.0;

/// Pixels per side of the tiles (from the window's corner) that share one list of samples.
pub const TILE: u32 = 8;

/// Largest relative depth range (`max / min - 1`) of the samples one layer's pixels see.
const LAYER_RANGE: f32 = 0.07;

/// Samples within this relative depth outside a layer's range are binned with it.
const LAYER_BAND: f32 = 0.03;

/// Side of a cell of the grid of pinhole positions, in pixels, for circles of confusion up
/// to [`CELLS_PER_RADIUS`] times as wide; wider ones get proportionally larger cells, so
/// that a pixel's integral reads a bounded number of them.
const CELL: f32 = 0.5;

/// Cells along the radius of the widest circle of confusion of a layer, at least.
const CELLS_PER_RADIUS: f32 = 24.0;

/// Half side, in cells, of the window over which the layer's radiance is averaged at each
/// cell (3x3 cells: 1.5 px square for the smallest cells).
const WINDOW: usize = 1;

/// How far beyond its circle of confusion, in pixels, a still sample's pinhole position may
/// lie from a tile's pixel centres and still be listed: the binning reads samples up to a
/// cell's window beyond the covered cells. (A tile of a buffer read tile by tile holds every
/// sample within its circle of confusion and 2 px of it.)
const LIST_MARGIN: f32 = 2.0;

/// Most samples one tile lists (4096 per pixel of a whole tile): tiles whose blur holds
/// more are left to the locations.
const MAX_LISTED: usize = 1 << 18;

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

/// Per-thread working memory of [`tile_integrals`].
#[derive(Default)]
struct LensScratch {
    /// The tile's still samples.
    listed: Vec<Seen>,
    /// Them by pinhole position.
    index: PinIndex,
    /// Where moving samples may land.
    taints: Vec<Rect>,
    /// Per cell of a layer's grid: samples, radiance sums, sums of the channel-mean squares.
    cells: Vec<CellSums>,
    /// Where each cell's samples start in `cell_members`, and the end of the last.
    cell_starts: Vec<u32>,
    /// Indices of the listed samples binned, cell by cell.
    cell_members: Vec<u32>,
    /// The listed samples in a layer's grid: cell and index.
    nearby: Vec<(u32, u32)>,
    /// Per cell: the window's mean radiance and the variance of that mean, when the window
    /// holds a sample.
    means: Vec<Option<([f64; 3], f64)>>,
    /// Per row of `means`, its prefix sums ([`row_prefixes`]).
    rows: Vec<[f64; 5]>,
}

/// A still sample as the integral reads it.
#[derive(Clone, Copy, Debug)]
struct Seen {
    pin: [f32; 2],
    radius: f32,
    depth: f32,
    rgb: [f32; 3],
}

impl Seen {
    /// A total order of the bits of every field, which does not depend on where the
    /// samples came from: by pinhole position first (which rarely ties).
    fn order(a: &Seen, b: &Seen) -> std::cmp::Ordering {
        let bits = |s: &Seen| {
            let [r, g, b] = s.rgb;
            [s.depth, s.radius, r, g, b].map(f32::to_bits)
        };
        let position = |s: &Seen| (s.pin[0].to_bits() as u64) << 32 | s.pin[1].to_bits() as u64;
        position(a)
            .cmp(&position(b))
            .then_with(|| bits(a).cmp(&bits(b)))
    }
}

/// A rectangle of pixel-centre positions, `lo..=hi` on each axis.
#[derive(Clone, Copy, Debug)]
struct Rect {
    lo: [f32; 2],
    hi: [f32; 2],
}

impl Rect {
    /// Every position.
    const EVERYWHERE: Rect = Rect {
        lo: [f32::NEG_INFINITY; 2],
        hi: [f32::INFINITY; 2],
    };

    /// Whether the rectangle holds all of `other`.
    fn holds(&self, other: &Rect) -> bool {
        (0..2).all(|a| self.lo[a] <= other.lo[a] && other.hi[a] <= self.hi[a])
    }

    /// The centres of the pixels of `window`.
    fn centres(window: PixelWindow) -> Rect {
        Rect {
            lo: [window.x as f32 + 0.5, window.y as f32 + 0.5],
            hi: [
                (window.x + window.width) as f32 - 0.5,
                (window.y + window.height) as f32 - 0.5,
            ],
        }
    }

    /// Squared distance from `p` to the rectangle.
    fn distance_squared(&self, p: [f32; 2]) -> f32 {
        let d = |a: usize| (self.lo[a] - p[a]).max(p[a] - self.hi[a]).max(0.0);
        d(0) * d(0) + d(1) * d(1)
    }

    /// Squared distance from `p` to the farthest point of the rectangle.
    fn farthest_squared(&self, p: [f32; 2]) -> f32 {
        let d = |a: usize| (p[a] - self.lo[a]).abs().max((self.hi[a] - p[a]).abs());
        d(0) * d(0) + d(1) * d(1)
    }

    /// Whether the two rectangles overlap.
    fn overlaps(&self, other: &Rect) -> bool {
        (0..2).all(|a| self.lo[a] <= other.hi[a] && other.lo[a] <= self.hi[a])
    }
}

#[derive(Clone, Copy, Default)]
struct CellSums {
    count: f64,
    rgb: [f64; 3],
    square: f64,
}

impl CellSums {
    fn add(&mut self, other: &CellSums) {
        self.count += other.count;
        for c in 0..3 {
            self.rgb[c] += other.rgb[c];
        }
        self.square += other.square;
    }
}

/// The circle-of-confusion radius, in pixels, at depth `w`.
fn coc_radius(coc: (f32, f32), w: f32) -> f32 {
    (coc.0 / w + coc.1).abs()
}

/// The lens integral of every pixel of `window` (row-major), `None` where a pixel does not
/// see one still layer far enough out of focus (see the module's doc); tiles in parallel on
/// the current rayon pool.
pub fn lens_integrals(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    window: PixelWindow,
) -> Vec<Option<LensEstimate>> {
    let tiles_x = window.width.div_ceil(TILE);
    let tiles = tiles_x * window.height.div_ceil(TILE);
    let results: Vec<(PixelWindow, Vec<Option<LensEstimate>>)> = (0..tiles)
        .into_par_iter()
        .map_init(LensScratch::default, |scratch, t| {
            let (tx, ty) = ((t % tiles_x) * TILE, (t / tiles_x) * TILE);
            let tile = PixelWindow {
                x: window.x + tx,
                y: window.y + ty,
                width: TILE.min(window.width - tx),
                height: TILE.min(window.height - ty),
            };
            (tile, tile_integrals(hierarchy, coc, tile, scratch))
        })
        .collect();
    let mut out = vec![None; (window.width * window.height) as usize];
    for (tile, values) in results {
        for (i, value) in values.into_iter().enumerate() {
            let (x, y) = (tile.x - window.x + i as u32 % tile.width, tile.y - window.y);
            out[(x + window.width * (y + i as u32 / tile.width)) as usize] = value;
        }
    }
    out
}

/// The lens integral of every pixel of `tile` (row-major).
fn tile_integrals(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    tile: PixelWindow,
    scratch: &mut LensScratch,
) -> Vec<Option<LensEstimate>> {
    let mut out = vec![None; (tile.width * tile.height) as usize];
    if !list_samples(hierarchy, coc, tile, scratch) {
        return out;
    }
    let listed = std::mem::take(&mut scratch.listed);
    let mut layers = Vec::new();
    find_layers(tile, &listed, &scratch.taints, &mut layers);
    let mut index = std::mem::take(&mut scratch.index);
    if !layers.is_empty() {
        index.build(&listed);
    }
    for (region, seen) in &layers {
        let near = (&listed[..], &index);
        integrate_layer(coc, *region, seen, near, scratch, &mut |x, y, value| {
            out[((x - tile.x) + tile.width * (y - tile.y)) as usize] = value;
        });
    }
    scratch.listed = listed;
    scratch.index = index;
    out
}

/// Lists in `scratch` the still samples within their circle of confusion and
/// [`LIST_MARGIN`] of the pixel centres of `tile`, and where moving samples may land;
/// `false` when the tile would list more than [`MAX_LISTED`] or a moving sample may reach
/// all of it.
fn list_samples(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    tile: PixelWindow,
    scratch: &mut LensScratch,
) -> bool {
    let centres = Rect::centres(tile);
    let reach = LIST_MARGIN + 0.5;
    let query = QueryBox {
        u: [-1.0, 1.0],
        v: [-1.0, 1.0],
        s: [-0.5, 0.5],
        x: [centres.lo[0] - reach, centres.hi[0] + reach],
        y: [centres.lo[1] - reach, centres.hi[1] + reach],
    };
    scratch.listed.clear();
    scratch.taints.clear();
    let samples = hierarchy.samples();
    // Stopping early leaves every pixel of the tile to the locations, whatever the order of
    // the walk: a moving sample may reach all of them, or the tile lists too many samples.
    let flow = hierarchy.try_for_each_candidate(&query, |i| {
        let p = &samples[i as usize];
        if p.motion != [0.0; 3] {
            let area = moving_reach(p, coc).unwrap_or(Rect::EVERYWHERE);
            if area.holds(&centres) {
                return ControlFlow::Break(());
            }
            if area.overlaps(&centres) {
                scratch.taints.push(area);
            }
            return ControlFlow::Continue(());
        }
        if p.hw <= 0.0 {
            return ControlFlow::Continue(());
        }
        let pin = [p.hx / p.hw, p.hy / p.hw];
        let radius = coc_radius(coc, p.hw);
        let within = radius + LIST_MARGIN;
        if centres.distance_squared(pin) <= within * within {
            if scratch.listed.len() == MAX_LISTED {
                return ControlFlow::Break(());
            }
            scratch.listed.push(Seen {
                pin,
                radius,
                depth: p.hw,
                rgb: p.rgb,
            });
        }
        ControlFlow::Continue(())
    });
    flow.is_continue()
}

/// The pixel-centre positions of the pixels a moving sample may reach (its circle of
/// confusion grown by half a pixel's diagonal, along its motion), or `None` when it is
/// behind the camera at either end of the shutter (a rare sample: its pixels are left to
/// the locations).
fn moving_reach(p: &Prepared, coc: (f32, f32)) -> Option<Rect> {
    let end = |s: f32| {
        let w = p.hw + p.motion[2] * s;
        let pin = [(p.hx + p.motion[0] * s) / w, (p.hy + p.motion[1] * s) / w];
        (w > 0.0).then_some((pin, coc_radius(coc, w)))
    };
    let ((a, ra), (b, rb)) = (end(-0.5)?, end(0.5)?);
    // In front of the camera throughout, the path is a straight segment and the radius is
    // largest at one of its ends.
    let grow = ra.max(rb) + std::f32::consts::FRAC_1_SQRT_2;
    let area = Rect {
        lo: [a[0].min(b[0]) - grow, a[1].min(b[1]) - grow],
        hi: [a[0].max(b[0]) + grow, a[1].max(b[1]) + grow],
    };
    area.lo
        .iter()
        .chain(&area.hi)
        .all(|c| c.is_finite())
        .then_some(area)
}

/// The regions of `region` that see one still layer, each with the samples that reach it
/// ([`reach_squared`] of one of its pixel centres), into `layers`.
fn find_layers(
    region: PixelWindow,
    listed: &[Seen],
    taints: &[Rect],
    layers: &mut Vec<(PixelWindow, Vec<Seen>)>,
) {
    let centres = Rect::centres(region);
    if taints.iter().any(|t| t.holds(&centres)) {
        return;
    }
    let reaching: Vec<Seen> = listed
        .iter()
        .filter(|s| centres.distance_squared(s.pin) <= reach_squared(s))
        .copied()
        .collect();
    if reaching.is_empty() {
        return;
    }
    let tainted = taints.iter().any(|t| t.overlaps(&centres));
    if !tainted && one_layer(reaching.iter()) {
        layers.push((region, reaching));
        return;
    }
    // Samples that reach every pixel centre of the region are seen by all of its pixels:
    // when those alone span more than one layer, no part of the region sees one.
    let everywhere = reaching
        .iter()
        .filter(|s| centres.farthest_squared(s.pin) <= reach_squared(s));
    if (region.width == 1 && region.height == 1) || !one_layer(everywhere) {
        return;
    }
    for part in quarters(region) {
        find_layers(part, &reaching, taints, layers);
    }
}

/// Squared distance from a pixel centre within which a sample counts as seen from it: its
/// circle of confusion grown by half a pixel, and at least [`SPARSE_REACH`].
fn reach_squared(s: &Seen) -> f32 {
    let reach = (s.radius + 0.5).max(SPARSE_REACH);
    reach * reach
}

/// Least reach of a sample, in pixels: a surface in focus leaves each of its samples a
/// footprint of a fraction of a pixel, so that a pixel that sees it between nearer blur may
/// hold none of them close to its centre; its neighbours' samples then stand for it.
const SPARSE_REACH: f32 = 1.5;

/// Whether the samples' depths lie within [`LAYER_RANGE`] of each other.
fn one_layer<'a>(seen: impl Iterator<Item = &'a Seen>) -> bool {
    let (lo, hi) = depth_range(seen);
    hi <= lo * (1.0 + LAYER_RANGE)
}

/// The least and greatest depth of `seen` (infinity and 0 for none).
fn depth_range<'a>(seen: impl Iterator<Item = &'a Seen>) -> (f32, f32) {
    seen.fold((f32::INFINITY, 0.0f32), |(lo, hi), s| {
        (lo.min(s.depth), hi.max(s.depth))
    })
}

/// The non-empty quarters of `region` (halves along an axis one pixel wide).
fn quarters(region: PixelWindow) -> Vec<PixelWindow> {
    let halves = |start: u32, size: u32| {
        let first = size.div_ceil(2);
        [(start, first), (start + first, size - first)]
    };
    let mut parts = Vec::with_capacity(4);
    for (y, height) in halves(region.y, region.height) {
        for (x, width) in halves(region.x, region.width) {
            if width > 0 && height > 0 {
                parts.push(PixelWindow {
                    x,
                    y,
                    width,
                    height,
                });
            }
        }
    }
    parts
}

/// The depth of the layer `seen` at pixel centre `at`: the least-squares plane through the
/// samples' depths over their pinhole positions, or their mean where the plane is not
/// determined (a single pixel's samples: its mean, as every lens point sees it).
struct DepthPlane {
    origin: [f64; 2],
    coefficients: [f64; 3],
}

impl DepthPlane {
    fn fit(seen: &[Seen], region: PixelWindow, lowest: f32) -> DepthPlane {
        let centres = Rect::centres(region);
        let origin = [0, 1].map(|a| 0.5 * (centres.lo[a] + centres.hi[a]) as f64);
        // Depths relative to the layer's least and positions relative to the region's
        // centre keep every term small enough for the fixed point.
        let sums = FixedSums::of(seen.iter().map(|s| {
            let (dx, dy) = (s.pin[0] as f64 - origin[0], s.pin[1] as f64 - origin[1]);
            let d = s.depth as f64 / lowest as f64;
            [1.0, dx, dy, dx * dx, dx * dy, dy * dy, d, d * dx, d * dy]
        }));
        let [n, x, y, xx, xy, yy, d, dx, dy] = sums;
        let scale = lowest as f64;
        let flat = DepthPlane {
            origin,
            coefficients: [scale * d / n, 0.0, 0.0],
        };
        if region.width * region.height == 1 {
            return flat;
        }
        // Normal equations of depth = a + b dx + c dy.
        let m = [[n, x, y], [x, xx, xy], [y, xy, yy]];
        match solve3(m, [d, dx, dy]) {
            Some(c) if c.iter().all(|c| c.is_finite()) => DepthPlane {
                origin,
                coefficients: c.map(|c| c * scale),
            },
            _ => flat,
        }
    }

    fn at(&self, p: [f32; 2]) -> f32 {
        let [a, b, c] = self.coefficients;
        (a + b * (p[0] as f64 - self.origin[0]) + c * (p[1] as f64 - self.origin[1])) as f32
    }
}

/// Sums of `f64` terms in fixed point (2^-24), exact and so the same in any order of the
/// terms; a sum beyond about ±5e11 saturates.
struct FixedSums;

impl FixedSums {
    const SCALE: f64 = (1u64 << 24) as f64;

    /// The sums of each of the `K` quantities over `terms`.
    fn of<const K: usize>(terms: impl Iterator<Item = [f64; K]>) -> [f64; K] {
        let sums = terms.fold([0i64; K], |mut sums, t| {
            for (sum, value) in sums.iter_mut().zip(t) {
                *sum = sum.saturating_add((value * Self::SCALE) as i64);
            }
            sums
        });
        sums.map(|s| s as f64 / Self::SCALE)
    }
}

/// The solution of `m x = rhs` by Cramer's rule, or `None` when `m` is near singular.
fn solve3(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    let scale = m[0][0] * m[1][1] * m[2][2];
    if d.is_nan() || d.abs() <= 1e-9 * scale.abs() {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut a = m;
        for (row, value) in a.iter_mut().zip(rhs) {
            row[k] = value;
        }
        det(a) / d
    }))
}

/// Integrates the layer of `region` (its reaching samples `seen`; the tile's listed ones and
/// their index, `near`, binned) over each of its pixels, calling `found(x, y, value)` for every pixel whose
/// circle of confusion is wide enough.
fn integrate_layer(
    coc: (f32, f32),
    region: PixelWindow,
    seen: &[Seen],
    near: (&[Seen], &PinIndex),
    scratch: &mut LensScratch,
    found: &mut impl FnMut(u32, u32, Option<LensEstimate>),
) {
    let (lo, hi) = depth_range(seen.iter());
    let plane = DepthPlane::fit(seen, region, lo);
    let centre = |x: u32, y: u32| [x as f32 + 0.5, y as f32 + 0.5];
    // Within the region the plane stays inside its samples' depths, unless it extrapolates.
    let depth = |x: u32, y: u32| plane.at(centre(x, y)).clamp(lo, hi);
    let pixels: Vec<(u32, u32, f32)> = (region.y..region.y + region.height)
        .flat_map(|y| (region.x..region.x + region.width).map(move |x| (x, y)))
        .map(|(x, y)| (x, y, coc_radius(coc, depth(x, y))))
        .collect();
    let widest = pixels.iter().fold(0.0f32, |m, p| m.max(p.2));
    if !(widest.is_finite() && widest <= MAX_COC) {
        return;
    }
    let band = [lo * (1.0 - LAYER_BAND), hi * (1.0 + LAYER_BAND)];
    let grid = Grid::around(Rect::centres(region), widest);
    bin_layer(&grid, band, near, scratch);
    for (x, y, radius) in pixels {
        if radius > MIN_COC {
            found(x, y, integrate(&grid, scratch, centre(x, y), radius));
        }
    }
}

/// The listed samples of a tile bucketed by pinhole position, so that a layer's binning
/// reads only those near it.
#[derive(Default)]
struct PinIndex {
    origin: [f32; 2],
    bucket: f32,
    dims: [usize; 2],
    /// Where each bucket's samples start in `members`, and the end of the last.
    starts: Vec<u32>,
    members: Vec<u32>,
}

/// Side of a bucket of [`PinIndex`], in pixels, and most buckets per axis.
const BUCKET: f32 = 2.0;
const MAX_BUCKETS: usize = 256;

impl PinIndex {
    fn build(&mut self, listed: &[Seen]) {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for s in listed {
            for a in 0..2 {
                lo[a] = lo[a].min(s.pin[a]);
                hi[a] = hi[a].max(s.pin[a]);
            }
        }
        let extent = (0..2).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max);
        self.origin = lo;
        self.bucket = BUCKET.max(extent / (MAX_BUCKETS - 1) as f32);
        self.dims = [0, 1].map(|a| ((hi[a] - lo[a]).max(0.0) / self.bucket) as usize + 1);
        let pairs: Vec<(u32, u32)> = (listed.iter().enumerate())
            .map(|(i, s)| (self.bucket_of(s.pin) as u32, i as u32))
            .collect();
        let buckets = self.dims[0] * self.dims[1];
        bucket_items(&pairs, buckets, &mut self.starts, &mut self.members);
    }

    fn axis(&self, value: f32, a: usize) -> usize {
        (((value - self.origin[a]) / self.bucket).max(0.0) as usize).min(self.dims[a] - 1)
    }

    fn bucket_of(&self, p: [f32; 2]) -> usize {
        self.axis(p[0], 0) + self.dims[0] * self.axis(p[1], 1)
    }

    /// Calls `found` with the index of every listed sample in a bucket that overlaps the
    /// rectangle from `lo` to `hi` (and of some others).
    fn for_each_in(&self, lo: [f32; 2], hi: [f32; 2], mut found: impl FnMut(u32)) {
        if self.starts.len() < 2 {
            return;
        }
        for by in self.axis(lo[1], 1)..=self.axis(hi[1], 1) {
            let row = self.dims[0] * by;
            let first = self.starts[row + self.axis(lo[0], 0)];
            let last = self.starts[row + self.axis(hi[0], 0) + 1];
            self.members[first as usize..last as usize]
                .iter()
                .for_each(|&i| found(i));
        }
    }
}

/// Counting sort of `(bucket, item)` pairs: `members` gets the items bucket by bucket, each
/// bucket's in the pairs' order, and `starts[b]..starts[b + 1]` is the run of bucket `b`.
fn bucket_items(
    pairs: &[(u32, u32)],
    buckets: usize,
    starts: &mut Vec<u32>,
    members: &mut Vec<u32>,
) {
    starts.clear();
    starts.resize(buckets + 1, 0);
    for &(b, _) in pairs {
        starts[b as usize + 1] += 1;
    }
    for b in 0..buckets {
        starts[b + 1] += starts[b];
    }
    members.clear();
    members.resize(pairs.len(), 0);
    let mut next = starts[..buckets].to_vec();
    for &(b, item) in pairs {
        members[next[b as usize] as usize] = item;
        next[b as usize] += 1;
    }
}

/// A grid of square cells of pinhole positions.
struct Grid {
    origin: [f32; 2],
    side: [usize; 2],
    /// Side of a cell, in pixels.
    cell: f32,
}

impl Grid {
    /// The grid holding every cell whose window a pixel of `centres` with a circle of
    /// confusion up to `radius` reads.
    fn around(centres: Rect, radius: f32) -> Grid {
        let cell = CELL.max(radius / CELLS_PER_RADIUS);
        let reach = radius + 1.0 + (WINDOW + 1) as f32 * cell;
        let side =
            [0, 1].map(|a| ((centres.hi[a] - centres.lo[a] + 2.0 * reach) / cell) as usize + 1);
        Grid {
            origin: centres.lo.map(|c| c - reach),
            side,
            cell,
        }
    }

    /// The far corner of the grid.
    fn end(&self) -> [f32; 2] {
        [0, 1].map(|a| self.origin[a] + self.side[a] as f32 * self.cell)
    }

    /// The cell holding `p`, if any.
    fn cell_of(&self, p: [f32; 2]) -> Option<usize> {
        let cx = (p[0] - self.origin[0]) / self.cell;
        let cy = (p[1] - self.origin[1]) / self.cell;
        (cx >= 0.0 && cy >= 0.0 && cx < self.side[0] as f32 && cy < self.side[1] as f32)
            .then(|| cx as usize + self.side[0] * cy as usize)
    }

    /// The centre of cell `(x, y)`.
    fn centre(&self, x: usize, y: usize) -> [f32; 2] {
        [
            self.origin[0] + (x as f32 + 0.5) * self.cell,
            self.origin[1] + (y as f32 + 0.5) * self.cell,
        ]
    }
}

/// Bins the listed samples within the depth `band` into the cells of `grid`, then averages
/// each cell's window into `scratch.means`.
fn bin_layer(
    grid: &Grid,
    band: [f32; 2],
    (listed, index): (&[Seen], &PinIndex),
    scratch: &mut LensScratch,
) {
    let [w, h] = grid.side;
    // Each cell's samples in one order of the samples alone: a counting sort by cell, then
    // each cell's few samples sorted.
    let cell_of = |s: &Seen| {
        (band[0]..=band[1])
            .contains(&s.depth)
            .then(|| grid.cell_of(s.pin))
            .flatten()
    };
    let nearby = &mut scratch.nearby;
    nearby.clear();
    index.for_each_in(grid.origin, grid.end(), |i| {
        if let Some(c) = cell_of(&listed[i as usize]) {
            nearby.push((c as u32, i));
        }
    });
    bucket_items(
        &scratch.nearby,
        w * h,
        &mut scratch.cell_starts,
        &mut scratch.cell_members,
    );
    let (starts, members) = (&scratch.cell_starts, &mut scratch.cell_members);
    scratch.cells.clear();
    scratch.cells.resize(w * h, CellSums::default());
    for (c, cell) in scratch.cells.iter_mut().enumerate() {
        let run = &mut members[starts[c] as usize..starts[c + 1] as usize];
        run.sort_unstable_by(|&a, &b| Seen::order(&listed[a as usize], &listed[b as usize]));
        for &i in run.iter() {
            let rgb = listed[i as usize].rgb.map(|c| c as f64);
            cell.count += 1.0;
            for (sum, value) in cell.rgb.iter_mut().zip(rgb) {
                *sum += value;
            }
            cell.square += rgb.iter().map(|c| c * c).sum::<f64>() / 3.0;
        }
    }
    scratch.means.clear();
    scratch.means.resize(w * h, None);
    for y in WINDOW..h.saturating_sub(WINDOW) {
        for x in WINDOW..w.saturating_sub(WINDOW) {
            let mut sums = CellSums::default();
            for wy in y - WINDOW..=y + WINDOW {
                for wx in x - WINDOW..=x + WINDOW {
                    sums.add(&scratch.cells[wx + w * wy]);
                }
            }
            if sums.count < 0.5 {
                continue;
            }
            let mean = sums.rgb.map(|c| c / sums.count);
            let grey = (mean[0] + mean[1] + mean[2]) / 3.0;
            let spread = (sums.square / sums.count - grey * grey).max(0.0);
            scratch.means[x + w * y] = Some((mean, spread / sums.count));
        }
    }
    row_prefixes(&scratch.means, w, &mut scratch.rows);
}

/// Per row of a grid `width` cells wide, the sums of `means` over its first `x` cells for
/// every `x` from 0 to `width`: how many hold a mean, their means, their variances.
fn row_prefixes(means: &[Option<([f64; 3], f64)>], width: usize, rows: &mut Vec<[f64; 5]>) {
    rows.clear();
    for row in means.chunks_exact(width) {
        let mut sum = [0.0f64; 5];
        rows.push(sum);
        for cell in row {
            if let Some((mean, variance)) = cell {
                sum[0] += 1.0;
                for c in 0..3 {
                    sum[1 + c] += mean[c];
                }
                sum[4] += variance;
            }
            rows.push(sum);
        }
    }
}

/// Integrates the layer binned in `scratch` over the pixel at `centre`: each cell's
/// window-averaged radiance weighted by the part of the pixel that the circle of confusion
/// of `radius` around the cell covers, over the cells whose window holds a sample.
fn integrate(
    grid: &Grid,
    scratch: &LensScratch,
    centre: [f32; 2],
    radius: f32,
) -> Option<LensEstimate> {
    let (mut weight, mut value, mut variance) = (0.0f64, [0.0f64; 3], 0.0f64);
    let window_cells = ((2 * WINDOW + 1) * (2 * WINDOW + 1)) as f64;
    let far = radius + std::f32::consts::FRAC_1_SQRT_2;
    let span = |a: usize| {
        let first = ((centre[a] - far - grid.origin[a]) / grid.cell)
            .floor()
            .max(0.0) as usize;
        let last =
            (((centre[a] + far - grid.origin[a]) / grid.cell).ceil() as usize).min(grid.side[a]);
        first..last
    };
    let (xs, stride) = (span(0), grid.side[0] + 1);
    for y in span(1) {
        // The cells of the row whose whole coverage of the pixel is certain, a cell inside
        // the exact test, come from the row's sums.
        let dy = (grid.centre(0, y)[1] - centre[1]).abs() + 0.5;
        let inner = (radius * radius - dy * dy).max(0.0).sqrt() - 0.5 - grid.cell;
        let cell_at = |p: f32| (p - grid.origin[0]) / grid.cell - 0.5;
        let (first, last) = match inner > 0.0 {
            true => (
                (cell_at(centre[0] - inner).ceil().max(0.0) as usize).max(xs.start),
                ((cell_at(centre[0] + inner).floor() + 1.0).max(0.0) as usize).min(xs.end),
            ),
            false => (xs.start, xs.start),
        };
        if first < last {
            let row = &scratch.rows[stride * y..stride * (y + 1)];
            let sums: [f64; 5] = std::array::from_fn(|k| row[last][k] - row[first][k]);
            weight += sums[0];
            for c in 0..3 {
                value[c] += sums[1 + c];
            }
            variance += sums[4];
        }
        for x in xs.clone().filter(|x| !(first..last).contains(x)) {
            let Some((mean, spread)) = scratch.means[x + grid.side[0] * y] else {
                continue;
            };
            let cover = coverage(grid.centre(x, y), centre, radius);
            if cover == 0.0 {
                continue;
            }
            weight += cover;
            for c in 0..3 {
                value[c] += cover * mean[c];
            }
            variance += cover * cover * spread;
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

/// Blends each pixel of `image` (the window's image, from `estimates`, row-major) that has
/// a lens integral in `lens` towards it ([`combine`]).
pub fn apply(image: &mut Image, estimates: &[Estimate], lens: &[Option<LensEstimate>]) {
    if lens.iter().any(Option::is_some) {
        let errors = location_errors(estimates, image.width as usize, image.height as usize);
        combine(image, lens, &errors);
    }
}

/// Errors of the locations' estimate, per pixel of a `width` x `height` image: the 3x3 mean
/// of the squared difference, averaged over the channels, between the mean of all of a
/// pixel's locations and of the first half of them ([`Estimate::half`]), both without the
/// blend with box. The difference of the two tracks the error of the stratified pattern's
/// mean, where the spread of the locations overstates it many times over smooth surfaces.
pub fn location_errors(estimates: &[Estimate], width: usize, height: usize) -> Vec<f32> {
    let squared: Vec<f32> = estimates
        .iter()
        .map(|e| (0..3).map(|c| (e.rgb[c] - e.half[c]).powi(2)).sum::<f32>() / 3.0)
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
        let window = PixelWindow::full(WIDTH, HEIGHT);
        let lens = lens_integrals(&reconstructor.hierarchy, coc, window);
        let at = |lens: &[Option<LensEstimate>], x: u32, y: u32| lens[(x + WIDTH * y) as usize];
        // The near plane's blur reaches the pixels up to 3 px right of its edge at x = 6.
        assert!(at(&lens, 3, 8).is_none() && at(&lens, 8, 8).is_none());
        let far = at(&lens, 16, 8).expect("only the far plane covers x = 16");
        assert!((far.rgb[0] - plane_pixel(16, 8)).abs() < 0.05, "{far:?}");
        assert!(far.variance > 0.0 && far.variance < 1e-2, "{far:?}");
        let mut moving = plane(4, false);
        moving.samples[WIDTH as usize * 8 * 4 + 16 * 4].motion = [0.5, 0.0, 0.0];
        let moving = Reconstructor::new(&moving).unwrap();
        let lens = lens_integrals(&moving.hierarchy, coc, window);
        // The moving sample's circle of confusion (6 px) reaches x = 16 but not x = 4.
        assert!(at(&lens, 16, 8).is_none() && at(&lens, 4, 8).is_some());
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
        let estimate = |rgb| Estimate {
            rgb,
            half: [0.0; 3],
            ..Default::default()
        };
        let errors = location_errors(&[estimate([1.0; 3]), estimate([0.0; 3])], 2, 1);
        // 3x3 windows clamped at the edges: each pixel sees the first pixel's 1 six times.
        assert_eq!(errors, vec![6.0 / 9.0, 3.0 / 9.0]);
    }
}
