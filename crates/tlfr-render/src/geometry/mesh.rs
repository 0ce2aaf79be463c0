//! Moving triangles and the triangle-mesh builder used by scene files and generators.

use super::Aabb;
use crate::math::{Ray, Vec3};

/// A triangle whose vertices move linearly from their t = 0 to their t = 1 positions.
///
/// Stored as a vertex and two edges (Moller-Trumbore form) at t = 0 plus their changes over
/// the shutter, so intersecting at time t costs three multiply-adds per vector.
#[derive(Clone, Copy, Debug)]
pub struct Triangle {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    dv0: Vec3,
    de1: Vec3,
    de2: Vec3,
    /// Texture coordinates at the three vertices.
    pub uv: [[f32; 2]; 3],
    /// Material index.
    pub material: u32,
}

impl Triangle {
    /// A triangle from its vertex positions at t = 0 and t = 1.
    pub fn new(p0: [Vec3; 3], p1: [Vec3; 3], uv: [[f32; 2]; 3], material: u32) -> Self {
        let (v0, e1, e2) = (p0[0], p0[1] - p0[0], p0[2] - p0[0]);
        let (w0, f1, f2) = (p1[0], p1[1] - p1[0], p1[2] - p1[0]);
        Triangle {
            v0,
            e1,
            e2,
            dv0: w0 - v0,
            de1: f1 - e1,
            de2: f2 - e2,
            uv,
            material,
        }
    }

    /// The vertex and edges at time `t`.
    #[inline]
    pub(crate) fn at(&self, t: f32) -> (Vec3, Vec3, Vec3) {
        (
            self.v0 + self.dv0 * t,
            self.e1 + self.de1 * t,
            self.e2 + self.de2 * t,
        )
    }

    /// Bounds of the triangle at time `t`.
    pub fn bounds_at(&self, t: f32) -> Aabb {
        let (v0, e1, e2) = self.at(t);
        Aabb::EMPTY.grow(v0).grow(v0 + e1).grow(v0 + e2)
    }

    /// Ray parameter and barycentrics (b1, b2) of the hit in (s_min, s_max), if any.
    #[inline]
    pub fn intersect(&self, ray: &Ray, s_min: f32, s_max: f32) -> Option<(f32, f32, f32)> {
        let (v0, e1, e2) = self.at(ray.time);
        let p = ray.dir.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            return None;
        }
        let inv = 1.0 / det;
        let tv = ray.origin - v0;
        let b1 = tv.dot(p) * inv;
        if !(0.0..=1.0).contains(&b1) {
            return None;
        }
        let q = tv.cross(e1);
        let b2 = ray.dir.dot(q) * inv;
        if b2 < 0.0 || b1 + b2 > 1.0 {
            return None;
        }
        let s = e2.dot(q) * inv;
        (s > s_min && s < s_max).then_some((s, b1, b2))
    }

    /// World-space point with barycentrics (b1, b2) at time `t`.
    pub fn point(&self, b1: f32, b2: f32, t: f32) -> Vec3 {
        let (v0, e1, e2) = self.at(t);
        v0 + e1 * b1 + e2 * b2
    }

    /// Unit geometric normal at time `t` (right-handed winding).
    pub fn normal(&self, t: f32) -> Vec3 {
        let (_, e1, e2) = self.at(t);
        e1.cross(e2).normalize()
    }

    /// Interpolated texture coordinates at barycentrics (b1, b2).
    pub fn texcoord(&self, b1: f32, b2: f32) -> [f32; 2] {
        let b0 = 1.0 - b1 - b2;
        [
            self.uv[0][0] * b0 + self.uv[1][0] * b1 + self.uv[2][0] * b2,
            self.uv[0][1] * b0 + self.uv[1][1] * b1 + self.uv[2][1] * b2,
        ]
    }
}

/// An indexed triangle mesh with vertex positions at t = 0 and t = 1.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    /// Vertex positions at t = 0.
    pub positions: Vec<Vec3>,
    /// Vertex positions at t = 1 (same length as `positions`).
    pub positions_end: Vec<Vec3>,
    /// Texture coordinates per vertex.
    pub uvs: Vec<[f32; 2]>,
    /// Triangles as vertex-index triples.
    pub indices: Vec<[u32; 3]>,
}

impl MeshData {
    /// Appends a vertex (static until a motion is applied) and returns its index.
    pub fn vertex(&mut self, p: Vec3, uv: [f32; 2]) -> u32 {
        self.positions.push(p);
        self.positions_end.push(p);
        self.uvs.push(uv);
        (self.positions.len() - 1) as u32
    }

    /// Appends a triangle.
    pub fn triangle(&mut self, a: u32, b: u32, c: u32) {
        self.indices.push([a, b, c]);
    }

    /// Appends a quad `a, b, c, d` (counter-clockwise seen from its front) as two triangles,
    /// with texture coordinates measured in world units along its edges.
    pub fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
        let (lu, lv) = ((b - a).length(), (d - a).length());
        let ia = self.vertex(a, [0.0, 0.0]);
        let ib = self.vertex(b, [lu, 0.0]);
        let ic = self.vertex(c, [lu, lv]);
        let id = self.vertex(d, [0.0, lv]);
        self.triangle(ia, ib, ic);
        self.triangle(ia, ic, id);
    }

    /// Appends an axis-aligned box between `min` and `max`, faces pointing outward.
    pub fn cuboid(&mut self, min: Vec3, max: Vec3) {
        let p = |x: bool, y: bool, z: bool| {
            Vec3::new(
                if x { max.x } else { min.x },
                if y { max.y } else { min.y },
                if z { max.z } else { min.z },
            )
        };
        let (f, t) = (false, true);
        self.quad(p(f, f, t), p(t, f, t), p(t, t, t), p(f, t, t)); // +z
        self.quad(p(t, f, f), p(f, f, f), p(f, t, f), p(t, t, f)); // -z
        self.quad(p(t, f, t), p(t, f, f), p(t, t, f), p(t, t, t)); // +x
        self.quad(p(f, f, f), p(f, f, t), p(f, t, t), p(f, t, f)); // -x
        self.quad(p(f, t, t), p(t, t, t), p(t, t, f), p(f, t, f)); // +y
        self.quad(p(f, f, f), p(t, f, f), p(t, f, t), p(f, f, t)); // -y
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &MeshData) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.positions_end.extend_from_slice(&other.positions_end);
        self.uvs.extend_from_slice(&other.uvs);
        self.indices
            .extend(other.indices.iter().map(|t| t.map(|i| i + base)));
    }

    /// Applies `f` to every vertex position at t = 0 and at t = 1.
    pub fn transform(&mut self, f: impl Fn(Vec3) -> Vec3) {
        for p in self
            .positions
            .iter_mut()
            .chain(self.positions_end.iter_mut())
        {
            *p = f(*p);
        }
    }

    /// Replaces each vertex's t = 0 and t = 1 positions by `f` of them.
    pub fn move_poses(&mut self, f: impl Fn(Vec3, Vec3) -> (Vec3, Vec3)) {
        for (start, end) in self.positions.iter_mut().zip(&mut self.positions_end) {
            (*start, *end) = f(*start, *end);
        }
    }

    /// Checks that every index is in range and every position finite; names the problem.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        if self.positions_end.len() != n || self.uvs.len() != n {
            return Err("vertex arrays differ in length".into());
        }
        if let Some(t) = self
            .indices
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(format!("triangle {t:?} indexes past {n} vertices"));
        }
        let finite = |p: &Vec3| p.is_finite();
        if !self.positions.iter().all(finite) || !self.positions_end.iter().all(finite) {
            return Err("a vertex position is not finite".into());
        }
        Ok(())
    }

    /// The mesh's triangles with material `material`.
    pub fn triangles(&self, material: u32) -> impl Iterator<Item = Triangle> + '_ {
        self.indices.iter().map(move |&[a, b, c]| {
            let (a, b, c) = (a as usize, b as usize, c as usize);
            Triangle::new(
                [self.positions[a], self.positions[b], self.positions[c]],
                [
                    self.positions_end[a],
                    self.positions_end[b],
                    self.positions_end[c],
                ],
                [self.uvs[a], self.uvs[b], self.uvs[c]],
                material,
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_triangle_is_hit_where_it_is_at_the_ray_time() {
        let p0 = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let p1 = p0.map(|p| p + Vec3::new(2.0, 0.0, 0.0));
        let tri = Triangle::new(p0, p1, [[0.0; 2]; 3], 0);
        let ray = |time| Ray {
            origin: Vec3::new(2.2, 0.2, 5.0),
            dir: Vec3::new(0.0, 0.0, -1.0),
            time,
        };
        assert!(tri.intersect(&ray(0.0), 0.0, f32::MAX).is_none());
        let (s, b1, b2) = tri.intersect(&ray(1.0), 0.0, f32::MAX).unwrap();
        assert!((s - 5.0).abs() < 1e-5);
        let p = tri.point(b1, b2, 1.0);
        assert!((p - Vec3::new(2.2, 0.2, 0.0)).length() < 1e-5);
    }

    #[test]
    fn cuboid_faces_point_outward() {
        let mut m = MeshData::default();
        m.cuboid(Vec3::splat(-1.0), Vec3::splat(1.0));
        assert_eq!(m.indices.len(), 12);
        for tri in m.triangles(0) {
            let c = tri.point(1.0 / 3.0, 1.0 / 3.0, 0.0);
            assert!(tri.normal(0.0).dot(c) > 0.0);
        }
        assert!(m.validate().is_ok());
    }
}
