//! Where the camera queries the shadow light field: the grid cells that the visibility
//! queries of the lit camera samples land in, and the rate of light-space samples there.
//!
//! A camera sample at light-space position `(x_l, y_l)` and depth `Z` asks the light field,
//! for a light point `(u', v')`, about location `(x_l + coc_l(Z) u', y_l + coc_l(Z) v')`
//! ([`ShadowReconstructor::depth_moments`](super::shadow::ShadowReconstructor::depth_moments)).
//! Seen from the light, receivers near the camera are few cells wide and fill much of the
//! image: on the presets at 160x90, half of the queries land in 0.6% to 4.4% of the cells,
//! and 47% to 59% of the cells are never queried. A renderer can spend its light-space rays where the queries are
//! ([`query_counts`]); the reconstruction then gathers with the radius of the rate the
//! queries meet ([`queried_rate`]), and a uniform light field keeps its own rate.

use crate::sample::channel_names::DIRECT;
use crate::sample::SampleBuffer;
use crate::sampling::sample;
use crate::shadow::{LightProjection, POSITION_CHANNEL};

/// Light points per camera sample whose queries are counted: enough to spread each sample
/// over its penumbra's cells.
pub const LIGHT_POINTS: u32 = 8;

/// How many visibility queries of `camera`'s lit samples (direct light above 0) land in each
/// cell of the `width` x `height` grid of `projection` (row-major), [`LIGHT_POINTS`] light
/// points per sample, each sample at its mid-shutter position (channel `position`). All zero
/// when the samples have no `direct` or `position` channel.
pub fn query_counts(
    projection: &LightProjection,
    camera: &SampleBuffer,
    width: u32,
    height: u32,
) -> Vec<u32> {
    let mut counts = vec![0u32; width as usize * height as usize];
    let channel = |name| camera.channel(name).map(|c| &c.data[..]).unwrap_or(&[]);
    let (direct, position) = (channel(DIRECT), channel(POSITION_CHANNEL));
    let coc = projection.coc();
    let lit = direct.chunks_exact(3).zip(position.chunks_exact(3));
    for (i, (d, p)) in lit.enumerate() {
        if d.iter().all(|&v| v <= 0.0) {
            continue;
        }
        let lp = projection.to_light([p[0] as f64, p[1] as f64, p[2] as f64]);
        if lp.z.is_nan() || lp.z <= 0.0 {
            continue;
        }
        let slope = coc.c0 / lp.z + coc.c1;
        for k in 0..LIGHT_POINTS {
            let lu = 2.0 * sample(k, 0, i as u32) as f64 - 1.0;
            let lv = 2.0 * sample(k, 1, i as u32) as f64 - 1.0;
            let (x, y) = (lp.x + slope * lu, lp.y + slope * lv);
            if (0.0..width as f64).contains(&x) && (0.0..height as f64).contains(&y) {
                counts[y as usize * width as usize + x as usize] += 1;
            }
        }
    }
    counts
}

/// The number of light-space samples of each cell of `light`'s grid (row-major), by the
/// cell its `(x, y)` falls in (empty for an empty grid).
pub fn samples_per_cell(light: &SampleBuffer) -> Vec<u32> {
    let (width, height) = (light.width as usize, light.height as usize);
    let mut counts = vec![0u32; width * height];
    if counts.is_empty() {
        return counts;
    }
    for s in &light.samples {
        let x = (s.x.max(0.0) as usize).min(width - 1);
        let y = (s.y.max(0.0) as usize).min(height - 1);
        counts[y * width + x] += 1;
    }
    counts
}

/// The samples per cell that the camera's queries meet in the light field `light` (grid of
/// `projection`), as the input rate of its reconstruction: the mean over the queries of
/// their cell's sample count, rounded up to a power of two as
/// [`dispersion::nominal_spp`](super::dispersion::nominal_spp) rounds; `None` where no
/// query lands on the grid, or where the grid is larger than its samples allow (the
/// reconstruction then refuses the light field). A uniform light field of `n` rays per
/// cell gives `n`'s rate.
pub fn queried_rate(
    projection: &LightProjection,
    camera: &SampleBuffer,
    light: &SampleBuffer,
) -> Option<u32> {
    if light.width == 0 || light.height == 0 || light.check_size().is_err() {
        return None;
    }
    let queries = query_counts(projection, camera, light.width, light.height);
    let cells = samples_per_cell(light);
    let total: u64 = queries.iter().map(|&q| q as u64).sum();
    if total == 0 {
        return None;
    }
    let met: u64 = queries
        .iter()
        .zip(&cells)
        .map(|(&q, &c)| q as u64 * c as u64)
        .sum();
    let mean = met.div_ceil(total).max(1);
    u32::try_from(mean.next_power_of_two()).ok()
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
        assert_eq!(counts.iter().sum::<u32>(), 2 * LIGHT_POINTS);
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
    fn the_queried_rate_is_the_rate_where_the_queries_land() {
        let p = projection();
        let points = [[0.5f32, 0.0, 0.5]; 4];
        let camera = camera(&points, &[true; 4]);
        let uniform = light_field(&p, |_, _| 3);
        assert_eq!(queried_rate(&p, &camera, &uniform), Some(4));
        let queried: Vec<usize> = query_counts(&p, &camera, 32, 32)
            .iter()
            .enumerate()
            .filter(|(_, &n)| n > 0)
            .map(|(cell, _)| cell)
            .collect();
        let dense = light_field(&p, |x, y| {
            if queried.contains(&((y * 32 + x) as usize)) {
                20
            } else {
                1
            }
        });
        assert_eq!(queried_rate(&p, &camera, &dense), Some(32));
        let unlit = self::camera(&points, &[false; 4]);
        assert_eq!(queried_rate(&p, &unlit, &dense), None);
    }
}
