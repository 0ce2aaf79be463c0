//! Gathering: the samples whose reprojection to a location's (u, v, t) lands within a radius.
//!
//! This module is the one definition of a gather, which every back end implements:
//!
//! * a location (x, y, u, v, t) and a radius select every sample `p` of the hierarchy whose
//!   reprojection [`Hit::new`] lies in front of the camera and within the radius
//!   ([`keep_within`]); the hits are the same whatever preselected the candidates, and their
//!   order does not matter (the surface separation sorts them);
//! * [`Gather`] is that contract as an interface: [`Walk`] walks the hierarchy for each
//!   location, [`cell::CellGather`] scans the candidate lists that one hierarchy walk gave a
//!   whole group of locations ([`lists`] for the few it leaves out, [`sheared`] bins for the
//!   rest), and the GPU back end walks the flattened hierarchy of [`super::work`] in a
//!   compute shader with the same arithmetic.
//!
//! The per-location query that consumes the hits ([`super::location`]) asks a [`Gather`]
//! for the base radius, then for doubled radii, and never sees how the hits were found.

pub mod cell;
pub mod lists;
pub mod sheared;

pub use lists::{Candidates, ModelList};

use super::hierarchy::{Hierarchy, QueryBox};
use super::preprocess::{Prepared, MIN_DEPTH};

/// A reconstruction location in the 5D light field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Location {
    /// Pixel x (continuous).
    pub x: f32,
    /// Pixel y (continuous).
    pub y: f32,
    /// Lens u on the unit disk.
    pub u: f32,
    /// Lens v on the unit disk.
    pub v: f32,
    /// Time in [0, 1].
    pub t: f32,
}

/// A gathered sample, reprojected to the query's lens point and time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Index of the sample in the hierarchy's sample array.
    pub index: u32,
    /// Offset from the query to the reprojected sample, in pixels.
    pub dx: f32,
    /// Offset from the query to the reprojected sample, in pixels.
    pub dy: f32,
    /// Squared distance to the query.
    pub d2: f32,
    /// Depth at the query time.
    pub w: f32,
    /// Defocus slope dx/du = dy/dv at the query time.
    pub coc: f32,
    /// Motion slope dx/dt at the query time.
    pub mx: f32,
    /// Motion slope dy/dt at the query time.
    pub my: f32,
}

impl Hit {
    /// Sample `p` (index `index`) reprojected to `q`, or `None` when it is then behind the
    /// camera.
    #[inline(always)]
    pub fn new(index: u32, p: &Prepared, coc: (f32, f32), q: &Location) -> Option<Hit> {
        let pr = p.project(coc, q.u, q.v, q.t);
        let (dx, dy) = (pr.x - q.x, pr.y - q.y);
        if pr.w <= MIN_DEPTH {
            return None;
        }
        let inv = 1.0 / pr.w;
        let s = q.t - 0.5;
        let pin_x = (p.hx + s * p.motion[0]) * inv;
        let pin_y = (p.hy + s * p.motion[1]) * inv;
        Some(Hit {
            index,
            dx,
            dy,
            d2: dx * dx + dy * dy,
            w: pr.w,
            coc: coc.0 * inv + coc.1,
            mx: (p.motion[0] - pin_x * p.motion[2]) * inv,
            my: (p.motion[1] - pin_y * p.motion[2]) * inv,
        })
    }
}

/// Appends sample `index` of `samples`, reprojected to `q`, to `hits` if it lies within a
/// squared distance `r2` of `q` (and in front of the camera): the decision every gather
/// makes, whatever preselected the sample.
#[inline]
pub(super) fn keep_within(
    hits: &mut Vec<Hit>,
    samples: &[Prepared],
    index: u32,
    coc: (f32, f32),
    q: &Location,
    r2: f32,
) {
    if let Some(hit) = Hit::new(index, &samples[index as usize], coc, q) {
        if hit.d2 <= r2 {
            hits.push(hit);
        }
    }
}

/// The squared distance a candidate scan preselects within for a gather at `radius`: the
/// radius with a margin for the scan's own rounding.
#[inline]
pub(super) fn scan_bound(radius: f32) -> f32 {
    (radius + 1e-3).powi(2)
}

/// Finds the hits of a location: every sample within a radius of it, as [`keep_within`]
/// decides.
pub trait Gather {
    /// Replaces `hits` with every sample within `radius` of `q` (in any order).
    fn gather(&mut self, q: &Location, radius: f32, hits: &mut Vec<Hit>);
}

/// The gather that walks the hierarchy for each location.
#[derive(Clone, Copy)]
pub struct Walk<'a> {
    /// Samples and their hierarchy.
    pub hierarchy: &'a Hierarchy,
    /// Circle-of-confusion coefficients `(c0, c1)`.
    pub coc: (f32, f32),
}

impl Gather for Walk<'_> {
    fn gather(&mut self, q: &Location, radius: f32, hits: &mut Vec<Hit>) {
        gather_point(self.hierarchy, self.coc, q, radius, hits);
    }
}

/// Gathers from the hierarchy directly: every sample within `radius` of `q`, into `hits`
/// (cleared first), in the hierarchy's order.
pub fn gather_point(
    hierarchy: &Hierarchy,
    coc: (f32, f32),
    q: &Location,
    radius: f32,
    hits: &mut Vec<Hit>,
) {
    hits.clear();
    let samples = hierarchy.samples();
    let r2 = radius * radius;
    let query = QueryBox::point(q.x, q.y, q.u, q.v, q.t, radius);
    hierarchy.for_each_candidate(&query, |i| keep_within(hits, samples, i, coc, q, r2));
}
