//! Reconstruction of one location (x, y, u, v, t): gather, separate apparent surfaces, find
//! the front-most one that covers the location, filter it. The hits come from any
//! [`Gather`]: this is the per-location query of every back end.

use super::coverage::{covering_triangle, fills_quadrants, outside_quadrants};
use super::filter;
use super::gather::{Gather, Hit, Location, Walk};
use super::hierarchy::Hierarchy;
use super::sharp::{Footprint, SharpIndex};
use super::surfaces::{Neighbourhood, Surfaces};

/// How many times the gather radius may double when no surface covers the location.
pub const MAX_DOUBLINGS: u32 = 3;

/// Surfaces of fewer samples are merged into the next one back after a regather.
pub const MIN_SURFACE_SAMPLES: usize = 4;

/// A gather keeps at most this many samples, the nearest, so that the separation into
/// surfaces and the coverage tests of one location take bounded time whatever the samples'
/// layout. (The presets' largest gathers, at 8 times the base radius, hold about 1,500.)
pub const MAX_HITS: usize = 4096;

/// At most this many surfaces are tried, front to back, after a regather; where none of
/// them covers the location, the last one tried counts as the back-most. (The presets try
/// at most 7.)
pub const MAX_SURFACES: usize = 64;

/// The constants of one reconstruction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Base gather radius in pixels (the input's dispersion).
    pub radius: f32,
    /// Circle-of-confusion coefficients `(c0, c1)`.
    pub coc: (f32, f32),
    /// Neighbourhood of the surface-separation test.
    pub neighbourhood: Neighbourhood,
    /// Image size in pixels.
    pub size: (f32, f32),
}

/// What location reconstruction reads: the hierarchy, the sharp-sample index, the constants.
#[derive(Clone, Copy)]
pub struct Context<'a> {
    /// Samples and their hierarchy.
    pub hierarchy: &'a Hierarchy,
    /// Sharp samples per pixel.
    pub sharp: &'a SharpIndex,
    /// Constants.
    pub params: &'a Params,
}

/// Counters of what the reconstruction of locations did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Locations reconstructed.
    pub queries: u64,
    /// Gathers repeated at a doubled radius.
    pub regathers: u64,
    /// Candidates reprojected by candidate-list gathers.
    pub candidates: u64,
    /// Samples gathered at the base radius.
    pub hits: u64,
    /// Locations no surface covered, which took the back-most surface at the largest radius.
    pub uncovered: u64,
    /// Locations with no sample at all within the largest radius (black).
    pub empty: u64,
}

impl Counters {
    /// Adds `other` to these counters.
    pub fn add(&mut self, other: &Counters) {
        self.queries += other.queries;
        self.regathers += other.regathers;
        self.candidates += other.candidates;
        self.hits += other.hits;
        self.uncovered += other.uncovered;
        self.empty += other.empty;
    }
}

/// Per-thread working memory of location reconstruction; reused, so the hot loop never
/// allocates once the buffers have grown.
#[derive(Default)]
pub struct Scratch {
    /// Gathered samples.
    pub hits: Vec<Hit>,
    nearest: Vec<u16>,
    /// What this scratch's locations did.
    pub counters: Counters,
}

/// Reconstructs location `q`, gathering through the hierarchy.
pub fn reconstruct_location(ctx: &Context, q: &Location, scratch: &mut Scratch) -> [f32; 3] {
    reconstruct_with(ctx, q, scratch, &mut walk(ctx))
}

/// The gather that walks the context's hierarchy.
fn walk<'a>(ctx: &Context<'a>) -> Walk<'a> {
    Walk {
        hierarchy: ctx.hierarchy,
        coc: ctx.params.coc,
    }
}

/// Reconstructs location `q` with the hits that `gather` finds at the base radius and, as
/// needed, at doubled radii.
#[inline(always)]
pub fn reconstruct_with(
    ctx: &Context,
    q: &Location,
    scratch: &mut Scratch,
    gather: &mut impl Gather,
) -> [f32; 3] {
    let samples = ctx.hierarchy.samples();
    match cover_with(ctx, q, scratch, gather) {
        Some(covering) => covering.filter(ctx.sharp, q, &scratch.hits, |i| samples[i as usize].rgb),
        None => [0.0; 3],
    }
}

/// The surface that a location's value comes from: `hits[start..end]` of the scratch that
/// found it, filtered at `radius`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covering {
    /// First of the surface's hits.
    pub start: usize,
    /// One past the last of the surface's hits.
    pub end: usize,
    /// Gather radius at which it was found.
    pub radius: f32,
}

impl Covering {
    /// The surface's value of the per-sample quantity `colour` (indexed as the hierarchy's
    /// samples) at `q`: the tent filter, blended towards the footprint mean of a sharp surface
    /// (from `sharp`, which indexes the same quantity) by the footprint's weight.
    #[inline(always)]
    pub fn filter(
        &self,
        sharp: &SharpIndex,
        q: &Location,
        hits: &[Hit],
        colour: impl Fn(u32) -> [f32; 3],
    ) -> [f32; 3] {
        let surface = &hits[self.start..self.end];
        match sharp.footprint(surface, q.x, q.y) {
            Some(footprint) if footprint.weight >= 1.0 => footprint.rgb,
            Some(Footprint { rgb, weight }) => {
                let tent = filter::tent(surface, colour, self.radius);
                [0, 1, 2].map(|c| weight * rgb[c] + (1.0 - weight) * tent[c])
            }
            None => filter::tent(surface, colour, self.radius),
        }
    }
}

/// Finds the surface covering location `q`, gathering through the hierarchy; its samples
/// stay in `scratch.hits`. `None` when no sample lies within the largest radius.
pub fn cover(ctx: &Context, q: &Location, scratch: &mut Scratch) -> Option<Covering> {
    cover_with(ctx, q, scratch, &mut walk(ctx))
}

/// Finds the surface covering location `q` with the hits `gather` finds: apparent surfaces
/// and coverage at the base radius, then at doubled radii.
#[inline(always)]
pub fn cover_with(
    ctx: &Context,
    q: &Location,
    scratch: &mut Scratch,
    gather: &mut impl Gather,
) -> Option<Covering> {
    gather.gather(q, ctx.params.radius, &mut scratch.hits);
    let params = ctx.params;
    scratch.counters.queries += 1;
    scratch.counters.hits += scratch.hits.len() as u64;
    let mut radius = params.radius;
    for round in 0..=MAX_DOUBLINGS {
        if round > 0 {
            radius *= 2.0;
            scratch.counters.regathers += 1;
            gather.gather(q, radius, &mut scratch.hits);
        }
        if scratch.hits.is_empty() {
            continue;
        }
        keep_nearest(&mut scratch.hits, MAX_HITS);
        let Scratch {
            hits,
            nearest,
            counters,
        } = scratch;
        let mut surfaces = Surfaces::new(hits, &params.neighbourhood);
        let outside = outside_quadrants(q.x, q.y, radius, params.size.0, params.size.1);
        let covers = |surface: &[Hit], nearest: &mut Vec<u16>| {
            fills_quadrants(surface, outside)
                || covering_triangle(surface, 2.0 * radius, params.radius, nearest).is_some()
        };
        let covering = |range: std::ops::Range<usize>| Covering {
            start: range.start,
            end: range.end,
            radius,
        };
        if round == 0 {
            // At the base radius only the front-most surface may claim the location. A front
            // surface that other geometry hides from much of the lens has sparse samples and
            // often no small triangle around the query; judged at once, the dense surface
            // behind it would show through.
            let front = surfaces.next().expect("the hits are not empty");
            if covers(&surfaces.hits()[front.clone()], nearest) {
                return Some(covering(front));
            }
            continue;
        }
        // After a regather, every surface is tried front to back, small ones merged into the
        // next one back; where none covers, the back-most is taken at the largest radius.
        let mut last = 0..0;
        let mut tried = 0;
        while let Some(surface) = surfaces.next_merged(MIN_SURFACE_SAMPLES) {
            if covers(&surfaces.hits()[surface.clone()], nearest) {
                return Some(covering(surface));
            }
            last = surface;
            tried += 1;
            if tried == MAX_SURFACES {
                break;
            }
        }
        if round == MAX_DOUBLINGS {
            counters.uncovered += 1;
            return Some(covering(last));
        }
    }
    scratch.counters.empty += 1;
    None
}

/// Keeps the `max` hits nearest the query (ties by sample index), in any order.
fn keep_nearest(hits: &mut Vec<Hit>, max: usize) {
    if hits.len() > max {
        hits.select_nth_unstable_by(max, |a, b| {
            a.d2.total_cmp(&b.d2).then(a.index.cmp(&b.index))
        });
        hits.truncate(max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recon::sharp::{one_white_pixel, SHARP_REACH};

    #[test]
    fn a_crowded_gather_keeps_its_nearest_hits() {
        let mut hits: Vec<Hit> = (0..10u32)
            .map(|i| Hit {
                index: 9 - i,
                dx: 0.0,
                dy: 0.0,
                d2: (i / 2) as f32,
                w: 1.0,
                coc: 0.0,
                mx: 0.0,
                my: 0.0,
            })
            .collect();
        keep_nearest(&mut hits, 5);
        let mut kept: Vec<(f32, u32)> = hits.iter().map(|h| (h.d2, h.index)).collect();
        kept.sort_by(|a, b| a.partial_cmp(b).unwrap());
        // The tie at distance 2 is broken by the lower index.
        assert_eq!(kept, [(0.0, 8), (0.0, 9), (1.0, 6), (1.0, 7), (2.0, 4)]);
    }

    #[test]
    fn filter_passes_from_footprint_to_tent_continuously() {
        // The pixel's own sample is white, the gathered ones black: the footprint gives 1,
        // the tent 0.
        let sharp = one_white_pixel();
        let q = Location {
            x: 0.5,
            y: 0.5,
            u: 0.0,
            v: 0.0,
            t: 0.5,
        };
        let value = |reach: f32| {
            let hits: Vec<Hit> = (0..4)
                .map(|i| Hit {
                    index: i,
                    dx: 0.1 * i as f32,
                    dy: 0.0,
                    d2: (0.1 * i as f32).powi(2),
                    w: 4.0,
                    coc: reach,
                    mx: 0.0,
                    my: 0.0,
                })
                .collect();
            let covering = Covering {
                start: 0,
                end: hits.len(),
                radius: 1.0,
            };
            covering.filter(&sharp, &q, &hits, |_| [0.0; 3])[0]
        };
        assert_eq!(value(0.0), 1.0);
        assert!((value(0.5 * SHARP_REACH) - 0.5).abs() < 1e-6);
        let (below, above) = (value(0.999 * SHARP_REACH), value(1.001 * SHARP_REACH));
        assert!(below > 0.0 && below < 0.01, "{below}");
        assert_eq!(above, 0.0);
    }
}
