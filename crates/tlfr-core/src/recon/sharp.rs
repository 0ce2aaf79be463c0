//! Sharp samples: samples that hardly move with the lens or over the shutter are point
//! samples of the image plane.
//!
//! Where the covering surface is sharp (in focus and static), the light field does not vary
//! with (u, v, t) and every location near a point sees the same surface, so a location's best
//! estimate is an interpolation of the surface's sharp samples around it on the image plane.
//! The tent of the gather radius blurs there (it widens the pixel footprint by R, whatever the
//! sampling density), so sharp surfaces are filtered instead by a tent whose support adapts to
//! the density of their samples: its radius is [`SUPPORT_SCALE`] times the distance to the
//! nearest sharp sample of the surface ([`NEIGHBOURS`]). Where samples are many (16 spp and
//! more) it is a fraction of a pixel, and the pixel's locations together converge to what box
//! filtering converges to; at 1 spp it reaches into the neighbouring pixels, so that a pixel's
//! value does not rest on its one sample. Its cost: on edges the samples' stratification
//! already resolves (axis-aligned edges at 4 spp and more), it blurs a little.
//!
//! The footprint's weight falls linearly from 1 for a surface that does not move at all to 0
//! at [`SHARP_REACH`], the tent of the gather radius taking the rest. A switch at one reach
//! would be biased where a surface's reach crosses it inside a pixel (a floor through the
//! focal plane): the locations on one side would take the sharp filter and those on the other
//! the gather's, so the pixel would count the local values twice.

use super::gather::Hit;
use super::preprocess::{LinearTrajectory, Prepared};
use crate::camera::{CocCoefficients, PixelWindow};
use crate::sample::Sample;
use rayon::prelude::*;

/// A trajectory is sharp when it moves less than this many pixels over all lens positions
/// and times; the footprint's weight reaches 0 here.
pub const SHARP_REACH: f32 = 0.3;

/// Depth tolerance, relative, of the depth window selecting a surface's samples.
pub const DEPTH_TOLERANCE: f32 = 0.02;

/// The sharp filter's radius is [`SUPPORT_SCALE`] times the distance to this nearest sample
/// (1: the nearest).
pub const NEIGHBOURS: usize = 1;

/// The sharp filter's radius in units of the distance to the [`NEIGHBOURS`]-th nearest
/// sample. Chosen on `texture_checker` and `texture_waves` (1 to 16 spp, Sobol and
/// independent samples) among 1 to 3 neighbours and scales of 1 to 2.
pub const SUPPORT_SCALE: f32 = 2.0;

/// The sharp filter's largest radius in pixels: the pixels searched for samples are those
/// within this many of the location's own pixel.
pub const MAX_SUPPORT: u32 = 2;

/// How far, in pixels, the defocus and motion slopes of a gathered sample at the query time
/// move it over the whole lens and shutter.
#[inline]
fn reach(h: &Hit) -> f32 {
    h.coc.abs() + 0.5 * (h.mx.abs() + h.my.abs())
}

/// Whether a gathered sample is sharp: it moves less than [`SHARP_REACH`] over all lens
/// positions and times.
#[inline(always)]
pub fn is_sharp(h: &Hit) -> bool {
    reach(h) < SHARP_REACH
}

/// A sharp surface's footprint-filtered colour and the weight it takes against the tent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// The sharp samples of the surface around the location, filtered by the adaptive tent.
    pub rgb: [f32; 3],
    /// In (0, 1]: 1 where no sample of the surface moves, falling to 0 at [`SHARP_REACH`].
    pub weight: f32,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Entry {
    w: f32,
    rgb: [f32; 3],
    x: f32,
    y: f32,
}

/// The sharp samples of the pixels of a rectangle in flat arrays (see
/// [`SharpIndex::flatten`]).
#[derive(Clone, Debug, PartialEq)]
pub struct FlatSharp {
    /// The pixels indexed.
    pub rect: PixelWindow,
    /// Start of each pixel's entries, and the end of the last.
    pub offsets: Vec<u32>,
    /// `[depth, r, g, b]` of each entry.
    pub entries: Vec<[f32; 4]>,
    /// `[x, y]`, the image position, of each entry.
    pub positions: Vec<[f32; 2]>,
}

/// The sharp samples of every pixel, for footprint filtering.
pub struct SharpIndex {
    width: u32,
    height: u32,
    /// `offsets[p]..offsets[p + 1]` are pixel `p`'s entries.
    offsets: Vec<u32>,
    entries: Vec<Entry>,
}

impl SharpIndex {
    /// Indexes the sharp samples among `samples` by the pixel they were taken in (where box
    /// filtering counts them, so that a pixel's footprint mean is box filtering's estimate
    /// of that surface, stratification included).
    pub fn new(samples: &[Sample], coc: &CocCoefficients, width: u32, height: u32) -> SharpIndex {
        let pixels = width as usize * height as usize;
        // A sharp sample's pixel and entry.
        let sharp_in_pixel = |s: &Sample| -> Option<(usize, Entry)> {
            let p = Prepared::new(s, coc)?;
            if p.motion[2] != 0.0 {
                return None;
            }
            let lin = LinearTrajectory::new(&p, coc)?;
            let reach = lin.k.abs() + 0.5 * (lin.mx.abs() + lin.my.abs());
            let (px, py) = s.pixel_in(width, height)?;
            let entry = Entry {
                w: p.hw,
                rgb: p.rgb,
                x: s.x,
                y: s.y,
            };
            (reach <= SHARP_REACH).then(|| (py as usize * width as usize + px as usize, entry))
        };
        // Found in parallel, kept in the samples' order.
        let sharp: Vec<(usize, Entry)> = samples.par_iter().filter_map(sharp_in_pixel).collect();
        let mut offsets = vec![0u32; pixels + 1];
        for &(pixel, _) in &sharp {
            offsets[pixel + 1] += 1;
        }
        for i in 0..pixels {
            offsets[i + 1] += offsets[i];
        }
        let mut cursor = offsets[..pixels].to_vec();
        let mut entries = vec![Entry::default(); sharp.len()];
        for &(pixel, entry) in &sharp {
            entries[cursor[pixel] as usize] = entry;
            cursor[pixel] += 1;
        }
        SharpIndex {
            width,
            height,
            offsets,
            entries,
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.offsets.len() * 4 + self.entries.len() * std::mem::size_of::<Entry>()
    }

    /// The entries of the pixels of `rect` (which must lie inside the index's image), row by
    /// row: `offsets[p]..offsets[p + 1]` are the entries of the rectangle's pixel `p`, each
    /// `[depth, r, g, b]` and `[x, y]` in the index's order.
    pub fn flatten(&self, rect: PixelWindow) -> FlatSharp {
        let mut flat = FlatSharp {
            rect,
            offsets: vec![0],
            entries: Vec::new(),
            positions: Vec::new(),
        };
        for y in rect.y..rect.y + rect.height {
            for x in rect.x..rect.x + rect.width {
                let pixel = y as usize * self.width as usize + x as usize;
                let range = self.offsets[pixel] as usize..self.offsets[pixel + 1] as usize;
                let entries = &self.entries[range];
                flat.entries
                    .extend(entries.iter().map(|e| [e.w, e.rgb[0], e.rgb[1], e.rgb[2]]));
                flat.positions.extend(entries.iter().map(|e| [e.x, e.y]));
                flat.offsets.push(flat.entries.len() as u32);
            }
        }
        flat
    }

    /// The footprint of a sharp surface at `(x, y)`: its sharp samples around the location
    /// (those within the surface's depth range) filtered by the adaptive tent, weighted by how
    /// little the surface's samples move; `None` when some sample moves [`SHARP_REACH`] or
    /// more or no such sample lies within [`MAX_SUPPORT`] pixels of the location's pixel.
    #[inline(always)]
    pub fn footprint(&self, surface: &[Hit], x: f32, y: f32) -> Option<Footprint> {
        // Stops at the first sample that moves too far: most surfaces are not sharp.
        let farthest = surface.iter().map(reach).try_fold(0.0f32, |farthest, r| {
            (r < SHARP_REACH).then(|| farthest.max(r))
        })?;
        let weight = 1.0 - farthest / SHARP_REACH;
        if x < 0.0 || y < 0.0 {
            return None;
        }
        let (px, py) = (x as u32, y as u32);
        if px >= self.width || py >= self.height {
            return None;
        }
        let (lo, hi) = surface.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), h| {
            (lo.min(h.w), hi.max(h.w))
        });
        let margin = DEPTH_TOLERANCE * hi + (hi - lo);
        let query = Query {
            x,
            y,
            px,
            py,
            depths: (lo - margin, hi + margin),
        };
        let (radius, searched) = self.support(&query)?;
        Some(Footprint {
            rgb: self.tent(&query, radius, searched),
            weight,
        })
    }

    /// The adaptive tent's radius at `query` and the pixels searched, which hold every sample
    /// within it; `None` when no sample lies within [`MAX_SUPPORT`] pixels of the query's
    /// pixel.
    ///
    /// The search starts with the query's pixel and grows to the pixels within
    /// [`SUPPORT_SCALE`] times the distance to the [`NEIGHBOURS`]-th nearest sample found so
    /// far (one ring of pixels at a time while fewer are found): that distance only shrinks
    /// as the search grows, so the nearest samples and those within the radius are exact.
    fn support(&self, query: &Query) -> Option<(f32, Pixels)> {
        // The NEIGHBOURS smallest squared distances, ascending.
        let mut nearest = [f32::INFINITY; NEIGHBOURS];
        let mut searched = Pixels::empty();
        let mut wanted = self.pixels_within(query, 0.0);
        for _ in 0..=2 * MAX_SUPPORT {
            for pixel in wanted.outside(&searched) {
                for e in self.pixel_entries(query, pixel) {
                    let d2 = query.distance2(e);
                    if d2 < nearest[NEIGHBOURS - 1] {
                        let at = nearest.partition_point(|&n| n <= d2);
                        nearest.copy_within(at..NEIGHBOURS - 1, at + 1);
                        nearest[at] = d2;
                    }
                }
            }
            searched = searched.union(&wanted);
            let kth = nearest[NEIGHBOURS - 1];
            wanted = if kth.is_finite() {
                self.pixels_within(query, SUPPORT_SCALE * kth.sqrt())
            } else {
                searched.grown(self.pixels_within(query, MAX_SUPPORT as f32))
            };
            if searched.contains(&wanted) {
                break;
            }
        }
        let farthest = nearest.iter().rev().find(|d2| d2.is_finite())?;
        let radius = (SUPPORT_SCALE * farthest.sqrt()).min(MAX_SUPPORT as f32);
        Some((radius, searched))
    }

    /// The tent of `radius` over the query's samples in `pixels`; the nearest sample's colour
    /// where none has weight (a radius of 0: samples on the query).
    fn tent(&self, query: &Query, radius: f32, pixels: Pixels) -> [f32; 3] {
        let mut sum = [0.0f32; 3];
        let mut total = 0.0f32;
        let mut nearest = (f32::INFINITY, [0.0f32; 3]);
        let within = self.pixels_within(query, radius);
        for pixel in within
            .outside(&Pixels::empty())
            .filter(|&p| pixels.holds(p))
        {
            for e in self.pixel_entries(query, pixel) {
                let d = query.distance2(e).sqrt();
                if d < nearest.0 {
                    nearest = (d, e.rgb);
                }
                let weight = 1.0 - d / radius;
                if weight > 0.0 {
                    for (t, v) in sum.iter_mut().zip(e.rgb) {
                        *t += weight * v;
                    }
                    total += weight;
                }
            }
        }
        if total > 0.0 {
            sum.map(|s| s / total)
        } else {
            nearest.1
        }
    }

    /// The pixels that a disc of `radius` around the query overlaps, within [`MAX_SUPPORT`]
    /// pixels of the query's pixel and inside the image.
    fn pixels_within(&self, query: &Query, radius: f32) -> Pixels {
        let reach = MAX_SUPPORT as i64;
        let span = |at: f32, own: u32, size: u32| {
            let own = own as i64;
            let lo = ((at - radius).floor() as i64)
                .clamp(own - reach, own)
                .max(0);
            let hi = ((at + radius).floor() as i64)
                .clamp(own, own + reach)
                .min(size as i64 - 1);
            (lo, hi)
        };
        let (x0, x1) = span(query.x, query.px, self.width);
        let (y0, y1) = span(query.y, query.py, self.height);
        Pixels { x0, x1, y0, y1 }
    }

    /// The entries of pixel `(x, y)` within the query's depth range.
    fn pixel_entries<'a>(
        &'a self,
        query: &'a Query,
        (x, y): (i64, i64),
    ) -> impl Iterator<Item = &'a Entry> {
        let pixel = (y * self.width as i64 + x) as usize;
        let range = self.offsets[pixel] as usize..self.offsets[pixel + 1] as usize;
        self.entries[range]
            .iter()
            .filter(|e| e.w >= query.depths.0 && e.w <= query.depths.1)
    }
}

/// A rectangle of pixels, `x0..=x1` by `y0..=y1` (empty when `x0 > x1`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pixels {
    x0: i64,
    x1: i64,
    y0: i64,
    y1: i64,
}

impl Pixels {
    fn empty() -> Pixels {
        Pixels {
            x0: 0,
            x1: -1,
            y0: 0,
            y1: -1,
        }
    }

    fn is_empty(&self) -> bool {
        self.x0 > self.x1 || self.y0 > self.y1
    }

    fn holds(&self, (x, y): (i64, i64)) -> bool {
        (self.x0..=self.x1).contains(&x) && (self.y0..=self.y1).contains(&y)
    }

    fn contains(&self, other: &Pixels) -> bool {
        other.is_empty()
            || (!self.is_empty()
                && self.x0 <= other.x0
                && other.x1 <= self.x1
                && self.y0 <= other.y0
                && other.y1 <= self.y1)
    }

    /// The smallest rectangle holding both.
    fn union(&self, other: &Pixels) -> Pixels {
        if self.is_empty() {
            return *other;
        }
        if other.is_empty() {
            return *self;
        }
        Pixels {
            x0: self.x0.min(other.x0),
            x1: self.x1.max(other.x1),
            y0: self.y0.min(other.y0),
            y1: self.y1.max(other.y1),
        }
    }

    /// One more pixel on every side, within `bounds`.
    fn grown(&self, bounds: Pixels) -> Pixels {
        Pixels {
            x0: (self.x0 - 1).max(bounds.x0),
            x1: (self.x1 + 1).min(bounds.x1),
            y0: (self.y0 - 1).max(bounds.y0),
            y1: (self.y1 + 1).min(bounds.y1),
        }
    }

    /// The pixels of this rectangle outside `other`, row by row.
    fn outside(self, other: &Pixels) -> impl Iterator<Item = (i64, i64)> + '_ {
        (self.y0..=self.y1)
            .flat_map(move |y| (self.x0..=self.x1).map(move |x| (x, y)))
            .filter(move |&p| !other.holds(p))
    }
}

/// Where the sharp filter is evaluated: the location, its pixel, the surface's depth range.
struct Query {
    x: f32,
    y: f32,
    px: u32,
    py: u32,
    depths: (f32, f32),
}

impl Query {
    fn distance2(&self, e: &Entry) -> f32 {
        (e.x - self.x).powi(2) + (e.y - self.y).powi(2)
    }
}

/// The index of a 1 x 1 image holding one white sample at depth 4, in focus for the
/// coefficients (-8, 2), for tests of what uses the footprint.
#[cfg(test)]
pub(crate) fn one_white_pixel() -> SharpIndex {
    let sample = Sample {
        x: 0.5,
        y: 0.5,
        w: 4.0,
        t: 0.5,
        radiance: [1.0; 3],
        ..Default::default()
    };
    SharpIndex::new(&[sample], &CocCoefficients { c0: -8.0, c1: 2.0 }, 1, 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Sample;

    fn hit(w: f32, coc: f32) -> Hit {
        Hit {
            index: 0,
            dx: 0.0,
            dy: 0.0,
            d2: 0.0,
            w,
            coc,
            mx: 0.0,
            my: 0.0,
        }
    }

    /// A sample in focus at depth `w` for the coefficients (-8, 2) of [`filtered`]'s index.
    fn sample(x: f32, y: f32, w: f32, value: f32) -> Sample {
        Sample {
            x,
            y,
            w,
            t: 0.5,
            radiance: [value; 3],
            ..Default::default()
        }
    }

    /// The footprint colour of the depth-4 surface at `(x, y)` among `samples` in an 8 x 8
    /// image.
    fn filtered(samples: &[Sample], x: f32, y: f32) -> Option<f32> {
        let index = SharpIndex::new(samples, &CocCoefficients { c0: -8.0, c1: 2.0 }, 8, 8);
        index.footprint(&[hit(4.0, 0.0)], x, y).map(|f| f.rgb[0])
    }

    #[test]
    fn sharp_surfaces_interpolate_their_nearest_samples() {
        // The nearest sample is 0.1 px from the query: the tent's radius is twice that, so
        // the samples 0.15 px away weigh in and the ones beyond 0.2 px do not.
        let samples = [
            sample(4.6, 4.5, 4.0, 1.0),
            sample(4.5, 4.65, 4.0, 2.0),
            sample(4.2, 4.5, 4.0, 4.0),
            sample(5.5, 4.5, 4.0, 100.0),
        ];
        let radius = SUPPORT_SCALE * 0.1;
        let weights = [0.1f32, 0.15].map(|d| 1.0 - d / radius);
        let expected = (weights[0] + 2.0 * weights[1]) / weights.iter().sum::<f32>();
        let value = filtered(&samples, 4.5, 4.5).unwrap();
        assert!((value - expected).abs() < 1e-5, "{value} {expected}");
    }

    #[test]
    fn sparse_samples_are_borrowed_from_neighbouring_pixels() {
        // One sample per pixel, none in the query's pixel: the tent reaches the neighbours.
        let samples: Vec<Sample> = [(2.5, 4.5, 1.0), (6.5, 4.5, 3.0), (4.5, 6.4, 2.0)]
            .iter()
            .map(|&(x, y, v)| sample(x, y, 4.0, v))
            .collect();
        let value = filtered(&samples, 4.5, 4.5).unwrap();
        assert!(value > 1.0 && value < 3.0, "{value}");
        // Nothing within two pixels of the query's pixel.
        assert_eq!(filtered(&samples[..1], 6.9, 0.5), None);
    }

    #[test]
    fn other_surfaces_and_blurred_samples_are_left_out() {
        let samples = [
            sample(4.5, 4.5, 4.0, 1.0),
            sample(4.6, 4.4, 4.0, 1.0),
            sample(4.4, 4.6, 4.0, 1.0),
            // A nearer surface on the query.
            sample(4.5, 4.5, 3.0, 9.0),
            // Defocused at depth 8: never indexed.
            sample(4.52, 4.5, 8.0, 5.0),
        ];
        assert_eq!(filtered(&samples, 4.5, 4.5), Some(1.0));
        let index = SharpIndex::new(&samples, &CocCoefficients { c0: -8.0, c1: 2.0 }, 8, 8);
        // A blurred surface is not filtered by footprint.
        assert_eq!(index.footprint(&[hit(8.0, 1.0)], 4.5, 4.5), None);
        // Outside the image.
        assert_eq!(index.footprint(&[hit(4.0, 0.0)], -0.5, 4.5), None);
    }

    #[test]
    fn footprint_weight_falls_to_zero_at_the_sharp_reach() {
        let index = one_white_pixel();
        let weight = |surface: &[Hit]| index.footprint(surface, 0.5, 0.5).map(|f| f.weight);
        assert_eq!(weight(&[hit(4.0, 0.0)]), Some(1.0));
        let half = weight(&[hit(4.0, 0.0), hit(4.0, -0.5 * SHARP_REACH)]).unwrap();
        assert!((half - 0.5).abs() < 1e-6, "{half}");
        // Motion counts half its length each way.
        let moving = Hit {
            mx: 0.5 * SHARP_REACH,
            ..hit(4.0, 0.0)
        };
        let quarter = weight(&[moving]).unwrap();
        assert!((quarter - 0.75).abs() < 1e-6, "{quarter}");
        assert_eq!(weight(&[hit(4.0, 0.0), hit(4.0, SHARP_REACH)]), None);
    }
}
