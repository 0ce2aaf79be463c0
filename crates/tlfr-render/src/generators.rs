//! Procedural models for scenes: butterflies with flapping wings, chairs, leaves, an
//! excavator with a moving arm. Each is built at its t = 0 and t = 1 poses with the same
//! topology, so every vertex moves linearly between the two.

use crate::geometry::MeshData;
use crate::math::Vec3;
use crate::scene::Part;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;
use tlfr_core::sampling::hash_words;

/// Most leaves one generator may place.
pub const MAX_LEAVES: u32 = 200_000;

/// A procedural model; `heading_deg` turns a model about the vertical axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "generator", rename_all = "snake_case", deny_unknown_fields)]
pub enum GeneratorDesc {
    /// A butterfly: thin body along its heading, two pairs of wings flapping about it from
    /// `flap_degrees[0]` (t = 0) to `flap_degrees[1]` (t = 1), 0 = flat, positive = up.
    Butterfly {
        /// Body centre.
        position: Vec3,
        /// Heading about +y in degrees (0 faces +z).
        heading_deg: f32,
        /// Body pitch about its local x axis in degrees, applied before the heading
        /// (-90 points the body up, wings facing +z).
        #[serde(default)]
        pitch_deg: f32,
        /// Wingspan scale (body length).
        size: f32,
        /// Wing angle at t = 0 and t = 1, degrees.
        flap_degrees: [f32; 2],
        /// Material of the wings (texture coordinates: wing-local, in body lengths).
        wing_material: String,
        /// Material of the body.
        body_material: String,
    },
    /// A chair of seat height `size / 2` standing on `position`.
    Chair {
        /// Floor point under the seat centre.
        position: Vec3,
        /// Heading about +y in degrees.
        heading_deg: f32,
        /// Overall height.
        size: f32,
        /// Material.
        material: String,
    },
    /// Randomly placed leaves inside a box, blades facing roughly towards `facing`.
    Leaves {
        /// Pattern seed.
        seed: u32,
        /// Number of leaves.
        count: u32,
        /// Box minimum corner for leaf bases.
        min: Vec3,
        /// Box maximum corner.
        max: Vec3,
        /// Leaf length range.
        length: [f32; 2],
        /// Direction the leaves face (e.g. towards the camera).
        facing: Vec3,
        /// Materials, picked at random per leaf (texture coordinates: along, across).
        materials: Vec<String>,
    },
    /// An excavator: tracks, turntable body, cab and a boom-stick-bucket arm whose boom
    /// rises from `boom_degrees[0]` to `boom_degrees[1]` over the shutter.
    Excavator {
        /// Ground point under the turntable centre.
        position: Vec3,
        /// Heading about +y in degrees (0: arm points along +x).
        heading_deg: f32,
        /// Uniform scale (track length about 2.6 units at scale 1).
        scale: f32,
        /// Boom elevation at t = 0 and t = 1, degrees.
        boom_degrees: [f32; 2],
        /// Body and cab material.
        body_material: String,
        /// Arm material.
        arm_material: String,
        /// Track material.
        track_material: String,
    },
}

/// The parts of a generated model.
pub fn generate(desc: &GeneratorDesc) -> Result<Vec<Part>, String> {
    match desc {
        GeneratorDesc::Butterfly {
            position,
            heading_deg,
            pitch_deg,
            size,
            flap_degrees,
            wing_material,
            body_material,
        } => {
            let pitch = pitch_deg.to_radians();
            let turn = placement(*position, *heading_deg, *size);
            let place = move |p: Vec3| turn(p.rotate(Vec3::new(1.0, 0.0, 0.0), pitch));
            let mut body = MeshData::default();
            body.cuboid(Vec3::new(-0.04, -0.04, -0.45), Vec3::new(0.04, 0.04, 0.4));
            body.transform(&place);
            let mut wings = posed(|pose| {
                let angle = flap_degrees[pose].to_radians();
                butterfly_wings(angle)
            });
            wings.transform(&place);
            Ok(vec![
                Part::Mesh(wings, wing_material.clone()),
                Part::Mesh(body, body_material.clone()),
            ])
        }
        GeneratorDesc::Chair {
            position,
            heading_deg,
            size,
            material,
        } => {
            let mut chair = chair();
            chair.transform(placement(*position, *heading_deg, *size));
            Ok(vec![Part::Mesh(chair, material.clone())])
        }
        GeneratorDesc::Leaves {
            seed,
            count,
            min,
            max,
            length,
            facing,
            materials,
        } => {
            if *count > MAX_LEAVES || materials.is_empty() {
                return Err(format!(
                    "leaves: count must be at most {MAX_LEAVES} with at least one material"
                ));
            }
            let mut meshes: Vec<MeshData> = vec![MeshData::default(); materials.len()];
            for i in 0..*count {
                let r = |k: u32| unit_random(*seed, i, k);
                let base = Vec3::new(
                    min.x + (max.x - min.x) * r(0),
                    min.y + (max.y - min.y) * r(1),
                    min.z + (max.z - min.z) * r(2),
                );
                let len = length[0] + (length[1] - length[0]) * r(3);
                let leaf = leaf_blade(base, len, facing.normalize(), r(4), r(5), r(6));
                let m = ((r(7) * materials.len() as f32) as usize).min(materials.len() - 1);
                meshes[m].append(&leaf);
            }
            Ok(meshes
                .into_iter()
                .zip(materials)
                .map(|(mesh, name)| Part::Mesh(mesh, name.clone()))
                .collect())
        }
        GeneratorDesc::Excavator {
            position,
            heading_deg,
            scale,
            boom_degrees,
            body_material,
            arm_material,
            track_material,
        } => {
            let place = placement(*position, *heading_deg, *scale);
            let mut tracks = MeshData::default();
            for side in [-1.0f32, 1.0] {
                let (z0, z1) = if side < 0.0 { (-1.0, -0.6) } else { (0.6, 1.0) };
                tracks.cuboid(Vec3::new(-1.3, 0.0, z0), Vec3::new(1.3, 0.45, z1));
            }
            tracks.transform(&place);
            let mut body = MeshData::default();
            body.cuboid(Vec3::new(-1.1, 0.45, -0.85), Vec3::new(0.9, 1.15, 0.85));
            body.cuboid(Vec3::new(0.05, 1.15, -0.85), Vec3::new(0.85, 2.0, -0.05));
            body.cuboid(Vec3::new(-1.25, 0.6, -0.8), Vec3::new(-1.1, 1.1, 0.8));
            body.transform(&place);
            let mut arm = posed(|pose| excavator_arm(boom_degrees[pose].to_radians()));
            arm.transform(&place);
            Ok(vec![
                Part::Mesh(tracks, track_material.clone()),
                Part::Mesh(body, body_material.clone()),
                Part::Mesh(arm, arm_material.clone()),
            ])
        }
    }
}

/// Scale by `scale`, turn by `heading_deg` about +y, move to `position`.
fn placement(position: Vec3, heading_deg: f32, scale: f32) -> impl Fn(Vec3) -> Vec3 {
    let up = Vec3::new(0.0, 1.0, 0.0);
    let angle = heading_deg.to_radians();
    move |p: Vec3| (p * scale).rotate(up, angle) + position
}

/// A mesh whose t = 0 positions come from `build(0)` and t = 1 positions from `build(1)`;
/// both must have the same topology.
fn posed(build: impl Fn(usize) -> MeshData) -> MeshData {
    let mut start = build(0);
    let end = build(1);
    start.positions_end = end.positions;
    start
}

/// Appends a fan of triangles over a closed outline of (position, uv) points, centred on
/// their mean.
fn fan(mesh: &mut MeshData, outline: &[(Vec3, [f32; 2])]) {
    let n = outline.len() as f32;
    let centre = outline.iter().fold(Vec3::ZERO, |a, &(p, _)| a + p) / n;
    let uv = outline
        .iter()
        .fold([0.0, 0.0], |a, &(_, t)| [a[0] + t[0] / n, a[1] + t[1] / n]);
    let c = mesh.vertex(centre, uv);
    let ids: Vec<u32> = outline.iter().map(|&(p, t)| mesh.vertex(p, t)).collect();
    for i in 0..ids.len() {
        mesh.triangle(c, ids[i], ids[(i + 1) % ids.len()]);
    }
}

/// Four wings in body-local space (body along z, up y), raised by `angle` about the body.
fn butterfly_wings(angle: f32) -> MeshData {
    let fore = [
        (0.0, 0.3),
        (0.35, 0.5),
        (0.7, 0.55),
        (0.78, 0.3),
        (0.6, 0.05),
        (0.3, -0.02),
        (0.0, -0.02),
    ];
    let hind = [
        (0.0, -0.02),
        (0.35, -0.05),
        (0.55, -0.25),
        (0.45, -0.5),
        (0.2, -0.55),
        (0.0, -0.35),
    ];
    let mut mesh = MeshData::default();
    let axis = Vec3::new(0.0, 0.0, 1.0);
    for side in [1.0f32, -1.0] {
        for outline in [&fore[..], &hind[..]] {
            // Texture coordinates from the flat wing, so the pattern moves with the wing.
            let points: Vec<(Vec3, [f32; 2])> = outline
                .iter()
                .map(|&(x, z)| {
                    (
                        Vec3::new(side * x, 0.0, z).rotate(axis, side * angle),
                        [x, z],
                    )
                })
                .collect();
            fan(&mut mesh, &points);
        }
    }
    mesh
}

/// A unit-height chair: four legs, seat, back posts, rail and slats; front faces +z.
fn chair() -> MeshData {
    let mut m = MeshData::default();
    let leg = 0.035;
    for (x, z) in [(-0.22, -0.22), (0.22, -0.22), (-0.22, 0.22), (0.22, 0.22)] {
        m.cuboid(
            Vec3::new(x - leg, 0.0, z - leg),
            Vec3::new(x + leg, 0.45, z + leg),
        );
    }
    m.cuboid(Vec3::new(-0.26, 0.45, -0.26), Vec3::new(0.26, 0.5, 0.26));
    for x in [-0.22, 0.22] {
        m.cuboid(
            Vec3::new(x - leg, 0.5, -0.257),
            Vec3::new(x + leg, 1.0, -0.187),
        );
    }
    m.cuboid(Vec3::new(-0.26, 0.9, -0.26), Vec3::new(0.26, 1.0, -0.19));
    for x in [-0.1, 0.0, 0.1] {
        m.cuboid(
            Vec3::new(x - 0.02, 0.5, -0.24),
            Vec3::new(x + 0.02, 0.9, -0.2),
        );
    }
    m
}

/// One leaf blade: base at `base`, length `len`, facing about `facing`, with random turn,
/// tilt and curl from the three unit randoms.
fn leaf_blade(base: Vec3, len: f32, facing: Vec3, turn: f32, tilt: f32, curl: f32) -> MeshData {
    const SEGMENTS: usize = 5;
    let helper = if facing.y.abs() < 0.9 {
        Vec3::new(0.0, 1.0, 0.0)
    } else {
        Vec3::new(1.0, 0.0, 0.0)
    };
    let side0 = facing.cross(helper).normalize();
    let up0 = side0.cross(facing).normalize();
    let angle = turn * 2.0 * PI;
    let along = up0.rotate(facing, angle);
    let across = side0.rotate(facing, angle);
    let tilt_angle = (tilt - 0.5) * 1.4;
    let normal = facing.rotate(across, tilt_angle);
    let along = along.rotate(across, tilt_angle);
    let width = 0.22 * len;
    let bend = (curl - 0.5) * 0.3 * len;
    let mut m = MeshData::default();
    let mut rows = Vec::new();
    for i in 0..=SEGMENTS {
        let s = i as f32 / SEGMENTS as f32;
        let half = width * (PI * s).sin().max(0.0).powf(0.8);
        let centre = base + along * (s * len) + normal * (bend * s * s);
        let droop = normal * (0.15 * half);
        rows.push([
            m.vertex(centre - across * half - droop, [s, 0.0]),
            m.vertex(centre, [s, 0.5]),
            m.vertex(centre + across * half - droop, [s, 1.0]),
        ]);
    }
    for w in rows.windows(2) {
        let (a, b) = (w[0], w[1]);
        for k in 0..2 {
            m.triangle(a[k], b[k], b[k + 1]);
            m.triangle(a[k], b[k + 1], a[k + 1]);
        }
    }
    m
}

/// Boom, stick and bucket in machine-local space (arm along +x), boom raised by `boom`.
fn excavator_arm(boom: f32) -> MeshData {
    let z = Vec3::new(0.0, 0.0, 1.0);
    let pivot = Vec3::new(0.7, 1.1, 0.4);
    let boom_len = 2.6;
    let stick_angle = boom - 1.9;
    let stick_len = 1.7;
    let elbow = pivot + Vec3::new(boom_len, 0.0, 0.0).rotate(z, boom);
    let wrist = elbow + Vec3::new(stick_len, 0.0, 0.0).rotate(z, stick_angle);
    let mut m = MeshData::default();
    let beam = |m: &mut MeshData, at: Vec3, len: f32, half: f32, angle: f32| {
        let mut b = MeshData::default();
        b.cuboid(
            Vec3::new(-0.1, -half, -0.15),
            Vec3::new(len + 0.1, half, 0.15),
        );
        b.transform(|p| p.rotate(z, angle) + at);
        m.append(&b);
    };
    beam(&mut m, pivot, boom_len, 0.18, boom);
    beam(&mut m, elbow, stick_len, 0.13, stick_angle);
    let mut bucket = MeshData::default();
    bucket.cuboid(Vec3::new(-0.1, -0.5, -0.35), Vec3::new(0.45, 0.0, 0.35));
    bucket.transform(|p| p.rotate(z, stick_angle + 1.2) + wrist);
    m.append(&bucket);
    m
}

/// Deterministic uniform random in [0, 1) for item `i`, draw `k`.
fn unit_random(seed: u32, i: u32, k: u32) -> f32 {
    (hash_words(&[seed, i, k]) >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wings_move_and_body_does_not() {
        let desc = GeneratorDesc::Butterfly {
            position: Vec3::new(0.0, 1.0, 0.0),
            heading_deg: 30.0,
            pitch_deg: -60.0,
            size: 0.5,
            flap_degrees: [-20.0, 60.0],
            wing_material: "w".into(),
            body_material: "b".into(),
        };
        let parts = generate(&desc).unwrap();
        let Part::Mesh(wings, _) = &parts[0] else {
            panic!("wings are a mesh")
        };
        let Part::Mesh(body, _) = &parts[1] else {
            panic!("body is a mesh")
        };
        assert!(wings.validate().is_ok());
        let moved = wings
            .positions
            .iter()
            .zip(&wings.positions_end)
            .filter(|(a, b)| (**a - **b).length() > 1e-3)
            .count();
        assert!(moved > wings.positions.len() / 2);
        assert_eq!(body.positions, body.positions_end);
    }

    #[test]
    fn leaf_count_is_bounded() {
        let desc = GeneratorDesc::Leaves {
            seed: 1,
            count: MAX_LEAVES + 1,
            min: Vec3::ZERO,
            max: Vec3::splat(1.0),
            length: [0.1, 0.2],
            facing: Vec3::new(0.0, 0.0, 1.0),
            materials: vec!["m".into()],
        };
        assert!(generate(&desc).is_err());
    }
}
