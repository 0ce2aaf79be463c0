//! Scene description files (JSON) and the built scene the integrator traces.

use crate::bvh::Bvh;
use crate::camera::CameraDesc;
use crate::error::RenderError;
use crate::generators::{self, GeneratorDesc};
use crate::geometry::{Aabb, MeshData, PrimHit, Sphere, Triangle};
use crate::light::{RectLight, Sky};
use crate::material::{Material, MaterialDesc};
use crate::math::{Ray, Vec3};
use crate::texture::Texture;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Most triangles a scene may hold, so a bad file cannot exhaust memory.
pub const MAX_TRIANGLES: usize = 8_000_000;

/// A whole scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDesc {
    /// The camera (static over the shutter).
    pub camera: CameraDesc,
    /// The area light, if any.
    #[serde(default)]
    pub light: Option<RectLight>,
    /// Ambient and background light.
    #[serde(default)]
    pub sky: Sky,
    /// Materials, referred to by name.
    pub materials: Vec<MaterialDesc>,
    /// The objects.
    pub objects: Vec<ObjectDesc>,
}

/// One object: a shape, its material and its motion over the shutter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectDesc {
    /// The geometry at t = 0 (and, for generators, its own motion).
    pub shape: ShapeDesc,
    /// Material name; generators name their materials themselves.
    #[serde(default)]
    pub material: Option<String>,
    /// Rigid motion from t = 0 to t = 1, applied on top of any motion the shape has.
    #[serde(default)]
    pub motion: Option<MotionDesc>,
}

/// Geometry of an object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeDesc {
    /// A sphere (texture coordinates: longitude, colatitude).
    Sphere {
        /// Centre.
        centre: Vec3,
        /// Radius.
        radius: f32,
    },
    /// An axis-aligned box (texture coordinates in world units along each face).
    Cuboid {
        /// Minimum corner.
        min: Vec3,
        /// Maximum corner.
        max: Vec3,
    },
    /// A parallelogram `corner + a edge_u + b edge_v` (texture coordinates in world units).
    Quad {
        /// One corner.
        corner: Vec3,
        /// First edge.
        edge_u: Vec3,
        /// Second edge.
        edge_v: Vec3,
    },
    /// An inline triangle mesh.
    Mesh {
        /// Vertex positions at t = 0.
        positions: Vec<Vec3>,
        /// Vertex positions at t = 1 (default: same as `positions`).
        #[serde(default)]
        positions_end: Option<Vec<Vec3>>,
        /// Texture coordinates per vertex (default: 0).
        #[serde(default)]
        uvs: Option<Vec<[f32; 2]>>,
        /// Vertex-index triples.
        indices: Vec<[u32; 3]>,
    },
    /// A Wavefront OBJ file, scaled then translated.
    Obj {
        /// Path relative to the scene file.
        path: String,
        /// Uniform scale.
        #[serde(default = "one")]
        scale: f32,
        /// Translation after scaling.
        #[serde(default)]
        translate: Vec3,
    },
    /// A procedural model (see [`GeneratorDesc`]).
    Generator(GeneratorDesc),
}

fn one() -> f32 {
    1.0
}

/// Rigid motion over the shutter: the t = 1 pose is the t = 0 pose rotated about `pivot`,
/// then translated. Vertices move linearly between the poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionDesc {
    /// Translation over the shutter.
    #[serde(default)]
    pub translate: Vec3,
    /// Rotation over the shutter, if any.
    #[serde(default)]
    pub rotate: Option<RotationDesc>,
}

/// A rotation by `degrees` about `axis` through `pivot`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationDesc {
    /// Rotation axis (normalised on use).
    pub axis: Vec3,
    /// Angle in degrees, right-handed about `axis`.
    pub degrees: f32,
    /// A point on the axis.
    #[serde(default)]
    pub pivot: Vec3,
}

impl MotionDesc {
    /// Where the motion takes a t = 0 point at t = 1.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        let rotated = match &self.rotate {
            Some(r) => (p - r.pivot).rotate(r.axis.normalize(), r.degrees.to_radians()) + r.pivot,
            None => p,
        };
        rotated + self.translate
    }

    /// The motion applied `times` times over: the pose after that many shutters.
    pub fn repeated(&self, times: u32) -> MotionDesc {
        let rotate = self.rotate.as_ref().map(|r| RotationDesc {
            degrees: r.degrees * times as f32,
            ..r.clone()
        });
        let mut translate = Vec3::splat(0.0);
        for j in 0..times {
            translate = translate
                + match &self.rotate {
                    Some(r) => self
                        .translate
                        .rotate(r.axis.normalize(), (r.degrees * j as f32).to_radians()),
                    None => self.translate,
                };
        }
        MotionDesc { translate, rotate }
    }
}

/// Where frame `frame` of an animation puts a point that moves from `start` to `end` over
/// one shutter by its own motion (at constant velocity, frame after frame), with its
/// object's rigid motion repeated once per frame on top.
struct FramePoses {
    frame: u32,
    /// The object's motion repeated `frame` times (none in frame 0) and `frame + 1` times.
    start: Option<MotionDesc>,
    end: Option<MotionDesc>,
}

impl FramePoses {
    fn new(motion: Option<&MotionDesc>, frame: u32) -> FramePoses {
        FramePoses {
            frame,
            start: motion.filter(|_| frame > 0).map(|m| m.repeated(frame)),
            end: motion.map(|m| m.repeated(frame + 1)),
        }
    }

    /// The point's positions at the start and end of the frame's shutter.
    fn of(&self, start: Vec3, end: Vec3) -> (Vec3, Vec3) {
        let (mut first, mut last) = (start, end);
        if self.frame > 0 {
            let velocity = end - start;
            first = start + velocity * self.frame as f32;
            last = first + velocity;
        }
        if let Some(m) = &self.start {
            first = m.apply(first);
        }
        if let Some(m) = &self.end {
            last = m.apply(last);
        }
        (first, last)
    }
}

/// A piece of geometry produced from an object description, material still by name.
pub enum Part {
    /// Triangles.
    Mesh(MeshData, String),
    /// A sphere centred at `.0` moving to `.1` with radius `.2`.
    Sphere(Vec3, Vec3, f32, String),
}

/// A scene ready to render: camera description, lights, materials and the primitives in a
/// hierarchy. Primitive index `i` is triangle `i` below [`Scene::triangle_count`], sphere
/// `i - triangle_count` above.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The camera.
    pub camera: CameraDesc,
    /// The area light, if any.
    pub light: Option<RectLight>,
    /// Ambient and background light.
    pub sky: Sky,
    materials: Vec<Material>,
    triangles: Vec<Triangle>,
    spheres: Vec<Sphere>,
    bvh: Bvh,
}

/// Shading information at a ray hit.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    /// The primitive and its surface parameters.
    pub hit: PrimHit,
    /// World-space point.
    pub point: Vec3,
    /// Unit geometric normal, facing the ray origin.
    pub normal: Vec3,
    /// Texture coordinates.
    pub uv: [f32; 2],
    /// Material index.
    pub material: u32,
}

/// Largest number of shadow rays per camera sample a light may ask for.
pub const MAX_LIGHT_SAMPLES: u32 = 256;

impl Scene {
    /// Builds a scene from its description; relative file paths resolve against `base_dir`.
    pub fn build(desc: &SceneDesc, base_dir: &Path) -> Result<Scene, RenderError> {
        Scene::build_frame(desc, base_dir, 0)
    }

    /// Builds frame `frame` of the scene's animation: its shutter is `[frame, frame + 1]` of
    /// the scene's motion. Each object's rigid motion repeats once per frame, and a shape's
    /// own motion (a generator's) goes on at the same velocity; frame 0 is the scene itself.
    pub fn build_frame(
        desc: &SceneDesc,
        base_dir: &Path,
        frame: u32,
    ) -> Result<Scene, RenderError> {
        if let Some(light) = &desc.light {
            if !(1..=MAX_LIGHT_SAMPLES).contains(&light.samples) {
                return Err(RenderError::Invalid(format!(
                    "light: samples must be 1 to {MAX_LIGHT_SAMPLES}, not {}",
                    light.samples
                )));
            }
        }
        let mut materials = Vec::with_capacity(desc.materials.len());
        for m in &desc.materials {
            materials.push(Material {
                albedo: Texture::load(&m.albedo, base_dir)?,
            });
        }
        let material_index = |name: &str| {
            desc.materials
                .iter()
                .position(|m| m.name == name)
                .map(|i| i as u32)
                .ok_or_else(|| RenderError::Invalid(format!("unknown material `{name}`")))
        };
        let mut triangles = Vec::new();
        let mut spheres = Vec::new();
        for (index, object) in desc.objects.iter().enumerate() {
            let parts = object_parts(object, base_dir)
                .map_err(|e| RenderError::Invalid(format!("object {index}: {e}")))?;
            for part in parts {
                match part {
                    Part::Mesh(mut mesh, name) => {
                        let poses = FramePoses::new(object.motion.as_ref(), frame);
                        mesh.move_poses(|start, end| poses.of(start, end));
                        mesh.validate()
                            .map_err(|e| RenderError::Invalid(format!("object {index}: {e}")))?;
                        if triangles.len() + mesh.indices.len() > MAX_TRIANGLES {
                            return Err(RenderError::Invalid(format!(
                                "object {index}: scene exceeds {MAX_TRIANGLES} triangles"
                            )));
                        }
                        triangles.extend(mesh.triangles(material_index(&name)?));
                    }
                    Part::Sphere(centre, centre_end, radius, name) => {
                        let (centre, centre_end) =
                            FramePoses::new(object.motion.as_ref(), frame).of(centre, centre_end);
                        if !(radius > 0.0
                            && radius.is_finite()
                            && centre.is_finite()
                            && centre_end.is_finite())
                        {
                            return Err(RenderError::Invalid(format!(
                                "object {index}: bad sphere"
                            )));
                        }
                        spheres.push(Sphere {
                            centre,
                            centre_end,
                            radius,
                            material: material_index(&name)?,
                        });
                    }
                }
            }
        }
        let bounds: Vec<(Aabb, Aabb)> = triangles
            .iter()
            .map(|t| (t.bounds_at(0.0), t.bounds_at(1.0)))
            .chain(spheres.iter().map(|s| (s.bounds_at(0.0), s.bounds_at(1.0))))
            .collect();
        Ok(Scene {
            camera: desc.camera.clone(),
            light: desc.light,
            sky: desc.sky,
            materials,
            triangles,
            spheres,
            bvh: Bvh::build(&bounds),
        })
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Number of spheres.
    pub fn sphere_count(&self) -> usize {
        self.spheres.len()
    }

    #[inline]
    fn intersect_prim(&self, prim: u32, ray: &Ray, s_min: f32, s_max: f32) -> Option<PrimHit> {
        let i = prim as usize;
        if i < self.triangles.len() {
            self.triangles[i]
                .intersect(ray, s_min, s_max)
                .map(|(s, b1, b2)| PrimHit { s, prim, b1, b2 })
        } else {
            self.spheres[i - self.triangles.len()]
                .intersect(ray, s_min, s_max)
                .map(|s| PrimHit {
                    s,
                    prim,
                    b1: 0.0,
                    b2: 0.0,
                })
        }
    }

    /// The nearest hit with ray parameter in (s_min, infinity); sphere hits carry their
    /// surface parameters in `b1, b2`.
    pub fn trace(&self, ray: &Ray, s_min: f32) -> Option<PrimHit> {
        let mut best: Option<PrimHit> = None;
        self.bvh.traverse(ray, f32::INFINITY, |prim, s_max| {
            if let Some(h) = self.intersect_prim(prim, ray, s_min, *s_max) {
                *s_max = h.s;
                best = Some(h);
            }
            false
        });
        best.map(|mut h| {
            let i = h.prim as usize;
            if i >= self.triangles.len() {
                let sphere = &self.spheres[i - self.triangles.len()];
                (h.b1, h.b2) = sphere.params(ray.origin + ray.dir * h.s, ray.time);
            }
            h
        })
    }

    /// Whether anything blocks the ray between parameters s_min and s_max.
    pub fn occluded(&self, ray: &Ray, s_min: f32, s_max: f32) -> bool {
        let mut blocked = false;
        self.bvh.traverse(ray, s_max, |prim, s| {
            blocked = self.intersect_prim(prim, ray, s_min, *s).is_some();
            blocked
        });
        blocked
    }

    /// World-space position at time `t` of the surface point of `prim` with parameters
    /// (b1, b2), or `None` for an unknown primitive.
    pub fn surface_point(&self, prim: u32, b1: f32, b2: f32, t: f32) -> Option<Vec3> {
        let i = prim as usize;
        if i < self.triangles.len() {
            Some(self.triangles[i].point(b1, b2, t))
        } else {
            self.spheres
                .get(i - self.triangles.len())
                .map(|s| s.point(b1, b2, t))
        }
    }

    /// Shading information for a hit of `ray`.
    pub fn surface(&self, ray: &Ray, hit: PrimHit) -> SurfaceHit {
        let i = hit.prim as usize;
        let (point, normal, uv, material) = if i < self.triangles.len() {
            let tri = &self.triangles[i];
            (
                ray.origin + ray.dir * hit.s,
                tri.normal(ray.time),
                tri.texcoord(hit.b1, hit.b2),
                tri.material,
            )
        } else {
            let s = &self.spheres[i - self.triangles.len()];
            let p = ray.origin + ray.dir * hit.s;
            (
                p,
                (p - s.centre_at(ray.time)).normalize(),
                [hit.b1, hit.b2],
                s.material,
            )
        };
        let normal = if normal.dot(ray.dir) > 0.0 {
            -normal
        } else {
            normal
        };
        SurfaceHit {
            hit,
            point,
            normal,
            uv,
            material,
        }
    }

    /// The albedo of a hit.
    pub fn albedo(&self, hit: &SurfaceHit) -> Vec3 {
        self.materials[hit.material as usize].albedo.eval(hit.uv)
    }
}

fn object_parts(object: &ObjectDesc, base_dir: &Path) -> Result<Vec<Part>, String> {
    let material = || {
        object
            .material
            .clone()
            .ok_or_else(|| "this shape needs a `material`".to_string())
    };
    let mut mesh = MeshData::default();
    match &object.shape {
        ShapeDesc::Sphere { centre, radius } => {
            return Ok(vec![Part::Sphere(*centre, *centre, *radius, material()?)]);
        }
        ShapeDesc::Cuboid { min, max } => mesh.cuboid(*min, *max),
        ShapeDesc::Quad {
            corner,
            edge_u,
            edge_v,
        } => mesh.quad(
            *corner,
            *corner + *edge_u,
            *corner + *edge_u + *edge_v,
            *corner + *edge_v,
        ),
        ShapeDesc::Mesh {
            positions,
            positions_end,
            uvs,
            indices,
        } => {
            mesh.positions = positions.clone();
            mesh.positions_end = positions_end.clone().unwrap_or_else(|| positions.clone());
            mesh.uvs = uvs
                .clone()
                .unwrap_or_else(|| vec![[0.0; 2]; positions.len()]);
            mesh.indices = indices.clone();
        }
        ShapeDesc::Obj {
            path,
            scale,
            translate,
        } => {
            mesh = crate::obj::load_obj(&base_dir.join(path)).map_err(|e| e.to_string())?;
            mesh.transform(|p| p * *scale + *translate);
        }
        ShapeDesc::Generator(g) => return generators::generate(g),
    }
    Ok(vec![Part::Mesh(mesh, material()?)])
}

/// Parses a scene description from JSON text; `path` names the source in errors.
///
/// Every number must fit the 32-bit field it fills: JSON numbers beyond the finite `f32`
/// range would otherwise become infinities in the scene and non-finite samples in the render.
pub fn parse_scene(text: &str, path: &Path) -> Result<SceneDesc, RenderError> {
    let fail = |message: String| RenderError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let desc = serde_json::from_str(text).map_err(|e| fail(e.to_string()))?;
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| fail(e.to_string()))?;
    if let Some((pointer, number)) = number_beyond_f32(&value, &mut String::new()) {
        return Err(fail(format!(
            "the number {number:e} at {pointer} is beyond the range of 32-bit floats \
             (magnitude at most {:e})",
            f32::MAX
        )));
    }
    Ok(desc)
}

/// The first number in `value` whose magnitude exceeds `f32::MAX`, with its JSON pointer
/// (`at` is the pointer of `value` itself).
fn number_beyond_f32(value: &serde_json::Value, at: &mut String) -> Option<(String, f64)> {
    use serde_json::Value;
    let mut child = |key: &dyn std::fmt::Display, item: &Value| {
        let len = at.len();
        at.push_str(&format!("/{key}"));
        let found = number_beyond_f32(item, at);
        at.truncate(len);
        found
    };
    match value {
        Value::Number(n) => n
            .as_f64()
            .filter(|v| v.abs() > f32::MAX as f64)
            .map(|v| (at.clone(), v)),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, item)| child(&i, item)),
        Value::Object(map) => map.iter().find_map(|(key, item)| child(key, item)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"{
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y_deg": 40,
                   "focus_distance": 5},
        "materials": [{"name": "grey", "albedo": {"type": "constant", "color": [0.5, 0.5, 0.5]}}],
        "objects": [
            {"shape": {"type": "sphere", "centre": [0, 0, 0], "radius": 1}, "material": "grey",
             "motion": {"translate": [1, 0, 0]}},
            {"shape": {"type": "quad", "corner": [-5, -5, -2], "edge_u": [10, 0, 0],
                       "edge_v": [0, 10, 0]}, "material": "grey"}
        ]
    }"#;

    #[test]
    fn parses_builds_and_traces() {
        let desc = parse_scene(SMALL, Path::new("small.json")).unwrap();
        let scene = Scene::build(&desc, Path::new(".")).unwrap();
        assert_eq!((scene.triangle_count(), scene.sphere_count()), (2, 1));
        let ray = Ray {
            origin: Vec3::new(1.0, 0.0, 5.0),
            dir: Vec3::new(0.0, 0.0, -1.0),
            time: 1.0,
        };
        let hit = scene.trace(&ray, 0.0).unwrap();
        assert_eq!(hit.prim, 2);
        assert!((hit.s - 4.0).abs() < 1e-4);
        assert!(scene.occluded(&ray, 0.0, 10.0));
        assert!(!scene.occluded(&ray, 0.0, 3.9));
    }

    #[test]
    fn bad_files_name_the_problem() {
        let err = parse_scene("{\"camera\": 3}", Path::new("bad.json")).unwrap_err();
        assert!(err.to_string().starts_with("bad.json:"));
        let unknown = SMALL.replace(
            "\"material\": \"grey\",\n             \"motion\"",
            "\"material\": \"red\", \"motion\"",
        );
        let desc = parse_scene(&unknown, Path::new("s.json")).unwrap();
        let err = Scene::build(&desc, Path::new(".")).unwrap_err().to_string();
        assert!(err.contains("unknown material `red`"), "{err}");
    }

    #[test]
    fn numbers_beyond_f32_are_refused() {
        let huge = SMALL.replace("\"radius\": 1", "\"radius\": 1e39");
        let err = parse_scene(&huge, Path::new("huge.json"))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("huge.json: the number 1e39 at /objects/0/shape/radius is beyond"),
            "{err}"
        );
        let largest = SMALL.replace("\"radius\": 1", "\"radius\": 3.4e38");
        assert!(parse_scene(&largest, Path::new("largest.json")).is_ok());
    }

    #[test]
    fn light_samples_must_be_in_range() {
        let with_samples = |samples: u32| {
            SMALL.replace(
                "\"materials\"",
                &format!(
                    "\"light\": {{\"corner\": [-1, 4, -1], \"edge_u\": [2, 0, 0], \
                     \"edge_v\": [0, 0, 2], \"radiance\": [1, 1, 1], \"samples\": {samples}}},\n\
                     \"materials\""
                ),
            )
        };
        for samples in [0, MAX_LIGHT_SAMPLES + 1] {
            let desc = parse_scene(&with_samples(samples), Path::new("s.json")).unwrap();
            let err = Scene::build(&desc, Path::new(".")).unwrap_err().to_string();
            assert!(err.contains("light: samples must be 1 to 256"), "{err}");
        }
        let desc = parse_scene(&with_samples(8), Path::new("s.json")).unwrap();
        assert_eq!(desc.light.unwrap().samples, 8);
        assert!(Scene::build(&desc, Path::new(".")).is_ok());
    }

    const ANIMATED: &str = r#"{
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y_deg": 40,
                   "focus_distance": 5},
        "materials": [{"name": "grey", "albedo": {"type": "constant", "color": [0.5, 0.5, 0.5]}}],
        "objects": [
            {"shape": {"type": "sphere", "centre": [0, 0, 0], "radius": 0.5},
             "material": "grey",
             "motion": {"translate": [0.3, 0, 0],
                        "rotate": {"axis": [0, 0, 1], "degrees": 20, "pivot": [1, 0, 0]}}},
            {"shape": {"type": "quad", "corner": [-1, -1, -2], "edge_u": [2, 0, 0],
                       "edge_v": [0, 2, 0]}, "material": "grey",
             "motion": {"translate": [0.1, 0, 0.05],
                        "rotate": {"axis": [0, 1, 1], "degrees": 15, "pivot": [0, 1, -2]}}}
        ]
    }"#;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).dot(a - b) < 1e-8
    }

    #[test]
    fn each_frame_starts_where_the_last_one_ended() {
        let desc = parse_scene(ANIMATED, Path::new("animated.json")).unwrap();
        let frames: Vec<Scene> = (0..4)
            .map(|k| Scene::build_frame(&desc, Path::new("."), k).unwrap())
            .collect();
        for pair in frames.windows(2) {
            let (last, next) = (&pair[0], &pair[1]);
            for (a, b) in last.triangles.iter().zip(&next.triangles) {
                let (end, start) = (a.at(1.0), b.at(0.0));
                assert!(close(end.0, start.0) && close(end.1, start.1) && close(end.2, start.2));
            }
            let (a, b) = (last.spheres[0], next.spheres[0]);
            assert!(close(a.centre_end, b.centre), "{a:?} then {b:?}");
        }
        let rigid = frames[2].triangles[0].at(0.0);
        let edge = |t: (Vec3, Vec3, Vec3)| t.1.dot(t.1);
        assert!((edge(rigid) - edge(frames[0].triangles[0].at(0.0))).abs() < 1e-4);
    }

    #[test]
    fn frame_zero_is_the_scene_itself() {
        let desc = parse_scene(ANIMATED, Path::new("animated.json")).unwrap();
        let scene = Scene::build(&desc, Path::new(".")).unwrap();
        let frame = Scene::build_frame(&desc, Path::new("."), 0).unwrap();
        assert_eq!(format!("{scene:?}"), format!("{frame:?}"));
        let sphere = scene.spheres[0];
        assert_eq!(sphere.centre, Vec3::new(0.0, 0.0, 0.0));
        let expected = desc.objects[0]
            .motion
            .as_ref()
            .unwrap()
            .apply(Vec3::new(0.0, 0.0, 0.0));
        assert_eq!(sphere.centre_end, expected);
    }

    #[test]
    fn a_sphere_keeps_its_own_velocity_from_frame_to_frame() {
        let motion = MotionDesc {
            translate: Vec3::new(0.0, 0.0, 1.0),
            rotate: None,
        };
        let (centre, end) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(1.5, 2.0, 3.0));
        let (start2, end2) = FramePoses::new(Some(&motion), 2).of(centre, end);
        assert!(close(start2, Vec3::new(2.0, 2.0, 5.0)), "{start2:?}");
        assert!(close(end2, Vec3::new(2.5, 2.0, 6.0)), "{end2:?}");
        assert_eq!(FramePoses::new(None, 0).of(centre, end), (centre, end));
    }
}
