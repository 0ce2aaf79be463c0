//! Soft shadows (7D) on the GPU: the camera side of each location as in 5D, with the
//! direct light, indirect light, position, normal and velocity filtered over one covering
//! surface, then the light's depth reconstructed at the light-space location, as
//! [`ShadowReconstructor::reconstruct_location`] does.

use crate::recon::{options_valid, tiles, Arrays, GpuSettings, GpuStats, Job};
use crate::{Gpu, GpuError};
use std::time::Instant;
use tlfr_core::image::Image;
use tlfr_core::recon::shadow::{location, ShadowReconstructor, ShadowScratch};
use tlfr_core::recon::ReconstructOptions;
use tlfr_core::shadow::LightProjection;
use tlfr_core::PixelWindow;

/// The light of a soft-shadow reconstruction as the shader reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LightWords {
    /// Centre, the light-space axes (X, Y, normal), corner and edges, each padded to four;
    /// grid scale and origin; lens `(c0, c1)`, four times the area's half edges, 0.
    pub words: [f32; 36],
    /// Whether the camera samples carry a velocity.
    pub velocity: bool,
}

impl LightWords {
    fn new(projection: &LightProjection, velocity: bool) -> LightWords {
        let light = &projection.light;
        let [eu, ev, n] = light.axes();
        let (hu, hv) = light.half_edges();
        let coc = projection.coc();
        let vectors = [
            light.centre(),
            eu,
            ev,
            n,
            light.corner,
            light.edge_u,
            light.edge_v,
        ];
        let mut words = [0.0f32; 36];
        for (i, v) in vectors.iter().enumerate() {
            for (k, &c) in v.iter().enumerate() {
                words[4 * i + k] = c as f32;
            }
        }
        let grid = [
            projection.pixels_per_unit[0],
            projection.pixels_per_unit[1],
            projection.origin[0],
            projection.origin[1],
        ];
        let lens = [coc.c0, coc.c1, 4.0 * hu * hv, 0.0];
        for (k, (&g, &l)) in grid.iter().zip(&lens).enumerate() {
            words[28 + k] = g as f32;
            words[32 + k] = l as f32;
        }
        LightWords { words, velocity }
    }
}

impl Gpu {
    /// Reconstructs the soft-shadowed image of `shadow` as
    /// [`ShadowReconstructor::reconstruct`] does, on this GPU.
    pub fn reconstruct_shadowed(
        &self,
        shadow: &ShadowReconstructor,
        options: &ReconstructOptions,
        settings: &GpuSettings,
    ) -> Result<(Image, GpuStats), GpuError> {
        options_valid(options)?;
        let camera = shadow.camera();
        let light = shadow.light();
        let (indirect, position, normal, velocity) = shadow.payloads();
        let pattern = options.pattern();
        let window = shadow.window();
        let constants = camera.constants();
        let mut stats = GpuStats {
            device: self.description(),
            ..Default::default()
        };
        let flatten = Instant::now();
        let light_pattern = tlfr_core::recon::pattern::Pattern {
            at: None,
            ..pattern
        };
        let light_tile = light.tile_work(light.window(), &light_pattern);
        stats.hierarchy_seconds += flatten.elapsed().as_secs_f64();
        let words = LightWords::new(shadow.projection(), velocity.is_some());
        let mut image = Image::new(window.width, window.height);
        for rect in tiles(window, self.tile_pixels(pattern.rps, settings)) {
            let flatten = Instant::now();
            let tile = camera.tile_work(rect, &pattern);
            let extra: Vec<_> = [Some(indirect), Some(position), Some(normal), velocity]
                .into_iter()
                .map(|payload| match payload {
                    Some(p) => camera.payload_tile(p, &tile),
                    // Never read: the shader filters velocity only where there is one.
                    None => camera.payload_tile(indirect, &tile),
                })
                .collect();
            let mut arrays = Arrays::default();
            let camera_source = arrays.push(&tile, constants, &extra);
            let light_source = arrays.push(&light_tile, light.constants(), &[]);
            arrays.finish();
            stats.hierarchy_seconds += flatten.elapsed().as_secs_f64();
            if arrays.bytes().iter().any(|&b| b > self.binding_limit()) {
                return Err(GpuError::TooLarge(format!(
                    "the samples of a {}x{} tile and the shadow light field exceed the \
                     device's largest buffer ({} MiB)",
                    rect.width,
                    rect.height,
                    self.binding_limit() >> 20
                )));
            }
            let job = Job {
                rect,
                pattern,
                max_doublings: constants.max_doublings,
                min_surface: constants.min_surface_samples,
                shadows: Some(words),
            };
            let result = self.run_tile(
                &arrays,
                &camera_source,
                &light_source,
                &job,
                &mut stats,
                |id| cpu_location(shadow, options, rect, id),
            )?;
            let blend = Instant::now();
            for (i, e) in result.estimates.iter().enumerate() {
                let (x, y) = (i as u32 % rect.width, i as u32 / rect.width);
                let at = (rect.y - window.y + y) * window.width + rect.x - window.x + x;
                image.pixels[at as usize] = e.rgb;
            }
            stats.blend_seconds += blend.elapsed().as_secs_f64();
            stats.tiles += 1;
            stats.on_cpu += result.on_cpu.len() as u64;
        }
        stats.queries = window.width as u64 * window.height as u64 * pattern.rps as u64;
        stats.nan_pixels = tlfr_core::recon::ensure_finite(&mut image);
        Ok((image, stats))
    }
}

/// Location `id` of `rect` reconstructed on the CPU.
fn cpu_location(
    shadow: &ShadowReconstructor,
    options: &ReconstructOptions,
    rect: PixelWindow,
    id: u32,
) -> [f32; 3] {
    let (pixel, index) = (id / options.rps, id % options.rps);
    let (px, py) = (rect.x + pixel % rect.width, rect.y + pixel / rect.width);
    let (q, light) = location(px, py, index, options);
    shadow.reconstruct_location(&q, light, &mut ShadowScratch::default())
}
