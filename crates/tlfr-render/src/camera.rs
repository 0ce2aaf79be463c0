//! The thin-lens camera: ray generation and projection under tlfr's pixel conventions.
//!
//! Camera space has X along increasing pixel x, Y along increasing pixel y (downward on the
//! image) and Z = w along the view direction. A point (X, Y, Z) projects through the lens
//! centre to pixel `(W/2 + K X/Z, H/2 + K Y/Z)` with `K = min(W, H) / (2 tan(fov/2))`. Lens
//! position (u, v) on the unit disk is the camera-space point `lens_radius * (u, v, 0)`, so a
//! point at depth w seen through (u, v) lands at its pinhole position plus `coc(w) (u, v)`
//! with `coc(w) = C0/w + C1` exactly as [`ThinLens::coc`] defines.

use crate::error::RenderError;
use crate::math::{Ray, Vec3};
use serde::{Deserialize, Serialize};
use tlfr_core::{Camera, CocCoefficients, MotionModel, PixelWindow, ThinLens};

/// A static look-at thin-lens camera as a scene file describes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    /// Lens centre in world space.
    pub position: Vec3,
    /// A point the camera looks at (the image centre).
    pub look_at: Vec3,
    /// World-space up direction.
    #[serde(default = "default_up")]
    pub up: Vec3,
    /// Vertical field of view in degrees (the shorter image side, see [`ThinLens`]).
    pub fov_y_deg: f32,
    /// Distance to the plane in focus, along the view direction.
    pub focus_distance: f32,
    /// Lens aperture radius in world units; 0 gives a pinhole.
    #[serde(default)]
    pub lens_radius: f32,
}

fn default_up() -> Vec3 {
    Vec3::new(0.0, 1.0, 0.0)
}

/// A camera prepared for one image resolution.
#[derive(Clone, Debug)]
pub struct RenderCamera {
    origin: Vec3,
    right: Vec3,
    down: Vec3,
    forward: Vec3,
    pixels_per_unit: f32,
    centre: (f32, f32),
    lens_radius: f32,
    focus_distance: f32,
    lens: ThinLens,
    width: u32,
    height: u32,
    display_window: Option<PixelWindow>,
}

impl RenderCamera {
    /// Prepares `desc` for a `width` x `height` image.
    pub fn new(desc: &CameraDesc, width: u32, height: u32) -> Result<Self, RenderError> {
        Self::with_overscan(desc, width, height, 0)
    }

    /// Prepares `desc` for a `width` x `height` image surrounded by a guard band of
    /// `overscan` pixels on each side: the film is `width + 2 overscan` x `height + 2
    /// overscan` pixels at the same pixel scale, and the image is its display window.
    pub fn with_overscan(
        desc: &CameraDesc,
        width: u32,
        height: u32,
        overscan: u32,
    ) -> Result<Self, RenderError> {
        let forward = (desc.look_at - desc.position).normalize();
        let right = forward.cross(desc.up).normalize();
        let valid = forward.length() > 0.5
            && right.length() > 0.5
            && desc.fov_y_deg > 0.0
            && desc.fov_y_deg < 179.0
            && desc.focus_distance > 0.0
            && desc.lens_radius >= 0.0
            && desc.focus_distance.is_finite()
            && desc.lens_radius.is_finite();
        if !valid || width == 0 || height == 0 {
            return Err(RenderError::Invalid(format!(
                "camera: unusable parameters {desc:?} for a {width}x{height} image"
            )));
        }
        let mut lens = ThinLens {
            fov_y: (desc.fov_y_deg as f64).to_radians(),
            focus_distance: desc.focus_distance as f64,
            lens_radius: desc.lens_radius as f64,
        };
        let display_window = (overscan > 0).then_some(PixelWindow {
            x: overscan,
            y: overscan,
            width,
            height,
        });
        let pixels_per_unit = lens.pixels_per_unit(width, height);
        let (width, height) = (width + 2 * overscan, height + 2 * overscan);
        if overscan > 0 {
            // The wider film keeps the pixel scale: its shorter side spans more of the view.
            lens.fov_y = 2.0 * (width.min(height) as f64 / (2.0 * pixels_per_unit)).atan();
        }
        Ok(RenderCamera {
            origin: desc.position,
            right,
            down: forward.cross(right),
            forward,
            pixels_per_unit: pixels_per_unit as f32,
            centre: (width as f32 * 0.5, height as f32 * 0.5),
            lens_radius: desc.lens_radius,
            focus_distance: desc.focus_distance,
            lens,
            width,
            height,
            display_window,
        })
    }

    /// The ray through pixel position `(x, y)` from lens position `(u, v)` at time `t`.
    ///
    /// The ray parameter `s` of a point is its depth divided by the focus distance.
    pub fn generate_ray(&self, x: f32, y: f32, u: f32, v: f32, t: f32) -> Ray {
        let k = self.pixels_per_unit;
        let f = self.focus_distance;
        let lens = (u * self.lens_radius, v * self.lens_radius);
        let focus = (f * (x - self.centre.0) / k, f * (y - self.centre.1) / k);
        Ray {
            origin: self.origin + self.right * lens.0 + self.down * lens.1,
            dir: self.right * (focus.0 - lens.0)
                + self.down * (focus.1 - lens.1)
                + self.forward * f,
            time: t,
        }
    }

    /// Camera-space coordinates (X, Y, Z = w) of a world-space point.
    #[inline]
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let d = p - self.origin;
        Vec3::new(d.dot(self.right), d.dot(self.down), d.dot(self.forward))
    }

    /// Camera-space components of a world-space direction.
    #[inline]
    pub fn to_camera_dir(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.right), d.dot(self.down), d.dot(self.forward))
    }

    /// Pinhole (lens-centre) pixel position of a camera-space point in front of the camera.
    #[inline]
    pub fn project_pinhole(&self, c: Vec3) -> (f32, f32) {
        let k = self.pixels_per_unit / c.z;
        (self.centre.0 + c.x * k, self.centre.1 + c.y * k)
    }

    /// Where a camera-space point appears through lens position `(u, v)`: the line from the lens
    /// point through the point, cut by the plane in focus, mapped to pixels.
    pub fn project_through_lens(&self, c: Vec3, u: f32, v: f32) -> (f32, f32) {
        let (lu, lv) = (u * self.lens_radius, v * self.lens_radius);
        let s = self.focus_distance / c.z;
        let fx = lu + (c.x - lu) * s;
        let fy = lv + (c.y - lv) * s;
        let k = self.pixels_per_unit / self.focus_distance;
        (self.centre.0 + fx * k, self.centre.1 + fy * k)
    }

    /// Pixels per unit of image-plane coordinate at distance 1.
    pub fn pixels_per_unit(&self) -> f32 {
        self.pixels_per_unit
    }

    /// Circle-of-confusion coefficients of this camera.
    pub fn coc(&self) -> CocCoefficients {
        self.lens.coc(self.width, self.height)
    }

    /// The camera constants stored with sample buffers.
    pub fn core_camera(&self) -> Camera {
        let k = self.pixels_per_unit as f64;
        let (cx, cy) = (self.centre.0 as f64, self.centre.1 as f64);
        Camera {
            coc: self.coc(),
            thin_lens: Some(self.lens),
            pixel_to_camera: Some([
                [1.0 / k, 0.0, -cx / k, 0.0],
                [0.0, 1.0 / k, -cy / k, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]),
            shutter: [0.0, 1.0],
            motion_model: MotionModel::Affine,
            display_window: self.display_window,
        }
    }

    /// Film width and height in pixels (the image and its guard band).
    pub fn film_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc() -> CameraDesc {
        CameraDesc {
            position: Vec3::new(1.0, 2.0, 3.0),
            look_at: Vec3::new(0.0, 1.0, -4.0),
            up: default_up(),
            fov_y_deg: 40.0,
            focus_distance: 5.0,
            lens_radius: 0.2,
        }
    }

    fn camera() -> RenderCamera {
        RenderCamera::new(&desc(), 320, 180).unwrap()
    }

    #[test]
    fn lens_offset_follows_the_coc_formula_with_positive_sign() {
        let cam = camera();
        let coc = cam.coc();
        for (c, u, v) in [
            (Vec3::new(0.3, -0.2, 2.0), 0.5, -0.3),
            (Vec3::new(-1.0, 0.4, 9.0), -0.7, 0.6),
            (Vec3::new(0.0, 0.0, 5.0), 1.0, 0.0),
        ] {
            let (px, py) = cam.project_pinhole(c);
            let (lx, ly) = cam.project_through_lens(c, u, v);
            let r = coc.coc(c.z);
            assert!((lx - (px + r * u)).abs() < 1e-3, "{lx} vs {}", px + r * u);
            assert!((ly - (py + r * v)).abs() < 1e-3);
        }
    }

    #[test]
    fn overscan_widens_the_film_around_the_same_image() {
        let plain = camera();
        let wide = RenderCamera::with_overscan(&desc(), 320, 180, 12).unwrap();
        assert_eq!(wide.film_size(), (344, 204));
        let a = plain.generate_ray(100.25, 40.5, 0.3, -0.8, 0.5);
        let b = wide.generate_ray(112.25, 52.5, 0.3, -0.8, 0.5);
        assert!((a.origin - b.origin).length() < 1e-6);
        assert!((a.dir - b.dir).length() < 1e-5);
        let (c0, c1) = (plain.coc(), wide.coc());
        assert!((c0.c0 - c1.c0).abs() < 1e-9 * c0.c0.abs() && (c0.c1 - c1.c1).abs() < 1e-9);
        let window = wide.core_camera().display_window.unwrap();
        assert_eq!(
            (window.x, window.y, window.width, window.height),
            (12, 12, 320, 180)
        );
        assert_eq!(plain.core_camera().display_window, None);
    }

    #[test]
    fn rays_pass_through_the_points_that_project_to_their_pixel() {
        let cam = camera();
        let ray = cam.generate_ray(100.25, 40.5, 0.3, -0.8, 0.0);
        for s in [0.2, 1.0, 3.0] {
            let c = cam.to_camera(ray.origin + ray.dir * s);
            let (x, y) = cam.project_through_lens(c, 0.3, -0.8);
            assert!((x - 100.25).abs() < 1e-3 && (y - 40.5).abs() < 1e-3);
            assert!((c.z - 5.0 * s).abs() < 1e-4);
        }
    }

    #[test]
    fn pixel_to_camera_inverts_the_pinhole_projection() {
        let cam = camera();
        let m = cam.core_camera().pixel_to_camera.unwrap();
        let c = Vec3::new(0.7, -0.3, 4.0);
        let (x, y) = cam.project_pinhole(c);
        let h = [x as f64 * 4.0, y as f64 * 4.0, 4.0, 1.0];
        let back: Vec<f64> = m
            .iter()
            .map(|row| row.iter().zip(h).map(|(a, b)| a * b).sum())
            .collect();
        assert!((back[0] - 0.7).abs() < 1e-4 && (back[1] + 0.3).abs() < 1e-4);
        assert!((back[2] - 4.0).abs() < 1e-9);
    }

    #[test]
    fn degenerate_camera_is_rejected() {
        let mut desc = CameraDesc {
            position: Vec3::ZERO,
            look_at: Vec3::new(0.0, 5.0, 0.0),
            up: default_up(),
            fov_y_deg: 40.0,
            focus_distance: 5.0,
            lens_radius: 0.0,
        };
        assert!(RenderCamera::new(&desc, 8, 8).is_err());
        desc.look_at = Vec3::new(0.0, 0.0, -1.0);
        desc.focus_distance = -1.0;
        assert!(RenderCamera::new(&desc, 8, 8).is_err());
    }
}
