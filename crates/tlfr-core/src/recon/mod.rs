//! Temporal light field reconstruction: depth of field and motion blur from a sparse sample
//! buffer.
//!
//! Stages, one module each: [`preprocess`] moves every sample to the lens centre and
//! mid-shutter; [`hierarchy`] bounds the samples' trajectories so that [`gather`] finds, for a
//! location (x, y, u, v, t), every sample that reprojects within the gather radius
//! ([`dispersion`]); [`surfaces`] separates the gathered samples into apparent surfaces,
//! [`coverage`] picks the front-most surface covering the location and [`filter`] averages its
//! samples ([`location`] chains these for one location); [`pattern`] places the locations of
//! each pixel, [`dense`] averages them per pixel, in parallel on the current rayon pool, and
//! [`blend`] combines the result with box integration. [`features`] reconstructs the samples'
//! albedo, normal and depth over the surfaces the colour comes from.

pub mod blend;
pub mod coverage;
pub mod dense;
pub mod dispersion;
pub mod features;
pub mod filter;
pub mod gather;
pub mod hierarchy;
pub mod lens_integral;
pub mod light_footprint;
pub mod location;
pub mod pattern;
pub mod preprocess;
pub mod shading_noise;
pub mod shadow;
pub mod sharp;
pub mod surfaces;
pub mod work;

use crate::box_filter::{box_moments, BoxMoment};
use crate::camera::CocCoefficients;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::image::Image;
use crate::sample::SampleBuffer;
use dense::{DenseScratch, Grouping, BLOCK};
use gather::Location;
use hierarchy::Hierarchy;
use location::{Context, Counters, Covering, Params, Scratch};
use pattern::Pattern;
use preprocess::{clamp_radiance, coc_limit, Dropped, Prepared, MAX_RADIANCE};
use rayon::prelude::*;
use sharp::FlatSharp;
use sharp::SharpIndex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;
use surfaces::Neighbourhood;
use work::{Constants, Estimate, TileWork};

/// Largest number of reconstruction locations per pixel accepted.
pub const MAX_RPS: u32 = 1 << 16;

/// Options of a dense reconstruction.
#[derive(Clone, Debug, PartialEq)]
pub struct ReconstructOptions {
    /// Reconstruction locations per pixel.
    pub rps: u32,
    /// `Some((u, v, t))`: a sharp pinhole image at one lens point and time (only x and y vary).
    pub at: Option<[f32; 3]>,
    /// Seed of the per-pixel scrambling of the locations.
    pub seed: u32,
    /// Combine each pixel with box integration of its own samples ([`blend`]: blended by
    /// inverse-variance weights, then corrected by the local bias box reveals); never with
    /// `at`, whose image box integration does not estimate.
    pub blend_with_box: bool,
    /// Integrate the pixels that see one still surface far out of focus over its circle of
    /// confusion from all of its samples, and blend them towards that integral by the two
    /// estimates' errors ([`lens_integral`]); never with `at`, whose image sees one lens
    /// point, nor in the soft-shadow reconstruction, whose samples' shading is noisy.
    pub lens_integral: bool,
}

impl ReconstructOptions {
    /// Where the locations of each pixel lie.
    pub fn pattern(&self) -> Pattern {
        Pattern {
            rps: self.rps,
            at: self.at,
            seed: self.seed,
        }
    }

    /// Whether the image is combined with box integration: asked for, and not a pinhole
    /// image at one lens point and time.
    pub fn blends(&self) -> bool {
        self.blend_with_box && self.at.is_none()
    }

    /// Whether pixels are blended towards their lens integral: asked for, and not a pinhole
    /// image at one lens point and time.
    pub fn integrates_lens(&self) -> bool {
        self.lens_integral && self.at.is_none()
    }
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions {
            rps: 128,
            at: None,
            seed: 0,
            blend_with_box: true,
            lens_integral: true,
        }
    }
}

/// What a reconstruction did and how long it took.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReconstructStats {
    /// Locations reconstructed.
    pub queries: u64,
    /// Samples dropped because they are behind the camera over the whole shutter.
    pub dropped_behind_camera: u64,
    /// Samples dropped because their circle of confusion exceeds the image's limit
    /// ([`preprocess::coc_limit`]) or their position cannot be represented.
    pub dropped_out_of_range: u64,
    /// Samples whose radiance was clamped to [`MAX_RADIANCE`] in magnitude.
    pub clamped_radiance: u64,
    /// Seconds spent pre-processing the samples and building the hierarchy.
    pub hierarchy_seconds: f64,
    /// Seconds spent reconstructing the locations.
    pub reconstruct_seconds: f64,
    /// Samples per pixel assumed (mean, rounded up to a power of two).
    pub nominal_spp: u32,
    /// Base gather radius in pixels.
    pub radius: f32,
    /// Samples whose trajectories could not be bounded (scanned by every gather).
    pub unbounded_samples: u64,
    /// Bytes held by the hierarchy, the pre-processed samples and the per-pixel box estimates.
    pub hierarchy_bytes: u64,
    /// Gathers repeated at a doubled radius.
    pub regathers: u64,
    /// Candidates reprojected by candidate-list gathers.
    pub candidates: u64,
    /// Samples gathered at the base radius.
    pub hits: u64,
    /// Locations no surface covered.
    pub uncovered: u64,
    /// Locations with no sample within the largest radius.
    pub empty: u64,
    /// Pixels that came out not a number and were made black ([`ensure_finite`]): none from
    /// valid input, so any is a fault worth reporting.
    #[serde(default)]
    pub nan_pixels: u64,
}

impl ReconstructStats {
    fn add_counters(&mut self, c: &Counters) {
        self.queries += c.queries;
        self.regathers += c.regathers;
        self.candidates += c.candidates;
        self.hits += c.hits;
        self.uncovered += c.uncovered;
        self.empty += c.empty;
    }
}

/// What the reconstruction of a part of a buffer takes from the whole buffer, so that it
/// computes exactly what the reconstruction of the whole computes for the part's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct WholeBuffer {
    /// The whole buffer's samples per pixel ([`dispersion::nominal_spp`]).
    pub nominal_spp: u32,
    /// The grouping of each block of the part's window, from the whole buffer's samples
    /// ([`dense::block_groupings`] over the whole window).
    pub groupings: Vec<Grouping>,
}

/// A per-sample quantity other than the radiance, in a [`Reconstructor`]'s sample order, with
/// its own index of sharp samples: several quantities filtered over one gather.
pub struct Payload {
    values: Vec<[f32; 3]>,
    sharp: SharpIndex,
}

/// A sample buffer prepared for reconstruction: pre-processed samples in their hierarchy.
pub struct Reconstructor {
    hierarchy: Hierarchy,
    sharp: SharpIndex,
    params: Params,
    window: PixelWindow,
    /// How each block of the window groups its locations, from its blur.
    groupings: Vec<Grouping>,
    dropped: DroppedCounts,
    /// Samples whose radiance was clamped to [`MAX_RADIANCE`].
    clamped: u64,
    nominal_spp: u32,
    build_seconds: f64,
    /// Each pixel's box estimate, blended into the reconstruction.
    boxes: Vec<BoxMoment>,
}

impl Reconstructor {
    /// Pre-processes `buffer`'s samples and builds their hierarchy (in parallel on the current
    /// rayon pool).
    pub fn new(buffer: &SampleBuffer) -> Result<Reconstructor> {
        Ok(Preparation::of(buffer, false, None)?.build().0)
    }

    /// As [`Reconstructor::new`], with the gather radius ([`dispersion::dispersion`]) of
    /// `nominal_spp` samples per pixel in place of the buffer's mean rate: for a buffer whose
    /// samples are denser where it is queried than on average.
    pub fn at_rate(buffer: &SampleBuffer, nominal_spp: u32) -> Result<Reconstructor> {
        Ok(Preparation::of(buffer, false, None)?
            .at_rate(nominal_spp)
            .build()
            .0)
    }

    /// As [`Reconstructor::new`], taking the buffer: its samples are freed once pre-processed,
    /// before the hierarchy is built, so that the decoded samples and the hierarchy never
    /// take memory at the same time.
    pub fn from_buffer(buffer: SampleBuffer) -> Result<Reconstructor> {
        let preparation = Preparation::of(&buffer, false, None)?;
        drop(buffer);
        Ok(preparation.build().0)
    }

    /// As [`Reconstructor::new`], and the index in `buffer.samples` of each of the
    /// hierarchy's samples, for [`Reconstructor::payload`].
    pub fn new_with_order(buffer: &SampleBuffer) -> Result<(Reconstructor, Vec<u32>)> {
        let (reconstructor, order) = Preparation::of(buffer, true, None)?.build();
        Ok((reconstructor, order.unwrap_or_default()))
    }

    /// Prepares part of a buffer: `part` holds the samples of its display window and of a
    /// guard band wide enough for every sample whose trajectory can reach the window, with
    /// the whole image's size; `whole` what only the whole buffer tells. Reconstructing the
    /// part then gives, for its window, the estimates and box moments the whole gives.
    /// Checks that concern the whole buffer (its size against its samples, whether any sample
    /// is left to reconstruct) are the caller's. The part's samples are freed once
    /// pre-processed, as [`Reconstructor::from_buffer`] does.
    pub fn for_part(part: SampleBuffer, whole: &WholeBuffer) -> Result<Reconstructor> {
        let preparation = Preparation::of(&part, false, Some(whole))?;
        drop(part);
        Ok(preparation.build().0)
    }

    /// The base gather radius in pixels.
    pub fn radius(&self) -> f32 {
        self.params.radius
    }

    /// The hierarchy over the pre-processed samples.
    pub fn hierarchy(&self) -> &Hierarchy {
        &self.hierarchy
    }

    /// Reconstructs the radiance at one location of the light field: gather, apparent
    /// surfaces, coverage, filter. `scratch` is reusable working memory (one per thread).
    pub fn reconstruct_location(&self, location: &Location, scratch: &mut Scratch) -> [f32; 3] {
        location::reconstruct_location(&self.context(), location, scratch)
    }

    /// The surface covering location `q` (gathering at the base radius first), whose samples
    /// stay in `scratch` for [`Reconstructor::filter`] and [`Reconstructor::filter_payload`];
    /// `None` when no sample lies within the largest radius.
    pub fn cover_location(&self, q: &Location, scratch: &mut Scratch) -> Option<Covering> {
        location::cover(&self.context(), q, scratch)
    }

    /// The buffer's radiance over the surface `covering` of location `q`, as
    /// [`Reconstructor::reconstruct_location`] gives it.
    pub fn filter(&self, covering: &Covering, q: &Location, scratch: &Scratch) -> [f32; 3] {
        let samples = self.hierarchy.samples();
        covering.filter(&self.sharp, q, &scratch.hits, |i| samples[i as usize].rgb)
    }

    /// Another per-sample quantity of the buffer, ready to be filtered over the surfaces this
    /// reconstructor finds: `values` holds the samples of `buffer` (the samples this
    /// reconstructor was built from, in the same order) with the quantity as their radiance;
    /// `order` is what [`Reconstructor::new_with_order`] returned.
    pub fn payload(&self, order: &[u32], values: &SampleBuffer) -> Result<Payload> {
        // The geometry is the one this reconstructor was built from and already checked.
        let channels = ["r", "g", "b"];
        let non_finite = values.samples.iter().enumerate().find_map(|(i, s)| {
            let c = s.radiance.iter().position(|v| !v.is_finite())?;
            Some((i, channels[c], format!("is not finite ({})", s.radiance[c])))
        });
        if let Some(invalid) = non_finite {
            return Err(invalid_sample(invalid));
        }
        let coc = &values.camera.coc;
        Ok(Payload {
            values: order
                .iter()
                .map(|&i| clamp_radiance(values.samples[i as usize].radiance))
                .collect(),
            sharp: SharpIndex::new(&values.samples, coc, values.width, values.height),
        })
    }

    /// The quantity `payload` over the surface `covering` of location `q`: what a
    /// reconstructor of the buffer with that quantity as its radiance would give.
    pub fn filter_payload(
        &self,
        payload: &Payload,
        covering: &Covering,
        q: &Location,
        scratch: &Scratch,
    ) -> [f32; 3] {
        covering.filter(&payload.sharp, q, &scratch.hits, |i| {
            payload.values[i as usize]
        })
    }

    fn context(&self) -> Context<'_> {
        Context {
            hierarchy: &self.hierarchy,
            sharp: &self.sharp,
            params: &self.params,
        }
    }

    /// Reconstructs the image (the buffer's display window, when it has one): the average of
    /// `options.rps` locations per pixel, in parallel over blocks of pixels on the current
    /// rayon pool; `progress(done, total)` counts blocks.
    pub fn reconstruct(
        &self,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> Result<(Image, ReconstructStats)> {
        let start = Instant::now();
        let (estimates, mut stats) = self.estimates(options, progress)?;
        let (mut image, nan_pixels) = self.finish(&estimates, options);
        if options.integrates_lens() {
            lens_integral::apply(&mut image, &estimates, &self.lens_integrals());
        }
        stats.nan_pixels = nan_pixels;
        stats.reconstruct_seconds = start.elapsed().as_secs_f64();
        Ok((image, stats))
    }

    /// The lens integral of each pixel of the window (row-major), `None` where the pixel
    /// does not see one still layer far out of focus ([`lens_integral`]), which
    /// [`lens_integral::apply`] blends into the image.
    pub fn lens_integrals(&self) -> Vec<Option<lens_integral::LensEstimate>> {
        lens_integral::lens_integrals(&self.hierarchy, self.params.coc, self.window)
    }

    /// Each pixel's estimate over the window (row-major), before [`Reconstructor::finish`]:
    /// the part of [`Reconstructor::reconstruct`] that reads the samples.
    pub fn estimates(
        &self,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> Result<(Vec<Estimate>, ReconstructStats)> {
        validate_options(options)?;
        let start = Instant::now();
        let pattern = options.pattern();
        let w = self.window;
        let end = (w.x + w.width, w.y + w.height);
        let blocks_x = w.width.div_ceil(BLOCK);
        let blocks_y = w.height.div_ceil(BLOCK);
        let total = blocks_x as u64 * blocks_y as u64;
        let done = AtomicU64::new(0);
        let results: Vec<(Vec<Estimate>, Counters)> = (0..total)
            .into_par_iter()
            .map_init(DenseScratch::default, |scratch, b| {
                let origin = (
                    w.x + (b % blocks_x as u64) as u32 * BLOCK,
                    w.y + (b / blocks_x as u64) as u32 * BLOCK,
                );
                let before = scratch.location.counters;
                let mut out = Vec::new();
                dense::reconstruct_block(
                    &self.context(),
                    &pattern,
                    &self.groupings[b as usize],
                    end,
                    origin,
                    scratch,
                    &mut out,
                );
                let mut counters = scratch.location.counters;
                subtract(&mut counters, &before);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                (out, counters)
            })
            .collect();
        let mut estimates = vec![Estimate::default(); (w.width * w.height) as usize];
        let mut stats = self.preparation_stats();
        for (b, (pixels, counters)) in results.into_iter().enumerate() {
            let bx = (b as u32 % blocks_x) * BLOCK;
            let by = (b as u32 / blocks_x) * BLOCK;
            let bw = BLOCK.min(w.width - bx);
            for (i, value) in pixels.iter().enumerate() {
                let (x, y) = (bx + i as u32 % bw, by + i as u32 / bw);
                estimates[(y * w.width + x) as usize] = *value;
            }
            stats.add_counters(&counters);
        }
        stats.reconstruct_seconds = start.elapsed().as_secs_f64();
        Ok((estimates, stats))
    }

    /// The image of the window from each pixel's estimate (row-major over the window), as
    /// every back end ends: the means, combined with box integration when `options` ask
    /// ([`ReconstructOptions::blends`]); and how many of its pixels [`ensure_finite`] found
    /// not a number.
    pub fn finish(&self, estimates: &[Estimate], options: &ReconstructOptions) -> (Image, u64) {
        let w = self.window;
        finish_image((w.width, w.height), estimates, &self.boxes, options)
    }

    /// Each pixel's box estimate over the window (row-major), which
    /// [`Reconstructor::finish`] blends in.
    pub fn box_moments(&self) -> &[BoxMoment] {
        &self.boxes
    }

    /// The pixels reconstructed: the buffer's display window, or the whole buffer.
    pub fn window(&self) -> PixelWindow {
        self.window
    }

    /// The constants of this reconstruction ([`work`]).
    pub fn constants(&self) -> Constants {
        let p = &self.params;
        Constants {
            radius: p.radius,
            coc: p.coc,
            neighbourhood: p.neighbourhood,
            size: p.size,
            window: self.window,
            max_doublings: location::MAX_DOUBLINGS,
            min_surface_samples: location::MIN_SURFACE_SAMPLES as u32,
        }
    }

    /// Everything a back end reads to reconstruct the pixels of `rect` (inside the window)
    /// with `pattern`'s locations ([`work`]).
    pub fn tile_work(&self, rect: PixelWindow, pattern: &Pattern) -> TileWork {
        let reach = work::tile_reach(rect, pattern, self.constants().largest_radius());
        let hierarchy = self.hierarchy.flatten(&reach);
        let samples = self.hierarchy.samples();
        let n = hierarchy.slots.len();
        let mut planes = vec![f32::NAN; work::SAMPLE_PLANES * n];
        for (slot, &index) in hierarchy.slots.iter().enumerate() {
            if let Some(p) = samples.get(index as usize) {
                let values = [
                    p.hx,
                    p.hy,
                    p.hw,
                    p.motion[0],
                    p.motion[1],
                    p.motion[2],
                    p.rgb[0],
                    p.rgb[1],
                    p.rgb[2],
                ];
                for (plane, value) in values.into_iter().enumerate() {
                    planes[plane * n + slot] = value;
                }
            }
        }
        TileWork {
            rect,
            sharp: self.sharp.flatten(self.sharp_rect(rect)),
            hierarchy,
            samples: planes,
        }
    }

    /// The pixels whose sharp samples the locations of `rect` may read: `rect` and the column
    /// and row after it (a location's coordinate can round up to its pixel's far edge), grown
    /// by the sharp filter's largest support, within the buffer.
    fn sharp_rect(&self, rect: PixelWindow) -> PixelWindow {
        let (width, height) = (self.params.size.0 as u32, self.params.size.1 as u32);
        let reach = sharp::MAX_SUPPORT;
        let (x0, y0) = (rect.x.saturating_sub(reach), rect.y.saturating_sub(reach));
        let x1 = (rect.x + rect.width + 1 + reach).min(width);
        let y1 = (rect.y + rect.height + 1 + reach).min(height);
        PixelWindow {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }

    /// The values of `payload` for the sample slots of `tile` (three planes, NaN in unused
    /// slots) and its sharp samples of the tile's pixels: what a back end filters over the
    /// surfaces it finds in that tile instead of the radiance.
    pub fn payload_tile(&self, payload: &Payload, tile: &TileWork) -> (Vec<f32>, FlatSharp) {
        let n = tile.slots();
        let mut planes = vec![f32::NAN; 3 * n];
        for (slot, &index) in tile.hierarchy.slots.iter().enumerate() {
            if let Some(value) = payload.values.get(index as usize) {
                for (c, &v) in value.iter().enumerate() {
                    planes[c * n + slot] = v;
                }
            }
        }
        (planes, payload.sharp.flatten(tile.sharp.rect))
    }

    /// What pre-processing did: the statistics of a reconstruction before any location.
    pub fn preparation_stats(&self) -> ReconstructStats {
        ReconstructStats {
            dropped_behind_camera: self.dropped.behind_camera,
            dropped_out_of_range: self.dropped.out_of_range,
            clamped_radiance: self.clamped,
            hierarchy_seconds: self.build_seconds,
            nominal_spp: self.nominal_spp,
            radius: self.params.radius,
            unbounded_samples: self.hierarchy.unbounded_count() as u64,
            hierarchy_bytes: (self.hierarchy.memory_bytes()
                + self.sharp.memory_bytes()
                + std::mem::size_of_val(self.boxes.as_slice())) as u64,
            ..Default::default()
        }
    }
}

/// What reconstruction takes from a buffer's samples before it builds their hierarchy: once
/// made, the samples themselves may be freed.
struct Preparation {
    start: Instant,
    /// The pre-processed samples, and the index in the buffer of each when asked for.
    prepared: Vec<Prepared>,
    kept: Option<Vec<u32>>,
    coc: CocCoefficients,
    sharp: SharpIndex,
    params: Params,
    window: PixelWindow,
    groupings: Vec<Grouping>,
    dropped: DroppedCounts,
    clamped: u64,
    nominal_spp: u32,
    boxes: Vec<BoxMoment>,
}

impl Preparation {
    /// Checks `buffer` and reads everything reconstruction needs from its samples: the
    /// per-pixel tables first, then the pre-processed samples, so that the buffer and the
    /// largest transient tables do not add up. `with_order` keeps the index of each kept
    /// sample; `whole` is given for a part of a buffer ([`Reconstructor::for_part`]).
    fn of(
        buffer: &SampleBuffer,
        with_order: bool,
        whole: Option<&WholeBuffer>,
    ) -> Result<Preparation> {
        let coc = buffer.camera.coc;
        if !(coc.c0.is_finite() && coc.c1.is_finite()) {
            return Err(Error::Invalid(format!(
                "circle-of-confusion coefficients ({}, {}) are not finite",
                coc.c0, coc.c1
            )));
        }
        if buffer.width == 0 || buffer.height == 0 {
            return Err(Error::Invalid(format!(
                "cannot reconstruct a {}x{} image",
                buffer.width, buffer.height
            )));
        }
        if whole.is_none() {
            buffer
                .check_size()
                .map_err(|m| Error::Invalid(format!("cannot reconstruct {m}")))?;
        }
        if let Some(invalid) = buffer.find_invalid_sample() {
            return Err(invalid_sample(invalid));
        }
        let window = buffer.camera.output_window(buffer.width, buffer.height)?;
        let start = Instant::now();
        let sharp = SharpIndex::new(&buffer.samples, &coc, buffer.width, buffer.height);
        let boxes = box_moments(buffer);
        let clamped = buffer
            .samples
            .par_iter()
            .filter(|s| s.radiance.iter().any(|c| c.abs() > MAX_RADIANCE))
            .count() as u64;
        let (prepared, kept, dropped) = prepare(buffer, with_order);
        if prepared.is_empty() && !buffer.is_empty() && whole.is_none() {
            return Err(Error::Invalid(format!(
                "nothing to reconstruct: all {} samples are left out ({})",
                buffer.len(),
                dropped.reasons(&coc, buffer.width, buffer.height)
            )));
        }
        let groupings = match whole {
            Some(whole) => {
                let blocks = window.width.div_ceil(BLOCK) * window.height.div_ceil(BLOCK);
                if whole.groupings.len() != blocks as usize {
                    return Err(Error::Invalid(format!(
                        "{} block groupings for a window of {blocks} blocks",
                        whole.groupings.len()
                    )));
                }
                whole.groupings.clone()
            }
            None => dense::block_groupings(&prepared, &coc, window),
        };
        let nominal_spp = whole.map_or_else(|| dispersion::nominal_spp(buffer), |w| w.nominal_spp);
        let radius = dispersion::dispersion(nominal_spp);
        Ok(Preparation {
            start,
            prepared,
            kept,
            coc,
            sharp,
            params: Params {
                radius,
                coc: (coc.c0 as f32, coc.c1 as f32),
                neighbourhood: Neighbourhood::for_radius(radius),
                size: (buffer.width as f32, buffer.height as f32),
            },
            window,
            groupings,
            dropped,
            clamped,
            nominal_spp,
            boxes,
        })
    }

    /// The same preparation with the gather radius of `nominal_spp` samples per pixel.
    fn at_rate(mut self, nominal_spp: u32) -> Preparation {
        let radius = dispersion::dispersion(nominal_spp);
        self.nominal_spp = nominal_spp;
        self.params.radius = radius;
        self.params.neighbourhood = Neighbourhood::for_radius(radius);
        self
    }

    /// Builds the hierarchy over the pre-processed samples; with the index in the buffer of
    /// each of its samples when they were kept.
    fn build(self) -> (Reconstructor, Option<Vec<u32>>) {
        let (hierarchy, order) = Hierarchy::build_with_order(self.prepared, &self.coc);
        let order = self
            .kept
            .map(|kept| order.iter().map(|&i| kept[i as usize]).collect());
        let reconstructor = Reconstructor {
            hierarchy,
            sharp: self.sharp,
            params: self.params,
            window: self.window,
            groupings: self.groupings,
            dropped: self.dropped,
            clamped: self.clamped,
            nominal_spp: self.nominal_spp,
            build_seconds: self.start.elapsed().as_secs_f64(),
            boxes: self.boxes,
        };
        (reconstructor, order)
    }
}

/// The `width` x `height` image of each pixel's estimate and box moment (row-major), as
/// every back end ends: the means, combined with box integration when `options` ask
/// ([`ReconstructOptions::blends`]), made finite; and how many pixels were not a number.
pub fn finish_image(
    (width, height): (u32, u32),
    estimates: &[Estimate],
    boxes: &[BoxMoment],
    options: &ReconstructOptions,
) -> (Image, u64) {
    let mut image = Image::new(width, height);
    for (pixel, estimate) in image.pixels.iter_mut().zip(estimates) {
        *pixel = estimate.rgb;
    }
    if options.blends() {
        let variances: Vec<f32> = estimates.iter().map(|e| e.variance).collect();
        blend::combine_with_box(&mut image, &variances, boxes);
    }
    let nan_pixels = ensure_finite(&mut image);
    (image, nan_pixels)
}

/// How many samples of a buffer reconstruction leaves out, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DroppedCounts {
    /// Behind the camera over the whole shutter.
    pub behind_camera: u64,
    /// Circle of confusion beyond the limit, or a position that cannot be represented.
    pub out_of_range: u64,
}

impl DroppedCounts {
    /// The counts of `buffer`'s samples.
    pub fn of(buffer: &SampleBuffer) -> DroppedCounts {
        let limit = coc_limit(buffer.width, buffer.height);
        let coc = &buffer.camera.coc;
        buffer
            .samples
            .par_iter()
            .map(|s| DroppedCounts::one(Prepared::classify(s, coc, limit).err()))
            .reduce(DroppedCounts::default, DroppedCounts::sum)
    }

    /// Counts one more sample left out for `reason`.
    pub fn add(&mut self, reason: Dropped) {
        *self = self.sum(DroppedCounts::one(Some(reason)));
    }

    /// The count of one sample left out for `reason`, if any.
    fn one(reason: Option<Dropped>) -> DroppedCounts {
        DroppedCounts {
            behind_camera: (reason == Some(Dropped::BehindCamera)) as u64,
            out_of_range: (reason == Some(Dropped::OutOfRange)) as u64,
        }
    }

    fn sum(self, other: DroppedCounts) -> DroppedCounts {
        DroppedCounts {
            behind_camera: self.behind_camera + other.behind_camera,
            out_of_range: self.out_of_range + other.out_of_range,
        }
    }

    /// Samples left out in all.
    pub fn total(&self) -> u64 {
        self.behind_camera + self.out_of_range
    }

    /// The reasons, in words, for a buffer of a `width` x `height` image with CoC
    /// coefficients `coc`: e.g. "12 behind the camera over the whole shutter".
    pub fn reasons(&self, coc: &CocCoefficients, width: u32, height: u32) -> String {
        let mut parts = Vec::new();
        if self.behind_camera > 0 {
            parts.push(format!(
                "{} behind the camera over the whole shutter (w <= 0 at t = 0, 0.5 and 1)",
                self.behind_camera
            ));
        }
        if self.out_of_range > 0 {
            parts.push(format!(
                "{} with a circle of confusion over {} px at their depth or a position out of \
                 range (CoC coefficients {}, {})",
                self.out_of_range,
                coc_limit(width, height),
                coc.c0,
                coc.c1
            ));
        }
        parts.join("; ")
    }
}

/// Samples classified per parallel batch of [`prepare`]: large enough to spread over the
/// threads, small enough that the batch's results take little memory beside the buffer.
const PREPARE_BATCH: usize = 1 << 16;

/// `buffer`'s samples pre-processed for reconstruction, the index of each in `buffer` when
/// `with_order`, and the counts of those left out.
fn prepare(
    buffer: &SampleBuffer,
    with_order: bool,
) -> (Vec<Prepared>, Option<Vec<u32>>, DroppedCounts) {
    let coc = buffer.camera.coc;
    let limit = coc_limit(buffer.width, buffer.height);
    let mut dropped = DroppedCounts::default();
    let mut prepared = Vec::with_capacity(buffer.len());
    let mut kept = with_order.then(Vec::new);
    let mut classified = Vec::with_capacity(PREPARE_BATCH);
    for (b, batch) in buffer.samples.chunks(PREPARE_BATCH).enumerate() {
        batch
            .par_iter()
            .map(|s| Prepared::classify(s, &coc, limit))
            .collect_into_vec(&mut classified);
        for (j, sample) in classified.drain(..).enumerate() {
            match sample {
                Ok(p) => {
                    prepared.push(p);
                    if let Some(kept) = &mut kept {
                        kept.push((b * PREPARE_BATCH + j) as u32);
                    }
                }
                Err(reason) => dropped.add(reason),
            }
        }
    }
    prepared.shrink_to_fit();
    (prepared, kept, dropped)
}

/// Makes every pixel finite, within [`MAX_RADIANCE`] in magnitude, and returns how many
/// pixels held a NaN, which become black: the guarantee that an image reconstructed from
/// finite samples is finite. Radiance is clamped before any sum, so this changes nothing but
/// what rounding at the limit could leave; a NaN is a fault, which the count makes visible.
pub fn ensure_finite(image: &mut Image) -> u64 {
    let mut nan_pixels = 0;
    for pixel in image.pixels.iter_mut() {
        let mut nan = false;
        for value in pixel.iter_mut() {
            if value.is_nan() {
                nan = true;
                *value = 0.0;
            } else {
                *value = value.clamp(-MAX_RADIANCE, MAX_RADIANCE);
            }
        }
        nan_pixels += u64::from(nan);
    }
    nan_pixels
}

/// The error for the invalid sample `(index, field, problem)` of a buffer.
fn invalid_sample((index, field, problem): (usize, &str, String)) -> Error {
    Error::Invalid(format!("sample {index}: field `{field}` {problem}"))
}

/// The smaller of `value` and `bound`, `bound` when `value` is NaN: like `f32::min` for the
/// running extremes of a loop, but one comparison, which vectorises and does not lengthen
/// the loop's chain of dependent operations.
#[inline(always)]
fn lesser(value: f32, bound: f32) -> f32 {
    if value < bound {
        value
    } else {
        bound
    }
}

/// The larger of `value` and `bound`, `bound` when `value` is NaN (see [`lesser`]).
#[inline(always)]
fn greater(value: f32, bound: f32) -> f32 {
    if value > bound {
        value
    } else {
        bound
    }
}

fn subtract(c: &mut Counters, before: &Counters) {
    c.queries -= before.queries;
    c.regathers -= before.regathers;
    c.candidates -= before.candidates;
    c.hits -= before.hits;
    c.uncovered -= before.uncovered;
    c.empty -= before.empty;
}

fn validate_options(options: &ReconstructOptions) -> Result<()> {
    if options.rps == 0 || options.rps > MAX_RPS {
        return Err(Error::Invalid(format!(
            "locations per pixel must be in 1..={MAX_RPS}, got {}",
            options.rps
        )));
    }
    if let Some([u, v, t]) = options.at {
        let finite = u.is_finite() && v.is_finite() && t.is_finite();
        if !finite || u * u + v * v > 1.0 + 1e-6 || !(0.0..=1.0).contains(&t) {
            return Err(Error::Invalid(format!(
                "--at ({u}, {v}, {t}): (u, v) must lie on the unit disk and t in [0, 1]"
            )));
        }
    }
    Ok(())
}

/// Reconstructs `buffer` into an image: pre-processing, hierarchy, then `options.rps`
/// locations per pixel, all in parallel on the current rayon pool (install a
/// `rayon::ThreadPool` to choose the thread count; the image does not depend on it).
/// `progress(done, total)` is called as blocks of pixels complete.
pub fn reconstruct(
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<(Image, ReconstructStats)> {
    validate_options(options)?;
    Reconstructor::new(buffer)?.reconstruct(options, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_not_a_number_are_counted_and_made_black() {
        let mut image = Image::new(3, 1);
        image.pixels = vec![
            [0.5, f32::NAN, 0.25],
            [f32::INFINITY, -f32::INFINITY, 1.0],
            [f32::NAN; 3],
        ];
        assert_eq!(ensure_finite(&mut image), 2);
        assert_eq!(image.pixels[0], [0.5, 0.0, 0.25]);
        assert_eq!(image.pixels[1], [MAX_RADIANCE, -MAX_RADIANCE, 1.0]);
        assert_eq!(image.pixels[2], [0.0; 3]);
        assert_eq!(ensure_finite(&mut image), 0);
    }
}
