//! Soft shadows (7D): reconstruction of area-light visibility from the shadow light field.
//!
//! For each location (x, y, u, v, t) the 5D machinery reconstructs, from the camera samples,
//! the unoccluded direct radiance (integrated over the light), the rest (`indirect`), the
//! world-space hit point at the location's time (mid-shutter position plus motion) and its
//! normal (all filtered over the covering surface of one camera-side gather, see
//! [`Reconstructor::cover_location`]; geometry is weighted by the direct light, so that where
//! the filter mixes a lit surface with the sky or a surface facing away, the point is the lit
//! surface's). A
//! point (u', v') of the light is drawn per location; the hit point's light-space position
//! and depth Z give the light-space location `(x_l + coc_l(Z) u', y_l + coc_l(Z) v', u', v', t)`,
//! where the same machinery reconstructs the depth of the front-most surface the light sees
//! (depth, not radiance: its first two moments). The lit fraction is the part of that
//! surface not in front of Z (see [`ShadowReconstructor::visibility`]); the location's value
//! is `indirect + lit * weight * direct`, where `weight` is the light point's geometry term
//! relative to its mean over the light (so light points below the surface's horizon count
//! for nothing and the estimate stays unbiased where the light is partly below it).

use super::gather::{Hit, Location};
use super::light_footprint::queried_rate;
use super::location::Scratch;
use super::{Payload, ReconstructOptions, ReconstructStats, Reconstructor};
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::image::Image;
use crate::sample::channel_names::{DIRECT, INDIRECT, NORMAL};
use crate::sample::SampleBuffer;
use crate::sampling::{hash_words, pixel_coordinate, sample, square_to_disk};
use crate::shadow::{
    LightPoint, LightProjection, ShadowedBuffer, POSITION_CHANNEL, VELOCITY_CHANNEL,
};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Relative depth tolerance of the visibility test: an occluder must be this much nearer
/// the light than the receiver (reconstructed receiver depths average a small neighbourhood).
pub const DEPTH_TOLERANCE: f32 = 0.02;

/// Reach, in units of the light field's base gather radius, within which a light-space
/// sample hides one behind it (see [`hidden_from`]): short of the spacing of the light
/// field's samples, so that a surface hides what lies behind it and not what lies beside it.
/// Chosen on `shadows` and `chairs` (128x72) among 0.25, 0.35, 0.5 and 1 (from 0.35 the lit
/// side of silhouettes darkens, in `foliage` and `chairs`).
pub const HIDING_REACH: f32 = 0.25;

/// Surfaces of more light-space samples than this are filtered whole, without looking for
/// hidden samples, so that the pairwise search stays bounded (a light-space surface holds
/// tens of samples; the shader holds at most 96 hits).
pub const MAX_HIDING_SAMPLES: usize = 256;

/// A camera sample buffer and its shadow light field, prepared for reconstruction.
pub struct ShadowReconstructor {
    /// The camera samples with their unoccluded direct radiance; the other quantities are
    /// filtered over the surfaces its gathers find.
    direct: Reconstructor,
    indirect: Payload,
    position: Payload,
    normal: Payload,
    velocity: Option<Payload>,
    light: Reconstructor,
    projection: LightProjection,
    light_size: (f32, f32),
    window: PixelWindow,
    /// Seconds spent preparing both buffers.
    build_seconds: f64,
}

/// Per-thread working memory of one 7D location.
#[derive(Default)]
pub struct ShadowScratch {
    camera: Scratch,
    light: Scratch,
}

/// The 3-component channel `name` of `buffer`.
fn channel<'a>(buffer: &'a SampleBuffer, name: &str) -> Result<&'a [f32]> {
    buffer
        .channel(name)
        .filter(|c| c.components == 3 && c.data.len() == 3 * buffer.len())
        .map(|c| &c.data[..])
        .ok_or_else(|| {
            Error::Invalid(format!(
                "soft shadows need a 3-component `{name}` channel in the camera samples"
            ))
        })
}

/// `buffer` with the radiance of every sample replaced by its values of channel `name`,
/// times `weights[i]` when given.
pub(super) fn with_radiance(
    buffer: &SampleBuffer,
    values: &[f32],
    weights: Option<&[f32]>,
) -> SampleBuffer {
    let mut out = SampleBuffer::new(buffer.width, buffer.height, buffer.camera.clone());
    out.samples = buffer
        .samples
        .iter()
        .zip(values.chunks_exact(3))
        .enumerate()
        .map(|(i, (s, rgb))| {
            let k = weights.map_or(1.0, |w| w[i]);
            let mut s = *s;
            s.radiance = [rgb[0] * k, rgb[1] * k, rgb[2] * k];
            s
        })
        .collect();
    out
}

/// The weight of a sample's geometry: its unoccluded direct light, summed over channels.
fn luminance(rgb: [f32; 3]) -> f32 {
    rgb[0] + rgb[1] + rgb[2]
}

impl ShadowReconstructor {
    /// Prepares the camera samples (channels `direct`, `indirect`, `position`, `normal` and,
    /// when present, `velocity`) and the
    /// light-space samples, in parallel on the current rayon pool.
    pub fn new(shadowed: &ShadowedBuffer) -> Result<ShadowReconstructor> {
        let start = Instant::now();
        shadowed.shadow.validate()?;
        let camera = &shadowed.camera;
        let light = &shadowed.shadow.samples;
        let direct = channel(camera, DIRECT)?;
        // Geometry is weighted by the direct light, so that samples the light does not reach
        // (the sky, surfaces facing away) drop out of the filtered positions and normals.
        let weights: Vec<f32> = direct
            .chunks_exact(3)
            .map(|d| luminance([d[0], d[1], d[2]]).max(0.0))
            .collect();
        let (reconstructor, order) =
            Reconstructor::new_with_order(&with_radiance(camera, direct, None))?;
        let payload = |name, weights: Option<&[f32]>| -> Result<Payload> {
            reconstructor.payload(
                &order,
                &with_radiance(camera, channel(camera, name)?, weights),
            )
        };
        let moving = channel(camera, VELOCITY_CHANNEL).is_ok_and(|v| v.iter().any(|&x| x != 0.0));
        Ok(ShadowReconstructor {
            indirect: payload(INDIRECT, None)?,
            position: payload(POSITION_CHANNEL, Some(&weights))?,
            normal: payload(NORMAL, Some(&weights))?,
            velocity: if moving {
                Some(payload(VELOCITY_CHANNEL, Some(&weights))?)
            } else {
                None
            },
            direct: reconstructor,
            light: match queried_rate(&shadowed.shadow.projection, camera, light) {
                Some(rate) => Reconstructor::at_rate(light, rate)?,
                None => Reconstructor::new(light)?,
            },
            projection: shadowed.shadow.projection,
            light_size: (light.width as f32, light.height as f32),
            window: camera.camera.output_window(camera.width, camera.height)?,
            build_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The light-space depth Z of the world point `p` and the first two moments `(E[z],
    /// E[z^2])` of the depths z of the front-most surface on the ray from light point
    /// `(lu, lv)` in [-1, 1]^2 towards it at time `t`; `None` when `p` is not in front of the
    /// light or its ray leaves the grid.
    pub fn depth_moments(
        &self,
        p: [f32; 3],
        lu: f32,
        lv: f32,
        t: f32,
        scratch: &mut Scratch,
    ) -> Option<(f32, [f32; 2])> {
        let lp = self
            .projection
            .query(p.map(|c| c as f64), lu as f64, lv as f64)?;
        let query = self.light_location(&lp, lu, lv, t)?;
        Some((lp.z as f32, self.visible_depth_moments(&query, scratch)))
    }

    /// The light-space location of the look-up `lp` for light point `(lu, lv)` at time `t`
    /// ([`LightProjection::query`]); `None` where it leaves the grid.
    fn light_location(&self, lp: &LightPoint, lu: f32, lv: f32, t: f32) -> Option<Location> {
        let query = Location {
            x: lp.x as f32,
            y: lp.y as f32,
            u: lu,
            v: lv,
            t,
        };
        let inside = (0.0..self.light_size.0).contains(&query.x)
            && (0.0..self.light_size.1).contains(&query.y);
        inside.then_some(query)
    }

    /// The depth moments `(E[z], E[z^2])` of the surface covering light-space location `q`,
    /// over its samples that no other of its samples hides ([`hidden_from`]), by the tent
    /// filter alone (without the footprint of sharp samples); the plain reconstruction where
    /// none is hidden, where all that the tent weighs are, and for surfaces of more than
    /// [`MAX_HIDING_SAMPLES`]; zero where no sample lies within the largest gather radius.
    fn visible_depth_moments(&self, q: &Location, scratch: &mut Scratch) -> [f32; 2] {
        let Some(covering) = self.light.cover_location(q, scratch) else {
            return [0.0; 2];
        };
        let surface = &scratch.hits[covering.start..covering.end];
        if surface.len() > MAX_HIDING_SAMPLES {
            let m = self.light.filter(&covering, q, scratch);
            return [m[0], m[1]];
        }
        let samples = self.light.hierarchy().samples();
        let reach = HIDING_REACH * self.light.radius();
        let inv = 1.0 / covering.radius;
        let (mut sum, mut total, mut any_hidden) = ([0.0f32; 2], 0.0f32, false);
        for (k, h) in surface.iter().enumerate() {
            let weight = 1.0 - h.d2.sqrt() * inv;
            if weight <= 0.0 {
                continue;
            }
            if hidden_from(h, &surface[..k], reach) {
                any_hidden = true;
                continue;
            }
            let rgb = samples[h.index as usize].rgb;
            sum[0] += weight * rgb[0];
            sum[1] += weight * rgb[1];
            total += weight;
        }
        if any_hidden && total > 0.0 {
            return sum.map(|s| s / total);
        }
        let m = self.light.filter(&covering, q, scratch);
        [m[0], m[1]]
    }

    /// The fraction of light from light point `(lu, lv)` in [-1, 1]^2 that reaches the world
    /// point `p` at time `t`, in [0, 1]. Points whose ray leaves the grid count as lit, points
    /// behind the light as unlit.
    ///
    /// The reconstruction filters the front-most surface's samples, which near a silhouette
    /// mixes occluder and receiver samples; with the receiver's own depth Z known, the two
    /// depth moments split the mixture into a receiver part at Z and an occluder part at
    /// `z_o = (E[z^2] - Z^2) / (E[z] - Z) - Z`, whose weight is the occluded fraction.
    /// Where an occluder meets its receiver (a contact shadow) the two are one surface, and
    /// receiver samples seen from other light points reproject among the occluder's: those
    /// the occluder hides from this light point are left out of the mixture.
    pub fn visibility(&self, p: [f32; 3], lu: f32, lv: f32, t: f32, scratch: &mut Scratch) -> f32 {
        let Some(lp) = (self.projection).query(p.map(|c| c as f64), lu as f64, lv as f64) else {
            return 0.0;
        };
        match self.light_location(&lp, lu, lv, t) {
            Some(q) => lit_fraction(lp.z as f32, self.visible_depth_moments(&q, scratch)),
            None => 1.0,
        }
    }

    /// The light point's share of the direct light at `p` (normal `n`) relative to the
    /// light's mean, so that `weight * direct` estimates the light from that point alone.
    fn light_weight(&self, p: [f32; 3], n: [f32; 3], (lu, lv): (f32, f32)) -> f32 {
        let light = &self.projection.light;
        let p = p.map(|c| c as f64);
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() as f64;
        if length.is_nan() || length <= 0.0 {
            return 1.0;
        }
        let n = n.map(|c| c as f64 / length);
        let mean = light.mean_geometry(p, n);
        if mean.is_nan() || mean <= 0.0 {
            return 0.0;
        }
        (light.geometry(p, n, light.point(lu as f64, lv as f64)) / mean) as f32
    }

    /// Reconstructs one 7D location: camera location `q` and light point `(lu, lv)`.
    pub fn reconstruct_location(
        &self,
        q: &Location,
        light_point: (f32, f32),
        scratch: &mut ShadowScratch,
    ) -> [f32; 3] {
        let camera = &mut scratch.camera;
        let Some(covering) = self.direct.cover_location(q, camera) else {
            return [0.0; 3];
        };
        let over_surface = |payload| self.direct.filter_payload(payload, &covering, q, camera);
        let indirect = over_surface(&self.indirect);
        let direct = self.direct.filter(&covering, q, camera);
        if direct.iter().all(|&d| d <= 0.0) {
            return indirect;
        }
        let total = luminance(direct);
        let mut position = over_surface(&self.position).map(|c| c / total);
        if let Some(velocity) = &self.velocity {
            let v = over_surface(velocity);
            for c in 0..3 {
                position[c] += (q.t - 0.5) * v[c] / total;
            }
        }
        let normal = over_surface(&self.normal);
        let weight = self.light_weight(position, normal, light_point);
        if weight <= 0.0 {
            return indirect;
        }
        let lit = self.visibility(
            position,
            light_point.0,
            light_point.1,
            q.t,
            &mut scratch.light,
        );
        [0, 1, 2].map(|c| indirect[c] + lit * weight * direct[c])
    }

    /// Reconstructs the image (the display window, when the camera buffer has one):
    /// `options.rps` 7D locations per pixel (low-discrepancy over
    /// pixel, lens, time and light, scrambled per pixel), in parallel over rows on the current
    /// rayon pool; `progress(done, total)` counts rows. Independent of the thread count.
    /// The statistics describe the camera-side reconstruction: locations, the preparation of
    /// both buffers, the camera samples' rate, radius and samples dropped behind the camera.
    pub fn reconstruct(
        &self,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> Result<(Image, ReconstructStats)> {
        super::validate_options(options)?;
        let start = Instant::now();
        let done = AtomicU64::new(0);
        let w = self.window;
        let total = w.height as u64;
        let rows: Vec<Vec<[f32; 3]>> = (w.y..w.y + w.height)
            .into_par_iter()
            .map_init(ShadowScratch::default, |scratch, y| {
                let row = (w.x..w.x + w.width)
                    .map(|x| self.pixel(x, y, options, scratch))
                    .collect();
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                row
            })
            .collect();
        let mut image = Image::new(w.width, w.height);
        image.pixels = rows.into_iter().flatten().collect();
        let nan_pixels = super::ensure_finite(&mut image);
        let stats = self.stats(options, start.elapsed().as_secs_f64());
        Ok((
            image,
            ReconstructStats {
                nan_pixels,
                ..stats
            },
        ))
    }

    /// The statistics of a reconstruction with `options` whose locations took `seconds`.
    pub fn stats(&self, options: &ReconstructOptions, seconds: f64) -> ReconstructStats {
        let w = self.window();
        ReconstructStats {
            queries: w.width as u64 * w.height as u64 * options.rps as u64,
            hierarchy_seconds: self.build_seconds,
            reconstruct_seconds: seconds,
            ..self.direct.preparation_stats()
        }
    }

    fn pixel(
        &self,
        x: u32,
        y: u32,
        options: &ReconstructOptions,
        scratch: &mut ShadowScratch,
    ) -> [f32; 3] {
        let mut sum = [0.0f64; 3];
        for k in 0..options.rps {
            let (q, light) = location(x, y, k, options);
            let value = self.reconstruct_location(&q, light, scratch);
            for c in 0..3 {
                sum[c] += value[c] as f64;
            }
        }
        sum.map(|s| (s / options.rps as f64) as f32)
    }

    /// The camera samples' reconstructor (their unoccluded direct light as the radiance).
    pub fn camera(&self) -> &Reconstructor {
        &self.direct
    }

    /// The quantities filtered over the camera-side surfaces besides the direct light:
    /// indirect light, position and normal (both weighted by the direct light) and, when the
    /// samples move, velocity (weighted likewise).
    pub fn payloads(&self) -> (&Payload, &Payload, &Payload, Option<&Payload>) {
        (
            &self.indirect,
            &self.position,
            &self.normal,
            self.velocity.as_ref(),
        )
    }

    /// The shadow light field's reconstructor (occluder depth and its square as radiance).
    pub fn light(&self) -> &Reconstructor {
        &self.light
    }

    /// How world points map to the light's sample buffer.
    pub fn projection(&self) -> &LightProjection {
        &self.projection
    }

    /// The pixels reconstructed: the camera buffer's display window, or all of it.
    pub fn window(&self) -> PixelWindow {
        self.window
    }
}

/// Location `k` of pixel `(x, y)` of a soft-shadow reconstruction and its light point:
/// low-discrepancy over pixel, lens, time and light, scrambled per pixel.
pub fn location(x: u32, y: u32, k: u32, options: &ReconstructOptions) -> (Location, (f32, f32)) {
    let seed = hash_words(&[x, y, options.seed, 0x7d5a]);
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
    (q, (2.0 * d(5) - 1.0, 2.0 * d(6) - 1.0))
}

/// Whether light-space sample `h`, reprojected to the query's light point, lies within
/// `reach` of one of `in_front` (the samples before it in the front-to-back order of its
/// surface) nearer the light by more than [`DEPTH_TOLERANCE`] of `h`'s depth: that surface
/// then hides it from the light point, although the light point it was traced from saw it.
#[inline]
pub fn hidden_from(h: &Hit, in_front: &[Hit], reach: f32) -> bool {
    let depth = h.w * (1.0 - DEPTH_TOLERANCE);
    in_front
        .iter()
        .take_while(|o| o.w < depth)
        .any(|o| (o.dx - h.dx).powi(2) + (o.dy - h.dy).powi(2) < reach * reach)
}

/// The unoccluded fraction of a receiver at depth `receiver` given the depth moments of the
/// surface in front of it (see [`ShadowReconstructor::visibility`]).
pub fn lit_fraction(receiver: f32, [mean, square]: [f32; 2]) -> f32 {
    let tolerance = DEPTH_TOLERANCE * receiver;
    let gap = receiver - mean;
    if gap <= tolerance {
        return 1.0;
    }
    let occluder = (receiver * receiver - square) / gap - receiver;
    let depth_gap = receiver - occluder;
    if depth_gap.is_nan() || depth_gap <= tolerance {
        // Moments of one surface spread around the receiver's depth: no occluder.
        return 1.0;
    }
    (1.0 - gap / depth_gap).clamp(0.0, 1.0)
}

/// Reconstructs a camera sample buffer with soft shadows from its shadow light field (see
/// [`ShadowReconstructor::reconstruct`] for the statistics).
pub fn reconstruct_shadowed(
    shadowed: &ShadowedBuffer,
    options: &ReconstructOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<(Image, ReconstructStats)> {
    super::validate_options(options)?;
    ShadowReconstructor::new(shadowed)?.reconstruct(options, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(dx: f32, w: f32) -> Hit {
        Hit {
            index: 0,
            dx,
            dy: 0.0,
            d2: dx * dx,
            w,
            coc: 0.0,
            mx: 0.0,
            my: 0.0,
        }
    }

    #[test]
    fn a_sample_is_hidden_only_by_a_nearer_one_within_reach() {
        let receiver = hit(0.0, 4.0);
        // Nearer the light and within reach: hidden.
        assert!(hidden_from(&receiver, &[hit(0.2, 3.0)], 0.25));
        // Beside it, beyond reach: not hidden.
        assert!(!hidden_from(&receiver, &[hit(0.3, 3.0)], 0.25));
        // At the receiver's depth, within the depth tolerance: the same surface.
        assert!(!hidden_from(&receiver, &[hit(0.1, 3.95)], 0.25));
        // Any of the samples in front may hide it.
        assert!(hidden_from(
            &receiver,
            &[hit(0.3, 2.0), hit(0.1, 3.0), hit(0.0, 4.0)],
            0.25
        ));
    }
}
