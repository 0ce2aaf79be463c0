//! Gathering: the samples whose reprojection to a query's (u, v, t) lands within a radius.
//!
//! A gather either walks the hierarchy for one location, or scans a candidate list that the
//! hierarchy produced once for a whole group of queries (a pixel tile and a box of lens
//! positions and times). Candidate lists are stored as structure-of-arrays so the
//! reprojection of every candidate compiles to a few vector instructions.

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
    fn new(index: u32, p: &Prepared, coc: (f32, f32), q: &Location) -> Option<Hit> {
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
    hierarchy.for_each_candidate(&query, |i| {
        if let Some(hit) = Hit::new(i, &samples[i as usize], coc, q) {
            if hit.d2 <= r2 {
                hits.push(hit);
            }
        }
    });
}

/// Calls `found(i)`, in increasing order, for every `i` with `values[i] <= bound`.
///
/// Few candidates of a scan are hits, so the values are compared four at a time and a group
/// without a hit costs one well-predicted branch instead of four.
#[inline]
fn for_each_at_most(values: &[f32], bound: f32, mut found: impl FnMut(usize)) {
    let groups = values.chunks_exact(4);
    let tail = groups.remainder();
    for (g, group) in groups.enumerate() {
        let mut mask = at_most_mask(group, bound);
        while mask != 0 {
            found(4 * g + mask.trailing_zeros() as usize);
            mask &= mask - 1;
        }
    }
    let start = values.len() - tail.len();
    for (i, &value) in tail.iter().enumerate() {
        if value <= bound {
            found(start + i);
        }
    }
}

/// Bit `j` set where `group[j] <= bound`, for a group of four values.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn at_most_mask(group: &[f32], bound: f32) -> u32 {
    use std::arch::x86_64::{_mm_cmple_ps, _mm_loadu_ps, _mm_movemask_ps, _mm_set1_ps};
    assert!(group.len() >= 4);
    // SAFETY: SSE is part of every x86_64 target, and the load reads the four values the
    // assertion guarantees.
    unsafe {
        let values = _mm_loadu_ps(group.as_ptr());
        _mm_movemask_ps(_mm_cmple_ps(values, _mm_set1_ps(bound))) as u32
    }
}

#[cfg(not(target_arch = "x86_64"))]
use portable_at_most_mask as at_most_mask;

/// [`at_most_mask`] without vector instructions.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
#[inline(always)]
fn portable_at_most_mask(group: &[f32], bound: f32) -> u32 {
    group[..4]
        .iter()
        .enumerate()
        .fold(0, |mask, (j, &v)| mask | (((v <= bound) as u32) << j))
}

/// A candidate list in structure-of-arrays form: samples at constant depth, whose
/// trajectories are linear (`x = x0 + k u + mx (t - 0.5)`), apart from the others.
#[derive(Default)]
pub struct Candidates {
    linear: LinearCandidates,
    curved: CurvedCandidates,
    /// Squared distances of the last scan.
    d2: Vec<f32>,
}

#[derive(Default)]
struct LinearCandidates {
    index: Vec<u32>,
    x0: Vec<f32>,
    y0: Vec<f32>,
    k: Vec<f32>,
    mx: Vec<f32>,
    my: Vec<f32>,
}

#[derive(Default)]
struct CurvedCandidates {
    index: Vec<u32>,
    hx: Vec<f32>,
    hy: Vec<f32>,
    hw: Vec<f32>,
    vx: Vec<f32>,
    vy: Vec<f32>,
    vw: Vec<f32>,
}

impl Candidates {
    /// Replaces the list with the hierarchy's candidates for `query`, in the hierarchy's
    /// order (the surface separation sorts the few hits of each scan itself).
    pub fn fill(&mut self, hierarchy: &Hierarchy, coc: (f32, f32), query: &QueryBox) {
        let samples = hierarchy.samples();
        let (l, c) = (&mut self.linear, &mut self.curved);
        for v in [&mut l.x0, &mut l.y0, &mut l.k, &mut l.mx, &mut l.my] {
            v.clear();
        }
        for v in [
            &mut c.hx, &mut c.hy, &mut c.hw, &mut c.vx, &mut c.vy, &mut c.vw,
        ] {
            v.clear();
        }
        l.index.clear();
        c.index.clear();
        hierarchy.for_each_candidate(query, |i| {
            let p = &samples[i as usize];
            if p.motion[2] == 0.0 && p.hw > MIN_DEPTH {
                let inv = 1.0 / p.hw;
                l.index.push(i);
                l.x0.push(p.hx * inv);
                l.y0.push(p.hy * inv);
                l.k.push(coc.0 * inv + coc.1);
                l.mx.push(p.motion[0] * inv);
                l.my.push(p.motion[1] * inv);
            } else {
                c.index.push(i);
                c.hx.push(p.hx);
                c.hy.push(p.hy);
                c.hw.push(p.hw);
                c.vx.push(p.motion[0]);
                c.vy.push(p.motion[1]);
                c.vw.push(p.motion[2]);
            }
        });
        self.d2
            .resize(self.linear.index.len().max(self.curved.index.len()), 0.0);
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.linear.index.len() + self.curved.index.len()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every candidate within `radius` of `q`, into `hits` (cleared first), in list order.
    ///
    /// Gives exactly the hits of [`gather_point`] whenever the list was filled for a box
    /// containing `q`: the scan only preselects, with a margin for its own rounding, and
    /// every hit is decided by the same arithmetic as there.
    pub fn gather(
        &mut self,
        hierarchy: &Hierarchy,
        coc: (f32, f32),
        q: &Location,
        radius: f32,
        hits: &mut Vec<Hit>,
    ) {
        hits.clear();
        let s = q.t - 0.5;
        let coarse = (radius + 1e-3).powi(2);
        let r2 = radius * radius;
        let samples = hierarchy.samples();
        let keep = |index: u32, hits: &mut Vec<Hit>| {
            if let Some(hit) = Hit::new(index, &samples[index as usize], coc, q) {
                if hit.d2 <= r2 {
                    hits.push(hit);
                }
            }
        };

        let l = &self.linear;
        let n = l.index.len();
        let (x0, y0, k, mx, my) = (&l.x0[..n], &l.y0[..n], &l.k[..n], &l.mx[..n], &l.my[..n]);
        for (i, d2) in self.d2[..n].iter_mut().enumerate() {
            let dx = x0[i] + k[i] * q.u + mx[i] * s - q.x;
            let dy = y0[i] + k[i] * q.v + my[i] * s - q.y;
            *d2 = dx * dx + dy * dy;
        }
        for_each_at_most(&self.d2[..n], coarse, |i| keep(l.index[i], hits));

        let c = &self.curved;
        let n = c.index.len();
        let (lens_x, lens_y) = (coc.0 * q.u, coc.0 * q.v);
        let (off_x, off_y) = (coc.1 * q.u - q.x, coc.1 * q.v - q.y);
        let (hx, hy, hw) = (&c.hx[..n], &c.hy[..n], &c.hw[..n]);
        let (vx, vy, vw) = (&c.vx[..n], &c.vy[..n], &c.vw[..n]);
        for (i, d2) in self.d2[..n].iter_mut().enumerate() {
            let w = hw[i] + s * vw[i];
            let inv = 1.0 / w;
            let dx = (hx[i] + s * vx[i] + lens_x) * inv + off_x;
            let dy = (hy[i] + s * vy[i] + lens_y) * inv + off_y;
            let d = dx * dx + dy * dy;
            *d2 = if w > MIN_DEPTH { d } else { f32::INFINITY };
        }
        for_each_at_most(&self.d2[..n], coarse, |i| keep(c.index[i], hits));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grouped_comparison_finds_exactly_the_values_at_most_the_bound() {
        let values: Vec<f32> = (0..23u32)
            .map(|i| match i % 7 {
                0 => f32::NAN,
                1 => 0.25,
                _ => crate::sampling::hash_u32(i) as f32 / u32::MAX as f32,
            })
            .collect();
        for n in 0..values.len() {
            let mut found = Vec::new();
            for_each_at_most(&values[..n], 0.25, |i| found.push(i));
            let expected: Vec<usize> = (0..n).filter(|&i| values[i] <= 0.25).collect();
            assert_eq!(found, expected, "first {n} values");
        }
        for group in values.windows(4) {
            assert_eq!(at_most_mask(group, 0.5), portable_at_most_mask(group, 0.5));
        }
    }
}
