//! Sharp samples: samples that hardly move with the lens or over the shutter are point
//! samples of their pixel.
//!
//! Where the covering surface is sharp (in focus and static), the light field does not vary
//! with (u, v, t) and every location of a pixel sees the same surface, so the pixel's best
//! estimate is the one box filtering gives: the mean of the pixel's own samples of that
//! surface. Spatial reconstruction filters only blur there (the tent of radius R widens the
//! pixel footprint by R), so sharp surfaces are filtered with the pixel footprint instead,
//! and the result converges to what box filtering converges to.
//!
//! The footprint's weight falls linearly from 1 for a surface that does not move at all to 0
//! at [`SHARP_REACH`], the tent taking the rest. A switch at one reach would be biased where a
//! surface's reach crosses it inside a pixel (a floor through the focal plane): the locations
//! on one side would take the pixel's mean and those on the other their local values, so the
//! pixel would count the local values twice.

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

/// How far, in pixels, the defocus and motion slopes of a gathered sample at the query time
/// move it over the whole lens and shutter.
#[inline]
fn reach(h: &Hit) -> f32 {
    h.coc.abs() + 0.5 * (h.mx.abs() + h.my.abs())
}

/// A sharp surface's footprint-filtered colour and the weight it takes against the tent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Mean of the pixel's sharp samples of the surface.
    pub rgb: [f32; 3],
    /// In (0, 1]: 1 where no sample of the surface moves, falling to 0 at [`SHARP_REACH`].
    pub weight: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    w: f32,
    rgb: [f32; 3],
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
        let mut entries = vec![
            Entry {
                w: 0.0,
                rgb: [0.0; 3]
            };
            sharp.len()
        ];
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
    /// `[depth, r, g, b]` in the index's order.
    pub fn flatten(&self, rect: PixelWindow) -> FlatSharp {
        let mut flat = FlatSharp {
            rect,
            offsets: vec![0],
            entries: Vec::new(),
        };
        for y in rect.y..rect.y + rect.height {
            for x in rect.x..rect.x + rect.width {
                let pixel = y as usize * self.width as usize + x as usize;
                let range = self.offsets[pixel] as usize..self.offsets[pixel + 1] as usize;
                let entries = self.entries[range].iter();
                flat.entries
                    .extend(entries.map(|e| [e.w, e.rgb[0], e.rgb[1], e.rgb[2]]));
                flat.offsets.push(flat.entries.len() as u32);
            }
        }
        flat
    }

    /// The footprint of a sharp surface at pixel `(x, y)`: the mean of the pixel's sharp
    /// samples within the surface's depth range, weighted by how little the surface's samples
    /// move; `None` when some sample moves [`SHARP_REACH`] or more or the pixel has no such
    /// sample.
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
        let (lo, hi) = (lo - margin, hi + margin);
        let pixel = py as usize * self.width as usize + px as usize;
        let entries = &self.entries[self.offsets[pixel] as usize..self.offsets[pixel + 1] as usize];
        let mut sum = [0.0f32; 3];
        let mut count = 0u32;
        for e in entries.iter().filter(|e| e.w >= lo && e.w <= hi) {
            for (total, value) in sum.iter_mut().zip(e.rgb) {
                *total += value;
            }
            count += 1;
        }
        (count > 0).then(|| Footprint {
            rgb: sum.map(|s| s / count as f32),
            weight,
        })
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

    #[test]
    fn sharp_surfaces_take_the_mean_of_their_pixel_samples() {
        // In focus at depth 4.
        let coc = CocCoefficients { c0: -8.0, c1: 2.0 };
        let prepared = |x: f32, y: f32, w: f32, value: f32| Sample {
            x,
            y,
            w,
            t: 0.5,
            radiance: [value; 3],
            ..Default::default()
        };
        let samples = [
            prepared(1.2, 0.5, 4.0, 1.0),
            prepared(1.7, 0.9, 4.0, 0.5),
            // Other pixels.
            prepared(2.5, 0.5, 4.0, 7.0),
            prepared(2.2, 0.7, 4.0, 5.0),
            prepared(3.5, 0.5, 4.0, 2.0),
            // Same pixel, a different (nearer, sharp-enough) surface.
            prepared(1.5, 0.5, 3.9, 9.0),
            // Same pixel, defocused: never indexed.
            prepared(1.5, 0.2, 8.0, 5.0),
            // Taken in this pixel through the lens edge; its lens-centre position is in the
            // next pixel, but it counts where it was taken, as for box filtering.
            Sample {
                u: -1.0,
                ..prepared(1.995, 0.5, 4.02, 0.75)
            },
        ];
        let index = SharpIndex::new(&samples, &coc, 4, 2);
        let mean = |surface: &[Hit], x, y| index.footprint(surface, x, y).map(|f| f.rgb);
        assert_eq!(mean(&[hit(4.0, 0.0)], 1.9, 0.1), Some([0.75; 3]));
        assert_eq!(mean(&[hit(4.0, 0.0)], 2.5, 0.5), Some([6.0; 3]));
        assert_eq!(mean(&[hit(4.0, 0.0)], 3.5, 0.5), Some([2.0; 3]));
        // A blurred surface is not filtered by footprint.
        assert_eq!(mean(&[hit(8.0, 1.0)], 1.9, 0.1), None);
        // No sample of the surface in that pixel.
        assert_eq!(mean(&[hit(4.0, 0.0)], 0.5, 0.5), None);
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
