//! The rectangular area light and the ambient sky.

use crate::math::Vec3;
use serde::{Deserialize, Serialize};

/// A one-sided rectangular emitter `corner + a edge_u + b edge_v`, (a, b) in [0, 1]^2,
/// emitting towards `edge_u x edge_v`. It lights surfaces but is invisible to camera rays.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectLight {
    /// One corner.
    pub corner: Vec3,
    /// First edge.
    pub edge_u: Vec3,
    /// Second edge.
    pub edge_v: Vec3,
    /// Emitted radiance (linear RGB).
    pub radiance: Vec3,
    /// Shadow rays per camera sample for direct light (default 1); more give camera samples
    /// less shading noise at the cost of more rays.
    #[serde(default = "one_sample", skip_serializing_if = "is_one_sample")]
    pub samples: u32,
}

fn one_sample() -> u32 {
    1
}

fn is_one_sample(samples: &u32) -> bool {
    *samples == 1
}

impl RectLight {
    /// Emitting side's unit normal.
    pub fn normal(&self) -> Vec3 {
        self.edge_u.cross(self.edge_v).normalize()
    }

    /// Area of the rectangle.
    pub fn area(&self) -> f32 {
        self.edge_u.cross(self.edge_v).length()
    }

    /// The light point for the unit-square sample `(a, b)`.
    pub fn point(&self, a: f32, b: f32) -> Vec3 {
        self.corner + self.edge_u * a + self.edge_v * b
    }

    /// Unoccluded direct irradiance-times-1/pi factor at `p` with normal `n` from the light
    /// point `q`: the estimate of reflected radiance per unit albedo, `L cos cos' A / (pi d^2)`.
    pub fn contribution(&self, p: Vec3, n: Vec3, q: Vec3) -> Vec3 {
        let d = q - p;
        let dist2 = d.dot(d);
        if dist2 < 1e-12 {
            return Vec3::ZERO;
        }
        let dir = d / dist2.sqrt();
        let cos_surface = n.dot(dir);
        let cos_light = -self.normal().dot(dir);
        if cos_surface <= 0.0 || cos_light <= 0.0 {
            return Vec3::ZERO;
        }
        self.radiance * (cos_surface * cos_light * self.area() / (std::f32::consts::PI * dist2))
    }
}

/// Light that does not come from the area light.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sky {
    /// Uniform ambient radiance reflected by every surface (times its albedo).
    pub ambient: Vec3,
    /// Radiance of rays that leave the scene.
    pub background: Vec3,
}

impl Default for Sky {
    fn default() -> Self {
        Sky {
            ambient: Vec3::splat(0.1),
            background: Vec3::splat(0.5),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_faces_its_normal_only() {
        let light = RectLight {
            corner: Vec3::new(-0.5, 2.0, -0.5),
            edge_u: Vec3::new(1.0, 0.0, 0.0),
            edge_v: Vec3::new(0.0, 0.0, 1.0),
            radiance: Vec3::splat(1.0),
            samples: 1,
        };
        assert!(light.normal().y < -0.99);
        let q = light.point(0.5, 0.5);
        let up = Vec3::new(0.0, 1.0, 0.0);
        let c = light.contribution(Vec3::ZERO, up, q);
        assert!((c.x - 1.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-6);
        assert_eq!(
            light.contribution(Vec3::new(0.0, 3.0, 0.0), -up, q),
            Vec3::ZERO
        );
    }
}
