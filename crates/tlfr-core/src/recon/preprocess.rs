//! Pre-processing: every sample moved to the lens centre and mid-shutter, plus a conservative
//! linear model of its screen trajectory for the hierarchy.
//!
//! A sample's homogeneous pinhole position at time `t`, `(x w, y w, w)`, moves linearly in
//! time, so one reference time is enough to reproject it anywhere. The method's reference is
//! t = 0.5, falling back to t = 0 or t = 1 when the depth at mid-shutter is not positive; the
//! reprojection `P' = P0 + (t' - t0) V` is affine in `t'`, so storing `P0` extrapolated to
//! t = 0.5 gives the same trajectory whatever `t0` was, and every stored record shares one
//! reference time. Samples behind the camera at t = 0.5, 0 and 1 are dropped.

use crate::camera::CocCoefficients;
use crate::sample::Sample;

/// Depth below which a trajectory point counts as behind the camera.
pub const MIN_DEPTH: f32 = 1e-6;

/// Radiance is clamped to this magnitude for reconstruction, far above any renderer's
/// output, so that no sum of the filters, means and variances can overflow: an image of
/// finite samples is finite.
pub const MAX_RADIANCE: f32 = 1e15;

/// A circle of confusion larger than this many times the image's longer side (and than
/// [`MIN_COC_LIMIT`]) at a sample's own depth puts the sample inside the image for under
/// 1/800 of the lens: such samples (absurd CoC coefficients, depths next to zero) are left
/// out, which keeps the work of every location bounded.
pub const COC_LIMIT_PER_SIDE: f64 = 16.0;

/// The smallest circle-of-confusion limit, in pixels, whatever the image size.
pub const MIN_COC_LIMIT: f64 = 1024.0;

/// Why reconstruction leaves a sample out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dropped {
    /// Behind the camera over the whole shutter.
    BehindCamera,
    /// A circle of confusion beyond [`coc_limit`], or a position too far out to represent.
    OutOfRange,
}

/// The largest circle of confusion, in pixels, of the samples of a `width` x `height` image
/// that reconstruction takes (see [`COC_LIMIT_PER_SIDE`]).
pub fn coc_limit(width: u32, height: u32) -> f64 {
    (COC_LIMIT_PER_SIDE * width.max(height) as f64).max(MIN_COC_LIMIT)
}

/// `rgb` clamped to [`MAX_RADIANCE`] in magnitude.
#[inline]
pub fn clamp_radiance(rgb: [f32; 3]) -> [f32; 3] {
    rgb.map(|c| c.clamp(-MAX_RADIANCE, MAX_RADIANCE))
}

/// A sample pre-processed to the lens centre, extrapolated to mid-shutter (t = 0.5).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Prepared {
    /// Homogeneous pinhole position `x w` at t = 0.5.
    pub hx: f32,
    /// Homogeneous pinhole position `y w` at t = 0.5.
    pub hy: f32,
    /// Depth `w` at t = 0.5 (may be negative when the sample is visible only near one end).
    pub hw: f32,
    /// Motion of `(x w, y w, w)` over the whole shutter.
    pub motion: [f32; 3],
    /// Linear radiance.
    pub rgb: [f32; 3],
}

/// Where a prepared sample lands when seen from one lens point at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Pixel coordinates.
    pub x: f32,
    /// Pixel coordinates.
    pub y: f32,
    /// Depth at the query time; not positive means the sample is behind the camera then.
    pub w: f32,
}

impl Prepared {
    /// Pre-processes `s` for reconstruction of an image whose circle-of-confusion limit is
    /// `limit` pixels ([`coc_limit`]), or says why it is left out.
    pub fn classify(s: &Sample, coc: &CocCoefficients, limit: f64) -> Result<Prepared, Dropped> {
        let p = Prepared::new(s, coc).ok_or(Dropped::BehindCamera)?;
        let w = s.w as f64;
        let own = if w > 0.0 { coc.c0 / w + coc.c1 } else { coc.c1 };
        // The coefficients are applied in float32 at the query.
        let representable = (coc.c0 as f32).is_finite() && (coc.c1 as f32).is_finite();
        let finite = [p.hx, p.hy, p.hw].iter().all(|v| v.is_finite());
        if own.abs() > limit || !finite || !representable {
            return Err(Dropped::OutOfRange);
        }
        Ok(p)
    }

    /// Pre-processes `s` with the camera's circle of confusion; `None` when the sample is
    /// behind the camera over the whole shutter. The radiance is clamped
    /// ([`clamp_radiance`]).
    pub fn new(s: &Sample, coc: &CocCoefficients) -> Option<Prepared> {
        if s.is_behind_camera() {
            return None;
        }
        let w = s.w as f64;
        // At the sample's own time the depth may be non-positive only for samples visible at
        // another time; their lens offset is then meaningless and they are rare, so they are
        // taken through the pinhole.
        let defocus = if w > 0.0 { coc.c0 / w + coc.c1 } else { 0.0 };
        let px = s.x as f64 - defocus * s.u as f64;
        let py = s.y as f64 - defocus * s.v as f64;
        let dt = 0.5 - s.t as f64;
        let [vx, vy, vw] = s.motion.map(|m| m as f64);
        Some(Prepared {
            hx: (px * w + dt * vx) as f32,
            hy: (py * w + dt * vy) as f32,
            hw: (w + dt * vw) as f32,
            motion: s.motion,
            rgb: clamp_radiance(s.radiance),
        })
    }

    /// Reprojects to lens point `(u, v)` at time `t`: `P' = P + (t - 0.5) V`,
    /// `xy' = P'.xy / P'.w + coc(P'.w) (u, v)`.
    #[inline]
    pub fn project(&self, coc: (f32, f32), u: f32, v: f32, t: f32) -> Projection {
        let s = t - 0.5;
        let w = self.hw + s * self.motion[2];
        let inv = 1.0 / w;
        Projection {
            x: (self.hx + s * self.motion[0] + coc.0 * u) * inv + coc.1 * u,
            y: (self.hy + s * self.motion[1] + coc.0 * v) * inv + coc.1 * v,
            w,
        }
    }
}

/// A conservative linear model of a trajectory over u, v in [-1, 1] and t in [0, 1]:
/// `x = x0 + k u + mx (t - 0.5) + e1`, `y = y0 + k v + my (t - 0.5) + e2`, `|e1|, |e2| <= err`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct LinearTrajectory {
    /// Pinhole x at mid-shutter.
    pub x0: f32,
    /// Pinhole y at mid-shutter.
    pub y0: f32,
    /// Defocus slope (circle of confusion) at mid-shutter.
    pub k: f32,
    /// Motion slope dx/dt.
    pub mx: f32,
    /// Motion slope dy/dt.
    pub my: f32,
    /// Bound on the distance between the model and the true (curved) trajectory.
    pub err: f32,
}

/// Trajectories deviating more than this (in pixels) from their linear model are not worth
/// bounding: such samples are scanned by every gather instead.
const MAX_LINEAR_ERROR: f64 = 4096.0;

impl LinearTrajectory {
    /// The linear model of `p`'s trajectory, or `None` when the sample gets behind or
    /// arbitrarily close to the camera during the shutter (its screen trajectory is then
    /// unbounded) or its model is too loose to be useful.
    pub fn new(p: &Prepared, coc: &CocCoefficients) -> Option<LinearTrajectory> {
        let (hx, hy, hw) = (p.hx as f64, p.hy as f64, p.hw as f64);
        let [vx, vy, vw] = p.motion.map(|m| m as f64);
        let min_depth = hw - 0.5 * vw.abs();
        if min_depth <= (MIN_DEPTH as f64).max(1e-4 * hw.abs()) {
            return None;
        }
        let x0 = hx / hw;
        let y0 = hy / hw;
        let k = coc.c0 / hw + coc.c1;
        // The chord of the u = 0 trajectory: exact when the depth does not change.
        let chord =
            |h: f64, v: f64| (h + 0.5 * v) / (hw + 0.5 * vw) - (h - 0.5 * v) / (hw - 0.5 * vw);
        let (mx, my) = if vw == 0.0 {
            (vx / hw, vy / hw)
        } else {
            (chord(hx, vx), chord(hy, vy))
        };
        let err = if vw == 0.0 {
            0.0
        } else {
            let ex = curve_deviation(hx, vx, hw, vw, coc, x0, k, mx);
            let ey = curve_deviation(hy, vy, hw, vw, coc, y0, k, my);
            ex.max(ey)
        };
        // Rounding: the f32 evaluation of both the model and the exact reprojection.
        let scale = 1.0 + x0.abs() + y0.abs() + k.abs() + coc.c1.abs() + mx.abs() + my.abs();
        let err = err * (1.0 + 1e-4) + 1e-3 + 4e-6 * scale;
        if !err.is_finite() || err > MAX_LINEAR_ERROR {
            return None;
        }
        Some(LinearTrajectory {
            x0: x0 as f32,
            y0: y0 as f32,
            k: k as f32,
            mx: mx as f32,
            my: my as f32,
            err: err as f32,
        })
    }
}

/// Largest distance between the curved trajectory of one coordinate,
/// `(h + s v + c0 u) / (hw + s vw) + c1 u`, and the model `x0 + k u + m s`, over
/// `u` in [-1, 1] and `s = t - 0.5` in [-0.5, 0.5] (depth positive throughout).
///
/// For fixed `s` the difference is linear in `u`, so its extremes lie at `u = +-1`; for fixed
/// `u` the trajectory is a Moebius function of `s`, convex or concave where the depth stays
/// positive, so the difference peaks at an end of the interval or where its derivative
/// vanishes, `(hw + s vw)^2 = (v hw - a vw) / m`.
#[allow(clippy::too_many_arguments)]
fn curve_deviation(
    h: f64,
    v: f64,
    hw: f64,
    vw: f64,
    coc: &CocCoefficients,
    x0: f64,
    k: f64,
    m: f64,
) -> f64 {
    let mut worst: f64 = 0.0;
    for u in [-1.0, 1.0] {
        let a = h + coc.c0 * u;
        let deviation =
            |s: f64| ((a + s * v) / (hw + s * vw) + coc.c1 * u - (x0 + k * u + m * s)).abs();
        worst = worst.max(deviation(-0.5)).max(deviation(0.5));
        if m != 0.0 {
            let square = (v * hw - a * vw) / m;
            if square > 0.0 {
                let s = (square.sqrt() - hw) / vw;
                if (-0.5..=0.5).contains(&s) {
                    worst = worst.max(deviation(s));
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coc() -> CocCoefficients {
        CocCoefficients { c0: -30.0, c1: 6.0 }
    }

    fn sample(x: f32, y: f32, u: f32, v: f32, t: f32, w: f32, motion: [f32; 3]) -> Sample {
        Sample {
            x,
            y,
            u,
            v,
            t,
            w,
            motion,
            radiance: [0.25, 0.5, 0.75],
            ..Default::default()
        }
    }

    #[test]
    fn reprojection_to_own_location_returns_the_sample() {
        let coc = coc();
        let pair = (coc.c0 as f32, coc.c1 as f32);
        let cases = [
            sample(10.25, 20.5, 0.3, -0.4, 0.1, 5.0, [0.0; 3]),
            sample(100.75, 3.5, -0.9, 0.1, 0.9, 2.0, [40.0, -12.0, 0.0]),
            sample(300.5, 170.25, 0.5, 0.5, 0.0, 8.0, [-200.0, 100.0, -3.0]),
            sample(1.5, 1.5, -0.2, 0.7, 1.0, 3.0, [15.0, 5.0, 2.5]),
        ];
        for s in cases {
            let p = Prepared::new(&s, &coc).unwrap();
            let q = p.project(pair, s.u, s.v, s.t);
            assert!((q.x - s.x).abs() < 1e-3, "{s:?} -> {q:?}");
            assert!((q.y - s.y).abs() < 1e-3, "{s:?} -> {q:?}");
            assert!((q.w - s.w).abs() < 1e-5 * s.w);
        }
    }

    #[test]
    fn reference_time_is_mid_shutter_and_lens_centre() {
        let coc = coc();
        let s = sample(50.0, 60.0, 0.5, -0.5, 0.25, 10.0, [20.0, -40.0, 4.0]);
        let p = Prepared::new(&s, &coc).unwrap();
        // Depth moves by a quarter of mv_w from t = 0.25 to 0.5.
        assert_eq!(p.hw, 11.0);
        let defocus = coc.coc(10.0);
        let expected_hx = (50.0 - defocus * 0.5) * 10.0 + 0.25 * 20.0;
        assert!((p.hx - expected_hx).abs() < 1e-3);
    }

    #[test]
    fn samples_behind_the_camera_are_dropped() {
        let coc = coc();
        assert!(Prepared::new(&sample(1.0, 1.0, 0.0, 0.0, 0.5, -1.0, [0.0; 3]), &coc).is_none());
        // Behind at mid-shutter but in front at t = 1: kept.
        let late = sample(1.0, 1.0, 0.0, 0.0, 1.0, 1.0, [0.0, 0.0, 4.0]);
        let p = Prepared::new(&late, &coc).unwrap();
        assert!(p.hw < 0.0);
        assert!(p.project((coc.c0 as f32, coc.c1 as f32), 0.0, 0.0, 1.0).w > 0.0);
        assert!(LinearTrajectory::new(&p, &coc).is_none());
    }

    #[test]
    fn absurd_circles_of_confusion_are_left_out_and_radiance_clamped() {
        let coc = coc();
        let limit = coc_limit(320, 180);
        assert_eq!(limit, 16.0 * 320.0);
        let mut s = sample(10.0, 20.0, 0.5, 0.0, 0.5, 4.0, [0.0; 3]);
        s.radiance = [3e38, -3e38, 1.0];
        let p = Prepared::classify(&s, &coc, limit).unwrap();
        assert_eq!(p.rgb, [MAX_RADIANCE, -MAX_RADIANCE, 1.0]);
        // coc(w) = -30 / w + 6: over 5120 px at a depth of 1e-3.
        s.w = 1e-3;
        assert_eq!(
            Prepared::classify(&s, &coc, limit),
            Err(Dropped::OutOfRange)
        );
        let absurd = CocCoefficients {
            c0: -7.5e15,
            c1: 6.0,
        };
        s.w = 4.0;
        assert_eq!(
            Prepared::classify(&s, &absurd, limit),
            Err(Dropped::OutOfRange)
        );
        s.w = -1.0;
        assert_eq!(
            Prepared::classify(&s, &coc, limit),
            Err(Dropped::BehindCamera)
        );
        // A position too far out for float32 once multiplied by its depth.
        let far = sample(100.0, 20.0, 0.0, 0.0, 0.5, 3e38, [0.0; 3]);
        assert_eq!(
            Prepared::classify(&far, &coc, limit),
            Err(Dropped::OutOfRange)
        );
        assert_eq!(coc_limit(4, 3), MIN_COC_LIMIT);
    }

    #[test]
    fn linear_model_bounds_curved_trajectories() {
        let coc = coc();
        let pair = (coc.c0 as f32, coc.c1 as f32);
        let cases = [
            sample(100.0, 80.0, 0.0, 0.0, 0.5, 4.0, [30.0, -60.0, 0.0]),
            sample(100.0, 80.0, 0.3, 0.2, 0.2, 4.0, [300.0, -60.0, 5.0]),
            sample(10.0, 170.0, -0.8, 0.2, 0.7, 3.0, [-500.0, 900.0, -5.5]),
        ];
        for s in cases {
            let p = Prepared::new(&s, &coc).unwrap();
            let lin = LinearTrajectory::new(&p, &coc).unwrap();
            for i in 0..=40 {
                for j in 0..=10 {
                    let u = -1.0 + j as f32 * 0.2;
                    let t = i as f32 / 40.0;
                    let q = p.project(pair, u, -u, t);
                    let mx = lin.x0 + lin.k * u + lin.mx * (t - 0.5);
                    let my = lin.y0 - lin.k * u + lin.my * (t - 0.5);
                    assert!((q.x - mx).abs() <= lin.err, "{s:?} u {u} t {t}");
                    assert!((q.y - my).abs() <= lin.err, "{s:?} u {u} t {t}");
                }
            }
        }
    }
}
