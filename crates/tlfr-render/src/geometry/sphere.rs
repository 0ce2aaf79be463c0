//! Spheres whose centres move linearly over the shutter.

use super::Aabb;
use crate::math::{Ray, Vec3};
use std::f32::consts::PI;

/// A sphere translating from `centre` (t = 0) to `centre_end` (t = 1).
#[derive(Clone, Copy, Debug)]
pub struct Sphere {
    /// Centre at t = 0.
    pub centre: Vec3,
    /// Centre at t = 1.
    pub centre_end: Vec3,
    /// Radius.
    pub radius: f32,
    /// Material index.
    pub material: u32,
}

impl Sphere {
    /// Centre at time `t`.
    #[inline]
    pub fn centre_at(&self, t: f32) -> Vec3 {
        self.centre.lerp(self.centre_end, t)
    }

    /// Bounds at time `t`.
    pub fn bounds_at(&self, t: f32) -> Aabb {
        let c = self.centre_at(t);
        Aabb {
            min: c - Vec3::splat(self.radius),
            max: c + Vec3::splat(self.radius),
        }
    }

    /// Ray parameter of the nearest hit in (s_min, s_max), if any.
    #[inline]
    pub fn intersect(&self, ray: &Ray, s_min: f32, s_max: f32) -> Option<f32> {
        let oc = ray.origin - self.centre_at(ray.time);
        let a = ray.dir.dot(ray.dir);
        let b = oc.dot(ray.dir);
        // Discriminant from the distance of the centre to the ray line, which keeps precision
        // when the sphere is small and far away.
        let perp = oc - ray.dir * (b / a);
        let disc = self.radius * self.radius - perp.dot(perp);
        if disc < 0.0 {
            return None;
        }
        let q = -b - b.signum() * (a * disc).sqrt();
        let (r0, r1) = (q / a, oc.dot(oc) - self.radius * self.radius);
        let r1 = if q != 0.0 { r1 / q } else { r0 };
        let (near, far) = if r0 < r1 { (r0, r1) } else { (r1, r0) };
        if near > s_min && near < s_max {
            Some(near)
        } else if far > s_min && far < s_max {
            Some(far)
        } else {
            None
        }
    }

    /// Surface parameters (longitude / 2 pi, colatitude / pi) of a world point on the sphere
    /// at time `t`; they double as texture coordinates.
    pub fn params(&self, p: Vec3, t: f32) -> (f32, f32) {
        let d = ((p - self.centre_at(t)) / self.radius).normalize();
        let phi = d.z.atan2(d.x);
        let phi = if phi < 0.0 { phi + 2.0 * PI } else { phi };
        (phi / (2.0 * PI), d.y.clamp(-1.0, 1.0).acos() / PI)
    }

    /// World point with surface parameters `(a, b)` at time `t`.
    pub fn point(&self, a: f32, b: f32, t: f32) -> Vec3 {
        let (phi, theta) = (a * 2.0 * PI, b * PI);
        let d = Vec3::new(
            theta.sin() * phi.cos(),
            theta.cos(),
            theta.sin() * phi.sin(),
        );
        self.centre_at(t) + d * self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip_to_the_same_point() {
        let s = Sphere {
            centre: Vec3::new(1.0, 2.0, 3.0),
            centre_end: Vec3::new(2.0, 2.0, 3.0),
            radius: 0.5,
            material: 0,
        };
        let ray = Ray {
            origin: Vec3::new(1.6, 2.1, 10.0),
            dir: Vec3::new(0.0, 0.0, -1.0),
            time: 0.5,
        };
        let hit = s.intersect(&ray, 0.0, f32::MAX).unwrap();
        let p = ray.origin + ray.dir * hit;
        assert!(((p - s.centre_at(0.5)).length() - 0.5).abs() < 1e-5);
        let (a, b) = s.params(p, 0.5);
        assert!((s.point(a, b, 0.5) - p).length() < 1e-5);
        let inside = Ray {
            origin: s.centre_at(0.5),
            ..ray
        };
        assert!((s.intersect(&inside, 1e-4, f32::MAX).unwrap() - 0.5).abs() < 1e-5);
    }
}
