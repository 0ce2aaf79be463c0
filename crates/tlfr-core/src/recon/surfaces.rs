//! Apparent surfaces: groups of gathered samples whose trajectories do not cross.
//!
//! Two samples whose trajectories cross near the query in the light field undergo a
//! visibility event there, so they cannot belong to one apparent surface; the nearer one (the
//! larger slope) is in front. The gathered samples are sorted front to back by their depth at
//! the query time and a new surface starts at the first sample that crosses one of the
//! current surface's samples anywhere in the query's neighbourhood: a box of lens positions
//! and times around the query.

use super::gather::Hit;
use super::sharp::is_sharp;
use super::{greater, lesser};

/// Size of the neighbourhood in which trajectories must not cross, and the tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbourhood {
    /// Half-width of the lens box.
    pub lens: f32,
    /// Half-length of the time interval.
    pub time: f32,
    /// Crossings by less than this many pixels are ignored.
    pub tolerance: f32,
    /// Half-width of the lens box for a pair whose front sample is sharp and the other not.
    pub sharp_lens: f32,
}

/// The crossing tolerance of the original method, in pixels.
const PUBLISHED_TOLERANCE: f32 = 0.1;

/// The gather radius (4 spp) at which the original method's tolerance applies.
const PUBLISHED_RADIUS: f32 = 1.1;

/// Half-width of the lens box of a sharp sample in front of a blurred one: the lens's radius.
/// On `defocus_spheres` and `defocus_pebbles` at 1, 4 and 16 spp, 8 and 16 times the
/// original box gave the same images within 0.02 dB, 4 times lost 2.9 dB at 1 spp.
const SHARP_LENS: f32 = 1.0;

impl Neighbourhood {
    /// The neighbourhood of gathers at `radius` pixels: the original lens box and time
    /// interval, and a crossing tolerance of 0.1 px at the 1.1 px of 4 spp that shrinks in
    /// proportion to smaller radii (a sharp sample in front of a blurred one: the lens box of
    /// [`SHARP_LENS`]). The gathered samples of two layers lie closer together
    /// as the input rate grows; a fixed tolerance would keep merging layers whose defocus
    /// slopes differ by less than about 1 px per unit of lens offset, at any input rate: a
    /// bias that never falls.
    pub fn for_radius(radius: f32) -> Neighbourhood {
        let spacing = 1.0 / 128f32.sqrt();
        Neighbourhood {
            lens: spacing,
            time: 0.5 * spacing,
            tolerance: PUBLISHED_TOLERANCE * (radius / PUBLISHED_RADIUS).min(1.0),
            sharp_lens: SHARP_LENS,
        }
    }
}

impl Default for Neighbourhood {
    /// The original method's neighbourhood (its 4-spp radius).
    fn default() -> Self {
        Neighbourhood::for_radius(PUBLISHED_RADIUS)
    }
}

/// Whether the trajectories of `a` and `b` cross within the neighbourhood: whether their
/// separation, projected on its direction at the query, changes sign somewhere in the box.
///
/// The separation is linear in the lens and time offsets, so its extremes lie at the box's
/// corners and follow in closed form. Both cases are evaluated and combined without
/// branches, so that a loop over many pairs runs without mispredictions.
#[inline]
pub fn crosses(a: &Hit, b: &Hit, n: &Neighbourhood) -> bool {
    let (sx, sy) = (b.dx - a.dx, b.dy - a.dy);
    let length2 = sx * sx + sy * sy;
    let coc = (b.coc - a.coc).abs();
    let (front, back) = if a.w <= b.w { (a, b) } else { (b, a) };
    let half = lens_box(n, is_sharp(front), is_sharp(back));
    // With the separation's length L and direction s / L, the test
    // L - (lens + time) / L < -tolerance reads L^2 + tolerance L < lens + time.
    let lens = coc * half * (sx.abs() + sy.abs());
    let time = (sx * (b.mx - a.mx) + sy * (b.my - a.my)).abs() * n.time;
    let reach = lens + time;
    let parted = (reach > length2) & (length2 + n.tolerance * length2.sqrt() < reach);
    // Coincident samples: any direction; take x.
    let coincident = coc * half + (b.mx - a.mx).abs() * n.time > n.tolerance;
    let apart = length2 > 1e-12;
    (apart & parted) | (!apart & coincident)
}

/// Half-width of the lens box of a pair: [`Neighbourhood::sharp_lens`] when its front sample
/// is sharp and its back one is not.
#[inline(always)]
fn lens_box(n: &Neighbourhood, front_sharp: bool, back_sharp: bool) -> f32 {
    if front_sharp && !back_sharp {
        n.sharp_lens
    } else {
        n.lens
    }
}

/// Whether `b` crosses any of `members` (see [`crosses`]), every pair tested.
#[inline]
fn crosses_any(members: &[Hit], b: &Hit, n: &Neighbourhood) -> bool {
    members.iter().fold(false, |any, a| any | crosses(a, b, n))
}

/// Most pairs of trajectories one separation into surfaces tests: a surface of `m` members
/// takes `m` tests per later hit, so a gather of thousands of hits of slightly different
/// slopes would take millions. Once they are spent, the hits left join the surface being
/// grown. (The presets' largest gathers, at 8 times the base radius, test up to 240,000
/// pairs.)
pub const MAX_PAIR_TESTS: usize = 1 << 20;

/// The apparent surfaces of gathered hits, front to back, found one at a time: each is a
/// range of the hits, which [`Surfaces::new`] sorts front to back (depth at the query time,
/// ties by where the samples land, see [`sort_key`]). A surface ends at the first hit that crosses one of its members;
/// the rest of the hits are not examined until the next surface is asked for. At most
/// [`MAX_PAIR_TESTS`] pairs are tested in all.
pub struct Surfaces<'a> {
    hits: &'a [Hit],
    n: &'a Neighbourhood,
    next: usize,
    /// Pair tests left.
    budget: usize,
}

impl<'a> Surfaces<'a> {
    /// Sorts `hits` front to back and starts at the front-most surface.
    #[inline(always)]
    pub fn new(hits: &'a mut [Hit], n: &'a Neighbourhood) -> Surfaces<'a> {
        sort_front_to_back(hits);
        Surfaces {
            hits,
            n,
            next: 0,
            budget: MAX_PAIR_TESTS,
        }
    }

    /// The hits, front to back.
    pub fn hits(&self) -> &'a [Hit] {
        self.hits
    }

    /// The next surface of at least `min_samples` samples: surfaces of fewer samples are
    /// merged into the next one back (the last one stays as it is).
    #[inline(always)]
    pub fn next_merged(&mut self, min_samples: usize) -> Option<std::ops::Range<usize>> {
        let first = self.next()?;
        let mut end = first.end;
        while end - first.start < min_samples {
            match self.next() {
                Some(surface) => end = surface.end,
                None => break,
            }
        }
        Some(first.start..end)
    }
}

impl Iterator for Surfaces<'_> {
    type Item = std::ops::Range<usize>;

    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        let (hits, start) = (self.hits, self.next);
        if start >= hits.len() {
            return None;
        }
        // Most gathers hold one surface: where no two of the hits' slopes differ enough to
        // cross, `surface_end` would take them all. Tested once, for the first surface: the
        // later ones are parts of the same range, which `surface_end` walks in linear time
        // when their slopes cannot part either (testing each would be quadratic in the
        // number of surfaces).
        let end = match start > 0 || SlopeRange::of_all(hits).may_part(self.n) {
            true => surface_end(hits, start, self.n, &mut self.budget),
            false => hits.len(),
        };
        self.next = end;
        Some(start..end)
    }
}

/// The end of the surface that starts at hit `start`: the first later hit that crosses one
/// of the hits before it from `start` on, spending one of `budget`'s pair tests per member
/// tested; the end of the hits once the budget would not cover a hit's tests.
#[inline(always)]
fn surface_end(hits: &[Hit], start: usize, n: &Neighbourhood, budget: &mut usize) -> usize {
    let mut slopes = SlopeRange::of(&hits[start]);
    let mut end = start + 1;
    let mut grid: Option<MemberGrid> = None;
    while let Some(b) = hits.get(end) {
        // Trajectories cross only if their slopes differ enough to move them past each
        // other within the neighbourhood: when no member's slopes differ that much, none
        // crosses.
        if slopes.may_cross(b, n) {
            let members = &hits[start..end];
            if grid.is_none() && members.len() >= GRID_MEMBERS {
                grid = Some(MemberGrid::new(hits, start, end));
            }
            let near = grid.as_ref().and_then(|g| {
                let mut spent = false;
                let cells = members.len() / MEMBERS_PER_CELL_VISITED;
                let crossed = g.any_near(b, slopes.crossing_reach(b, n), cells, |m| {
                    spent = *budget == 0;
                    *budget = budget.saturating_sub(1);
                    spent || crosses(&hits[m], b, n)
                })?;
                Some((crossed, spent))
            });
            let crossed = match near {
                Some((_, true)) => return hits.len(),
                Some((crossed, false)) => crossed,
                None => {
                    let Some(left) = budget.checked_sub(members.len()) else {
                        return hits.len();
                    };
                    *budget = left;
                    crosses_any(members, b, n)
                }
            };
            if crossed {
                break;
            }
        }
        slopes.include(b);
        if let Some(grid) = &mut grid {
            grid.insert(hits, end);
        }
        end += 1;
    }
    end
}

/// Surfaces of at least this many members test a later hit only against the members near
/// enough to cross it, found through a grid of their positions: two samples cross only if
/// they are closer than their slopes can move them relative to each other within the
/// neighbourhood. (The same crossings as testing every member, in far fewer tests where a
/// gather holds many samples.)
const GRID_MEMBERS: usize = 32;

/// A hit's test visits at most one grid cell per this many members; a hit whose slopes
/// could move it further is tested against every member (a cell costs about what this
/// many members tested together do).
const MEMBERS_PER_CELL_VISITED: usize = 4;

/// No member in a cell, or none before.
const NO_MEMBER: u32 = u32::MAX;

/// The members of a surface binned by position, each cell a list threaded through `next`.
struct MemberGrid {
    origin: [f32; 2],
    inv_cell: f32,
    side: usize,
    /// The last member added to each cell, as an index into the hits.
    head: Vec<u32>,
    /// For hit `start + i`, the member added before it to its cell.
    next: Vec<u32>,
    start: usize,
}

impl MemberGrid {
    /// A grid over the positions of `hits[start..]` (the members and every hit that may
    /// join them), holding the members `hits[start..end]`.
    fn new(hits: &[Hit], start: usize, end: usize) -> MemberGrid {
        let rest = &hits[start..];
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for h in rest {
            lo = [lo[0].min(h.dx), lo[1].min(h.dy)];
            hi = [hi[0].max(h.dx), hi[1].max(h.dy)];
        }
        let side = ((rest.len() as f32).sqrt() as usize).clamp(1, 256);
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
        let mut grid = MemberGrid {
            origin: lo,
            inv_cell: side as f32 / extent,
            side,
            head: vec![NO_MEMBER; side * side],
            next: vec![NO_MEMBER; rest.len()],
            start,
        };
        for i in start..end {
            grid.insert(hits, i);
        }
        grid
    }

    /// The cell along `axis` of coordinate `value`, clamped to the grid (monotonic, so a
    /// range of coordinates maps onto a range of cells holding all of them).
    #[inline]
    fn cell(&self, axis: usize, value: f32) -> usize {
        (((value - self.origin[axis]) * self.inv_cell).max(0.0) as usize).min(self.side - 1)
    }

    /// Adds hit `i` as a member.
    fn insert(&mut self, hits: &[Hit], i: usize) {
        let h = &hits[i];
        let c = self.cell(0, h.dx) + self.side * self.cell(1, h.dy);
        self.next[i - self.start] = self.head[c];
        self.head[c] = i as u32;
    }

    /// Calls `test` on the members within `reach` of `b` along both axes (and perhaps a few
    /// more) until one returns true; whether one did, or `None` when `reach` spans more than
    /// `max_cells` cells (or is not finite).
    fn any_near(
        &self,
        b: &Hit,
        reach: f32,
        max_cells: usize,
        mut test: impl FnMut(usize) -> bool,
    ) -> Option<bool> {
        if !reach.is_finite() {
            return None;
        }
        let (x0, x1) = (self.cell(0, b.dx - reach), self.cell(0, b.dx + reach));
        let (y0, y1) = (self.cell(1, b.dy - reach), self.cell(1, b.dy + reach));
        if (x1 - x0 + 1) * (y1 - y0 + 1) > max_cells {
            return None;
        }
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                let mut m = self.head[cx + self.side * cy];
                while m != NO_MEMBER {
                    if test(m as usize) {
                        return Some(true);
                    }
                    m = self.next[m as usize - self.start];
                }
            }
        }
        Some(false)
    }
}

/// Ranges of the slopes of a surface's samples, and whether some are sharp and some not.
struct SlopeRange {
    coc: [f32; 2],
    mx: [f32; 2],
    my: [f32; 2],
    sharp: bool,
    blurred: bool,
}

impl SlopeRange {
    fn of(h: &Hit) -> SlopeRange {
        let sharp = is_sharp(h);
        SlopeRange {
            coc: [h.coc; 2],
            mx: [h.mx; 2],
            my: [h.my; 2],
            sharp,
            blurred: !sharp,
        }
    }

    /// The ranges of the slopes of `hits`, which must not be empty: the slopes of even and
    /// odd hits in separate ranges, so that the comparisons of consecutive hits do not wait
    /// for each other (the extremes of finite values do not depend on the order).
    fn of_all(hits: &[Hit]) -> SlopeRange {
        type Extremes = ([f32; 3], [f32; 3]);
        let slopes = |h: &Hit| [h.coc, h.mx, h.my];
        let grow = |(lo, hi): Extremes, v: [f32; 3]| -> Extremes {
            (
                std::array::from_fn(|d| lesser(v[d], lo[d])),
                std::array::from_fn(|d| greater(v[d], hi[d])),
            )
        };
        let first = slopes(&hits[0]);
        let (mut even, mut odd) = ((first, first), (first, first));
        let mut pairs = hits[1..].chunks_exact(2);
        for pair in &mut pairs {
            even = grow(even, slopes(&pair[0]));
            odd = grow(odd, slopes(&pair[1]));
        }
        for h in pairs.remainder() {
            even = grow(even, slopes(h));
        }
        let (lo, hi) = grow(grow(even, odd.0), odd.1);
        let sharp = hits.iter().fold(0usize, |n, h| n + is_sharp(h) as usize);
        SlopeRange {
            coc: [lo[0], hi[0]],
            mx: [lo[1], hi[1]],
            my: [lo[2], hi[2]],
            sharp: sharp > 0,
            blurred: sharp < hits.len(),
        }
    }

    fn include(&mut self, h: &Hit) {
        let grow = |r: &mut [f32; 2], v: f32| *r = [lesser(v, r[0]), greater(v, r[1])];
        grow(&mut self.coc, h.coc);
        grow(&mut self.mx, h.mx);
        grow(&mut self.my, h.my);
        let sharp = is_sharp(h);
        self.sharp |= sharp;
        self.blurred |= !sharp;
    }

    /// The widest lens box of a pair of members ([`lens_box`]): the wide one when some are
    /// sharp and some not.
    fn members_lens(&self, n: &Neighbourhood) -> f32 {
        if self.sharp && self.blurred {
            n.sharp_lens
        } else {
            n.lens
        }
    }

    /// The widest lens box of `h` paired with a member, whichever is in front.
    fn lens_with(&self, h: &Hit, n: &Neighbourhood) -> f32 {
        let sharp = is_sharp(h);
        if (sharp && self.blurred) || (!sharp && self.sharp) {
            n.sharp_lens
        } else {
            n.lens
        }
    }

    /// Whether any member may move by more than the crossing tolerance relative to another
    /// over the neighbourhood: [`SlopeRange::may_cross`] with the ranges' widths, which bound
    /// every member's spread. Rounding is monotonic, so when this is false, `may_cross` is
    /// false for every member against any part of the range.
    fn may_part(&self, n: &Neighbourhood) -> bool {
        let width = |r: &[f32; 2]| r[1] - r[0];
        let lens = width(&self.coc) * self.members_lens(n) * std::f32::consts::SQRT_2;
        let (mx, my) = (width(&self.mx), width(&self.my));
        let left = n.tolerance - lens;
        (left < 0.0) | ((mx * mx + my * my) * (n.time * n.time) > left * left)
    }

    /// A distance, in pixels, beyond which `h` crosses no member over the neighbourhood: a
    /// separation of length L and direction d changes by at most
    /// `L (sqrt 2 lens |dcoc| + time |dm|)` over it, which [`crosses`] needs to exceed `L^2`.
    /// With a margin for the rounding of both computations.
    fn crossing_reach(&self, h: &Hit, n: &Neighbourhood) -> f32 {
        let spread = |r: &[f32; 2], v: f32| (v - r[0]).abs().max((v - r[1]).abs());
        let lens = spread(&self.coc, h.coc) * self.lens_with(h, n) * std::f32::consts::SQRT_2;
        // |m| <= |mx| + |my|, without the library's careful hypotenuse.
        let motion = (spread(&self.mx, h.mx) + spread(&self.my, h.my)) * n.time;
        (lens + motion) * (1.0 + 1e-3) + 1e-4
    }

    /// Whether `h` may move by more than the crossing tolerance relative to some member over
    /// the neighbourhood, judged from the slope differences alone: an upper bound of that
    /// move, its lens part plus its motion part, compared without a square root.
    fn may_cross(&self, h: &Hit, n: &Neighbourhood) -> bool {
        let spread = |r: &[f32; 2], v: f32| {
            let (a, b) = ((v - r[0]).abs(), (v - r[1]).abs());
            if a > b {
                a
            } else {
                b
            }
        };
        let lens = spread(&self.coc, h.coc) * self.lens_with(h, n) * std::f32::consts::SQRT_2;
        let mx = spread(&self.mx, h.mx);
        let my = spread(&self.my, h.my);
        let left = n.tolerance - lens;
        (left < 0.0) | ((mx * mx + my * my) * (n.time * n.time) > left * left)
    }
}

/// Lists up to this long are sorted by counting ranks: most gathers, and the first regather
/// at twice the radius; longer ones use the library sort. Both give the same order, by depth
/// then offset from the query ([`sort_key`]), then sample index: a strict total order (a
/// gather holds each sample once).
const SHORT_LIST_MAX: usize = 64;

/// Sorts `hits` front to back (gathered depths exceed `MIN_DEPTH > 0`): by ranks for the
/// short lists of most gathers.
#[inline(always)]
fn sort_front_to_back(hits: &mut [Hit]) {
    let n = hits.len();
    if n < 2 {
        return;
    }
    if n > SHORT_LIST_MAX || !sort_by_ranks(hits) {
        hits.sort_unstable_by_key(|h| (sort_key(h), h.dx.to_bits(), h.dy.to_bits(), h.index));
    }
}

/// The order of the front-to-back sort as one integer: the depth's bits (a positive float's
/// bits order it) above the sample's horizontal offset from the query, as bits that order it.
/// Below `i64::MAX` for every finite depth.
///
/// Samples at one depth are ordered by where they land, not by their index: the order then
/// depends on the samples alone, not on the hierarchy they were gathered from, so that a part
/// of a buffer with its own hierarchy separates the same surfaces as the whole
/// ([`crate::out_of_core`]). Equal keys (equal depths and horizontal offsets) fall back to
/// the library sort by depth, offsets and index.
#[inline(always)]
fn sort_key(h: &Hit) -> i64 {
    let bits = h.dx.to_bits();
    let place = if bits >> 31 == 1 {
        !bits
    } else {
        bits | 1 << 31
    };
    ((h.w.to_bits() as i64) << 32) | place as i64
}

/// Sorts a list of at most [`SHORT_LIST_MAX`] hits by moving each, once, to its rank: the
/// number of keys below its own, every pair compared without a branch to mispredict. Returns
/// false, leaving `hits` as they were, if two keys are equal (the ranks are then no
/// permutation).
#[inline(always)]
fn sort_by_ranks(hits: &mut [Hit]) -> bool {
    let n = hits.len();
    let mut keys = RankKeys([i64::MAX; SHORT_LIST_MAX]);
    for (key, h) in keys.0.iter_mut().zip(hits.iter()) {
        *key = sort_key(h);
    }
    let mut ranks = [0u8; SHORT_LIST_MAX];
    let taken = keys.ranks(n, &mut ranks);
    if taken != u64::MAX >> (64 - n) {
        return false;
    }
    let mut sorted = [std::mem::MaybeUninit::<Hit>::uninit(); SHORT_LIST_MAX];
    for (h, &rank) in hits.iter().zip(&ranks) {
        sorted[rank as usize].write(*h);
    }
    for (to, from) in hits.iter_mut().zip(&sorted) {
        // SAFETY: the ranks of the n hits are a permutation of 0..n (checked above), so
        // each of the first n entries was written.
        *to = unsafe { from.assume_init() };
    }
    true
}

/// Sort keys of a short list, the unused entries holding the largest key, which no hit's
/// reaches.
struct RankKeys([i64; SHORT_LIST_MAX]);

impl RankKeys {
    /// Keys compared at a time.
    const LANES: usize = 4;

    /// Writes the rank of each of the first `n` keys into `ranks` (the number of keys below
    /// it); returns the set of ranks taken, as bits.
    fn ranks(&self, n: usize, ranks: &mut [u8; SHORT_LIST_MAX]) -> u64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2.
            return unsafe { self.ranks_avx2(n, ranks) };
        }
        self.ranks_portable(n, ranks)
    }

    /// [`RankKeys::ranks`] one key at a time.
    fn ranks_portable(&self, n: usize, ranks: &mut [u8; SHORT_LIST_MAX]) -> u64 {
        let keys = &self.0[..n];
        let mut taken = 0u64;
        for (rank, &key) in ranks.iter_mut().zip(keys) {
            let r = keys.iter().filter(|&&other| other < key).count();
            *rank = r as u8;
            taken |= 1 << r;
        }
        taken
    }

    /// [`RankKeys::ranks`] with the ranks of four keys counted at a time in AVX2 registers:
    /// each key of the list, broadcast, is compared with the four at once, so that the
    /// counts need no horizontal sums.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn ranks_avx2(&self, n: usize, ranks: &mut [u8; SHORT_LIST_MAX]) -> u64 {
        use std::arch::x86_64::{
            _mm256_cmpgt_epi64, _mm256_loadu_si256, _mm256_set1_epi64x, _mm256_setzero_si256,
            _mm256_storeu_si256, _mm256_sub_epi64,
        };
        let mut taken = 0u64;
        for (g, group) in self.0[..Self::LANES * n.div_ceil(Self::LANES)]
            .chunks_exact(Self::LANES)
            .enumerate()
        {
            // SAFETY: four keys of a chunk of four.
            let keys = unsafe { _mm256_loadu_si256(group.as_ptr().cast()) };
            let mut below = _mm256_setzero_si256();
            for &other in &self.0[..n] {
                // A comparison that holds is -1 in its lane.
                below =
                    _mm256_sub_epi64(below, _mm256_cmpgt_epi64(keys, _mm256_set1_epi64x(other)));
            }
            let mut counts = [0i64; Self::LANES];
            // SAFETY: four counts into an array of four.
            unsafe { _mm256_storeu_si256(counts.as_mut_ptr().cast(), below) };
            for (lane, &count) in counts.iter().enumerate() {
                let i = Self::LANES * g + lane;
                if i < n {
                    ranks[i] = count as u8;
                    taken |= 1 << count;
                }
            }
        }
        taken
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(index: u32, dx: f32, w: f32, coc: f32) -> Hit {
        Hit {
            index,
            dx,
            dy: 0.0,
            d2: dx * dx,
            w,
            coc,
            mx: 0.0,
            my: 0.0,
        }
    }

    #[test]
    fn surfaces_found_at_once_are_those_found_hit_by_hit() {
        let n = Neighbourhood::for_radius(0.5);
        let random =
            |i: u32, d: u32| crate::sampling::hash_words(&[i, d]) as f32 / u32::MAX as f32 - 0.5;
        let (mut single, mut several) = (0, 0);
        for set in 0..2000 {
            // From nearly parallel trajectories to widely differing ones, near each other
            // and apart.
            let spread = 10f32.powf(5.0 * random(set, 100) - 0.5);
            let extent = 10f32.powf(2.0 * random(set, 101) - 1.0);
            let count = 1 + set % 24;
            let mut hits: Vec<Hit> = (0..count)
                .map(|i| {
                    let r = |d: u32| random(set * 64 + i, d);
                    let (dx, dy) = (extent * r(0), extent * r(1));
                    Hit {
                        index: i,
                        dx,
                        dy,
                        d2: dx * dx + dy * dy,
                        w: 2.0 + r(2),
                        coc: 3.0 + spread * r(3),
                        mx: spread * r(4),
                        my: spread * r(5),
                    }
                })
                .collect();
            let mut surfaces = Surfaces::new(&mut hits, &n);
            let found: Vec<_> = surfaces.by_ref().collect();
            let hits = surfaces.hits();
            let mut start = 0;
            let mut one_by_one = Vec::new();
            let mut unlimited = usize::MAX;
            while start < hits.len() {
                let end = surface_end(hits, start, &n, &mut unlimited);
                one_by_one.push(start..end);
                start = end;
            }
            assert_eq!(found, one_by_one, "set {set}");
            match found.len() {
                1 => single += 1,
                _ => several += 1,
            }
        }
        assert!(
            single > 300 && several > 300,
            "{single} single, {several} several"
        );
    }

    /// The end of a surface found by testing every member, as the method states it.
    fn end_testing_every_member(hits: &[Hit], start: usize, n: &Neighbourhood) -> usize {
        let mut end = start + 1;
        while end < hits.len() && !crosses_any(&hits[start..end], &hits[end], n) {
            end += 1;
        }
        end
    }

    #[test]
    fn the_member_grid_finds_the_crossings_that_testing_every_member_finds() {
        let random = |i: u32, d: u32| {
            crate::sampling::hash_words(&[i, d, 77]) as f32 / u32::MAX as f32 - 0.5
        };
        let mut gridded = 0;
        for set in 0..400 {
            let n = Neighbourhood::for_radius(0.25 + 2.0 * (random(set, 99) + 0.5));
            // Dense crowds to sparse spreads, slopes from nearly equal to widely different.
            let spread = 10f32.powf(4.0 * random(set, 100) - 1.5);
            let extent = 10f32.powf(2.5 * random(set, 101) - 1.0);
            let count = 40 + (set % 7) * 60;
            let mut hits: Vec<Hit> = (0..count)
                .map(|i| {
                    let r = |d: u32| random(set * 1024 + i, d);
                    let (dx, dy) = (extent * r(0), extent * r(1));
                    Hit {
                        index: i,
                        dx,
                        dy,
                        d2: dx * dx + dy * dy,
                        w: 2.0 + r(2),
                        coc: 3.0 + spread * r(3),
                        mx: spread * r(4),
                        my: spread * r(5),
                    }
                })
                .collect();
            sort_front_to_back(&mut hits);
            let mut start = 0;
            while start < hits.len() {
                let mut unlimited = usize::MAX;
                let end = surface_end(&hits, start, &n, &mut unlimited);
                assert_eq!(end, end_testing_every_member(&hits, start, &n), "set {set}");
                gridded += usize::from(end - start > GRID_MEMBERS);
                start = end;
            }
        }
        assert!(
            gridded > 100,
            "{gridded} surfaces grew past the grid's threshold"
        );
    }

    #[test]
    fn pair_tests_stop_at_the_budget_and_the_rest_joins_the_surface() {
        let n = Neighbourhood::default();
        // A crowd on a line whose motions across it differ enough to cross but move no
        // sample along it: none crosses, and every later hit is tested against every member
        // (the motions reach too far for the grid), about n^2 / 2 tests.
        let count = 2000;
        let mut hits: Vec<Hit> = (0..count)
            .map(|i| Hit {
                my: 4.0 * (i % 50) as f32,
                ..hit(i, 0.01 * i as f32, 2.0 + 1e-3 * i as f32, 3.0)
            })
            .collect();
        let mut unlimited = usize::MAX;
        let hits_sorted = {
            let mut sorted = hits.clone();
            sort_front_to_back(&mut sorted);
            sorted
        };
        assert_eq!(
            surface_end(&hits_sorted, 0, &n, &mut unlimited),
            count as usize
        );
        let spent = usize::MAX - unlimited;
        assert!(spent > MAX_PAIR_TESTS, "{spent} tests");
        let mut surfaces = Surfaces::new(&mut hits, &n);
        assert_eq!(surfaces.next(), Some(0..count as usize));
        // Spent: what is left would not cover the next hit's tests.
        assert!(surfaces.budget < count as usize, "{} left", surfaces.budget);
        let mut none = 0;
        assert_eq!(surface_end(&hits_sorted, 0, &n, &mut none), count as usize);
    }

    #[test]
    fn parallel_trajectories_form_one_surface() {
        let n = Neighbourhood::default();
        let mut hits = vec![
            hit(0, 0.3, 2.0, 5.0),
            hit(1, -0.2, 2.1, 5.0),
            hit(2, 0.1, 1.9, 5.1),
        ];
        let mut surfaces = Surfaces::new(&mut hits, &n);
        assert_eq!((surfaces.next(), surfaces.next()), (Some(0..3), None));
        assert_eq!(hits[0].index, 2);
    }

    #[test]
    fn crossing_trajectories_split_front_to_back() {
        let n = Neighbourhood::default();
        // Two sharp samples of a far wall and two blurry ones of a near object, interleaved.
        let original = vec![
            hit(0, 0.3, 10.0, 0.0),
            hit(1, -0.2, 1.0, 30.0),
            hit(2, -0.3, 10.0, 0.0),
            hit(3, 0.25, 1.0, 30.0),
        ];
        let mut hits = original.clone();
        let surfaces: Vec<_> = Surfaces::new(&mut hits, &n).collect();
        assert_eq!(surfaces, vec![0..2, 2..4]);
        assert!(hits[..2].iter().all(|h| h.w == 1.0));
        let mut hits = original;
        let mut merged = Surfaces::new(&mut hits, &n);
        assert_eq!(merged.next_merged(4), Some(0..4));
        assert_eq!(merged.next_merged(4), None);
    }

    #[test]
    fn a_sharp_sample_parts_from_a_blurred_one_behind_it_over_the_whole_lens() {
        let n = Neighbourhood::default();
        // An in-focus sphere's sample and a wall's 1.5 px beyond it, 10 px out of focus:
        // their trajectories cross 0.15 lens radii away, outside the original box.
        let sphere = hit(0, 0.0, 1.0, 0.0);
        let wall = hit(1, 1.5, 5.0, 10.0);
        assert!(crosses(&sphere, &wall, &n));
        assert!(crosses(&wall, &sphere, &n));
        let mut hits = vec![wall, sphere];
        assert_eq!(Surfaces::new(&mut hits, &n).count(), 2);
        // Blurred in front of sharp (a wall in focus seen past defocused leaves), or both
        // blurred: the original box.
        let leaf = hit(0, 0.0, 1.0, 10.0);
        let focused_wall = hit(1, 1.5, 5.0, 0.0);
        assert!(!crosses(&leaf, &focused_wall, &n));
        let far = hit(1, 1.5, 5.0, 20.0);
        assert!(!crosses(&leaf, &far, &n));
        let mut hits = vec![leaf, focused_wall];
        assert_eq!(Surfaces::new(&mut hits, &n).count(), 1);
    }

    #[test]
    fn small_surfaces_merge_into_the_next_one_back() {
        let n = Neighbourhood::default();
        // Three layers: near and blurry, middle, far and sharp, each of two samples.
        let layers = [(1.0, 30.0), (3.0, 12.0), (10.0, 0.0)];
        let original: Vec<Hit> = (0..6)
            .map(|i| {
                let (w, coc) = layers[i % 3];
                hit(i as u32, if i < 3 { 0.2 } else { -0.25 }, w, coc)
            })
            .collect();
        let mut hits = original.clone();
        let surfaces: Vec<_> = Surfaces::new(&mut hits, &n).collect();
        assert_eq!(surfaces, vec![0..2, 2..4, 4..6]);
        for (min_samples, ends) in [(2, vec![2, 4, 6]), (3, vec![4, 6]), (5, vec![6])] {
            let mut hits = original.clone();
            let mut merged = Surfaces::new(&mut hits, &n);
            let found: Vec<_> = std::iter::from_fn(|| merged.next_merged(min_samples)).collect();
            let starts = std::iter::once(0).chain(ends.iter().copied());
            let expected: Vec<_> = starts
                .zip(ends.iter().copied())
                .map(|(a, b)| a..b)
                .collect();
            assert_eq!(found, expected, "at least {min_samples} samples");
        }
    }

    #[test]
    fn vector_and_portable_ranks_agree() {
        for n in [1, 3, 4, 5, 17, SHORT_LIST_MAX] {
            let mut keys = RankKeys([i64::MAX; SHORT_LIST_MAX]);
            for (i, key) in keys.0[..n].iter_mut().enumerate() {
                // Distinct, in scrambled order, some negative; one tie when n > 4.
                *key = (i as i64 * 7919 % 101 - 50) << 32 | i as i64;
            }
            if n > 4 {
                keys.0[4] = keys.0[1];
            }
            let (mut vector, mut portable) = ([0u8; SHORT_LIST_MAX], [0u8; SHORT_LIST_MAX]);
            let taken = keys.ranks(n, &mut vector);
            assert_eq!(taken, keys.ranks_portable(n, &mut portable), "{n} keys");
            assert_eq!(vector[..n], portable[..n], "{n} keys");
        }
    }

    #[test]
    fn short_and_long_lists_sort_front_to_back_the_same_way() {
        // Depths repeat, so ties are broken by where the samples land; the order of arrival
        // must not matter.
        let make = |count: u32| -> Vec<Hit> {
            (0..count)
                .map(|i| {
                    let scrambled = (i * 7919) % count;
                    hit(
                        scrambled,
                        0.01 * i as f32,
                        2.0 + (scrambled % 5) as f32,
                        1.0,
                    )
                })
                .collect()
        };
        for count in [2, 7, SHORT_LIST_MAX as u32, 3 * SHORT_LIST_MAX as u32] {
            let original = make(count);
            let mut hits = original.clone();
            sort_front_to_back(&mut hits);
            let full = |h: &Hit| (sort_key(h), h.dx.to_bits(), h.dy.to_bits(), h.index);
            assert!(hits.windows(2).all(|p| full(&p[0]) < full(&p[1])));
            assert!(hits.windows(2).all(|p| p[0].w <= p[1].w));
            // A permutation: every hit is one of the originals, whole, and none repeats.
            let mut indices: Vec<u32> = hits.iter().map(|h| h.index).collect();
            indices.sort_unstable();
            assert_eq!(indices, (0..count).collect::<Vec<_>>());
            assert!(hits.iter().all(|h| original.contains(h)));
        }
        // Ties between indices on both sides of 2^31 order as unsigned integers.
        let mut hits: Vec<Hit> = [u32::MAX, 5, 1 << 31, (1 << 31) - 1, 0]
            .iter()
            .map(|&index| hit(index, 0.0, 2.0, 1.0))
            .collect();
        sort_front_to_back(&mut hits);
        let order: Vec<u32> = hits.iter().map(|h| h.index).collect();
        assert_eq!(order, vec![0, 5, (1 << 31) - 1, 1 << 31, u32::MAX]);
        // A list holding one sample twice has no permutation of ranks; it still sorts.
        let mut hits: Vec<Hit> = [3, 1, 3, 2]
            .iter()
            .map(|&i| hit(i, 0.0, 2.0, 1.0))
            .collect();
        assert!(!sort_by_ranks(&mut hits.clone()));
        sort_front_to_back(&mut hits);
        let order: Vec<u32> = hits.iter().map(|h| h.index).collect();
        assert_eq!(order, vec![1, 2, 3, 3]);
    }

    #[test]
    fn far_apart_samples_do_not_cross() {
        let n = Neighbourhood::default();
        assert!(!crosses(
            &hit(0, -3.0, 10.0, 0.0),
            &hit(1, 3.0, 1.0, 30.0),
            &n
        ));
        assert!(crosses(
            &hit(0, -0.1, 10.0, 0.0),
            &hit(1, 0.1, 1.0, 30.0),
            &n
        ));
    }

    #[test]
    fn close_layers_separate_at_the_small_radii_of_dense_inputs() {
        // Two layers 0.2 px apart whose slopes differ by 3 px over the lens: the original
        // tolerance merges them, as it would at any input rate; at 64 spp's radius they part.
        let (back, front) = (hit(0, 0.0, 4.0, 1.0), hit(1, 0.2, 3.0, 4.0));
        assert!(!crosses(&back, &front, &Neighbourhood::default()));
        assert!(crosses(&back, &front, &Neighbourhood::for_radius(0.27)));
        assert_eq!(Neighbourhood::for_radius(2.0), Neighbourhood::default());
        assert!(Neighbourhood::for_radius(0.55).tolerance < 0.051);
    }
}
