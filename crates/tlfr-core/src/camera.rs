//! The camera constants that reconstruction needs: circle of confusion, thin lens, shutter.
//!
//! Reprojection needs only the circle-of-confusion coefficients; the thin-lens parameters and
//! the pixel-to-camera transform are kept when a renderer knows them, for refocusing and for
//! recovering camera-space positions.

use serde::{Deserialize, Serialize};

/// Coefficients of the signed circle of confusion `coc(w) = c0 / w + c1`, in pixels.
///
/// `coc(w)` is the defocus slope dx/du = dy/dv of a point at camera-space depth `w`: a sample
/// seen through lens position (u, v) lands at its pinhole position plus `coc(w) * (u, v)`.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct CocCoefficients {
    /// Coefficient of `1 / w`.
    pub c0: f64,
    /// Constant term: the slope of points at infinity.
    pub c1: f64,
}

impl CocCoefficients {
    /// The defocus slope, in pixels per unit of lens coordinate, at depth `w`.
    #[inline]
    pub fn coc(&self, w: f32) -> f32 {
        (self.c0 / w as f64 + self.c1) as f32
    }

    /// Whether the coefficients describe a pinhole (no defocus at any depth).
    pub fn is_pinhole(&self) -> bool {
        self.c0 == 0.0 && self.c1 == 0.0
    }

    /// The focus distance `-c0 / c1` at which the circle of confusion vanishes, if any.
    pub fn focus_distance(&self) -> Option<f64> {
        (self.c1 != 0.0).then(|| -self.c0 / self.c1)
    }
}

/// Thin-lens parameters of a perspective camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThinLens {
    /// Vertical field of view, in radians.
    pub fov_y: f64,
    /// Distance from the lens to the plane in focus, in camera-space units.
    pub focus_distance: f64,
    /// Radius of the lens aperture, in camera-space units (0 for a pinhole).
    pub lens_radius: f64,
}

impl ThinLens {
    /// Pixels per unit of normalised image-plane coordinate, for a `width` x `height` image.
    ///
    /// The image plane sits at distance 1; the shorter image side spans `2 tan(fov/2)` units
    /// there, as in the authors' convention.
    pub fn pixels_per_unit(&self, width: u32, height: u32) -> f64 {
        width.min(height) as f64 / (2.0 * (self.fov_y * 0.5).tan())
    }

    /// The circle-of-confusion coefficients of this lens for a `width` x `height` image.
    ///
    /// `f = 1 / (1 + 1/F)`, `C1 = A f / (F - f) * min(W, H) / (2 tan(fov/2))`, `C0 = -C1 F`.
    pub fn coc(&self, width: u32, height: u32) -> CocCoefficients {
        let focus = self.focus_distance;
        let focal = 1.0 / (1.0 + 1.0 / focus);
        let c1 = self.lens_radius * focal / (focus - focal) * self.pixels_per_unit(width, height);
        CocCoefficients {
            c0: -c1 * focus,
            c1,
        }
    }
}

/// How motion vectors are to be interpreted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotionModel {
    /// World-space affine motion: homogeneous pixel-space positions move linearly in time.
    #[default]
    Affine,
    /// The authors' "perspective" label; the motion vector is read the same way.
    Perspective,
}

impl MotionModel {
    /// The name the v1.3 header uses.
    pub fn name(&self) -> &'static str {
        match self {
            MotionModel::Affine => "affine",
            MotionModel::Perspective => "perspective",
        }
    }
}

/// Everything known about the camera that produced a sample buffer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Circle-of-confusion coefficients, always known.
    pub coc: CocCoefficients,
    /// Thin-lens parameters, when the renderer knows them (enables absolute refocusing).
    pub thin_lens: Option<ThinLens>,
    /// Row-major 4x4 transform from homogeneous pixel space `(x w, y w, w, 1)` at the lens
    /// centre to camera space, when known (enables recovering camera-space hit points).
    pub pixel_to_camera: Option<[[f64; 4]; 4]>,
    /// Shutter open and close times; sample times in [0, 1] map linearly onto it.
    pub shutter: [f64; 2],
    /// Interpretation of the motion vectors.
    pub motion_model: MotionModel,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            coc: CocCoefficients::default(),
            thin_lens: None,
            pixel_to_camera: None,
            shutter: [0.0, 1.0],
            motion_model: MotionModel::Affine,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thin_lens_coc_vanishes_at_focus_and_matches_closed_form() {
        let lens = ThinLens {
            fov_y: 0.7,
            focus_distance: 5.0,
            lens_radius: 0.1,
        };
        let coc = lens.coc(320, 180);
        assert!(coc.coc(5.0).abs() < 1e-5);
        // C1 simplifies to A * K / F with K pixels per unit.
        let expected_c1 = 0.1 * lens.pixels_per_unit(320, 180) / 5.0;
        assert!((coc.c1 - expected_c1).abs() < 1e-9);
        assert_eq!(coc.focus_distance(), Some(5.0));
    }
}
