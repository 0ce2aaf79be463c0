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

/// A candidate list in structure-of-arrays form.
#[derive(Default)]
pub struct Candidates {
    index: Vec<u32>,
    hx: Vec<f32>,
    hy: Vec<f32>,
    hw: Vec<f32>,
    vx: Vec<f32>,
    vy: Vec<f32>,
    vw: Vec<f32>,
    /// Squared distances of the last scan.
    d2: Vec<f32>,
}

impl Candidates {
    /// Replaces the list with the hierarchy's candidates for `query`.
    pub fn fill(&mut self, hierarchy: &Hierarchy, query: &QueryBox) {
        self.index.clear();
        self.hx.clear();
        self.hy.clear();
        self.hw.clear();
        self.vx.clear();
        self.vy.clear();
        self.vw.clear();
        let samples = hierarchy.samples();
        hierarchy.for_each_candidate(query, |i| {
            let p = &samples[i as usize];
            self.index.push(i);
            self.hx.push(p.hx);
            self.hy.push(p.hy);
            self.hw.push(p.hw);
            self.vx.push(p.motion[0]);
            self.vy.push(p.motion[1]);
            self.vw.push(p.motion[2]);
        });
        self.d2.resize(self.index.len(), 0.0);
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Every candidate within `radius` of `q`, into `hits` (cleared first), in list order.
    ///
    /// Gives exactly the hits of [`gather_point`] whenever the list was filled for a box
    /// containing `q`.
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
        let (lens_x, lens_y) = (coc.0 * q.u, coc.0 * q.v);
        let (off_x, off_y) = (coc.1 * q.u - q.x, coc.1 * q.v - q.y);
        // Pass 1, vectorisable: squared distances, infinite where the sample is behind the
        // camera at the query time.
        let n = self.index.len();
        let (hx, hy, hw) = (&self.hx[..n], &self.hy[..n], &self.hw[..n]);
        let (vx, vy, vw) = (&self.vx[..n], &self.vy[..n], &self.vw[..n]);
        for (i, d2) in self.d2[..n].iter_mut().enumerate() {
            let w = hw[i] + s * vw[i];
            let inv = 1.0 / w;
            let dx = (hx[i] + s * vx[i] + lens_x) * inv + off_x;
            let dy = (hy[i] + s * vy[i] + lens_y) * inv + off_y;
            let d = dx * dx + dy * dy;
            *d2 = if w > MIN_DEPTH { d } else { f32::INFINITY };
        }
        // Pass 2: the few that are close enough, with their slopes, decided by the same
        // arithmetic as `gather_point` (pass 1 rounds differently, hence its margin).
        let r2 = radius * radius;
        let coarse = (radius + 1e-3).powi(2);
        let samples = hierarchy.samples();
        for (i, &d2) in self.d2[..n].iter().enumerate() {
            if d2 <= coarse {
                let index = self.index[i];
                if let Some(hit) = Hit::new(index, &samples[index as usize], coc, q) {
                    if hit.d2 <= r2 {
                        hits.push(hit);
                    }
                }
            }
        }
    }
}
