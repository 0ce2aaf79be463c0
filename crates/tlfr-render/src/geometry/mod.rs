//! Scene primitives over the shutter: moving triangles and moving spheres.
//!
//! Every primitive is described by its pose at t = 0 and at t = 1; points in between move
//! linearly (world-affine motion), so a surface point with fixed surface parameters follows a
//! straight line in world and camera space.

pub mod mesh;
pub mod sphere;

pub use mesh::{MeshData, Triangle};
pub use sphere::Sphere;

use crate::math::Vec3;

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (grows to anything).
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The smallest box holding both boxes.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The box grown to hold `p`.
    pub fn grow(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Half the surface area (the SAH cost measure); 0 for an empty box.
    pub fn half_area(self) -> f32 {
        let d = self.max - self.min;
        if d.x < 0.0 {
            return 0.0;
        }
        d.x * d.y + d.y * d.z + d.z * d.x
    }

    /// Centre point.
    pub fn centre(self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
}

/// What a ray hit: the primitive and where on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimHit {
    /// Ray parameter of the hit.
    pub s: f32,
    /// Index of the primitive in the scene's primitive list.
    pub prim: u32,
    /// Surface parameters: barycentrics (b1, b2) of a triangle, unused (0) for a sphere.
    pub b1: f32,
    /// See `b1`.
    pub b2: f32,
}
