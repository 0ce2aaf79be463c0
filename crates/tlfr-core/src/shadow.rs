//! The shadow light field of a rectangular area light: light-space samples of occluder depth.
//!
//! An area light is like a lens and the receivers like a sensor. Light-space rays leave points
//! on the light, `centre + u h_u e_u + v h_v e_v` with (u, v) in [-1, 1]^2 (`e_u`, `e_v` the
//! unit edge directions, `h_u`, `h_v` the half edges), and cross a virtual plane parallel to
//! the light at distance `D` along its normal `n`. Light space has X along `e_u`, Y along
//! `e_v` and Z along `n`; a point projects through the light centre to the grid pixel
//! `(K_x (X/Z - o_x), K_y (Y/Z - o_y))`. Choosing `K_x h_u = K_y h_v = a` makes a point at
//! depth Z seen from light point (u, v) land at its centre projection plus `coc(Z) (u, v)`
//! with `coc(Z) = -a / Z + a / D`: the camera model of the 5D samples, so the light-space
//! samples form an ordinary [`SampleBuffer`] whose "radiance" holds the depth Z of the first
//! surface along the ray (and Z^2), reconstructed by the same machinery.

use crate::camera::{Camera, CocCoefficients};
use crate::error::{Error, Result};
use crate::sample::SampleBuffer;
use serde::{Deserialize, Serialize};

/// Name of the camera-sample channel holding the world-space hit point at mid-shutter
/// (3 components).
pub const POSITION_CHANNEL: &str = "position";

/// Name of the camera-sample channel holding the hit point's world-space motion over the
/// shutter, position at t = 1 minus position at t = 0 (3 components).
pub const VELOCITY_CHANNEL: &str = "velocity";

/// Name of the `.tlfr` section holding the light-space samples.
pub const SHADOW_SECTION: &str = "shadow";

/// A one-sided rectangular emitter `corner + a edge_u + b edge_v`, (a, b) in [0, 1]^2,
/// emitting towards `edge_u x edge_v`, in world space.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaLight {
    /// One corner.
    pub corner: [f64; 3],
    /// First edge.
    pub edge_u: [f64; 3],
    /// Second edge, perpendicular to the first.
    pub edge_v: [f64; 3],
    /// Emitted radiance (linear RGB).
    pub radiance: [f64; 3],
}

/// The light's frame and the virtual plane's pixel grid: how world points map to light space.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightProjection {
    /// The light geometry.
    pub light: AreaLight,
    /// Distance `D` of the virtual plane from the light, along its normal.
    pub plane_depth: f64,
    /// Grid pixels per unit of `X/Z` and `Y/Z`: `(K_x, K_y)` with `K_x h_u = K_y h_v`.
    pub pixels_per_unit: [f64; 2],
    /// `(o_x, o_y)`: the `X/Z`, `Y/Z` of the grid's corner (pixel 0, 0).
    pub origin: [f64; 2],
}

/// A world point in light space: grid position through the light centre and depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightPoint {
    /// Grid x through the light centre.
    pub x: f64,
    /// Grid y through the light centre.
    pub y: f64,
    /// Depth along the light's normal (positive in front of the light).
    pub z: f64,
}

/// Whether a camera sample's unoccluded direct light `direct` (its `direct` channel) reaches
/// it at all: the samples the shadow light field is fitted to and looked up for.
pub fn is_lit(direct: &[f32]) -> bool {
    direct.iter().any(|&v| v > 0.0)
}

/// The polygon `corners` clipped to the half-space `n . x >= 0` (Sutherland-Hodgman).
fn clip_above(corners: &[[f64; 3]], n: [f64; 3]) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(corners.len() + 1);
    for (i, a) in corners.iter().enumerate() {
        let b = corners[(i + 1) % corners.len()];
        let (da, db) = (dot(n, *a), dot(n, b));
        if da >= 0.0 {
            out.push(*a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let s = da / (da - db);
            out.push([0, 1, 2].map(|k| a[k] + s * (b[k] - a[k])));
        }
    }
    out
}

/// Fraction of receivers, on each side of each axis, that the grid may leave out.
pub const COVERAGE_SLACK: f64 = 0.005;

/// The `fraction` quantile of `values` (nearest rank; reorders them).
fn percentile(values: &mut [f64], fraction: f64) -> f64 {
    let rank = ((values.len() - 1) as f64 * fraction).round() as usize;
    *values.select_nth_unstable_by(rank, f64::total_cmp).1
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|x| x * s)
}

fn length(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl AreaLight {
    /// The centre of the rectangle.
    pub fn centre(&self) -> [f64; 3] {
        let half = |i: usize| self.corner[i] + 0.5 * (self.edge_u[i] + self.edge_v[i]);
        [half(0), half(1), half(2)]
    }

    /// Half lengths of the two edges, `(h_u, h_v)`.
    pub fn half_edges(&self) -> (f64, f64) {
        (0.5 * length(self.edge_u), 0.5 * length(self.edge_v))
    }

    /// Unit axes of light space: along `edge_u`, along `edge_v`, and the emitting normal.
    pub fn axes(&self) -> [[f64; 3]; 3] {
        let eu = scale(self.edge_u, 1.0 / length(self.edge_u));
        let ev = scale(self.edge_v, 1.0 / length(self.edge_v));
        let n = cross(eu, ev);
        [eu, ev, scale(n, 1.0 / length(n))]
    }

    /// The world point of light coordinates (u, v) in [-1, 1]^2.
    pub fn point(&self, u: f64, v: f64) -> [f64; 3] {
        let (a, b) = (0.5 * (u + 1.0), 0.5 * (v + 1.0));
        [0, 1, 2].map(|i| self.corner[i] + a * self.edge_u[i] + b * self.edge_v[i])
    }

    /// The geometry term `cos(surface) cos(light) / d^2` between the point `p` with unit
    /// normal `n` and the light point `q` (0 when either side faces away).
    pub fn geometry(&self, p: [f64; 3], n: [f64; 3], q: [f64; 3]) -> f64 {
        let d = sub(q, p);
        let dist2 = dot(d, d);
        let [_, _, normal] = self.axes();
        let cos_surface = dot(n, d);
        let cos_light = -dot(normal, d);
        if cos_surface <= 0.0 || cos_light <= 0.0 || dist2 <= 0.0 {
            return 0.0;
        }
        cos_surface * cos_light / (dist2 * dist2)
    }

    /// The mean of [`AreaLight::geometry`] over the light, exactly: the light's cosine-weighted
    /// solid angle seen from `p` with unit normal `n` (Lambert's polygon formula, the light
    /// clipped to the hemisphere above `p`) divided by its area. Zero behind the light.
    pub fn mean_geometry(&self, p: [f64; 3], n: [f64; 3]) -> f64 {
        let [_, _, normal] = self.axes();
        if dot(sub(p, self.centre()), normal) <= 0.0 {
            return 0.0;
        }
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .map(|(u, v)| sub(self.point(u, v), p));
        let polygon = clip_above(&corners, n);
        if polygon.len() < 3 {
            return 0.0;
        }
        let mut sum = 0.0;
        for (i, a) in polygon.iter().enumerate() {
            let b = polygon[(i + 1) % polygon.len()];
            let (ua, ub) = (scale(*a, 1.0 / length(*a)), scale(b, 1.0 / length(b)));
            let edge_normal = cross(ua, ub);
            let sine = length(edge_normal);
            if sine > 0.0 {
                let angle = dot(ua, ub).clamp(-1.0, 1.0).acos();
                sum += angle * dot(n, edge_normal) / sine;
            }
        }
        let (hu, hv) = self.half_edges();
        (0.5 * sum).abs() / (4.0 * hu * hv)
    }

    /// Checks that the light is a finite, non-degenerate rectangle.
    pub fn validate(&self) -> Result<()> {
        let values = self
            .corner
            .iter()
            .chain(&self.edge_u)
            .chain(&self.edge_v)
            .chain(&self.radiance);
        if values.clone().any(|v| !v.is_finite()) {
            return Err(Error::Invalid("area light: a value is not finite".into()));
        }
        let (lu, lv) = (length(self.edge_u), length(self.edge_v));
        if lu <= 0.0 || lv <= 0.0 || dot(self.edge_u, self.edge_v).abs() > 1e-3 * lu * lv {
            return Err(Error::Invalid(
                "area light: the edges must be non-zero and perpendicular".into(),
            ));
        }
        Ok(())
    }
}

impl LightProjection {
    /// A projection whose grid of `width` x `height` pixels covers, from every point of the
    /// light, the world points `receivers` in front of the light (all but the outermost
    /// [`COVERAGE_SLACK`] on each side), with the virtual plane at their median depth. `None` when no receiver is in front of the light.
    pub fn covering(
        light: &AreaLight,
        receivers: &[[f64; 3]],
        width: u32,
        height: u32,
    ) -> Option<LightProjection> {
        let [eu, ev, n] = light.axes();
        let centre = light.centre();
        let (hu, hv) = light.half_edges();
        let local: Vec<[f64; 3]> = receivers
            .iter()
            .map(|p| {
                let d = sub(*p, centre);
                [dot(d, eu), dot(d, ev), dot(d, n)]
            })
            .filter(|l| l[2] > 1e-6 * (hu + hv))
            .collect();
        if local.is_empty() {
            return None;
        }
        let mut depths: Vec<f64> = local.iter().map(|l| l[2]).collect();
        let plane_depth = percentile(&mut depths, 0.5);
        // Extents of X/Z and Y/Z, widened by the lens offset h (1/D - 1/Z) of each point.
        // Receivers nearly in the light's plane project arbitrarily far, so the grid covers
        // all but the outermost COVERAGE_SLACK of receivers on each side (those count as lit).
        let mut lo = [0.0; 2];
        let mut hi = [0.0; 2];
        for (axis, half) in [(0, hu), (1, hv)] {
            let (mut low, mut high): (Vec<f64>, Vec<f64>) = local
                .iter()
                .map(|l| {
                    let spread = half * (1.0 / plane_depth - 1.0 / l[2]).abs();
                    let centre_tan = l[axis] / l[2];
                    (centre_tan - spread, centre_tan + spread)
                })
                .unzip();
            lo[axis] = percentile(&mut low, COVERAGE_SLACK);
            hi[axis] = percentile(&mut high, 1.0 - COVERAGE_SLACK);
        }
        let extent = [0, 1].map(|a| (hi[a] - lo[a]).max(1e-9) * 1.02);
        let margin = [0, 1].map(|a| 0.01 * (hi[a] - lo[a]).max(1e-9));
        // K_x h_u = K_y h_v; the grid spans extent[0] K_x by extent[1] K_y pixels and must
        // contain width x height pixels, so the binding axis decides the scale.
        let kx = (width as f64 / extent[0]).min(height as f64 / extent[1] * hv / hu);
        let ky = kx * hu / hv;
        Some(LightProjection {
            light: *light,
            plane_depth,
            pixels_per_unit: [kx, ky],
            origin: [lo[0] - margin[0], lo[1] - margin[1]],
        })
    }

    /// The defocus slope constant `a = K_x h_u`.
    pub fn aperture_pixels(&self) -> f64 {
        self.pixels_per_unit[0] * self.light.half_edges().0
    }

    /// Circle-of-confusion coefficients of the light-space samples: `coc(Z) = -a/Z + a/D`.
    pub fn coc(&self) -> CocCoefficients {
        let a = self.aperture_pixels();
        CocCoefficients {
            c0: -a,
            c1: a / self.plane_depth,
        }
    }

    /// The camera of the light-space sample buffer.
    pub fn camera(&self) -> Camera {
        Camera {
            coc: self.coc(),
            ..Camera::default()
        }
    }

    /// A world point in light space.
    pub fn to_light(&self, p: [f64; 3]) -> LightPoint {
        let [eu, ev, n] = self.light.axes();
        let d = sub(p, self.light.centre());
        let (x, y, z) = (dot(d, eu), dot(d, ev), dot(d, n));
        LightPoint {
            x: self.pixels_per_unit[0] * (x / z - self.origin[0]),
            y: self.pixels_per_unit[1] * (y / z - self.origin[1]),
            z,
        }
    }

    /// Where a receiver at world point `p` looks the light field up for light point `(u, v)`:
    /// the grid position of the ray from that light point through `p`, `(x_l + coc_l(z) u,
    /// y_l + coc_l(z) v)`, and `p`'s depth `z`; `None` where `p` is not in front of the light.
    pub fn query(&self, p: [f64; 3], u: f64, v: f64) -> Option<LightPoint> {
        let lp = self.to_light(p);
        if lp.z.is_nan() || lp.z <= 0.0 {
            return None;
        }
        let coc = self.coc();
        let slope = coc.c0 / lp.z + coc.c1;
        Some(LightPoint {
            x: lp.x + slope * u,
            y: lp.y + slope * v,
            z: lp.z,
        })
    }

    /// `(x z, y z, z)` of a world point, linear in the point (so motion stays affine).
    pub fn homogeneous(&self, p: [f64; 3]) -> [f64; 3] {
        let [eu, ev, n] = self.light.axes();
        let d = sub(p, self.light.centre());
        let (x, y, z) = (dot(d, eu), dot(d, ev), dot(d, n));
        [
            self.pixels_per_unit[0] * (x - self.origin[0] * z),
            self.pixels_per_unit[1] * (y - self.origin[1] * z),
            z,
        ]
    }

    /// The world point on the virtual plane at grid position `(x, y)`.
    pub fn plane_point(&self, x: f64, y: f64) -> [f64; 3] {
        let [eu, ev, n] = self.light.axes();
        let d = self.plane_depth;
        let tx = x / self.pixels_per_unit[0] + self.origin[0];
        let ty = y / self.pixels_per_unit[1] + self.origin[1];
        let c = self.light.centre();
        [0, 1, 2].map(|i| c[i] + d * (tx * eu[i] + ty * ev[i] + n[i]))
    }

    /// Checks the light and that the grid constants are finite and positive.
    pub fn validate(&self) -> Result<()> {
        self.light.validate()?;
        let ok = self.plane_depth.is_finite()
            && self.plane_depth > 0.0
            && self
                .pixels_per_unit
                .iter()
                .all(|k| k.is_finite() && *k > 0.0)
            && self.origin.iter().all(|o| o.is_finite());
        let (hu, hv) = self.light.half_edges();
        let [kx, ky] = self.pixels_per_unit;
        if !ok || ((kx * hu) - (ky * hv)).abs() > 1e-6 * kx * hu {
            return Err(Error::Invalid(
                "shadow light field: unusable virtual plane or grid scale".into(),
            ));
        }
        Ok(())
    }
}

/// The light-space samples of one area light and how they map to the world.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowBuffer {
    /// Light frame and grid.
    pub projection: LightProjection,
    /// Light-space samples: x, y on the grid, (u, v) on the light in [-1, 1]^2, time, depth
    /// w = Z of the first surface along the ray, its depth moments `(Z, Z^2, 0)` as radiance
    /// (rays that miss: a far depth), motion in light space; the camera's CoC is
    /// [`LightProjection::coc`].
    pub samples: SampleBuffer,
}

impl ShadowBuffer {
    /// Checks that the samples' camera matches the projection.
    pub fn validate(&self) -> Result<()> {
        self.projection.validate()?;
        let expected = self.projection.coc();
        let coc = self.samples.camera.coc;
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        if !close(coc.c0, expected.c0) || !close(coc.c1, expected.c1) {
            return Err(Error::Invalid(format!(
                "shadow light field: CoC coefficients ({}, {}) do not match the light's \
                 ({}, {})",
                coc.c0, coc.c1, expected.c0, expected.c1
            )));
        }
        Ok(())
    }
}

/// A camera sample buffer with the shadow light field of its area light.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowedBuffer {
    /// Camera samples, with the `direct`, `indirect`, `position`, `velocity` and `normal`
    /// channels.
    pub camera: SampleBuffer,
    /// Light-space samples.
    pub shadow: ShadowBuffer,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn light() -> AreaLight {
        AreaLight {
            corner: [-1.0, 4.0, -0.5],
            edge_u: [2.0, 0.0, 0.0],
            edge_v: [0.0, 0.0, 1.0],
            radiance: [5.0; 3],
        }
    }

    #[test]
    fn projection_follows_the_coc_model() {
        let receivers = [[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [-2.0, 0.5, -1.0]];
        let p = LightProjection::covering(&light(), &receivers, 64, 48).unwrap();
        p.validate().unwrap();
        let coc = p.coc();
        // A point seen from light point (u, v) lands at its centre projection + coc (u, v).
        let occluder = [0.3, 2.0, 0.2];
        let c = p.to_light(occluder);
        for (u, v) in [(0.5, -0.25), (-1.0, 1.0)] {
            let from = p.light.point(u, v);
            // Where the ray from `from` through the occluder crosses the virtual plane.
            let d = sub(occluder, from);
            let [_, _, n] = p.light.axes();
            let s = (p.plane_depth - dot(sub(from, p.light.centre()), n)) / dot(d, n);
            let hit = [0, 1, 2].map(|i| from[i] + s * d[i]);
            let on_plane = p.to_light(hit);
            let r = coc.c0 / c.z + coc.c1;
            assert!((on_plane.x - (c.x + r * u)).abs() < 1e-9, "{on_plane:?}");
            assert!((on_plane.y - (c.y + r * v)).abs() < 1e-9);
        }
        // The plane point of a grid position projects back to it.
        let q = p.to_light(p.plane_point(10.5, 20.25));
        assert!((q.x - 10.5).abs() < 1e-9 && (q.y - 20.25).abs() < 1e-9);
        let h = p.homogeneous(occluder);
        assert!((h[0] / h[2] - c.x).abs() < 1e-9);
    }

    #[test]
    fn receivers_fit_in_the_grid_from_every_light_point() {
        let receivers = [[0.0, 0.0, 0.0], [3.0, 0.0, 2.0], [-3.0, 1.0, -2.0]];
        let p = LightProjection::covering(&light(), &receivers, 80, 40).unwrap();
        let coc = p.coc();
        for r in receivers {
            let c = p.to_light(r);
            for (u, v) in [(-1.0, -1.0), (1.0, 1.0), (1.0, -1.0)] {
                let k = coc.c0 / c.z + coc.c1;
                let (x, y) = (c.x + k * u, c.y + k * v);
                assert!(
                    (0.0..80.0).contains(&x) && (0.0..40.0).contains(&y),
                    "{x} {y}"
                );
            }
        }
        assert!(LightProjection::covering(&light(), &[[0.0, 9.0, 0.0]], 8, 8).is_none());
    }

    #[test]
    fn mean_geometry_matches_a_fine_quadrature_even_across_the_horizon() {
        let l = light();
        let (p, tilted) = ([0.3, 0.0, 0.2], [0.6f64.sin(), 0.6f64.cos(), 0.0]);
        for n in [[0.0, 1.0, 0.0], tilted, [1.0, 0.0, 0.0]] {
            let side = 400;
            let mut sum = 0.0;
            for j in 0..side {
                for i in 0..side {
                    let u = 2.0 * (i as f64 + 0.5) / side as f64 - 1.0;
                    let v = 2.0 * (j as f64 + 0.5) / side as f64 - 1.0;
                    sum += l.geometry(p, n, l.point(u, v));
                }
            }
            let numeric = sum / (side * side) as f64;
            let exact = l.mean_geometry(p, n);
            assert!(
                (exact - numeric).abs() < 1e-3 * numeric,
                "{exact} vs {numeric}"
            );
        }
        assert_eq!(l.mean_geometry([0.0, 9.0, 0.0], [0.0, -1.0, 0.0]), 0.0);
    }

    #[test]
    fn degenerate_lights_are_rejected() {
        let mut l = light();
        l.edge_v = [1.0, 0.0, 0.0];
        assert!(l.validate().is_err());
        l.edge_v = [0.0, 0.0, f64::NAN];
        assert!(l.validate().is_err());
    }
}
