//! Sheared bins: the constant-depth candidates of a box of locations, grouped by slope and
//! binned by where they are at the box's centre, so that a location scans only the few bins
//! that its own lens offset and time bring within its radius.
//!
//! At lens point `u` and time offset `s` a constant-depth sample lies at `x0 + k u + mx s`:
//! relative to the box's centre `(uc, sc)`, at `p + k du + mx ds`, `p` being where it lies at
//! the centre. Candidates whose slopes round to the same class `(k', mx', my')` move together
//! over the box, up to a small residual `|k - k'| |du| + |mx - mx'| |ds|`. So a location
//! shifted back by its class's slopes, `q - k' du - mx' ds`, finds the class's samples within
//! its radius plus the class's largest residual of their `p`: a few bins of a grid over `p`.
//! A candidate list of the whole box would hold every sample that any of its locations can
//! reach; the bins hand each location about the samples of a few square pixels around it.
//! A sample whose depth changes follows its linear model only up to the model's error bound,
//! which its class's residual includes: samples of each kind get their own bins (a
//! [`ShearedList`] of `LinearCandidates` or of `CurvedCandidates`), scanned with their own
//! arithmetic.

use super::lists::{CurvedCandidates, LinearCandidates, ModelList, SCAN_SLACK};
use super::{keep_within, scan_bound, Hit, Location};
use crate::recon::hierarchy::{for_each_bit, Hierarchy, ModelLanes, QueryBox, LEAF_SIZE};
use crate::recon::preprocess::Prepared;

/// Candidates stored bin by bin and scanned a run of bins at a time.
pub trait Runs: Default {
    /// The lanes of `lanes` that this kind of list holds.
    fn takes(lanes: &ModelLanes) -> u32;
    /// Number of candidates.
    fn count(&self) -> usize;
    /// Makes the list `n` candidates long, to be written by [`Runs::set`].
    fn resize(&mut self, n: usize);
    /// Writes candidate `index` (sample `p`, linear model `model`) at position `i`.
    fn set(&mut self, i: usize, index: u32, model: [f32; 5], p: &Prepared);
    /// Appends unused entries after the last candidate, so that runs scan in whole groups.
    fn pad(&mut self);
    /// Sample index of candidate `i`.
    fn sample(&self, i: usize) -> u32;
    /// Writes to the front of `found` the candidates of `range` within a squared distance
    /// `bound` of `q`, up to the scans' rounding; returns how many. `d2` is scratch; `found`
    /// holds [`SCAN_SLACK`] entries more than `range` has candidates.
    fn scan(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        d2: &mut [f32],
        found: &mut [u32],
    ) -> usize;
}

/// Largest move, in pixels, of a member relative to its class over the box due to either of
/// its slope differences (lens or motion): the classes are as fine as that requires.
const CLASS_REACH: f32 = 0.25;

/// Side of a bin in pixels; a class spreading over more than [`MAX_BINS`] of them gets wider
/// bins.
const BIN: f32 = 1.0;

/// Most bins per axis of one class.
const MAX_BINS: u32 = 64;

/// Most slope classes of one list: a location tests every class, so candidates of further
/// classes (a crowd of samples each moving its own way) are left to the candidate lists.
/// (Where the blur is wide, a box's samples span many classes: 32 left 44% of the candidates
/// of chairs at 1280x720 to the lists; 128 and 256 measured alike, and leave none.)
const MAX_CLASSES: usize = 256;

/// Samples whose linear model may stray further than this, in pixels, from their trajectory
/// are left to the candidate lists: they would widen the window of their whole class.
const MAX_ERROR: f32 = 8.0;

/// Margin, in pixels, for the rounding of positions computed when binning and when querying.
const ROUNDING: f32 = 0.01;

/// The integer nearest `x` (halves away from zero; saturating), by a truncating conversion
/// rather than the library's rounding call: any fixed rounding serves, as each class's
/// residual is measured from its rounded slopes.
#[inline]
fn nearest(x: f32) -> i32 {
    (x + 0.5f32.copysign(x)) as i32
}

/// The candidates whose slopes round to the same values, and their grid of bins.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SlopeClass {
    /// The rounded slopes, in class steps.
    key: [i32; 3],
    /// The class's lens slope and motion slopes.
    slopes: [f32; 3],
    /// Largest residual of a member over the box, per axis, plus the rounding margin.
    reach: [f32; 2],
    /// Corner of the members' positions at the box's centre.
    lo: [f32; 2],
    /// Far corner of the members' positions at the box's centre.
    hi: [f32; 2],
    /// Bins per pixel.
    inv_bin: f32,
    /// Bins per row and rows.
    size: [u32; 2],
    /// First bin of the class in [`ShearedList::bins`].
    first_bin: usize,
}

impl SlopeClass {
    fn new(key: [i32; 3], slopes: [f32; 3]) -> SlopeClass {
        SlopeClass {
            key,
            slopes,
            reach: [0.0; 2],
            lo: [f32::INFINITY; 2],
            hi: [f32::NEG_INFINITY; 2],
            inv_bin: 1.0,
            size: [1; 2],
            first_bin: 0,
        }
    }

    fn include(&mut self, at: [f32; 2], reach: [f32; 2]) {
        for axis in 0..2 {
            self.lo[axis] = self.lo[axis].min(at[axis]);
            self.hi[axis] = self.hi[axis].max(at[axis]);
            self.reach[axis] = self.reach[axis].max(reach[axis]);
        }
    }

    /// Sizes the grid of bins, its bins starting at `first_bin`; returns how many it has.
    fn lay_out(&mut self, first_bin: usize) -> usize {
        let extent = (self.hi[0] - self.lo[0]).max(self.hi[1] - self.lo[1]);
        self.inv_bin = 1.0 / BIN.max(extent / (MAX_BINS - 1) as f32);
        for axis in 0..2 {
            let bins = ((self.hi[axis] - self.lo[axis]) * self.inv_bin) as u32 + 1;
            self.size[axis] = bins.min(MAX_BINS);
            self.reach[axis] += ROUNDING;
        }
        self.first_bin = first_bin;
        (self.size[0] * self.size[1]) as usize
    }

    /// The bin of a member at `at`.
    fn bin(&self, at: [f32; 2]) -> usize {
        let cell = |axis: usize| {
            let offset = (at[axis] - self.lo[axis]) * self.inv_bin;
            (offset as u32).min(self.size[axis] - 1) as usize
        };
        self.first_bin + cell(0) + cell(1) * self.size[0] as usize
    }

    /// The bins along `axis` holding members within `reach` of `value`, or `None`.
    #[inline]
    fn span(&self, axis: usize, value: f32, reach: f32) -> Option<std::ops::Range<usize>> {
        // Bin offsets; their floors are the bins. Both are compared before the conversions,
        // which then truncate non-negative values (a floor without a library call).
        let lo = (value - reach - self.lo[axis]) * self.inv_bin;
        let hi = (value + reach - self.lo[axis]) * self.inv_bin;
        let bins = self.size[axis] as f32;
        (hi >= 0.0 && lo < bins).then(|| lo.max(0.0) as usize..hi.min(bins - 1.0) as usize + 1)
    }
}

/// The centre and half-extents of a box of locations, and the slope steps of its classes.
#[derive(Clone, Copy, Debug)]
struct Placement {
    /// Lens point and time offset at the centre of the box.
    centre: [f32; 3],
    /// Half-widths of the box's lens ranges and half-length of its time range.
    half: [f32; 3],
    /// Class step of the lens slope, keeping each member's residual within `CLASS_REACH`.
    lens_step: f32,
    /// Class step of the motion slopes, likewise.
    motion_step: f32,
    /// Lens-slope classes per unit of slope: the inverse of `lens_step`.
    per_lens: f32,
    /// Motion-slope classes per unit of slope: the inverse of `motion_step`.
    per_motion: f32,
}

impl Placement {
    fn of(query: &QueryBox) -> Placement {
        let mid = |r: [f32; 2]| 0.5 * (r[0] + r[1]);
        let centre = [mid(query.u), mid(query.v), mid(query.s)];
        let half = |r: [f32; 2], c: f32| (r[1] - c).max(c - r[0]).max(0.0);
        let [uc, vc, sc] = centre;
        let (hu, hv, hs) = (half(query.u, uc), half(query.v, vc), half(query.s, sc));
        let lens_step = 2.0 * CLASS_REACH / hu.max(hv).max(1e-6);
        let motion_step = 2.0 * CLASS_REACH / hs.max(1e-6);
        Placement {
            centre,
            half: [hu, hv, hs],
            lens_step,
            motion_step,
            per_lens: 1.0 / lens_step,
            per_motion: 1.0 / motion_step,
        }
    }

    /// The class key of slopes `(k, mx, my)`.
    #[inline]
    fn key(&self, k: f32, mx: f32, my: f32) -> [i32; 3] {
        [
            nearest(k * self.per_lens),
            nearest(mx * self.per_motion),
            nearest(my * self.per_motion),
        ]
    }
}

/// A candidate being binned.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    /// The candidate's position in the list being binned.
    slot: u32,
    class: u32,
    /// The entry's bin, once the classes are laid out.
    bin: u32,
    at: [f32; 2],
}

/// The candidates of one kind (constant depth or not) of one box of locations, by slope
/// class and bin.
#[derive(Default)]
pub struct ShearedList<R: Runs> {
    /// Lens point and time offset at the centre of the box.
    centre: [f32; 3],
    /// Candidates, class by class, row by row, bin by bin.
    candidates: R,
    classes: Vec<SlopeClass>,
    /// Start of each bin's candidates, class by class, and the end of the last.
    bins: Vec<u32>,
    /// Where the next candidate of each bin goes while binning.
    cursor: Vec<u32>,
    entries: Vec<Entry>,
    /// Positions in `candidates` of what the last scan found.
    found: Vec<u32>,
    /// Scratch of the scans.
    d2: Vec<f32>,
    /// Whether candidates are classified one lane at a time even where the processor could
    /// place whole groups in vector registers (see [`ShearedList::place_in_class`]): only to
    /// test the two paths against each other.
    one_lane_at_a_time: bool,
}

impl<R: Runs> ShearedList<R> {
    /// Replaces the list with the candidates of its kind of `list`, which holds every
    /// candidate of `query` (samples from `samples`), binned for the locations inside
    /// `query`; those of too many slope classes, or whose models stray more than
    /// `MAX_ERROR` (8 px), are appended to `rest`, in `list`'s order.
    pub fn fill(
        &mut self,
        list: &ModelList,
        samples: &[Prepared],
        query: &QueryBox,
        rest: &mut ModelList,
    ) {
        let placement = Placement::of(query);
        let [uc, vc, sc] = placement.centre;
        let [hu, hv, hs] = placement.half;
        self.centre = placement.centre;
        let steps = [placement.lens_step, placement.motion_step];
        self.classes.clear();
        self.entries.clear();
        let mut last = 0;
        for (group, (lanes, indices)) in list.groups().enumerate() {
            let first_slot = (group * LEAF_SIZE) as u32;
            let taken = R::takes(lanes);
            if taken == 0 {
                continue;
            }
            if let Some(at) = self.place_in_class(lanes, taken, last, &placement) {
                for_each_bit(taken, |j| {
                    let j = j as usize;
                    self.entries.push(Entry {
                        slot: first_slot + j as u32,
                        class: last as u32,
                        bin: 0,
                        at: [at[0][j], at[1][j]],
                    });
                });
                continue;
            }
            let mut unbinned = 0;
            for_each_bit(taken, |j| {
                let j = j as usize;
                let [x0, y0, k, mx, my] = lanes.model(j);
                let e = lanes.error(j);
                let class = match e <= MAX_ERROR {
                    true => self.class_of(placement.key(k, mx, my), last, steps),
                    false => None,
                };
                let Some(class) = class else {
                    unbinned |= 1 << j;
                    return;
                };
                last = class;
                let c = &mut self.classes[last];
                let [ck, cmx, cmy] = c.slopes;
                let lens = (k - ck).abs();
                let reach = [
                    lens * hu + (mx - cmx).abs() * hs + e,
                    lens * hv + (my - cmy).abs() * hs + e,
                ];
                let at = [x0 + k * uc + mx * sc, y0 + k * vc + my * sc];
                c.include(at, reach);
                self.entries.push(Entry {
                    slot: first_slot + j as u32,
                    class: last as u32,
                    bin: 0,
                    at,
                });
            });
            for_each_bit(unbinned, |j| {
                rest.push(lanes, j as usize, indices[j as usize])
            });
        }
        self.bin_entries(list, samples);
    }

    /// Where the `taken` lanes of `lanes` lie at the box's centre, lane by lane, if every
    /// one of them belongs to class `hint` (the class of the candidate before them) and may
    /// be binned: the class then grows to include them, exactly as one lane at a time would
    /// grow it. `None` leaves everything as it was. Neighbouring candidates mostly share a
    /// class, so most groups are placed at once.
    fn place_in_class(
        &mut self,
        lanes: &ModelLanes,
        taken: u32,
        hint: usize,
        placement: &Placement,
    ) -> Option<[[f32; LEAF_SIZE]; 2]> {
        #[cfg(target_arch = "x86_64")]
        if !self.one_lane_at_a_time && std::arch::is_x86_feature_detected!("avx2") {
            let class = self.classes.get_mut(hint)?;
            // SAFETY: the processor has AVX2.
            return unsafe { place_in_class_avx2(lanes, taken, class, placement) };
        }
        let _ = (lanes, taken, hint, placement);
        None
    }

    /// The class of slopes `key`, added if new and there are fewer than [`MAX_CLASSES`];
    /// `hint` is tried first.
    fn class_of(&mut self, key: [i32; 3], hint: usize, [lens, motion]: [f32; 2]) -> Option<usize> {
        if self.classes.get(hint).is_some_and(|c| c.key == key) {
            return Some(hint);
        }
        if let Some(found) = self.classes.iter().position(|c| c.key == key) {
            return Some(found);
        }
        if self.classes.len() == MAX_CLASSES {
            return None;
        }
        let slopes = [
            key[0] as f32 * lens,
            key[1] as f32 * motion,
            key[2] as f32 * motion,
        ];
        self.classes.push(SlopeClass::new(key, slopes));
        Some(self.classes.len() - 1)
    }

    /// Sorts the entries into the candidates, class by class and bin by bin (a counting sort,
    /// stable, so each bin keeps the entries' order).
    fn bin_entries(&mut self, list: &ModelList, samples: &[Prepared]) {
        let mut bins = 0;
        for c in &mut self.classes {
            bins += c.lay_out(bins);
        }
        self.bins.clear();
        self.bins.resize(bins + 1, 0);
        for e in &mut self.entries {
            e.bin = self.classes[e.class as usize].bin(e.at) as u32;
            self.bins[e.bin as usize + 1] += 1;
        }
        for b in 0..bins {
            self.bins[b + 1] += self.bins[b];
        }
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.bins[..bins]);
        self.candidates.resize(self.entries.len());
        for e in &self.entries {
            let cursor = &mut self.cursor[e.bin as usize];
            let (index, model) = list.candidate(e.slot as usize);
            let p = &samples[index as usize];
            self.candidates.set(*cursor as usize, index, model, p);
            *cursor += 1;
        }
        self.candidates.pad();
        self.found.resize(self.entries.len() + SCAN_SLACK, 0);
        self.d2.resize(self.entries.len(), 0.0);
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.candidates.count()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends to `hits` every candidate within `radius` of `q`, a location inside the box
    /// the list was filled for; returns how many candidates were reprojected.
    ///
    /// The hits are exactly those of the same samples in a [`super::lists::Candidates`]
    /// list: the bins only preselect, and every hit is decided by the same arithmetic.
    #[inline(always)]
    pub fn gather(
        &mut self,
        hierarchy: &Hierarchy,
        coc: (f32, f32),
        q: &Location,
        radius: f32,
        hits: &mut Vec<Hit>,
    ) -> usize {
        let [uc, vc, sc] = self.centre;
        let (du, dv, ds) = (q.u - uc, q.v - vc, q.t - 0.5 - sc);
        let bound = scan_bound(radius);
        let r2 = radius * radius;
        let samples = hierarchy.samples();
        let Self {
            candidates,
            classes,
            bins,
            found,
            d2,
            ..
        } = self;
        let mut scanned = 0;
        for c in classes.iter() {
            let [k, mx, my] = c.slopes;
            let x = q.x - k * du - mx * ds;
            let Some(columns) = c.span(0, x, radius + c.reach[0]) else {
                continue;
            };
            let y = q.y - k * dv - my * ds;
            let Some(rows) = c.span(1, y, radius + c.reach[1]) else {
                continue;
            };
            for row in rows {
                let first = c.first_bin + row * c.size[0] as usize;
                let run = bins[first + columns.start] as usize..bins[first + columns.end] as usize;
                scanned += run.len();
                let count = candidates.scan(q, coc, bound, run, d2, found);
                for &i in &found[..count] {
                    keep_within(hits, samples, candidates.sample(i as usize), coc, q, r2);
                }
            }
        }
        scanned
    }
}

impl Runs for LinearCandidates {
    fn takes(lanes: &ModelLanes) -> u32 {
        lanes.valid_mask() & lanes.straight_mask()
    }

    fn count(&self) -> usize {
        self.len()
    }

    fn resize(&mut self, n: usize) {
        LinearCandidates::resize(self, n);
    }

    #[inline]
    fn set(&mut self, i: usize, index: u32, model: [f32; 5], _: &Prepared) {
        LinearCandidates::set(self, i, index, model);
    }

    fn pad(&mut self) {
        LinearCandidates::pad(self);
    }

    #[inline(always)]
    fn sample(&self, i: usize) -> u32 {
        LinearCandidates::sample(self, i)
    }

    #[inline(always)]
    fn scan(
        &self,
        q: &Location,
        _: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        _: &mut [f32],
        found: &mut [u32],
    ) -> usize {
        self.scan_padded(q, bound, range, found)
    }
}

impl Runs for CurvedCandidates {
    fn takes(lanes: &ModelLanes) -> u32 {
        lanes.valid_mask() & !lanes.straight_mask()
    }

    fn count(&self) -> usize {
        self.len()
    }

    fn resize(&mut self, n: usize) {
        CurvedCandidates::resize(self, n);
    }

    #[inline]
    fn set(&mut self, i: usize, index: u32, _: [f32; 5], p: &Prepared) {
        CurvedCandidates::set(self, i, index, p);
    }

    fn pad(&mut self) {
        CurvedCandidates::pad(self);
    }

    #[inline(always)]
    fn sample(&self, i: usize) -> u32 {
        CurvedCandidates::sample(self, i)
    }

    #[inline(always)]
    fn scan(
        &self,
        q: &Location,
        coc: (f32, f32),
        bound: f32,
        range: std::ops::Range<usize>,
        d2: &mut [f32],
        found: &mut [u32],
    ) -> usize {
        self.scan_padded(q, coc, bound, range, d2, found)
    }
}

/// [`ShearedList::place_in_class`] in AVX2 registers: the keys, residuals and positions
/// of all eight lanes with the scalar path's operations in its order, the class's corners
/// and reaches grown by the lanes' minimum and maximum.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn place_in_class_avx2(
    lanes: &ModelLanes,
    taken: u32,
    class: &mut SlopeClass,
    placement: &Placement,
) -> Option<[[f32; LEAF_SIZE]; 2]> {
    use std::arch::x86_64::*;
    const _: () = assert!(LEAF_SIZE == 8);
    // SAFETY: each field holds eight lanes.
    let load = |values: &[f32; LEAF_SIZE]| unsafe { _mm256_loadu_ps(values.as_ptr()) };
    let splat = |x: f32| _mm256_set1_ps(x);
    let sign = splat(-0.0);
    let abs = |x: __m256| _mm256_andnot_ps(sign, x);
    let (x0, y0, k, mx, my) = (
        load(&lanes.x0),
        load(&lanes.y0),
        load(&lanes.k),
        load(&lanes.mx),
        load(&lanes.my),
    );
    let e = abs(load(&lanes.err));
    // `nearest`; a lane whose conversion overflows (the saturating scalar conversion and the
    // vector one differ there) never matches, and the scalar path takes the group.
    let overflow = _mm256_set1_epi32(i32::MIN);
    let matches = |slope: __m256, per: f32, key: i32| {
        let x = _mm256_mul_ps(slope, splat(per));
        let half = _mm256_or_ps(_mm256_and_ps(x, sign), splat(0.5));
        let rounded = _mm256_cvttps_epi32(_mm256_add_ps(x, half));
        let same = _mm256_cmpeq_epi32(rounded, _mm256_set1_epi32(key));
        _mm256_andnot_si256(_mm256_cmpeq_epi32(rounded, overflow), same)
    };
    let (per_lens, per_motion) = (placement.per_lens, placement.per_motion);
    let in_class = _mm256_and_si256(
        matches(k, per_lens, class.key[0]),
        _mm256_and_si256(
            matches(mx, per_motion, class.key[1]),
            matches(my, per_motion, class.key[2]),
        ),
    );
    let binnable = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(e, splat(MAX_ERROR)));
    let placed = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_and_si256(in_class, binnable)));
    if (placed as u32) & taken != taken {
        return None;
    }
    let [uc, vc, sc] = placement.centre.map(splat);
    let [hu, hv, hs] = placement.half.map(splat);
    let [ck, cmx, cmy] = class.slopes.map(splat);
    let lens = abs(_mm256_sub_ps(k, ck));
    let reach = |h: __m256, m: __m256, cm: __m256| {
        let motion = _mm256_mul_ps(abs(_mm256_sub_ps(m, cm)), hs);
        _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(lens, h), motion), e)
    };
    let at = |p0: __m256, c: __m256, m: __m256| {
        _mm256_add_ps(_mm256_add_ps(p0, _mm256_mul_ps(k, c)), _mm256_mul_ps(m, sc))
    };
    let (reach_x, reach_y) = (reach(hu, mx, cmx), reach(hv, my, cmy));
    let (at_x, at_y) = (at(x0, uc, mx), at(y0, vc, my));
    let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    let used = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_set1_epi32(taken as i32), bits),
        bits,
    ));
    let lowest = |v: __m256| horizontal_min(_mm256_blendv_ps(splat(f32::INFINITY), v, used));
    let highest = |v: __m256| horizontal_max(_mm256_blendv_ps(splat(f32::NEG_INFINITY), v, used));
    class.lo = [class.lo[0].min(lowest(at_x)), class.lo[1].min(lowest(at_y))];
    class.hi = [
        class.hi[0].max(highest(at_x)),
        class.hi[1].max(highest(at_y)),
    ];
    class.reach = [
        class.reach[0].max(highest(reach_x)),
        class.reach[1].max(highest(reach_y)),
    ];
    let mut positions = [[0.0; LEAF_SIZE]; 2];
    // SAFETY: each row holds eight lanes.
    unsafe {
        _mm256_storeu_ps(positions[0].as_mut_ptr(), at_x);
        _mm256_storeu_ps(positions[1].as_mut_ptr(), at_y);
    }
    Some(positions)
}

/// The least of eight lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn horizontal_min(v: std::arch::x86_64::__m256) -> f32 {
    use std::arch::x86_64::*;
    let m = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
    _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps::<1>(m, m)))
}

/// The greatest of eight lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn horizontal_max(v: std::arch::x86_64::__m256) -> f32 {
    use std::arch::x86_64::*;
    let m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
    _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps::<1>(m, m)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CocCoefficients;
    use crate::recon::gather::gather_point;
    use crate::recon::gather::lists::Candidates;
    use crate::recon::hierarchy::tests::samples_of_kinds;

    /// Locations inside a box of `size` pixels at `(x, y)`, lens points within `lens` of
    /// `(u, v)` (clamped to the disk's square) and times within `time` of `t`.
    fn locations(seed: u32, corner: [f32; 5], extent: [f32; 5], count: u32) -> Vec<Location> {
        let r =
            |i: u32, d: u32| crate::sampling::hash_words(&[seed, i, d]) as f32 / u32::MAX as f32;
        (0..count)
            .map(|i| {
                let c = |d: usize| corner[d] + extent[d] * r(i, d as u32);
                Location {
                    x: c(0),
                    y: c(1),
                    u: c(2).clamp(-1.0, 1.0),
                    v: c(3).clamp(-1.0, 1.0),
                    t: c(4).clamp(0.0, 1.0),
                }
            })
            .collect()
    }

    fn bounding_box(locations: &[Location], radius: f32) -> QueryBox {
        let range = |f: fn(&Location) -> f32| {
            let values = locations.iter().map(f);
            let lo = values.clone().fold(f32::INFINITY, f32::min);
            [lo, values.fold(f32::NEG_INFINITY, f32::max)]
        };
        let [x0, x1] = range(|q| q.x);
        let [y0, y1] = range(|q| q.y);
        QueryBox {
            u: range(|q| q.u),
            v: range(|q| q.v),
            s: range(|q| q.t - 0.5),
            x: [x0 - radius - 2e-3, x1 + radius + 2e-3],
            y: [y0 - radius - 2e-3, y1 + radius + 2e-3],
        }
    }

    #[test]
    fn groups_placed_at_once_bin_as_one_lane_at_a_time() {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let hierarchy = Hierarchy::build(samples_of_kinds(30000, 5, &coc), &coc);
        let mut models = ModelList::default();
        for (corner, extent) in [
            ([20.0, 16.0, -1.0, 0.0, 0.0], [16.0, 16.0, 2.0, 1.0, 0.5]),
            ([10.0, 10.0, -1.0, -1.0, 0.0], [16.0, 16.0, 2.0, 2.0, 1.0]),
            ([30.0, 20.0, 0.4, -0.3, 0.8], [8.0, 8.0, 0.0, 0.0, 0.0]),
        ] {
            let reach = bounding_box(&locations(1, corner, extent, 400), 1.0);
            models.fill(&hierarchy, &reach);
            let mut rests = [ModelList::default(), ModelList::default()];
            let mut lists = [
                ShearedList::<LinearCandidates>::default(),
                ShearedList::<LinearCandidates>::default(),
            ];
            lists[1].one_lane_at_a_time = true;
            for (list, rest) in lists.iter_mut().zip(&mut rests) {
                list.fill(&models, hierarchy.samples(), &reach, rest);
            }
            let [vector, scalar] = &lists;
            assert!(
                scalar.entries.len() > 200,
                "{} entries",
                scalar.entries.len()
            );
            assert_eq!(vector.classes, scalar.classes);
            assert_eq!(vector.entries, scalar.entries);
            assert_eq!(vector.bins, scalar.bins);
            let indices = |rest: &ModelList| -> Vec<u32> {
                rest.groups().flat_map(|(_, i)| i.to_vec()).collect()
            };
            assert_eq!(indices(&rests[0]), indices(&rests[1]));
        }
    }

    #[test]
    fn bins_and_split_lists_gather_what_the_hierarchy_gathers() {
        let coc = CocCoefficients { c0: -20.0, c1: 5.0 };
        let pair = (-20.0, 5.0);
        let hierarchy = Hierarchy::build(samples_of_kinds(30000, 5, &coc), &coc);
        let (mut models, mut rest) = (ModelList::default(), ModelList::default());
        let mut sheared = ShearedList::<LinearCandidates>::default();
        let mut curved = ShearedList::<CurvedCandidates>::default();
        let mut list = Candidates::default();
        let (mut direct, mut binned) = (Vec::new(), Vec::new());
        let (mut hits, mut scanned, mut listed, mut classes) = (0, 0, 0, 0);
        let boxes = [
            // 8 px, a quarter of the lens, half the shutter.
            ([20.0, 16.0, -1.0, 0.0, 0.0], [8.0, 8.0, 1.0, 1.0, 0.5]),
            ([41.0, 30.0, 0.0, -1.0, 0.5], [8.0, 8.0, 1.0, 1.0, 0.5]),
            // The whole lens and shutter.
            ([10.0, 10.0, -1.0, -1.0, 0.0], [8.0, 8.0, 2.0, 2.0, 1.0]),
            // One lens point and time, as for a pinhole image.
            ([30.0, 20.0, 0.4, -0.3, 0.8], [8.0, 8.0, 0.0, 0.0, 0.0]),
        ];
        for (b, (corner, extent)) in boxes.into_iter().enumerate() {
            for radius in [0.5, 1.1] {
                let queries = locations(b as u32, corner, extent, 400);
                let reach = bounding_box(&queries, radius);
                models.fill(&hierarchy, &reach);
                rest.clear();
                sheared.fill(&models, hierarchy.samples(), &reach, &mut rest);
                curved.fill(&models, hierarchy.samples(), &reach, &mut rest);
                rest.pad();
                list.fill(&rest, &hierarchy, pair, &reach);
                classes += sheared.classes.len() + curved.classes.len();
                for (i, q) in queries.iter().enumerate() {
                    gather_point(&hierarchy, pair, q, radius, &mut direct);
                    list.gather(&hierarchy, pair, q, radius, &mut binned);
                    scanned += sheared.gather(&hierarchy, pair, q, radius, &mut binned);
                    curved.gather(&hierarchy, pair, q, radius, &mut binned);
                    listed += sheared.len();
                    direct.sort_by_key(|h| h.index);
                    binned.sort_by_key(|h| h.index);
                    assert_eq!(direct, binned, "box {b}, radius {radius}, location {i}");
                    hits += direct.len();
                }
            }
        }
        assert!(hits > 5000, "{hits} hits");
        assert!(classes > 8 * MAX_CLASSES, "{classes} slope classes");
        // The bins preselect: a location reads a small part of the constant-depth list.
        assert!(
            10 * scanned < listed,
            "{scanned} of {listed} candidates read"
        );
    }
}
