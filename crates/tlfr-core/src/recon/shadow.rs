//! Soft shadows (7D): reconstruction of area-light visibility from the shadow light field.
//!
//! For each location (x, y, u, v, t) the 5D machinery reconstructs, from the camera samples,
//! the unoccluded direct radiance, the rest (`indirect`) and the world-space hit point (each
//! a [`Reconstructor`] over the same samples, so gather, surfaces and coverage agree). A
//! point (u', v') of the light is drawn per location; the hit point's light-space position
//! and depth Z give the light-space location `(x_l + coc_l(Z) u', y_l + coc_l(Z) v', u', v', t)`,
//! where the same machinery reconstructs the depth of the front-most surface the light sees
//! (depth, not radiance). The location is lit when that depth is not in front of Z; its
//! value is `indirect + visible * direct`.

use super::gather::Location;
use super::location::Scratch;
use super::{ReconstructOptions, Reconstructor};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::sample::channel_names::{DIRECT, INDIRECT};
use crate::sample::SampleBuffer;
use crate::sampling::{hash_words, pixel_coordinate, sample, square_to_disk};
use crate::shadow::{LightProjection, ShadowedBuffer, POSITION_CHANNEL};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Relative depth tolerance of the visibility test: an occluder must be this much nearer
/// the light than the receiver (reconstructed receiver depths average a small neighbourhood).
pub const DEPTH_TOLERANCE: f32 = 0.02;

/// A camera sample buffer and its shadow light field, prepared for reconstruction.
pub struct ShadowReconstructor {
    direct: Reconstructor,
    indirect: Reconstructor,
    position: Reconstructor,
    light: Reconstructor,
    projection: LightProjection,
    light_size: (f32, f32),
    width: u32,
    height: u32,
}

/// Per-thread working memory of one 7D location.
#[derive(Default)]
pub struct ShadowScratch {
    camera: Scratch,
    light: Scratch,
}

/// `buffer` with the radiance of every sample replaced by its values of channel `name`.
fn with_radiance(buffer: &SampleBuffer, name: &str) -> Result<SampleBuffer> {
    let channel = buffer
        .channel(name)
        .filter(|c| c.components == 3 && c.data.len() == 3 * buffer.len())
        .ok_or_else(|| {
            Error::Invalid(format!(
                "soft shadows need a 3-component `{name}` channel in the camera samples"
            ))
        })?;
    let mut out = SampleBuffer::new(buffer.width, buffer.height, buffer.camera.clone());
    out.samples = buffer
        .samples
        .iter()
        .zip(channel.data.chunks_exact(3))
        .map(|(s, rgb)| {
            let mut s = *s;
            s.radiance = [rgb[0], rgb[1], rgb[2]];
            s
        })
        .collect();
    Ok(out)
}

impl ShadowReconstructor {
    /// Prepares the camera samples (channels `direct`, `indirect`, `position`) and the
    /// light-space samples, in parallel on the current rayon pool.
    pub fn new(shadowed: &ShadowedBuffer) -> Result<ShadowReconstructor> {
        shadowed.shadow.validate()?;
        let camera = &shadowed.camera;
        let light = &shadowed.shadow.samples;
        Ok(ShadowReconstructor {
            direct: Reconstructor::new(&with_radiance(camera, DIRECT)?)?,
            indirect: Reconstructor::new(&with_radiance(camera, INDIRECT)?)?,
            position: Reconstructor::new(&with_radiance(camera, POSITION_CHANNEL)?)?,
            light: Reconstructor::new(light)?,
            projection: shadowed.shadow.projection,
            light_size: (light.width as f32, light.height as f32),
            width: camera.width,
            height: camera.height,
        })
    }

    /// Whether the world point `p` sees light point `(lu, lv)` in [-1, 1]^2 at time `t`.
    pub fn visible(&self, p: [f32; 3], lu: f32, lv: f32, t: f32, scratch: &mut Scratch) -> bool {
        let lp = self.projection.to_light(p.map(|c| c as f64));
        if !(lp.z > 0.0) {
            return false;
        }
        let coc = self.projection.coc();
        let slope = coc.c0 / lp.z + coc.c1;
        let query = Location {
            x: (lp.x + slope * lu as f64) as f32,
            y: (lp.y + slope * lv as f64) as f32,
            u: lu,
            v: lv,
            t,
        };
        let inside = (0.0..self.light_size.0).contains(&query.x)
            && (0.0..self.light_size.1).contains(&query.y);
        if !inside {
            return true;
        }
        let occluder = self.light.reconstruct_location(&query, scratch)[0];
        occluder >= lp.z as f32 * (1.0 - DEPTH_TOLERANCE)
    }

    /// Reconstructs one 7D location: camera location `q` and light point `(lu, lv)`.
    pub fn reconstruct_location(
        &self,
        q: &Location,
        light_point: (f32, f32),
        scratch: &mut ShadowScratch,
    ) -> [f32; 3] {
        let indirect = self.indirect.reconstruct_location(q, &mut scratch.camera);
        let direct = self.direct.reconstruct_location(q, &mut scratch.camera);
        if direct.iter().all(|&d| d <= 0.0) {
            return indirect;
        }
        let position = self.position.reconstruct_location(q, &mut scratch.camera);
        let lit = self.visible(
            position,
            light_point.0,
            light_point.1,
            q.t,
            &mut scratch.light,
        );
        if lit {
            [0, 1, 2].map(|c| indirect[c] + direct[c])
        } else {
            indirect
        }
    }

    /// Reconstructs the image: `options.rps` 7D locations per pixel (low-discrepancy over
    /// pixel, lens, time and light, scrambled per pixel), in parallel over rows on the current
    /// rayon pool; `progress(done, total)` counts rows. Independent of the thread count.
    pub fn reconstruct(
        &self,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> Result<Image> {
        super::validate_options(options)?;
        let done = AtomicU64::new(0);
        let total = self.height as u64;
        let rows: Vec<Vec<[f32; 3]>> = (0..self.height)
            .into_par_iter()
            .map_init(ShadowScratch::default, |scratch, y| {
                let row = (0..self.width)
                    .map(|x| self.pixel(x, y, options, scratch))
                    .collect();
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                row
            })
            .collect();
        let mut image = Image::new(self.width, self.height);
        image.pixels = rows.into_iter().flatten().collect();
        Ok(image)
    }

    fn pixel(
        &self,
        x: u32,
        y: u32,
        options: &ReconstructOptions,
        scratch: &mut ShadowScratch,
    ) -> [f32; 3] {
        let seed = hash_words(&[x, y, options.seed, 0x7d5a]);
        let mut sum = [0.0f64; 3];
        for k in 0..options.rps {
            let d = |dim| sample(k, dim, seed);
            let (u, v, t) = match options.at {
                Some([u, v, t]) => (u, v, t),
                None => {
                    let (u, v) = square_to_disk(d(2), d(3));
                    (u, v, d(4))
                }
            };
            let q = Location {
                x: pixel_coordinate(x, d(0)),
                y: pixel_coordinate(y, d(1)),
                u,
                v,
                t,
            };
            let light = (2.0 * d(5) - 1.0, 2.0 * d(6) - 1.0);
            let value = self.reconstruct_location(&q, light, scratch);
            for c in 0..3 {
                sum[c] += value[c] as f64;
            }
        }
        sum.map(|s| (s / options.rps as f64) as f32)
    }
}

/// Reconstructs a camera sample buffer with soft shadows from its shadow light field.
pub fn reconstruct_shadowed(
    shadowed: &ShadowedBuffer,
    options: &ReconstructOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Image> {
    super::validate_options(options)?;
    ShadowReconstructor::new(shadowed)?.reconstruct(options, progress)
}
