//! Where the camera looks the shadow light field up: an estimate of the grid cells that the
//! visibility queries of the lit camera samples land in, and the rate of light-space samples
//! there.
//!
//! A receiver at light-space position `(x_l, y_l)` and depth `Z` asks the light field, for a
//! light point `(u', v')`, about location `(x_l + coc_l(Z) u', y_l + coc_l(Z) v')`
//! ([`LightProjection::query`]). Seen from the light, receivers near the camera are few cells
//! wide and fill much of the image, so the queries crowd into a small part of the grid
//! (docs/QUALITY.md, "Soft shadows"). A renderer can spend its light-space rays where the
//! queries are ([`query_counts`]); the reconstruction then gathers with the radius of the
//! rate the queries meet ([`queried_rate`]), and a light field whose samples are spread
//! evenly keeps the radius of its mean rate.

use crate::recon::dispersion::nominal_spp;
use crate::sample::channel_names::DIRECT;
use crate::sample::SampleBuffer;
use crate::sampling::sample;
use crate::shadow::{is_lit, LightProjection, POSITION_CHANNEL};

/// How many times denser than on average the light field must be where it is queried for
/// its reconstruction to take the queried rate (half a doubling of the rate).
pub const DENSER: f64 = std::f64::consts::SQRT_2;

/// Light points per lit camera sample whose queries [`query_counts`] counts: enough to
/// spread each sample over its penumbra's cells.
pub const QUERIES_PER_SAMPLE: u32 = 8;

/// Estimated visibility queries of `camera`'s lit samples ([`is_lit`]) in each cell of the
/// `width` x `height` grid of `projection` (row-major): [`QUERIES_PER_SAMPLE`] light points
/// per sample, from its mid-shutter position (channel `position`). The reconstruction's own
/// queries start from positions filtered around each location, at other light points; these
/// land where they do, up to that filtering. All zero when the samples lack a 3-component
/// `direct` or `position` channel.
pub fn query_counts(
    projection: &LightProjection,
    camera: &SampleBuffer,
    width: u32,
    height: u32,
) -> Vec<u32> {
    let mut counts = vec![0u32; width as usize * height as usize];
    let channel = |name| {
        (camera.channel(name))
            .filter(|c| c.components == 3)
            .map_or(&[][..], |c| &c.data[..])
    };
    let (direct, position) = (channel(DIRECT), channel(POSITION_CHANNEL));
    let lit = direct.chunks_exact(3).zip(position.chunks_exact(3));
    for (i, (d, p)) in lit.enumerate() {
        if !is_lit(d) {
            continue;
        }
        let p = [p[0] as f64, p[1] as f64, p[2] as f64];
        for k in 0..QUERIES_PER_SAMPLE {
            let lu = 2.0 * sample(k, 0, i as u32) as f64 - 1.0;
            let lv = 2.0 * sample(k, 1, i as u32) as f64 - 1.0;
            let Some(q) = projection.query(p, lu, lv) else {
                break;
            };
            if (0.0..width as f64).contains(&q.x) && (0.0..height as f64).contains(&q.y) {
                counts[q.y as usize * width as usize + q.x as usize] += 1;
            }
        }
    }
    counts
}

/// The input rate of the light field `light` (grid of `projection`) where the camera looks it
/// up, for its reconstruction's gather radius: the samples per cell that the queries meet
/// ([`query_counts`], a mean over the queries, of [`SampleBuffer::samples_per_pixel`]),
/// rounded up to a power of two as
/// [`nominal_spp`] rounds the mean, where that is more than [`DENSER`] times the light
/// field's mean samples per cell; else the light field's own rate ([`nominal_spp`]), so that
/// one spread evenly, whatever the jitter of its cells' counts, keeps it. `None` where no
/// query lands on the grid, or where the grid is larger than its samples allow (the
/// reconstruction then refuses the light field).
pub fn queried_rate(
    projection: &LightProjection,
    camera: &SampleBuffer,
    light: &SampleBuffer,
) -> Option<u32> {
    if light.width == 0 || light.height == 0 || light.check_size().is_err() {
        return None;
    }
    let queries = query_counts(projection, camera, light.width, light.height);
    let cells = light.samples_per_pixel();
    let total: u64 = queries.iter().map(|&q| q as u64).sum();
    if total == 0 {
        return None;
    }
    let met: u64 = queries
        .iter()
        .zip(&cells)
        .map(|(&q, &c)| q as u64 * c as u64)
        .sum();
    let mean = light.len() as f64 / cells.len() as f64;
    if (met as f64) <= DENSER * mean * total as f64 {
        return Some(nominal_spp(light));
    }
    let rate = met.div_ceil(total).next_power_of_two();
    Some(u32::try_from(rate).unwrap_or(1 << 31).min(1 << 31))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::sample::{Channel, Sample};
    use crate::shadow::AreaLight;

    fn projection() -> LightProjection {
        let light = AreaLight {
            corner: [-1.0, 4.0, -0.5],
            edge_u: [2.0, 0.0, 0.0],
            edge_v: [0.0, 0.0, 1.0],
            radiance: [5.0; 3],
        };
        let receivers = [[-3.0, 0.0, -3.0], [3.0, 0.0, 3.0], [0.0, 1.0, 0.0]];
        LightProjection::covering(&light, &receivers, 32, 32).unwrap()
    }

    /// Camera samples at `points`, lit where `lit` says, with `direct` and `position`.
    fn camera(points: &[[f32; 3]], lit: &[bool]) -> SampleBuffer {
        let mut buffer = SampleBuffer::new(8, 8, Camera::default());
        buffer.samples = vec![Sample::default(); points.len()];
        let direct = lit.iter().flat_map(|&l| [l as u8 as f32; 3]).collect();
        let position = points.iter().flatten().copied().collect();
        buffer.channels = vec![
            Channel {
                name: DIRECT.into(),
                components: 3,
                data: direct,
            },
            Channel {
                name: POSITION_CHANNEL.into(),
                components: 3,
                data: position,
            },
        ];
        buffer
    }

    /// A light field of the projection's grid with `rays(x, y)` samples in each cell.
    fn light_field(p: &LightProjection, rays: impl Fn(u32, u32) -> u32) -> SampleBuffer {
        let (w, h) = (32, 32);
        let mut light = SampleBuffer::new(w, h, p.camera());
        for y in 0..h {
            for x in 0..w {
                for _ in 0..rays(x, y) {
                    light.samples.push(Sample {
                        x: x as f32 + 0.5,
                        y: y as f32 + 0.5,
                        ..Default::default()
                    });
                }
            }
        }
        light
    }

    #[test]
    fn queries_of_lit_samples_land_around_their_light_space_position() {
        let p = projection();
        let points = [[0.5f32, 0.0, 0.5], [0.5, 0.0, 0.5], [-2.0, 0.0, 2.0]];
        let counts = query_counts(&p, &camera(&points, &[true, true, false]), 32, 32);
        // Two lit samples, every query of theirs on the grid; the unlit one asks nothing.
        assert_eq!(counts.iter().sum::<u32>(), 2 * QUERIES_PER_SAMPLE);
        let lp = p.to_light([0.5, 0.0, 0.5]);
        let reach = (p.coc().c0 / lp.z + p.coc().c1).abs() + 1.0;
        for (cell, &n) in counts.iter().enumerate() {
            let (x, y) = ((cell % 32) as f64 + 0.5, (cell / 32) as f64 + 0.5);
            if n > 0 {
                assert!((x - lp.x).abs() <= reach && (y - lp.y).abs() <= reach);
            }
        }
    }

    #[test]
    fn an_evenly_spread_light_field_keeps_its_own_rate() {
        let p = projection();
        let camera = camera(&[[0.5f32, 0.0, 0.5]; 4], &[true; 4]);
        for rays in [1, 3, 4, 8] {
            let even = light_field(&p, |_, _| rays);
            assert_eq!(queried_rate(&p, &camera, &even), Some(nominal_spp(&even)));
        }
        // 3 to 5 rays per cell, 4 on average: the queried cells may hold 5.
        let jittered = light_field(&p, |x, y| 3 + (x * 7 + y * 3) % 3);
        assert_eq!(nominal_spp(&jittered), 4);
        assert_eq!(queried_rate(&p, &camera, &jittered), Some(4));
    }

    #[test]
    fn a_light_field_dense_where_it_is_queried_takes_the_rate_there() {
        let p = projection();
        let points = [[0.5f32, 0.0, 0.5]; 4];
        let camera = camera(&points, &[true; 4]);
        let queries = query_counts(&p, &camera, 32, 32);
        let queried = |x: u32, y: u32| queries[(y * 32 + x) as usize] > 0;
        // 64 rays in each queried cell, 2 elsewhere.
        let dense = light_field(&p, |x, y| if queried(x, y) { 64 } else { 2 });
        let cells = queries.iter().filter(|&&q| q > 0).count() as f64;
        let mean = (64.0 * cells + 2.0 * (1024.0 - cells)) / 1024.0;
        assert!(64.0 > 4.0 * mean, "{cells} queried cells");
        assert_eq!(queried_rate(&p, &camera, &dense), Some(64));
        // Barely denser where queried: the light field's own rate.
        let slightly = light_field(&p, |x, y| if queried(x, y) { 5 } else { 4 });
        assert_eq!(
            queried_rate(&p, &camera, &slightly),
            Some(nominal_spp(&slightly))
        );
        let unlit = self::camera(&points, &[false; 4]);
        assert_eq!(queried_rate(&p, &unlit, &dense), None);
    }
}
