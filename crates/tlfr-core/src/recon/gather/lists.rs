//! Candidate lists: the hierarchy's candidates for a whole group of locations (a pixel tile
//! and a box of lens positions and times), gathered once and scanned by each location.
//! Candidate lists are stored as structure-of-arrays so the reprojection of every candidate
//! compiles to a few vector instructions.

use super::{keep_within, scan_bound, Hit, Location};
use crate::recon::hierarchy::{for_each_bit, Hierarchy, ModelLanes, QueryBox, LEAF_SIZE};
use crate::recon::preprocess::{Prepared, MIN_DEPTH};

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

/// Appends to `found[*count..]` the position `first + j` of every bit `j` set in `mask` (an
/// 8-bit mask), in increasing order: the candidates that one vector comparison found.
///
/// Eight entries are written whatever the mask, the lanes found first (by [`LEFT_PACK`]), so
/// that the found candidates cost no branch each: `found` holds [`SCAN_SLACK`] entries more
/// than the candidates scanned.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn note_lanes(mask: u32, first: usize, found: &mut [u32], count: &mut usize) {
    let lanes = &LEFT_PACK[mask as usize];
    let first = first as u32;
    for (to, &lane) in found[*count..*count + 8].iter_mut().zip(lanes) {
        *to = first + lane as u32;
    }
    *count += mask.count_ones() as usize;
}

/// Entries of a scan's `found` beyond one per candidate scanned: [`note_lanes`] writes a whole
/// group's eight whatever it found.
pub(super) const SCAN_SLACK: usize = 8;

/// The bounded samples that one hierarchy query may reach, with their linear models packed
/// eight to a group: walked once for a large box, split into the candidate lists of smaller
/// boxes inside it ([`Candidates::fill`]) without walking the hierarchy again.
#[derive(Default)]
pub struct ModelList {
    /// Sample indices, padded to whole groups.
    index: Vec<u32>,
    lanes: Vec<ModelLanes>,
}

impl ModelList {
    /// Replaces the list with the hierarchy's bounded candidates for `query`, in leaf order.
    pub fn fill(&mut self, hierarchy: &Hierarchy, query: &QueryBox) {
        self.clear();
        let _ = hierarchy.for_each_leaf(query, |first, mask, models| {
            for_each_bit(mask, |j| self.push(models, j as usize, first + j));
            std::ops::ControlFlow::Continue(())
        });
        self.pad();
    }

    /// Empties the list, to be refilled by [`ModelList::push`] and [`ModelList::pad`].
    pub(super) fn clear(&mut self) {
        self.index.clear();
        self.lanes.clear();
    }

    /// Appends sample `index` with the model in lane `lane` of `models`.
    #[inline]
    pub(super) fn push(&mut self, models: &ModelLanes, lane: usize, index: u32) {
        let n = self.index.len();
        if n % LEAF_SIZE == 0 {
            self.lanes.push(ModelLanes::EMPTY);
        }
        self.lanes[n / LEAF_SIZE].set_lane(n % LEAF_SIZE, models, lane);
        self.index.push(index);
    }

    /// Pads the indices to whole groups, after the last [`ModelList::push`]; the lanes of
    /// the padding are NaN and reach nothing.
    pub(super) fn pad(&mut self) {
        self.index.resize(self.lanes.len() * LEAF_SIZE, 0);
    }

    /// The sample index and model of candidate `slot` (lane `slot % LEAF_SIZE` of group
    /// `slot / LEAF_SIZE`).
    #[inline]
    pub(super) fn candidate(&self, slot: usize) -> (u32, [f32; 5]) {
        (
            self.index[slot],
            self.lanes[slot / LEAF_SIZE].model(slot % LEAF_SIZE),
        )
    }

    /// The groups of the list: models and sample indices, [`LEAF_SIZE`] lanes each.
    pub(super) fn groups(&self) -> impl Iterator<Item = (&ModelLanes, &[u32])> {
        self.lanes.iter().zip(self.index.chunks_exact(LEAF_SIZE))
    }
}

/// A candidate list in structure-of-arrays form: samples at constant depth, whose
/// trajectories are linear (`x = x0 + k u + mx (t - 0.5)`), apart from the others.
#[derive(Default)]
pub struct Candidates {
    linear: LinearCandidates,
    curved: CurvedCandidates,
    /// Squared distances of the last scan of the curved candidates.
    d2: Vec<f32>,
    /// Positions in their part of the list of the candidates the last scan found.
    found: Vec<u32>,
}

/// Candidates of constant depth in structure-of-arrays form, with their linear models.
#[derive(Default)]
pub(super) struct LinearCandidates {
    index: Vec<u32>,
    x0: Vec<f32>,
    y0: Vec<f32>,
    k: Vec<f32>,
    mx: Vec<f32>,
    my: Vec<f32>,
}

/// Candidates whose depth changes over the shutter, in structure-of-arrays form, with their
/// homogeneous positions and motions.
#[derive(Default)]
pub(super) struct CurvedCandidates {
    index: Vec<u32>,
    hx: Vec<f32>,
    hy: Vec<f32>,
    hw: Vec<f32>,
    vx: Vec<f32>,
    vy: Vec<f32>,
    vw: Vec<f32>,
}

impl LinearCandidates {
    /// Empties the list.
    pub(super) fn clear(&mut self) {
        self.index.clear();
        for v in self.models_mut() {
            v.clear();
        }
    }

    /// The model coefficients, one vector per coefficient, in the order of
    /// [`LinearCandidates::push`].
    fn models_mut(&mut self) -> [&mut Vec<f32>; 5] {
        [
            &mut self.x0,
            &mut self.y0,
            &mut self.k,
            &mut self.mx,
            &mut self.my,
        ]
    }

    /// Number of candidates.
    pub(super) fn len(&self) -> usize {
        self.index.len()
    }

    /// Makes the list `n` candidates long, to be written by [`LinearCandidates::set`].
    pub(super) fn resize(&mut self, n: usize) {
        self.index.resize(n, 0);
        for v in self.models_mut() {
            v.resize(n, 0.0);
        }
    }

    /// Writes candidate `index` with its model `[x0, y0, k, mx, my]` at position `i`.
    #[inline]
    pub(super) fn set(&mut self, i: usize, index: u32, model: [f32; 5]) {
        self.index[i] = index;
        for (v, value) in self.models_mut().into_iter().zip(model) {
            v[i] = value;
        }
    }

    /// Appends unused entries after the last candidate, so that runs scan in whole groups.
    pub(super) fn pad(&mut self) {
        for v in self.models_mut() {
            v.extend([f32::NAN; LEAF_SIZE]);
        }
    }

    /// Sample index of candidate `i`.
    #[inline]
    pub(super) fn sample(&self, i: usize) -> u32 {
        self.index[i]
    }

    /// [`LinearCandidates::scan`] of a list padded by [`LinearCandidates::pad`]: eight
    /// candidates at a time up to the end of the range, the lanes past it masked off, so that
    /// a short range costs no candidate-by-candidate remainder.
    #[inline(always)]
    pub(super) fn scan_padded(
        &self,
        q: &Location,
        bound: f32,
        range: std::ops::Range<usize>,
        found: &mut [u32],
    ) -> usize {
        #[cfg(target_arch = "x86_64")]
        if has_avx_fma() {
            assert!(
                self.x0.len() >= range.end + LEAF_SIZE - 1,
                "the list is padded"
            );
            // SAFETY: the processor has AVX and FMA, and the models extend past the range.
            return unsafe { scan_eights::<true>(self, q, bound, range, found) }.1;
        }
        self.scan(q, bound, range, found)
    }

    /// Appends candidate `index` with its model `[x0, y0, k, mx, my]`.
    #[inline]
    fn push(&mut self, index: u32, [x0, y0, k, mx, my]: [f32; 5]) {
        self.index.push(index);
        self.x0.push(x0);
        self.y0.push(y0);
        self.k.push(k);
        self.mx.push(mx);
        self.my.push(my);
    }

    /// Writes to the front of `found`, in increasing order, every candidate `i` of `range`
    /// whose reprojection to `q` lies within a squared distance `bound` of it; returns how
    /// many. `found` holds [`SCAN_SLACK`] entries more than the range has candidates. The
    /// distances are those of [`LinearCandidates::squared_distance`] up to rounding (with fused
    /// multiply-adds where the processor has them), which the caller's bound must allow for.
    ///
    /// Few candidates are found, so on x86-64 eight (with AVX and FMA) or four are
    /// reprojected and compared at a time in vector registers, a group without one costs one
    /// well-predicted branch, and the found ones are only noted, so that the loop keeps
    /// everything in registers.
    #[inline]
    pub(super) fn scan(
        &self,
        q: &Location,
        bound: f32,
        range: std::ops::Range<usize>,
        found: &mut [u32],
    ) -> usize {
        let end = range.end;
        let (start, mut count) = scan_vectors(self, q, bound, range, found);
        for i in start..end {
            if self.squared_distance(i, q) <= bound {
                found[count] = i as u32;
                count += 1;
            }
        }
        count
    }

    /// Squared distance from `q` to candidate `i` reprojected to its lens point and time.
    #[inline(always)]
    fn squared_distance(&self, i: usize, q: &Location) -> f32 {
        let s = q.t - 0.5;
        let dx = self.x0[i] + self.k[i] * q.u + self.mx[i] * s - q.x;
        let dy = self.y0[i] + self.k[i] * q.v + self.my[i] * s - q.y;
        dx * dx + dy * dy
    }
}

impl CurvedCandidates {
    fn clear(&mut self) {
        self.index.clear();
        for v in self.values_mut() {
            v.clear();
        }
    }

    /// The arrays, one per quantity, in the order of [`CurvedCandidates::set`].
    fn values_mut(&mut self) -> [&mut Vec<f32>; 6] {
        [
            &mut self.hx,
            &mut self.hy,
            &mut self.hw,
            &mut self.vx,
            &mut self.vy,
            &mut self.vw,
        ]
    }

    /// Number of candidates.
    pub(super) fn len(&self) -> usize {
        self.index.len()
    }

    /// Makes the list `n` candidates long, to be written by [`CurvedCandidates::set`].
    pub(super) fn resize(&mut self, n: usize) {
        self.index.resize(n, 0);
        for v in self.values_mut() {
            v.resize(n, 0.0);
        }
    }

    /// Writes candidate `index`, sample `p`, at position `i`.
    #[inline]
    pub(super) fn set(&mut self, i: usize, index: u32, p: &Prepared) {
        self.index[i] = index;
        let [vx, vy, vw] = p.motion;
        for (v, value) in self
            .values_mut()
            .into_iter()
            .zip([p.hx, p.hy, p.hw, vx, vy, vw])
        {
            v[i] = value;
        }
    }

    /// Appends unused entries after the last candidate, so that runs scan in whole groups.
    pub(super) fn pad(&mut self) {
        for v in self.values_mut() {
            v.extend([f32::NAN; LEAF_SIZE]);
        }
    }

    /// Sample index of candidate `i`.
    #[inline]
    pub(super) fn sample(&self, i: usize) -> u32 {
        self.index[i]
    }

    /// [`CurvedCandidates::scan`] of the candidates of `range` of a list padded by
    /// [`CurvedCandidates::pad`]: eight at a time up to the end of the range, the lanes past
    /// it masked off. `d2` is scratch for processors without AVX.
    #[inline(always)]
    pub(super) fn scan_padded(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        d2: &mut [f32],
        found: &mut [u32],
    ) -> usize {
        #[cfg(target_arch = "x86_64")]
        if has_avx_fma() {
            assert!(
                self.hx.len() >= range.end + LEAF_SIZE - 1,
                "the list is padded"
            );
            // SAFETY: the processor has AVX and FMA, and the arrays extend past the range.
            return unsafe { self.scan_eights::<true>(q, coc, bound, range, found) };
        }
        self.scan_portable(q, coc, bound, range, d2, found)
    }

    /// Appends candidate `index`, sample `p`, with its homogeneous position and motion.
    #[inline]
    fn push_sample(&mut self, index: u32, p: &Prepared) {
        let [vx, vy, vw] = p.motion;
        let (hx, hy, hw) = (p.hx, p.hy, p.hw);
        self.index.push(index);
        self.hx.push(hx);
        self.hy.push(hy);
        self.hw.push(hw);
        self.vx.push(vx);
        self.vy.push(vy);
        self.vw.push(vw);
    }

    /// [`LinearCandidates::scan`] for trajectories that change depth: writes to the front of
    /// `found` every candidate whose reprojection to `q` lies within a squared distance
    /// `bound` of it and in front of the camera, up to rounding as there; returns how many.
    /// `d2` is scratch, of one entry per candidate; `found` holds [`SCAN_SLACK`] entries more.
    #[inline]
    fn scan(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        d2: &mut [f32],
        found: &mut [u32],
    ) -> usize {
        let all = 0..self.len();
        #[cfg(target_arch = "x86_64")]
        if has_avx_fma() {
            // SAFETY: the processor has AVX and FMA.
            return unsafe { self.scan_eights::<false>(q, coc, bound, all, found) };
        }
        self.scan_portable(q, coc, bound, all, d2, found)
    }

    /// [`CurvedCandidates::scan`] without AVX: distances first (a loop the compiler
    /// vectorises), then the grouped comparison.
    fn scan_portable(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        d2: &mut [f32],
        found: &mut [u32],
    ) -> usize {
        let (start, n) = (range.start, range.len());
        for (i, d2) in d2[..n].iter_mut().enumerate() {
            *d2 = self.squared_distance(start + i, q, coc);
        }
        let mut count = 0;
        for_each_at_most(&d2[..n], bound, |i| {
            found[count] = (start + i) as u32;
            count += 1;
        });
        count
    }

    /// Squared distance from `q` to candidate `i` reprojected to its lens point and time;
    /// infinite when it is then behind the camera.
    #[inline(always)]
    fn squared_distance(&self, i: usize, q: &Location, coc: (f32, f32)) -> f32 {
        let s = q.t - 0.5;
        let w = self.hw[i] + s * self.vw[i];
        let inv = 1.0 / w;
        let dx = (self.hx[i] + s * self.vx[i] + coc.0 * q.u) * inv + (coc.1 * q.u - q.x);
        let dy = (self.hy[i] + s * self.vy[i] + coc.0 * q.v) * inv + (coc.1 * q.v - q.y);
        let d = dx * dx + dy * dy;
        if w > MIN_DEPTH {
            d
        } else {
            f32::INFINITY
        }
    }

    /// [`CurvedCandidates::scan`] of the candidates of `range`, eight at a time in AVX
    /// registers (the arithmetic of [`CurvedCandidates::squared_distance`] with fused
    /// multiply-adds), the rest one by one; `PADDED`: eight at a time up to the end of the
    /// range, the last group's lanes past it masked off.
    ///
    /// # Safety
    /// The processor must have AVX and FMA; with `PADDED`, the arrays must extend at least
    /// seven entries past the range.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,fma")]
    unsafe fn scan_eights<const PADDED: bool>(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        found: &mut [u32],
    ) -> usize {
        use std::arch::x86_64::{
            _mm256_add_ps, _mm256_and_ps, _mm256_cmp_ps, _mm256_div_ps, _mm256_fmadd_ps,
            _mm256_loadu_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_set1_ps, _CMP_GT_OQ,
            _CMP_LE_OQ,
        };
        let end = range.end;
        let groups = match PADDED {
            true => range.len().div_ceil(8),
            false => range.len() / 8,
        };
        let n = if PADDED { end + 7 } else { end };
        let (hx, hy, hw) = (&self.hx[..n], &self.hy[..n], &self.hw[..n]);
        let (vx, vy, vw) = (&self.vx[..n], &self.vy[..n], &self.vw[..n]);
        let mut count = 0;
        let s = q.t - 0.5;
        let (lens_x, lens_y) = (_mm256_set1_ps(coc.0 * q.u), _mm256_set1_ps(coc.0 * q.v));
        let (off_x, off_y) = (
            _mm256_set1_ps(coc.1 * q.u - q.x),
            _mm256_set1_ps(coc.1 * q.v - q.y),
        );
        let (one, near, limit) = (
            _mm256_set1_ps(1.0),
            _mm256_set1_ps(MIN_DEPTH),
            _mm256_set1_ps(bound),
        );
        let time = _mm256_set1_ps(s);
        for g in 0..groups {
            let i = range.start + 8 * g;
            // SAFETY: eight values from i of a slice of length n, with i + 8 <= n.
            let load = |values: &[f32]| unsafe { _mm256_loadu_ps(values.as_ptr().add(i)) };
            let w = _mm256_fmadd_ps(time, load(vw), load(hw));
            let inv = _mm256_div_ps(one, w);
            let x = _mm256_add_ps(_mm256_fmadd_ps(time, load(vx), load(hx)), lens_x);
            let dx = _mm256_fmadd_ps(x, inv, off_x);
            let y = _mm256_add_ps(_mm256_fmadd_ps(time, load(vy), load(hy)), lens_y);
            let dy = _mm256_fmadd_ps(y, inv, off_y);
            let d2 = _mm256_fmadd_ps(dx, dx, _mm256_mul_ps(dy, dy));
            let within = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_LE_OQ>(d2, limit),
                _mm256_cmp_ps::<_CMP_GT_OQ>(w, near),
            );
            let mut mask = _mm256_movemask_ps(within) as u32;
            if PADDED && end - i < 8 {
                mask &= (1 << (end - i)) - 1;
            }
            note_lanes(mask, i, found, &mut count);
        }
        for i in (range.start + 8 * groups).min(end)..end {
            if self.squared_distance(i, q, coc) <= bound {
                found[count] = i as u32;
                count += 1;
            }
        }
        count
    }
}

/// Whether the processor has the AVX2 instructions of the packed split.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// For each 8-bit mask, the lanes whose bits are set, in increasing order (zeros after them):
/// the permutation that moves the selected lanes of a vector to its front.
#[cfg(target_arch = "x86_64")]
static LEFT_PACK: [[u8; 8]; 256] = {
    let mut table = [[0u8; 8]; 256];
    let mut mask = 0;
    while mask < 256 {
        let mut next = 0;
        let mut lane = 0;
        while lane < 8 {
            if mask & (1 << lane) != 0 {
                table[mask][next] = lane as u8;
                next += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// Whether the processor has the AVX and FMA instructions of the eight-wide scans.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_avx_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("fma")
}

/// [`LinearCandidates::scan`] over the candidates that fill vector registers: groups of
/// eight where the processor has AVX and FMA, else of four; returns where the remainder
/// starts and how many were found.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn scan_vectors(
    l: &LinearCandidates,
    q: &Location,
    bound: f32,
    range: std::ops::Range<usize>,
    found: &mut [u32],
) -> (usize, usize) {
    if has_avx_fma() {
        // SAFETY: the processor has AVX and FMA.
        unsafe { scan_eights::<false>(l, q, bound, range, found) }
    } else {
        scan_groups(l, q, bound, range, found)
    }
}

#[cfg(not(target_arch = "x86_64"))]
use scan_groups as scan_vectors;

/// [`scan_groups`] eight candidates at a time, in AVX registers, with fused multiply-adds
/// and the query's position subtracted first (the difference of two nearby positions is
/// exact, so this rounds less than the scalar order of operations). `PADDED`: up to the end
/// of the range, the last group's lanes past it masked off.
///
/// # Safety
/// The processor must have AVX and FMA; with `PADDED`, the models must extend at least
/// seven entries past the range.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,fma")]
unsafe fn scan_eights<const PADDED: bool>(
    l: &LinearCandidates,
    q: &Location,
    bound: f32,
    range: std::ops::Range<usize>,
    found: &mut [u32],
) -> (usize, usize) {
    use std::arch::x86_64::{
        _mm256_cmp_ps, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_movemask_ps, _mm256_mul_ps,
        _mm256_set1_ps, _mm256_sub_ps, _CMP_LE_OQ,
    };
    let (end, groups) = match PADDED {
        true => (range.end, range.len().div_ceil(8)),
        false => (range.end, range.len() / 8),
    };
    let n = if PADDED { end + 7 } else { end };
    let (x0, y0, k) = (&l.x0[..n], &l.y0[..n], &l.k[..n]);
    let (mx, my) = (&l.mx[..n], &l.my[..n]);
    let mut count = 0;
    let (u, v, s) = (
        _mm256_set1_ps(q.u),
        _mm256_set1_ps(q.v),
        _mm256_set1_ps(q.t - 0.5),
    );
    let (qx, qy, bound) = (
        _mm256_set1_ps(q.x),
        _mm256_set1_ps(q.y),
        _mm256_set1_ps(bound),
    );
    for g in 0..groups {
        let i = range.start + 8 * g;
        // SAFETY: eight values from i of a slice of length n, with i + 8 <= n.
        let load = |values: &[f32]| unsafe { _mm256_loadu_ps(values.as_ptr().add(i)) };
        let slope = load(k);
        let dx = _mm256_fmadd_ps(slope, u, _mm256_sub_ps(load(x0), qx));
        let dx = _mm256_fmadd_ps(load(mx), s, dx);
        let dy = _mm256_fmadd_ps(slope, v, _mm256_sub_ps(load(y0), qy));
        let dy = _mm256_fmadd_ps(load(my), s, dy);
        let d2 = _mm256_fmadd_ps(dx, dx, _mm256_mul_ps(dy, dy));
        let mut mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(d2, bound)) as u32;
        if PADDED && end - i < 8 {
            mask &= (1 << (end - i)) - 1;
        }
        note_lanes(mask, i, found, &mut count);
    }
    ((range.start + 8 * groups).min(end), count)
}

/// [`LinearCandidates::scan`] over every complete group of four candidates, with the same
/// arithmetic as [`LinearCandidates::squared_distance`] in each lane; returns where the
/// remainder starts and how many were found.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn scan_groups(
    l: &LinearCandidates,
    q: &Location,
    bound: f32,
    range: std::ops::Range<usize>,
    found: &mut [u32],
) -> (usize, usize) {
    use std::arch::x86_64::{
        _mm_add_ps, _mm_cmple_ps, _mm_loadu_ps, _mm_movemask_ps, _mm_mul_ps, _mm_set1_ps,
        _mm_sub_ps,
    };
    let n = range.end;
    let groups = (n - range.start) / 4;
    let (x0, y0, k) = (&l.x0[..n], &l.y0[..n], &l.k[..n]);
    let (mx, my) = (&l.mx[..n], &l.my[..n]);
    let mut count = 0;
    // SAFETY: SSE is part of every x86_64 target, and every load reads the four values from
    // i = start + 4 g of a slice of length n, with i + 4 <= n.
    unsafe {
        let (u, v, s) = (_mm_set1_ps(q.u), _mm_set1_ps(q.v), _mm_set1_ps(q.t - 0.5));
        let (qx, qy, bound) = (_mm_set1_ps(q.x), _mm_set1_ps(q.y), _mm_set1_ps(bound));
        for g in 0..groups {
            let i = range.start + 4 * g;
            let load = |values: &[f32]| _mm_loadu_ps(values.as_ptr().add(i));
            let slope = load(k);
            let dx = _mm_add_ps(load(x0), _mm_mul_ps(slope, u));
            let dx = _mm_sub_ps(_mm_add_ps(dx, _mm_mul_ps(load(mx), s)), qx);
            let dy = _mm_add_ps(load(y0), _mm_mul_ps(slope, v));
            let dy = _mm_sub_ps(_mm_add_ps(dy, _mm_mul_ps(load(my), s)), qy);
            let d2 = _mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy));
            let mask = _mm_movemask_ps(_mm_cmple_ps(d2, bound)) as u32;
            note_lanes(mask, i, found, &mut count);
        }
    }
    (range.start + 4 * groups, count)
}

/// Without vector instructions the remainder is everything.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn scan_groups(
    _: &LinearCandidates,
    _: &Location,
    _: f32,
    range: std::ops::Range<usize>,
    _: &mut [u32],
) -> (usize, usize) {
    (range.start, 0)
}

impl Candidates {
    /// Replaces the list with the candidates of `list` whose trajectories may reach `query`,
    /// in `list`'s order, followed by the hierarchy's unbounded samples (the surface
    /// separation sorts the few hits of each scan itself). With `list` filled for a box
    /// containing `query`, these are exactly the hierarchy's candidates for `query`: the
    /// same lane test decides both.
    pub fn fill(
        &mut self,
        list: &ModelList,
        hierarchy: &Hierarchy,
        coc: (f32, f32),
        query: &QueryBox,
    ) {
        let samples = hierarchy.samples();
        self.linear.clear();
        self.curved.clear();
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            // SAFETY: the processor has AVX2.
            unsafe { self.split_packed(list, samples, query) };
        } else {
            self.split(list, samples, query);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.split(list, samples, query);
        let (l, c) = (&mut self.linear, &mut self.curved);
        for i in hierarchy.unbounded() {
            let p = &samples[i as usize];
            if p.motion[2] == 0.0 && p.hw > MIN_DEPTH {
                let inv = 1.0 / p.hw;
                let k = coc.0 * inv + coc.1;
                l.push(
                    i,
                    [
                        p.hx * inv,
                        p.hy * inv,
                        k,
                        p.motion[0] * inv,
                        p.motion[1] * inv,
                    ],
                );
            } else {
                c.push_sample(i, p);
            }
        }
        self.d2.resize(self.curved.index.len(), 0.0);
        self.found.resize(
            self.linear.index.len().max(self.curved.index.len()) + SCAN_SLACK,
            0,
        );
    }

    /// Appends the candidates of `list` that may reach `query`: those of constant depth with
    /// the model of `list`, the others with their sample from `samples`.
    fn split(&mut self, list: &ModelList, samples: &[Prepared], query: &QueryBox) {
        let (l, c) = (&mut self.linear, &mut self.curved);
        for (lanes, indices) in list.lanes.iter().zip(list.index.chunks(LEAF_SIZE)) {
            let reach = lanes.reach_mask(query);
            let straight = reach & lanes.straight_mask();
            for_each_bit(straight, |j| {
                l.push(indices[j as usize], lanes.model(j as usize))
            });
            for_each_bit(reach & !straight, |j| {
                let i = indices[j as usize];
                c.push_sample(i, &samples[i as usize])
            });
        }
    }

    /// [`Candidates::split`] eight lanes at a time: the lane test of
    /// [`ModelLanes::reach_mask`] in one vector register per quantity (the same operations in
    /// the same order, so the same result), and the models of the lanes found moved to the
    /// front of a register by one permutation ([`LEFT_PACK`]) and stored at once.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2")]
    unsafe fn split_packed(&mut self, list: &ModelList, samples: &[Prepared], q: &QueryBox) {
        use std::arch::x86_64::{
            __m256, __m256i, _mm256_add_ps, _mm256_and_ps, _mm256_castsi256_ps, _mm256_cmp_ps,
            _mm256_cvtepu8_epi32, _mm256_loadu_ps, _mm256_loadu_si256, _mm256_max_ps,
            _mm256_min_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_permutevar8x32_epi32,
            _mm256_permutevar8x32_ps, _mm256_set1_epi32, _mm256_set1_ps, _mm256_storeu_ps,
            _mm256_storeu_si256, _mm256_sub_ps, _mm_loadl_epi64, _CMP_GE_OQ, _CMP_LE_OQ,
        };
        let (l, c) = (&mut self.linear, &mut self.curved);
        // Every store writes eight lanes past the current end.
        let room = list.index.len() + LEAF_SIZE;
        l.index.reserve(room);
        for v in l.models_mut() {
            v.reserve(room);
        }
        let set = |range: [f32; 2]| (_mm256_set1_ps(range[0]), _mm256_set1_ps(range[1]));
        let (u, v, s) = (set(q.u), set(q.v), set(q.s));
        let (x_range, y_range) = (set(q.x), set(q.y));
        let magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
        let mut len = l.index.len();
        for (lanes, indices) in list.lanes.iter().zip(list.index.chunks_exact(LEAF_SIZE)) {
            // SAFETY: eight values of an array of eight.
            let load = |values: &[f32; LEAF_SIZE]| unsafe { _mm256_loadu_ps(values.as_ptr()) };
            let (k, err) = (load(&lanes.k), load(&lanes.err));
            let e = _mm256_and_ps(err, magnitude);
            let axis =
                |base: __m256, lens: (__m256, __m256), motion: __m256, range: (__m256, __m256)| {
                    let (ku0, ku1) = (_mm256_mul_ps(k, lens.0), _mm256_mul_ps(k, lens.1));
                    let (ms0, ms1) = (_mm256_mul_ps(motion, s.0), _mm256_mul_ps(motion, s.1));
                    let lo = _mm256_add_ps(base, _mm256_min_ps(ku0, ku1));
                    let lo = _mm256_sub_ps(_mm256_add_ps(lo, _mm256_min_ps(ms0, ms1)), e);
                    let hi = _mm256_add_ps(base, _mm256_max_ps(ku0, ku1));
                    let hi = _mm256_add_ps(_mm256_add_ps(hi, _mm256_max_ps(ms0, ms1)), e);
                    _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_LE_OQ>(lo, range.1),
                        _mm256_cmp_ps::<_CMP_GE_OQ>(hi, range.0),
                    )
                };
            let (x0, y0) = (load(&lanes.x0), load(&lanes.y0));
            let (mx, my) = (load(&lanes.mx), load(&lanes.my));
            let within = _mm256_and_ps(axis(x0, u, mx, x_range), axis(y0, v, my, y_range));
            let reach = _mm256_movemask_ps(within) as u32;
            if reach == 0 {
                continue;
            }
            let straight = reach & !(_mm256_movemask_ps(err) as u32);
            // SAFETY: the table has an entry for every 8-bit mask; `len + 8` stays within
            // the capacity reserved above, since at most `list.index.len()` candidates are
            // appended.
            unsafe {
                let order: __m256i = _mm256_cvtepu8_epi32(_mm_loadl_epi64(
                    LEFT_PACK[straight as usize].as_ptr().cast(),
                ));
                let index = _mm256_loadu_si256(indices.as_ptr().cast());
                _mm256_storeu_si256(
                    l.index.as_mut_ptr().add(len).cast(),
                    _mm256_permutevar8x32_epi32(index, order),
                );
                for (values, to) in [x0, y0, k, mx, my].into_iter().zip(l.models_mut()) {
                    _mm256_storeu_ps(
                        to.as_mut_ptr().add(len),
                        _mm256_permutevar8x32_ps(values, order),
                    );
                }
            }
            len += straight.count_ones() as usize;
            for_each_bit(reach & !straight, |j| {
                let i = indices[j as usize];
                c.push_sample(i, &samples[i as usize])
            });
        }
        // SAFETY: the first `len` entries of each vector are written.
        unsafe {
            l.index.set_len(len);
            for v in l.models_mut() {
                v.set_len(len);
            }
        }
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
    #[inline(always)]
    pub fn gather(
        &mut self,
        hierarchy: &Hierarchy,
        coc: (f32, f32),
        q: &Location,
        radius: f32,
        hits: &mut Vec<Hit>,
    ) {
        hits.clear();
        let coarse = scan_bound(radius);
        let r2 = radius * radius;
        let samples = hierarchy.samples();
        let keep = |index: u32, hits: &mut Vec<Hit>| keep_within(hits, samples, index, coc, q, r2);

        let l = &self.linear;
        let found = l.scan(q, coarse, 0..l.len(), &mut self.found);
        for &i in &self.found[..found] {
            keep(l.index[i as usize], hits);
        }

        let c = &self.curved;
        let found = c.scan(q, coc, coarse, &mut self.d2, &mut self.found);
        for &i in &self.found[..found] {
            keep(c.index[i as usize], hits);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recon::gather::gather_point;
    use crate::recon::hierarchy::tests::samples_of_kinds;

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

    /// Rounding allowed between a vector scan's squared distances and the scalar ones, for
    /// the test lists' coordinates of about 10 px.
    const SCAN_ROUNDING: f32 = 1e-4;

    /// Checks that `found` lists, in increasing order, every one of `n` candidates whose
    /// squared `distance` is within `bound` and none outside it, up to [`SCAN_ROUNDING`].
    fn assert_agrees(
        found: &[u32],
        distance: impl Fn(usize) -> f32,
        range: std::ops::Range<usize>,
        bound: f32,
    ) {
        assert!(found.windows(2).all(|p| p[0] < p[1]), "increasing");
        assert!(
            found.iter().all(|&i| range.contains(&(i as usize))),
            "in the range"
        );
        let n = range.end;
        for i in range {
            let listed = found.contains(&(i as u32));
            let d = distance(i);
            assert!(
                !listed || d <= bound + SCAN_ROUNDING,
                "{i} of {n} found at {d}, bound {bound}"
            );
            assert!(
                listed || d > bound - SCAN_ROUNDING,
                "{i} of {n} missed at {d}, bound {bound}"
            );
        }
    }

    /// Linear candidates spread over a few pixels around (8, 8), with blur and motion.
    fn linear_candidates(count: u32) -> LinearCandidates {
        let mut list = LinearCandidates::default();
        let r = |i: u32, d: u32| crate::sampling::hash_words(&[i, d]) as f32 / u32::MAX as f32;
        for i in 0..count {
            let model = [
                8.0 + 4.0 * r(i, 0),
                8.0 + 4.0 * r(i, 1),
                3.0 * (r(i, 2) - 0.5),
                4.0 * (r(i, 3) - 0.5),
                4.0 * (r(i, 4) - 0.5),
            ];
            list.push(i, model);
        }
        list
    }

    #[test]
    fn curved_scans_agree_with_the_scalar_distance() {
        let q = Location {
            x: 9.6,
            y: 10.1,
            u: 0.3,
            v: -0.55,
            t: 0.9,
        };
        let coc = (-6.0, 2.0);
        let r = |i: u32, d: u32| crate::sampling::hash_words(&[i, d]) as f32 / u32::MAX as f32;
        for count in [0, 5, 8, 21, 64] {
            let mut list = CurvedCandidates::default();
            for i in 0..count {
                let w = 0.5 + 2.0 * r(i, 0);
                // Every fourth one passes behind the camera before the query's time.
                let vw = if i % 4 == 0 {
                    -3.0 * w
                } else {
                    w * (r(i, 1) - 0.5)
                };
                let (x, y) = (8.0 + 4.0 * r(i, 2), 8.0 + 4.0 * r(i, 3));
                let sample = Prepared {
                    hx: x * w,
                    hy: y * w,
                    hw: w,
                    motion: [3.0 * r(i, 4), 3.0 * r(i, 5), vw],
                    rgb: [0.0; 3],
                };
                list.push_sample(i, &sample);
            }
            let n = count as usize;
            for bound in [0.25, 2.0, 1e9] {
                let expected: Vec<u32> = (0..n)
                    .filter(|&i| list.squared_distance(i, &q, coc) <= bound)
                    .map(|i| i as u32)
                    .collect();
                let (mut d2, mut found) = (vec![0.0; n], vec![0; n + SCAN_SLACK]);
                let found_count = list.scan(&q, coc, bound, &mut d2, &mut found);
                let distance = |i: usize| list.squared_distance(i, &q, coc);
                assert_agrees(&found[..found_count], distance, 0..n, bound);
                let found_count = list.scan_portable(&q, coc, bound, 0..n, &mut d2, &mut found);
                assert_eq!(
                    found[..found_count],
                    expected[..],
                    "portable, {n} candidates"
                );
                // Any run of a padded list, eight at a time to its end.
                let mut padded = CurvedCandidates::default();
                padded.resize(n);
                for i in 0..n {
                    padded.set(i, list.index[i], &sample_of(&list, i));
                }
                padded.pad();
                let run = n / 3..n - n / 5;
                let found_count =
                    padded.scan_padded(&q, coc, bound, run.clone(), &mut d2, &mut found);
                assert_agrees(&found[..found_count], distance, run, bound);
            }
            assert!(count < 8 || (0..n).any(|i| list.squared_distance(i, &q, coc).is_infinite()));
        }
    }

    /// The sample that candidate `i` of a curved list was made of.
    fn sample_of(list: &CurvedCandidates, i: usize) -> Prepared {
        Prepared {
            hx: list.hx[i],
            hy: list.hy[i],
            hw: list.hw[i],
            motion: [list.vx[i], list.vy[i], list.vw[i]],
            rgb: [0.0; 3],
        }
    }

    #[test]
    fn split_lists_hold_every_candidate_of_the_smaller_boxes() {
        use crate::camera::CocCoefficients;
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let hierarchy = Hierarchy::build(samples_of_kinds(6000, 5, &coc), &coc);
        assert!(hierarchy.unbounded_count() > 0);
        let samples = hierarchy.samples();
        let r = |i: u32, d: u32| crate::sampling::hash_words(&[i, d, 5]) as f32 / u32::MAX as f32;
        let (mut models, mut split) = (ModelList::default(), Candidates::default());
        let mut listed_in_all = 0;
        for b in 0..40 {
            let (u, v, s) = (
                1.5 * r(b, 0) - 1.0,
                1.5 * r(b, 1) - 1.0,
                0.5 * r(b, 2) - 0.5,
            );
            let (x, y) = (60.0 * r(b, 3), 44.0 * r(b, 4));
            let coarse = QueryBox {
                u: [u, u + 0.5],
                v: [v, v + 0.5],
                s: [s, s + 0.5],
                x: [x, x + 8.0],
                y: [y, y + 8.0],
            };
            models.fill(&hierarchy, &coarse);
            for part in 0..4 {
                let half = |range: [f32; 2], upper: bool| {
                    let mid = 0.5 * (range[0] + range[1]);
                    if upper {
                        [mid, range[1]]
                    } else {
                        [range[0], mid]
                    }
                };
                let fine = QueryBox {
                    u: half(coarse.u, part & 1 != 0),
                    x: half(coarse.x, part & 2 != 0),
                    ..coarse
                };
                split.fill(&models, &hierarchy, (-20.0, 5.0), &fine);
                let mut listed: Vec<u32> = split
                    .linear
                    .index
                    .iter()
                    .chain(&split.curved.index)
                    .copied()
                    .collect();
                listed.sort_unstable();
                let mut direct = Vec::new();
                hierarchy.for_each_candidate(&fine, |i| direct.push(i));
                assert!(
                    direct.iter().all(|i| listed.binary_search(i).is_ok()),
                    "box {b}"
                );
                assert!(listed.len() < hierarchy.samples().len());
                listed_in_all += listed.len();
                // Samples of constant depth are listed with their models, the others apart.
                for &i in &split.linear.index {
                    assert!(
                        samples[i as usize].motion[2] == 0.0 || i >= hierarchy.unbounded().start
                    );
                }
                for &i in &split.curved.index {
                    assert!(
                        samples[i as usize].motion[2] != 0.0 || i >= hierarchy.unbounded().start
                    );
                }
                #[cfg(target_arch = "x86_64")]
                if has_avx2() {
                    let mut portable = Candidates::default();
                    portable.split(&models, samples, &fine);
                    let mut packed = Candidates::default();
                    // SAFETY: the processor has AVX2.
                    unsafe { packed.split_packed(&models, samples, &fine) };
                    let (a, b) = (&portable.linear, &packed.linear);
                    assert_eq!((&a.index, &a.x0, &a.y0), (&b.index, &b.x0, &b.y0));
                    assert_eq!((&a.k, &a.mx, &a.my), (&b.k, &b.mx, &b.my));
                    assert_eq!(portable.curved.index, packed.curved.index);
                }
            }
        }
        assert!(listed_in_all > 1000, "{listed_in_all} candidates in all");
    }

    #[test]
    fn split_lists_gather_what_the_hierarchy_gathers_at_the_ends_of_lens_and_shutter() {
        use crate::camera::CocCoefficients;
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let pair = (-20.0, 5.0);
        let hierarchy = Hierarchy::build(samples_of_kinds(20000, 5, &coc), &coc);
        let r = |i: u32, d: u32| crate::sampling::hash_words(&[i, d, 9]) as f32 / u32::MAX as f32;
        let (mut models, mut list) = (ModelList::default(), Candidates::default());
        let (mut direct, mut listed) = (Vec::new(), Vec::new());
        let mut hits = 0;
        for b in 0..300 {
            // Lens points near the rim and times near the ends of the shutter, where curved
            // trajectories stray furthest from their linear models.
            let angle = std::f32::consts::TAU * r(b, 0);
            let rim = 0.9 + 0.1 * r(b, 1);
            let q = Location {
                x: 64.0 * r(b, 2),
                y: 48.0 * r(b, 3),
                u: rim * angle.cos(),
                v: rim * angle.sin(),
                t: if b % 2 == 0 {
                    0.02 * r(b, 4)
                } else {
                    1.0 - 0.02 * r(b, 4)
                },
            };
            let radius = 0.5 + 1.5 * r(b, 5);
            let reach = QueryBox::point(q.x, q.y, q.u, q.v, q.t, radius + 2e-3);
            models.fill(&hierarchy, &reach);
            list.fill(&models, &hierarchy, pair, &reach);
            gather_point(&hierarchy, pair, &q, radius, &mut direct);
            list.gather(&hierarchy, pair, &q, radius, &mut listed);
            direct.sort_by_key(|h| h.index);
            listed.sort_by_key(|h| h.index);
            assert_eq!(direct, listed, "query {b}");
            hits += direct.len();
        }
        assert!(hits > 1000, "{hits} hits");
    }

    #[test]
    fn vector_scans_agree_with_the_scalar_distance() {
        let q = Location {
            x: 9.6,
            y: 10.1,
            u: 0.3,
            v: -0.55,
            t: 0.8,
        };
        for count in [0, 3, 4, 9, 16, 61] {
            let list = linear_candidates(count);
            let mut padded = linear_candidates(count);
            padded.pad();
            let n = count as usize;
            for (bound, range) in [
                (0.25, 0..n),
                (1.0, 0..n),
                (4.0, 0..n),
                (4.0, n / 3..n - n / 4),
            ] {
                let expected: Vec<u32> = range
                    .clone()
                    .filter(|&i| list.squared_distance(i, &q) <= bound)
                    .map(|i| i as u32)
                    .collect();
                let mut found = vec![0; n + SCAN_SLACK];
                let distance = |i: usize| list.squared_distance(i, &q);
                let count = list.scan(&q, bound, range.clone(), &mut found);
                assert_agrees(&found[..count], distance, range.clone(), bound);
                let count = padded.scan_padded(&q, bound, range.clone(), &mut found);
                assert_agrees(&found[..count], distance, range.clone(), bound);
                // Four at a time, the arithmetic is the scalar one.
                let (start, count) = scan_groups(&list, &q, bound, range.clone(), &mut found);
                let groups: Vec<u32> = expected
                    .iter()
                    .copied()
                    .filter(|&i| (i as usize) < start)
                    .collect();
                assert_eq!(found[..count], groups[..], "groups of four, {n} candidates");
            }
        }
    }
}
