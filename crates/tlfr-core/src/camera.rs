//! The camera constants that reconstruction needs: circle of confusion, thin lens, shutter.
//!
//! Reprojection needs only the circle-of-confusion coefficients; the thin-lens parameters and
//! the pixel-to-camera transform are kept when a renderer knows them, for refocusing and for
//! recovering camera-space positions.

use crate::error::{Error, Result};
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
    /// The part of the image to output, when the samples also cover a guard band around it
    /// (overscan: the buffer's width x height is the rendered area, and refocusing or strong
    /// blur can bring samples from the band into the window). `None`: the whole image.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub display_window: Option<PixelWindow>,
}

/// A rectangle of whole pixels: columns `x..x + width`, rows `y..y + height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelWindow {
    /// First column.
    pub x: u32,
    /// First row.
    pub y: u32,
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
}

impl PixelWindow {
    /// The whole of a `width` x `height` image.
    pub fn full(width: u32, height: u32) -> Self {
        PixelWindow {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// Whether the window is non-empty and lies inside a `width` x `height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        let end_x = self.x as u64 + self.width as u64;
        let end_y = self.y as u64 + self.height as u64;
        self.width > 0 && self.height > 0 && end_x <= width as u64 && end_y <= height as u64
    }
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            coc: CocCoefficients::default(),
            thin_lens: None,
            pixel_to_camera: None,
            shutter: [0.0, 1.0],
            motion_model: MotionModel::Affine,
            display_window: None,
        }
    }
}

/// A change of focus and aperture applied after rendering (see [`Camera::refocused`]).
///
/// Refocusing does not change the 4D set of rays the lens integrates over, so the same samples
/// can be reconstructed with new circle-of-confusion coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refocus {
    /// Absolute thin-lens parameters; `None` keeps the current value. Needs [`Camera::thin_lens`].
    ThinLens {
        /// New distance to the plane in focus, in camera-space units.
        focus_distance: Option<f64>,
        /// New lens radius, in camera-space units (0 gives a pinhole).
        aperture: Option<f64>,
    },
    /// Relative change, usable with circle-of-confusion coefficients alone.
    Scale {
        /// Factor applied to the focus distance.
        focus_scale: f64,
        /// Factor applied to the aperture (0 gives a pinhole).
        aperture_scale: f64,
    },
}

impl Camera {
    /// The pixels to output for a `width` x `height` buffer: the display window if there is
    /// one, else the whole image. Errors when the window does not fit the image.
    pub fn output_window(&self, width: u32, height: u32) -> Result<PixelWindow> {
        match self.display_window {
            None => Ok(PixelWindow::full(width, height)),
            Some(w) if w.fits(width, height) => Ok(w),
            Some(w) => Err(Error::Invalid(format!(
                "display window {}x{} at ({}, {}) does not fit the {width}x{height} image",
                w.width, w.height, w.x, w.y
            ))),
        }
    }

    /// This camera with a new focus and aperture, for a `width` x `height` image.
    ///
    /// With thin-lens parameters the coefficients are recomputed by [`ThinLens::coc`]. With
    /// coefficients alone, `coc(w) = a (1/F - 1/w)` with `a = -C0` and `F = -C0 / C1`: the
    /// aperture scales `a` and the focus sets `F`. Errors on absolute parameters without a thin
    /// lens, non-positive or non-finite focus, negative apertures, and coefficients that
    /// describe no positive focus distance.
    pub fn refocused(&self, width: u32, height: u32, focus: Refocus) -> Result<Camera> {
        let mut camera = self.clone();
        match focus {
            Refocus::ThinLens {
                focus_distance,
                aperture,
            } => {
                let Some(mut lens) = self.thin_lens else {
                    return Err(Error::Invalid(
                        "absolute focus distance or aperture needs the camera's thin-lens \
                         parameters, which this buffer lacks; use a focus or aperture scale"
                            .into(),
                    ));
                };
                if let Some(distance) = focus_distance {
                    lens.focus_distance = check_positive("focus distance", distance)?;
                }
                if let Some(radius) = aperture {
                    lens.lens_radius = check_non_negative("aperture", radius)?;
                }
                camera.coc = if lens.lens_radius == 0.0 {
                    CocCoefficients::default()
                } else {
                    lens.coc(width, height)
                };
                camera.thin_lens = Some(lens);
            }
            Refocus::Scale {
                focus_scale,
                aperture_scale,
            } => {
                check_positive("focus scale", focus_scale)?;
                check_non_negative("aperture scale", aperture_scale)?;
                camera.coc = self.coc.rescaled(focus_scale, aperture_scale)?;
                if let Some(lens) = &mut camera.thin_lens {
                    lens.focus_distance *= focus_scale;
                    lens.lens_radius *= aperture_scale;
                }
            }
        }
        Ok(camera)
    }
}

/// The focus distances of an `frames`-frame focus pull from `from` to `to`, evenly spaced in
/// inverse distance so that the circle of confusion changes by the same amount every frame.
pub fn focus_pull(from: f64, to: f64, frames: u32) -> Result<Vec<f64>> {
    check_positive("start focus distance", from)?;
    check_positive("end focus distance", to)?;
    if frames == 0 {
        return Err(Error::Invalid(
            "a focus pull needs at least one frame".into(),
        ));
    }
    let steps = (frames - 1).max(1) as f64;
    Ok((0..frames)
        .map(|i| {
            let s = i as f64 / steps;
            1.0 / ((1.0 - s) / from + s / to)
        })
        .collect())
}

impl Camera {
    /// This camera focused at `distance` (camera-space units), with lens radius `aperture`
    /// when given: absolute through the thin lens when known, otherwise by rescaling the
    /// coefficients' own focus distance (which then must exist, and the aperture stay).
    pub fn focused_at(
        &self,
        width: u32,
        height: u32,
        distance: f64,
        aperture: Option<f64>,
    ) -> Result<Camera> {
        if self.thin_lens.is_some() {
            let refocus = Refocus::ThinLens {
                focus_distance: Some(distance),
                aperture,
            };
            return self.refocused(width, height, refocus);
        }
        if aperture.is_some() {
            return Err(Error::Invalid(
                "an absolute aperture needs the camera's thin-lens parameters, which this \
                 buffer lacks"
                    .into(),
            ));
        }
        check_positive("focus distance", distance)?;
        match self.coc.focus_distance() {
            Some(current) if current > 0.0 => self.refocused(
                width,
                height,
                Refocus::Scale {
                    focus_scale: distance / current,
                    aperture_scale: 1.0,
                },
            ),
            _ => Err(Error::Invalid(
                "the buffer has neither thin-lens parameters nor a finite focus distance to \
                 refocus from"
                    .into(),
            )),
        }
    }
}

impl CocCoefficients {
    /// The coefficients with the focus distance scaled by `focus_scale` and the aperture by
    /// `aperture_scale` (`a = -C0` scales, `F = -C0 / C1` is multiplied).
    fn rescaled(&self, focus_scale: f64, aperture_scale: f64) -> Result<CocCoefficients> {
        let a = -self.c0 * aperture_scale;
        if a == 0.0 {
            return Ok(CocCoefficients::default());
        }
        if self.c1 == 0.0 {
            // In focus at infinity, which no scale moves.
            return Ok(CocCoefficients { c0: -a, c1: 0.0 });
        }
        let focus = -self.c0 / self.c1;
        if focus.is_nan() || focus <= 0.0 {
            return Err(Error::Invalid(format!(
                "circle-of-confusion coefficients ({}, {}) describe no positive focus distance",
                self.c0, self.c1
            )));
        }
        Ok(CocCoefficients {
            c0: -a,
            c1: a / (focus * focus_scale),
        })
    }
}

fn check_positive(what: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::Invalid(format!(
            "{what} must be positive and finite, got {value}"
        )))
    }
}

fn check_non_negative(what: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::Invalid(format!(
            "{what} must be non-negative and finite, got {value}"
        )))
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

    fn lens_camera() -> Camera {
        let lens = ThinLens {
            fov_y: 0.7,
            focus_distance: 5.0,
            lens_radius: 0.1,
        };
        Camera {
            coc: lens.coc(320, 180),
            thin_lens: Some(lens),
            ..Camera::default()
        }
    }

    fn close(a: CocCoefficients, b: CocCoefficients) -> bool {
        (a.c0 - b.c0).abs() < 1e-9 * b.c0.abs().max(1.0) && (a.c1 - b.c1).abs() < 1e-9
    }

    #[test]
    fn thin_lens_refocus_recomputes_coefficients() {
        let cam = lens_camera();
        let refocus = Refocus::ThinLens {
            focus_distance: Some(8.0),
            aperture: Some(0.2),
        };
        let out = cam.refocused(320, 180, refocus).unwrap();
        let lens = out.thin_lens.unwrap();
        assert_eq!((lens.focus_distance, lens.lens_radius), (8.0, 0.2));
        assert!(close(out.coc, lens.coc(320, 180)));
        assert!((out.coc.focus_distance().unwrap() - 8.0).abs() < 1e-9);
    }

    #[test]
    fn scaling_matches_thin_lens_and_works_without_it() {
        let cam = lens_camera();
        let by_lens = cam
            .refocused(
                320,
                180,
                Refocus::ThinLens {
                    focus_distance: Some(7.5),
                    aperture: Some(0.05),
                },
            )
            .unwrap();
        let mut bare = cam.clone();
        bare.thin_lens = None;
        let scale = Refocus::Scale {
            focus_scale: 1.5,
            aperture_scale: 0.5,
        };
        let by_scale = bare.refocused(320, 180, scale).unwrap();
        assert!(close(by_scale.coc, by_lens.coc));
        let with_lens = cam.refocused(320, 180, scale).unwrap();
        assert!((with_lens.thin_lens.unwrap().focus_distance - 7.5).abs() < 1e-12);
    }

    #[test]
    fn zero_aperture_gives_a_pinhole() {
        let cam = lens_camera();
        let scale = Refocus::Scale {
            focus_scale: 1.0,
            aperture_scale: 0.0,
        };
        assert!(cam.refocused(320, 180, scale).unwrap().coc.is_pinhole());
        let lens = Refocus::ThinLens {
            focus_distance: None,
            aperture: Some(0.0),
        };
        assert!(cam.refocused(320, 180, lens).unwrap().coc.is_pinhole());
    }

    #[test]
    fn refocus_rejects_unusable_requests() {
        let cam = lens_camera();
        let bad_focus = Refocus::ThinLens {
            focus_distance: Some(0.0),
            aperture: None,
        };
        assert!(cam.refocused(320, 180, bad_focus).is_err());
        let bad_scale = Refocus::Scale {
            focus_scale: -1.0,
            aperture_scale: 1.0,
        };
        assert!(cam.refocused(320, 180, bad_scale).is_err());
        let bad_aperture = Refocus::Scale {
            focus_scale: 1.0,
            aperture_scale: f64::NAN,
        };
        assert!(cam.refocused(320, 180, bad_aperture).is_err());
        let mut bare = cam.clone();
        bare.thin_lens = None;
        let absolute = Refocus::ThinLens {
            focus_distance: Some(3.0),
            aperture: None,
        };
        let message = bare.refocused(320, 180, absolute).unwrap_err().to_string();
        assert!(message.contains("thin-lens"), "{message}");
        bare.coc = CocCoefficients { c0: 1.0, c1: 1.0 };
        let scale = Refocus::Scale {
            focus_scale: 2.0,
            aperture_scale: 1.0,
        };
        assert!(bare.refocused(320, 180, scale).is_err());
    }

    #[test]
    fn focus_pull_is_even_in_inverse_distance() {
        let d = focus_pull(2.0, 8.0, 4).unwrap();
        assert_eq!(d.len(), 4);
        assert!((d[0] - 2.0).abs() < 1e-12 && (d[3] - 8.0).abs() < 1e-12);
        let steps: Vec<f64> = d.windows(2).map(|w| 1.0 / w[0] - 1.0 / w[1]).collect();
        assert!((steps[0] - steps[2]).abs() < 1e-12);
        assert_eq!(focus_pull(3.0, 5.0, 1).unwrap(), vec![3.0]);
        assert!(focus_pull(3.0, 5.0, 0).is_err());
        assert!(focus_pull(-3.0, 5.0, 2).is_err());
    }

    #[test]
    fn focused_at_works_with_and_without_a_thin_lens() {
        let cam = lens_camera();
        let a = cam.focused_at(320, 180, 9.0, None).unwrap();
        let mut bare = cam.clone();
        bare.thin_lens = None;
        let b = bare.focused_at(320, 180, 9.0, None).unwrap();
        assert!(close(a.coc, b.coc));
        assert!(bare.focused_at(320, 180, 9.0, Some(0.1)).is_err());
        bare.coc = CocCoefficients::default();
        assert!(bare.focused_at(320, 180, 9.0, None).is_err());
    }
}
