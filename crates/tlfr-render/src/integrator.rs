//! Shading of one camera sample: trace, shade once at the hit, fill the sample's slopes.
//!
//! Sample dimensions (Owen-scrambled Sobol, one pattern per pixel): 0, 1 pixel position,
//! 2, 3 lens (mapped to the unit disk), 4 time, 5, 6 point on the area light.

use crate::camera::RenderCamera;
use crate::light::RectLight;
use crate::math::{Ray, Vec3};
use crate::scene::Scene;
use tlfr_core::sampling::{
    bits_to_unit, hash_words, owen_scramble, pixel_coordinate, sobol_bits, square_to_disk,
};
use tlfr_core::Sample;

/// Depth given to samples whose ray leaves the scene: far, but finite for every reader.
pub const BACKGROUND_DEPTH: f32 = 1.0e4;

/// Number of extra-channel values per sample (albedo, normal, direct, indirect).
pub const EXTRA_VALUES: usize = 12;

/// Names and component counts of the extra channels, in the order their values are stored.
pub const EXTRA_CHANNELS: [(&str, u32); 4] = [
    (tlfr_core::sample::channel_names::ALBEDO, 3),
    (tlfr_core::sample::channel_names::NORMAL, 3),
    (tlfr_core::sample::channel_names::DIRECT, 3),
    (tlfr_core::sample::channel_names::INDIRECT, 3),
];

/// The per-pixel sampling pattern seed.
pub fn pixel_seed(px: u32, py: u32, global_seed: u32) -> u32 {
    hash_words(&[px, py, global_seed])
}

/// A camera sample's position in the 5D domain plus its light-sample point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SamplePoint {
    /// Pixel x with sub-pixel offset.
    pub x: f32,
    /// Pixel y with sub-pixel offset.
    pub y: f32,
    /// Lens u on the unit disk.
    pub u: f32,
    /// Lens v on the unit disk.
    pub v: f32,
    /// Shutter time.
    pub t: f32,
    /// Unit-square point on the area light.
    pub light: (f32, f32),
}

impl SamplePoint {
    /// A sample record at this point, with everything the hit determines still zero.
    pub fn record(&self) -> Sample {
        Sample {
            x: self.x,
            y: self.y,
            u: self.u,
            v: self.v,
            t: self.t,
            ..Default::default()
        }
    }
}

/// How the renderer places a pixel's samples in the 5D domain (and on the light).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sampler {
    /// Owen-scrambled Sobol, one pattern per pixel: stratified in every dimension and every
    /// projection (the default).
    #[default]
    Sobol,
    /// Independent uniform random numbers in every dimension: no stratification at all, as
    /// a renderer's independent sampler gives (Mitsuba's `independent`, pbrt's `random`).
    Independent,
}

impl Sampler {
    /// The sampler of a name: `sobol` or `independent`.
    pub fn from_name(name: &str) -> Option<Sampler> {
        match name {
            "sobol" => Some(Sampler::Sobol),
            "independent" => Some(Sampler::Independent),
            _ => None,
        }
    }
}

/// Sample `index` of pixel `(px, py)` for `global_seed`, from the Sobol sampler.
///
/// Padded: each 2D sample of the point (pixel position, lens, time, light) is the first two
/// Sobol dimensions, a (0, 2)-sequence, under its own index shuffle and scrambling. Higher
/// Sobol dimensions taken together with the lower ones are correlated at some sample counts
/// (defocus at 1024 spp had 2.5 times the variance of 256 or 4096 spp, per sample); padded
/// pairs are stratified each, and independent of one another.
pub fn sample_point(px: u32, py: u32, index: u32, global_seed: u32) -> SamplePoint {
    let seed = pixel_seed(px, py, global_seed);
    let d = |dim: usize| {
        let pair = (dim / 2) as u32;
        let shuffled = owen_scramble(index, hash_words(&[seed, pair, SHUFFLE_STREAM]));
        let bits = sobol_bits(shuffled, dim % 2);
        bits_to_unit(owen_scramble(bits, hash_words(&[seed, dim as u32])))
    };
    point_of(px, py, d)
}

/// Mixed into the hashes of the padded pairs' index shuffles.
const SHUFFLE_STREAM: u32 = 0x7061_6473;

/// Sample `index` of pixel `(px, py)` for `global_seed`, from `sampler`.
pub fn sample_point_from(
    sampler: Sampler,
    px: u32,
    py: u32,
    index: u32,
    global_seed: u32,
) -> SamplePoint {
    match sampler {
        Sampler::Sobol => sample_point(px, py, index, global_seed),
        Sampler::Independent => {
            let seed = hash_words(&[pixel_seed(px, py, global_seed), index]);
            point_of(px, py, |dim| {
                bits_to_unit(hash_words(&[seed, dim as u32, INDEPENDENT_STREAM]))
            })
        }
    }
}

/// Mixed into the independent sampler's hashes, so that its numbers share nothing with the
/// Sobol pattern's scrambling seeds.
const INDEPENDENT_STREAM: u32 = 0x696e_6470;

/// The sample point of pixel `(px, py)` whose seven unit coordinates are `d(0..7)`.
fn point_of(px: u32, py: u32, d: impl Fn(usize) -> f32) -> SamplePoint {
    let (u, v) = square_to_disk(d(2), d(3));
    SamplePoint {
        x: pixel_coordinate(px, d(0)),
        y: pixel_coordinate(py, d(1)),
        u,
        v,
        t: d(4),
        light: (d(5), d(6)),
    }
}

/// Traces and shades the camera sample at `p`; fills `extra` (if given, [`EXTRA_VALUES`]
/// long) with albedo, world normal, unoccluded direct and non-area-light radiance.
///
/// With one light sample, the first shadow ray goes to the camera sample's own light point.
pub fn shade(
    scene: &Scene,
    camera: &RenderCamera,
    p: &SamplePoint,
    extra: Option<&mut [f32]>,
) -> Sample {
    let ray = camera.generate_ray(p.x, p.y, p.u, p.v, p.t);
    let mut out = p.record();
    let Some(hit) = scene.trace(&ray, 0.0) else {
        let far = camera
            .to_camera(ray.origin + ray.dir * (BACKGROUND_DEPTH / ray_depth_rate(camera, &ray)));
        out.w = far.z;
        out.radiance = scene.sky.background.to_array();
        if let Some(e) = extra {
            e.fill(0.0);
            e[9..12].copy_from_slice(&out.radiance);
        }
        return out;
    };
    let surf = scene.surface(&ray, hit);
    let cam_point = camera.to_camera(surf.point);
    out.w = cam_point.z;
    out.motion = motion_vector(scene, camera, hit.prim, hit.b1, hit.b2);
    (out.dwdx, out.dwdy) = depth_gradient(camera, cam_point, camera.to_camera_dir(surf.normal));

    let albedo = scene.albedo(&surf);
    let ambient = albedo.mul_elem(scene.sky.ambient);
    let (direct, lit) = match &scene.light {
        Some(light) => direct_light(scene, light, &surf.point, surf.normal, p),
        None => (Vec3::ZERO, Vec3::ZERO),
    };
    let (direct, lit) = (albedo.mul_elem(direct), albedo.mul_elem(lit));
    out.radiance = (ambient + lit).to_array();
    if let Some(e) = extra {
        e[0..3].copy_from_slice(&albedo.to_array());
        e[3..6].copy_from_slice(&surf.normal.to_array());
        e[6..9].copy_from_slice(&direct.to_array());
        e[9..12].copy_from_slice(&ambient.to_array());
    }
    out
}

/// Direct light at surface point `x` (normal `n`) per unit albedo, estimated with the light's
/// `samples` shadow rays: `(unoccluded, lit)`, both means over the light points.
///
/// The light points are a stratified pattern of `samples` points (Hammersley), shifted
/// modulo 1 by the camera sample's light point, so they stay stratified within each camera
/// sample and across the pixel's samples.
fn direct_light(
    scene: &Scene,
    light: &RectLight,
    x: &Vec3,
    n: Vec3,
    p: &SamplePoint,
) -> (Vec3, Vec3) {
    let count = light.samples.max(1);
    let mut unoccluded = Vec3::ZERO;
    let mut lit = Vec3::ZERO;
    for k in 0..count {
        let a = (k as f32 / count as f32 + p.light.0).fract();
        let b = (bits_to_unit(k.reverse_bits()) + p.light.1).fract();
        let q = light.point(a, b);
        let contribution = light.contribution(*x, n, q);
        if contribution == Vec3::ZERO {
            continue;
        }
        unoccluded = unoccluded + contribution;
        if !shadowed(scene, x, n, q, p.t) {
            lit = lit + contribution;
        }
    }
    let scale = 1.0 / count as f32;
    (unoccluded * scale, lit * scale)
}

/// Camera depth gained per unit of ray parameter.
fn ray_depth_rate(camera: &RenderCamera, ray: &Ray) -> f32 {
    camera.to_camera_dir(ray.dir).z
}

/// Whether the segment from the surface point `p` (normal `n`) to the light point `q` is
/// blocked at time `t`: the shadow ray of the built-in renderer.
pub fn shadowed(scene: &Scene, p: &Vec3, n: Vec3, q: Vec3, t: f32) -> bool {
    let scale = 1.0 + p.x.abs().max(p.y.abs()).max(p.z.abs());
    let origin = *p + n * (1e-4 * scale);
    let ray = Ray {
        origin,
        dir: q - origin,
        time: t,
    };
    scene.occluded(&ray, 0.0, 1.0 - 1e-4)
}

/// The homogeneous pixel-space motion `d/dt (x w, y w, w)` of a surface point, `x, y` its
/// pinhole pixel position. Points move linearly, so this is the t = 1 minus t = 0 position.
pub fn motion_vector(
    scene: &Scene,
    camera: &RenderCamera,
    prim: u32,
    b1: f32,
    b2: f32,
) -> [f32; 3] {
    let at = |t| {
        scene
            .surface_point(prim, b1, b2, t)
            .map(|p| camera.to_camera(p))
    };
    let (Some(c0), Some(c1)) = (at(0.0), at(1.0)) else {
        return [0.0; 3];
    };
    let h0 = homogeneous_pixel(camera, c0);
    let h1 = homogeneous_pixel(camera, c1);
    [h1[0] - h0[0], h1[1] - h0[1], h1[2] - h0[2]]
}

/// `(x w, y w, w)` of a camera-space point, `x, y` its pinhole pixel position (linear in the
/// point, so it can be evaluated behind the camera too).
pub fn homogeneous_pixel(camera: &RenderCamera, c: Vec3) -> [f32; 3] {
    let k = camera.pixels_per_unit();
    let (cx, cy) = camera.project_pinhole(Vec3::new(0.0, 0.0, 1.0));
    [k * c.x + cx * c.z, k * c.y + cy * c.z, c.z]
}

/// Screen-space gradient `(dw/dx, dw/dy)` of the depth of the plane through camera-space
/// point `c` with camera-space normal `n`, seen through the lens centre.
pub fn depth_gradient(camera: &RenderCamera, c: Vec3, n: Vec3) -> (f32, f32) {
    let d = n.dot(c);
    let k = camera.pixels_per_unit();
    let scale = -c.z * c.z / (k * d);
    let (gx, gy) = (n.x * scale, n.y * scale);
    if gx.is_finite() && gy.is_finite() {
        (gx, gy)
    } else {
        (0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_pair_of_dimensions_is_stratified_on_its_own() {
        let points: Vec<SamplePoint> = (0..16).map(|i| sample_point(3, 5, i, 9)).collect();
        // The strata of 16 points in [0, 1), 16 of one dimension or 4 x 4 of a pair.
        let strata = |f: &dyn Fn(&SamplePoint) -> (f32, f32), cells: f32| {
            let mut seen: Vec<(u32, u32)> = points
                .iter()
                .map(f)
                .map(|(a, b)| ((a * cells) as u32, (b * cells) as u32))
                .collect();
            seen.sort_unstable();
            seen.dedup();
            seen.len()
        };
        let pixel = |p: &SamplePoint| (p.x - 3.0, p.y - 5.0);
        let lens = |p: &SamplePoint| (0.5 * (p.u + 1.0), 0.5 * (p.v + 1.0));
        assert_eq!(strata(&|p| (pixel(p).0, 0.0), 16.0), 16);
        assert_eq!(strata(&|p| (0.0, pixel(p).1), 16.0), 16);
        assert_eq!(strata(&pixel, 4.0), 16);
        assert_eq!(strata(&|p| (p.t, 0.0), 16.0), 16);
        assert_eq!(strata(&|p| p.light, 4.0), 16);
        for p in &points {
            assert!(p.u * p.u + p.v * p.v <= 1.0 + 1e-6);
            assert!((0.0..=1.0).contains(&lens(p).0));
        }
        // Each pair has its own shuffle: the pixel's strata and the time's come in another
        // order.
        let order = |f: &dyn Fn(&SamplePoint) -> f32| -> Vec<u32> {
            points.iter().map(|p| (f(p) * 16.0) as u32).collect()
        };
        assert_ne!(order(&|p| pixel(p).0), order(&|p| p.t));
    }

    /// A floor point a quarter in the shadow of a blocker under a square light, seen from above.
    fn penumbra_scene(light_samples: u32) -> Scene {
        let json = format!(
            r#"{{
            "camera": {{"position": [-0.3, 3, 0.01], "look_at": [-0.3, 0, 0], "fov_y_deg": 10,
                       "focus_distance": 3}},
            "light": {{"corner": [-1, 2, -1], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
                      "radiance": [4, 4, 4], "samples": {light_samples}}},
            "sky": {{"ambient": [0, 0, 0], "background": [0, 0, 0]}},
            "materials": [{{"name": "white", "albedo": {{"type": "constant", "color": [1, 1, 1]}}}}],
            "objects": [
                {{"shape": {{"type": "quad", "corner": [-5, 0, 5], "edge_u": [10, 0, 0],
                           "edge_v": [0, 0, -10]}}, "material": "white"}},
                {{"shape": {{"type": "quad", "corner": [0.3, 1.5, 5], "edge_u": [10, 0, 0],
                           "edge_v": [0, 0, -10]}}, "material": "white"}}
            ]
        }}"#
        );
        let desc = crate::scene::parse_scene(&json, std::path::Path::new("penumbra.json")).unwrap();
        Scene::build(&desc, std::path::Path::new(".")).unwrap()
    }

    /// Mean and variance of the radiance of `count` samples of the pixel at the image centre.
    fn centre_pixel_statistics(scene: &Scene, count: u32) -> (f64, f64) {
        let camera = RenderCamera::new(&scene.camera, 16, 16).unwrap();
        let values: Vec<f64> = (0..count)
            .map(|i| {
                let mut p = sample_point(7, 8, i, 3);
                (p.x, p.y) = (7.5, 8.5);
                shade(scene, &camera, &p, None).radiance[0] as f64
            })
            .collect();
        let mean = values.iter().sum::<f64>() / count as f64;
        let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / count as f64;
        (mean, variance)
    }

    #[test]
    fn more_light_samples_estimate_the_same_light_with_less_noise() {
        let (one_mean, one_variance) = centre_pixel_statistics(&penumbra_scene(1), 1024);
        let (many_mean, many_variance) = centre_pixel_statistics(&penumbra_scene(16), 1024);
        assert!(one_variance > 0.0, "the pixel is not in the penumbra");
        assert!(
            (one_mean - many_mean).abs() < 0.05 * one_mean,
            "{one_mean} vs {many_mean}"
        );
        assert!(
            many_variance < one_variance / 8.0,
            "{many_variance} vs {one_variance}"
        );
    }
}
