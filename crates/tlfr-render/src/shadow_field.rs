//! Rendering for soft-shadow reconstruction: camera samples without shadow rays plus the
//! shadow light field of the area light (light-space rays storing the first surface's depth).
//!
//! Camera samples store what the 7D reconstruction shades with: channels `direct` (the
//! unoccluded direct radiance, integrated over the light in closed form, so no ray is traced
//! for it), `indirect` (everything else: here the ambient term), `position` (world-space hit
//! point at mid-shutter), `velocity` (its motion over the shutter), `normal` and `albedo` (the
//! last two also what a denoiser's auxiliary images are made of); their radiance is
//! `indirect + direct`, the image without shadows.
//! The light-space rays leave low-discrepancy points of the light, cross the virtual plane of
//! [`LightProjection::covering`] (fitted to the camera samples' hit points) and record the
//! depth of their first hit, with its motion, as a [`ShadowBuffer`]; their radiance holds the
//! depth moments `(z, z^2, 0)` that the reconstruction filters. Each cell of the plane's grid
//! gets its share of the rays by how many of the camera samples' visibility queries land
//! near it (`rays_per_cell`), and the reconstruction gathers with the radius of the rate
//! those queries meet ([`tlfr_core::recon::light_footprint`]).

use crate::camera::RenderCamera;
use crate::error::RenderError;
use crate::integrator::{depth_gradient, motion_vector, sample_point_from, BACKGROUND_DEPTH};
use crate::light::RectLight;
use crate::math::{Ray, Vec3};
use crate::render::{check_rendered_buffer, prepare, split_channels, RenderOptions};
use crate::scene::Scene;
use rayon::prelude::*;
use tlfr_core::recon::blend::local_means;
use tlfr_core::recon::light_footprint::query_counts;
use tlfr_core::recon::shadow::ShadowReconstructor;
use tlfr_core::sample::channel_names::{ALBEDO, DIRECT, INDIRECT, NORMAL};
use tlfr_core::sampling::{hash_words, pixel_coordinate, sample};
use tlfr_core::shadow::{
    is_lit, AreaLight, LightProjection, ShadowBuffer, ShadowedBuffer, POSITION_CHANNEL,
    VELOCITY_CHANNEL,
};
use tlfr_core::{Sample, SampleBuffer};

/// Depth of light-space rays that leave the scene: beyond every receiver.
pub const MISS_DEPTH: f32 = BACKGROUND_DEPTH;

/// Depth, as a multiple of the virtual plane's, that misses contribute to depth moments:
/// beyond the receivers, without letting a miss dominate a filtered mixture.
const MISS_MOMENT_SCALE: f32 = 8.0;

/// The "radiance" of a light-space sample: its depth moments `(z, z^2, 0)`.
fn depth_moments(z: f32) -> [f32; 3] {
    [z, z * z, 0.0]
}

/// Camera-sample channels: direct, indirect, position, normal, velocity, albedo, 3
/// components each.
pub const SHADOWED_CHANNELS: [(&str, u32); 6] = [
    (DIRECT, 3),
    (INDIRECT, 3),
    (POSITION_CHANNEL, 3),
    (NORMAL, 3),
    (VELOCITY_CHANNEL, 3),
    (ALBEDO, 3),
];

/// Values of the [`SHADOWED_CHANNELS`] of one sample.
const CHANNEL_VALUES: usize = 18;

/// Resolution and rate of the shadow light field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShadowOptions {
    /// Grid width on the virtual plane.
    pub width: u32,
    /// Grid height on the virtual plane.
    pub height: u32,
    /// Light-space rays per grid pixel on average; each cell gets its share by where the
    /// camera samples look the light field up (see the module's documentation).
    pub spp: u32,
}

/// Rays a render traced: camera rays plus light-space (or shadow) rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RayCount {
    /// Camera rays.
    pub camera: u64,
    /// Light-space rays (7D) or shadow rays (brute force).
    pub light: u64,
}

/// One camera sample's record and its [`SHADOWED_CHANNELS`] values.
fn camera_sample(
    scene: &Scene,
    light: &RectLight,
    camera: &RenderCamera,
    (x, y, index): (u32, u32, u32),
    options: &RenderOptions,
) -> (Sample, [f32; CHANNEL_VALUES]) {
    let p = sample_point_from(options.sampler, x, y, index, options.seed);
    let ray = camera.generate_ray(p.x, p.y, p.u, p.v, p.t);
    let mut out = p.record();
    let mut extra = [0.0f32; CHANNEL_VALUES];
    let Some(hit) = scene.trace(&ray, 0.0) else {
        let rate = camera.to_camera_dir(ray.dir).z;
        out.w = camera
            .to_camera(ray.origin + ray.dir * (BACKGROUND_DEPTH / rate))
            .z;
        out.radiance = scene.sky.background.to_array();
        extra[3..6].copy_from_slice(&out.radiance);
        // A far point along the ray keeps the position channel finite and meaningful.
        extra[6..9].copy_from_slice(&(ray.origin + ray.dir * (BACKGROUND_DEPTH / rate)).to_array());
        return (out, extra);
    };
    let surf = scene.surface(&ray, hit);
    let cam_point = camera.to_camera(surf.point);
    out.w = cam_point.z;
    out.motion = motion_vector(scene, camera, hit.prim, hit.b1, hit.b2);
    (out.dwdx, out.dwdy) = depth_gradient(camera, cam_point, camera.to_camera_dir(surf.normal));
    let albedo = scene.albedo(&surf);
    let indirect = albedo.mul_elem(scene.sky.ambient);
    let direct = albedo.mul_elem(unoccluded_direct(
        &area_light(light),
        light.radiance,
        surf.point,
        surf.normal,
    ));
    out.radiance = (indirect + direct).to_array();
    extra[0..3].copy_from_slice(&direct.to_array());
    extra[3..6].copy_from_slice(&indirect.to_array());
    let at = |time| scene.surface_point(hit.prim, hit.b1, hit.b2, time);
    let (mid, velocity) = match (at(0.0), at(0.5), at(1.0)) {
        (Some(p0), Some(mid), Some(p1)) => (mid, p1 - p0),
        _ => (surf.point, Vec3::ZERO),
    };
    extra[6..9].copy_from_slice(&mid.to_array());
    extra[9..12].copy_from_slice(&surf.normal.to_array());
    extra[12..15].copy_from_slice(&velocity.to_array());
    extra[15..18].copy_from_slice(&albedo.to_array());
    (out, extra)
}

/// The light's unoccluded contribution at `p` (normal `n`): radiance times the exact
/// cosine-weighted solid angle of the light over pi (no ray is traced, no noise).
fn unoccluded_direct(light: &AreaLight, radiance: Vec3, p: Vec3, n: Vec3) -> Vec3 {
    let f = |v: Vec3| v.to_array().map(|x| x as f64);
    let (hu, hv) = light.half_edges();
    let solid = light.mean_geometry(f(p), f(n)) * 4.0 * hu * hv;
    radiance * (solid / std::f64::consts::PI) as f32
}

fn area_light(light: &RectLight) -> AreaLight {
    let f = |v: Vec3| v.to_array().map(|x| x as f64);
    AreaLight {
        corner: f(light.corner),
        edge_u: f(light.edge_u),
        edge_v: f(light.edge_v),
        radiance: f(light.radiance),
    }
}

/// One light-space sample: the ray from light point (u, v) through grid position (x, y).
fn light_sample(
    scene: &Scene,
    projection: &LightProjection,
    cell: (u32, u32),
    index: u32,
    seed: u32,
) -> Sample {
    let pattern = hash_words(&[cell.0, cell.1, seed, 0x5ade]);
    let d = |dim| sample(index, dim, pattern);
    let (x, y) = (
        pixel_coordinate(cell.0, d(0)),
        pixel_coordinate(cell.1, d(1)),
    );
    let (u, v) = (2.0 * d(2) - 1.0, 2.0 * d(3) - 1.0);
    let t = d(4);
    let origin = projection.light.point(u as f64, v as f64);
    let target = projection.plane_point(x as f64, y as f64);
    let to_vec = |p: [f64; 3]| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
    let ray = Ray {
        origin: to_vec(origin),
        dir: to_vec(target) - to_vec(origin),
        time: t,
    };
    let mut out = Sample {
        x,
        y,
        u,
        v,
        t,
        w: MISS_DEPTH,
        radiance: depth_moments(MISS_MOMENT_SCALE * projection.plane_depth as f32),
        ..Default::default()
    };
    let Some(hit) = scene.trace(&ray, 1e-4) else {
        return out;
    };
    let at = |time| {
        scene
            .surface_point(hit.prim, hit.b1, hit.b2, time)
            .map(|p| projection.homogeneous(p.to_array().map(|c| c as f64)))
    };
    let point = ray.origin + ray.dir * hit.s;
    let z = projection.to_light(point.to_array().map(|c| c as f64)).z as f32;
    if !(z > 0.0 && z.is_finite()) {
        return out;
    }
    out.w = z;
    out.radiance = depth_moments(z);
    if let (Some(h0), Some(h1)) = (at(0.0), at(1.0)) {
        let motion = [0, 1, 2].map(|i| (h1[i] - h0[i]) as f32);
        if motion.iter().all(|m| m.is_finite()) {
            out.motion = motion;
        }
    }
    out
}

/// Renders the camera samples (no shadow rays) and the shadow light field of the scene's
/// area light. `progress` receives the number of rays finished, in increments.
pub fn render_shadowed(
    scene: &Scene,
    options: &RenderOptions,
    shadow: &ShadowOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(ShadowedBuffer, RayCount), RenderError> {
    let light = scene
        .light
        .ok_or_else(|| RenderError::Invalid("the scene has no area light to shadow".into()))?;
    if options.spp == 0 || shadow.spp == 0 || shadow.width == 0 || shadow.height == 0 {
        return Err(RenderError::Invalid(format!(
            "cannot render {} camera samples per pixel and a {}x{} shadow light field at {} \
             rays per pixel",
            options.spp, shadow.width, shadow.height, shadow.spp
        )));
    }
    area_light(&light).validate().map_err(|e| {
        RenderError::Invalid(format!(
            "the scene's light cannot cast a shadow light field: {e}"
        ))
    })?;
    let (camera, options) = &prepare(scene, options)?;
    let rows: Vec<(Vec<Sample>, Vec<[f32; CHANNEL_VALUES]>)> = (0..options.height)
        .into_par_iter()
        .map(|y| {
            let row: (Vec<Sample>, Vec<[f32; CHANNEL_VALUES]>) = (0..options.width)
                .flat_map(|x| (0..options.spp).map(move |i| (x, i)))
                .map(|(x, i)| camera_sample(scene, &light, camera, (x, y, i), options))
                .unzip();
            progress(row.0.len() as u64);
            row
        })
        .collect();
    let mut buffer = SampleBuffer::new(options.width, options.height, camera.core_camera());
    let mut extra = Vec::new();
    for (samples, values) in rows {
        buffer.samples.extend(samples);
        extra.extend(values);
    }
    buffer.channels = split_channels(&SHADOWED_CHANNELS, extra.as_flattened());
    check_rendered_buffer(&buffer)?;
    let projection = fit_projection(&light, &buffer, shadow)?;
    let cell_rays = rays_per_cell(&projection, &buffer, shadow);
    let rays_of = |x: u32, y: u32| cell_rays[y as usize * shadow.width as usize + x as usize];
    let light_rows: Vec<Vec<Sample>> = (0..shadow.height)
        .into_par_iter()
        .map(|y| {
            let row: Vec<Sample> = (0..shadow.width)
                .flat_map(|x| (0..rays_of(x, y)).map(move |i| (x, i)))
                .map(|(x, i)| light_sample(scene, &projection, (x, y), i, options.seed))
                .collect();
            progress(row.len() as u64);
            row
        })
        .collect();
    let mut light_samples = SampleBuffer::new(shadow.width, shadow.height, projection.camera());
    light_samples.samples = light_rows.into_iter().flatten().collect();
    check_rendered_buffer(&light_samples)?;
    let rays = RayCount {
        camera: buffer.len() as u64,
        light: light_samples.len() as u64,
    };
    let shadowed = ShadowedBuffer {
        camera: buffer,
        shadow: ShadowBuffer {
            projection,
            samples: light_samples,
        },
    };
    shadowed.shadow.validate().map_err(|e| {
        RenderError::Invalid(format!(
            "the scene gives an unusable shadow light field: {e}"
        ))
    })?;
    Ok((shadowed, rays))
}

/// Least ray density of a cell, relative to the mean density of the queries, before the
/// exponent: cells no query lands in keep some rays, for the occluders beside the queried
/// cells and for the queries of filtered positions, which stray a little.
const MIN_RELATIVE_DENSITY: f64 = 0.25;

/// Half-width in cells of the square window over which the query counts are averaged
/// before the rays follow them.
const QUERY_SMOOTHING: usize = 1;

/// Light-space rays of each cell of the shadow grid (row-major): `shadow.spp` per cell on
/// average, in proportion to the square root of the density of the camera samples'
/// visibility queries ([`query_counts`], averaged over [`QUERY_SMOOTHING`] cells around),
/// the density floored at [`MIN_RELATIVE_DENSITY`] of its mean; so that receivers near the
/// camera, which fill much of the image and few of the light's cells, get more of them. The
/// square root was chosen on `shadows` among the exponents 0.5, 0.75 and 1 (docs/QUALITY.md,
/// "Soft shadows"). The total is exactly `shadow.spp` times the cells; a grid no query
/// lands on gets `shadow.spp` rays per cell.
fn rays_per_cell(
    projection: &LightProjection,
    camera: &SampleBuffer,
    shadow: &ShadowOptions,
) -> Vec<u32> {
    let (width, height) = (shadow.width as usize, shadow.height as usize);
    let queries: Vec<f32> = query_counts(projection, camera, shadow.width, shadow.height)
        .iter()
        .map(|&q| q as f32)
        .collect();
    let density = local_means(&queries, width, height, QUERY_SMOOTHING);
    let mean = density.iter().map(|&d| d as f64).sum::<f64>() / density.len() as f64;
    if mean <= 0.0 {
        return vec![shadow.spp; density.len()];
    }
    let weights: Vec<f64> = density
        .iter()
        .map(|&d| (d as f64 / mean).max(MIN_RELATIVE_DENSITY).sqrt())
        .collect();
    apportion(&weights, shadow.spp as u64 * density.len() as u64)
}

/// `total` split in proportion to `weights` (all positive): each share is the difference of
/// the rounded running sums, so that the shares add up to `total` exactly (shares beyond
/// `u32::MAX`, a grid of billions of rays in one cell, saturate).
fn apportion(weights: &[f64], total: u64) -> Vec<u32> {
    let scale = total as f64 / weights.iter().sum::<f64>();
    let mut running = 0.0;
    let mut given = 0u64;
    let mut shares: Vec<u32> = weights
        .iter()
        .map(|w| {
            running += w * scale;
            let upto = ((running + 0.5) as u64).min(total);
            let share = upto - given;
            given = upto;
            u32::try_from(share).unwrap_or(u32::MAX)
        })
        .collect();
    if let Some(last) = shares.last_mut() {
        *last = last.saturating_add(u32::try_from(total - given).unwrap_or(u32::MAX));
    }
    shares
}

/// How the visibility that a 7D reconstruction finds compares with traced shadow rays (see
/// [`visibility_agreement`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct VisibilityAgreement {
    /// Pairs of a camera sample and a light point facing it that were tested.
    pub tests: u32,
    /// Of those, the pairs whose shadow ray is blocked.
    pub shadowed: u32,
    /// Blocked pairs that the reconstruction finds lit (lit fraction above one half).
    pub wrongly_lit: u32,
    /// Unblocked pairs that the reconstruction finds shadowed.
    pub wrongly_shadowed: u32,
}

/// Compares the visibility that [`ShadowReconstructor::visibility`] reconstructs from
/// `shadowed`'s light field with shadow rays traced in `scene` (the scene it was rendered
/// from): for every `step`-th camera sample with unoccluded direct light, at the sample's own hit
/// point, mid-shutter, towards one light point facing it. A measurement of the light side
/// alone, free of the camera side's filtering.
pub fn visibility_agreement(
    scene: &Scene,
    shadowed: &ShadowedBuffer,
    step: usize,
) -> Result<VisibilityAgreement, RenderError> {
    let light = scene
        .light
        .ok_or_else(|| RenderError::Invalid("the scene has no area light to shadow".into()))?;
    let reconstructor = ShadowReconstructor::new(shadowed)?;
    let camera = &shadowed.camera;
    let channel = |name| {
        camera
            .channel(name)
            .ok_or_else(|| RenderError::Invalid(format!("the samples have no `{name}` channel")))
    };
    let (position, direct, normal) = (
        channel(POSITION_CHANNEL)?,
        channel(DIRECT)?,
        channel(NORMAL)?,
    );
    let vec3 = |v: &[f32]| Vec3::new(v[0], v[1], v[2]);
    let mut scratch = Default::default();
    let mut agreement = VisibilityAgreement::default();
    for i in (0..camera.len()).step_by(step.max(1)) {
        if !is_lit(direct.get(i)) {
            continue;
        }
        let (a, b) = (sample(i as u32, 0, 99), sample(i as u32, 1, 99));
        let (p, n, q) = (
            vec3(position.get(i)),
            vec3(normal.get(i)),
            light.point(a, b),
        );
        if light.contribution(p, n, q).x <= 0.0 {
            continue;
        }
        let blocked = crate::integrator::shadowed(scene, &p, n, q, 0.5);
        let lit = reconstructor.visibility(
            p.to_array(),
            2.0 * a - 1.0,
            2.0 * b - 1.0,
            0.5,
            &mut scratch,
        ) > 0.5;
        agreement.tests += 1;
        agreement.shadowed += blocked as u32;
        agreement.wrongly_lit += (lit && blocked) as u32;
        agreement.wrongly_shadowed += (!lit && !blocked) as u32;
    }
    Ok(agreement)
}

/// The light projection covering the lit camera hit points.
fn fit_projection(
    light: &RectLight,
    buffer: &SampleBuffer,
    shadow: &ShadowOptions,
) -> Result<LightProjection, RenderError> {
    let direct = buffer.channel(DIRECT).map(|c| &c.data[..]).unwrap_or(&[]);
    let position = buffer
        .channel(POSITION_CHANNEL)
        .map(|c| &c.data[..])
        .unwrap_or(&[]);
    let receivers: Vec<[f64; 3]> = direct
        .chunks_exact(3)
        .zip(position.chunks_exact(3))
        .filter(|(d, _)| is_lit(d))
        .map(|(_, p)| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    LightProjection::covering(&area_light(light), &receivers, shadow.width, shadow.height)
        .ok_or_else(|| RenderError::Invalid("no camera sample is lit by the area light".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apportion_splits_exactly_and_in_proportion() {
        let shares = apportion(&[1.0, 3.0, 0.5, 0.5], 100);
        assert_eq!(shares, vec![20, 60, 10, 10]);
        let uneven = apportion(&[1.0; 7], 10);
        assert_eq!(uneven.iter().sum::<u32>(), 10);
        assert!(uneven.iter().all(|&s| s == 1 || s == 2), "{uneven:?}");
    }

    /// Camera samples at `points`, lit, with the `direct` and `position` channels.
    fn lit_samples(points: &[[f32; 3]]) -> SampleBuffer {
        let mut buffer = SampleBuffer::new(8, 8, tlfr_core::camera::Camera::default());
        buffer.samples = vec![Sample::default(); points.len()];
        let channel = |name: &str, data: Vec<f32>| tlfr_core::sample::Channel {
            name: name.into(),
            components: 3,
            data,
        };
        buffer.channels = vec![
            channel(DIRECT, vec![1.0; 3 * points.len()]),
            channel(POSITION_CHANNEL, points.iter().flatten().copied().collect()),
        ];
        buffer
    }

    #[test]
    fn rays_gather_where_the_queries_land_and_keep_their_total() {
        let light = AreaLight {
            corner: [-1.0, 4.0, -0.5],
            edge_u: [2.0, 0.0, 0.0],
            edge_v: [0.0, 0.0, 1.0],
            radiance: [5.0; 3],
        };
        let receivers = [[-3.0, 0.0, -3.0], [3.0, 0.0, 3.0]];
        let projection = LightProjection::covering(&light, &receivers, 32, 32).unwrap();
        let shadow = ShadowOptions {
            width: 32,
            height: 32,
            spp: 4,
        };
        let camera = lit_samples(&[[0.5, 0.0, 0.5]; 16]);
        let rays = rays_per_cell(&projection, &camera, &shadow);
        assert_eq!(rays.iter().map(|&r| r as u64).sum::<u64>(), 4 * 32 * 32);
        let queries = query_counts(&projection, &camera, 32, 32);
        let (most, _) = queries.iter().enumerate().max_by_key(|(_, &q)| q).unwrap();
        let far = rays[0].max(rays[32 * 32 - 1]);
        assert!(
            rays[most] > 4 * far && far >= 1,
            "{} against {far}",
            rays[most]
        );
        // Nothing lit: every cell gets the mean.
        let unlit = SampleBuffer::new(8, 8, tlfr_core::camera::Camera::default());
        assert_eq!(
            rays_per_cell(&projection, &unlit, &shadow),
            vec![4; 32 * 32]
        );
    }
}
