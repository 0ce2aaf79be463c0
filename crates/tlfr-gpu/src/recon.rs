//! Dense reconstruction on the GPU: the arrays of [`tlfr_core::recon::work`] uploaded tile by
//! tile, one location per invocation of `recon.wgsl`, each pixel's estimate downloaded and
//! finished on the CPU as every back end finishes ([`Reconstructor::finish`]).

use crate::{Gpu, GpuError};
use rayon::prelude::*;
use std::time::Instant;
use tlfr_core::image::Image;
use tlfr_core::recon::gather::Location;
use tlfr_core::recon::hierarchy::{LEAF_WORDS, NODE_WORDS};
use tlfr_core::recon::location::Scratch;
use tlfr_core::recon::pattern::{reversed_sobol_tables, Pattern};
use tlfr_core::recon::work::{Constants, Estimate, TileWork, SAMPLE_PLANES};
use tlfr_core::recon::{lens_integral, ReconstructOptions, ReconstructStats, Reconstructor};
use tlfr_core::sampling::{sobol_bits, SOBOL_DIMENSIONS};
use tlfr_core::PixelWindow;
use wgpu::util::DeviceExt;

/// Invocations per workgroup (`@workgroup_size` of the shader).
const WORKGROUP: u32 = 64;

/// Most locations per dispatch of `locate`.
const LOCATIONS_PER_DISPATCH: u32 = 1 << 20;

/// Most bytes of the per-location values of one tile (the tile's size follows).
const VALUES_BUDGET: u64 = 256 << 20;

/// Bytes of one pixel's estimate as the reduction writes it: the mean and variance, then the
/// mean of the first half of the locations and a pad.
const ESTIMATE_BYTES: u64 = 32;

/// Hits a location keeps in private memory (`LOCAL_CAP` in the shader).
pub const LOCAL_HITS: usize = 96;

/// Words of the uniform parameters (`Params` in the shader).
const PARAM_WORDS: usize = 96;

/// Settings of a GPU reconstruction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuSettings {
    /// At most this many pixels per tile (by default the device's buffer limits decide).
    pub max_tile_pixels: Option<u32>,
}

/// What a GPU reconstruction did and how long each stage took.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuStats {
    /// The adapter.
    pub device: String,
    /// Tiles the window was split into.
    pub tiles: u32,
    /// Locations reconstructed.
    pub queries: u64,
    /// Locations whose hits outgrew the shader's private memory, reconstructed on the CPU.
    pub on_cpu: u64,
    /// Seconds flattening the hierarchy and samples of each tile.
    pub hierarchy_seconds: f64,
    /// Seconds uploading.
    pub upload_seconds: f64,
    /// Seconds reconstructing the locations (GPU, and the CPU's share).
    pub query_seconds: f64,
    /// Seconds downloading the estimates.
    pub download_seconds: f64,
    /// Seconds assembling the image and blending it with box integration.
    pub blend_seconds: f64,
    /// Pixels that came out not a number and were made black
    /// ([`tlfr_core::recon::ensure_finite`]).
    pub nan_pixels: u64,
}

impl GpuStats {
    /// Seconds of every stage after the preparation.
    pub fn total_seconds(&self) -> f64 {
        self.hierarchy_seconds
            + self.upload_seconds
            + self.query_seconds
            + self.download_seconds
            + self.blend_seconds
    }
}

/// The pipelines of `recon.wgsl` and their shared layout.
pub(crate) struct Pipelines {
    layout: wgpu::BindGroupLayout,
    locate: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
    gather_slots: wgpu::ComputePipeline,
}

/// Binding of each buffer of the shader.
mod binding {
    pub const PARAMS: u32 = 0;
    pub const NODES: u32 = 1;
    pub const LEAVES: u32 = 2;
    pub const PLANES: u32 = 3;
    pub const OFFSETS: u32 = 4;
    pub const ENTRIES: u32 = 5;
    pub const TABLES: u32 = 6;
    pub const VALUES: u32 = 7;
    pub const COUNTS: u32 = 8;
    pub const QUEUE: u32 = 9;
    pub const ESTIMATES: u32 = 10;
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Pipelines {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("tlfr reconstruction"),
            source: wgpu::ShaderSource::Wgsl(include_str!("recon.wgsl").into()),
        });
        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: binding::PARAMS,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }];
        entries.extend((binding::NODES..=binding::TABLES).map(|b| storage(b, true)));
        entries.extend((binding::VALUES..=binding::ESTIMATES).map(|b| storage(b, false)));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tlfr reconstruction"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("tlfr reconstruction"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Pipelines {
            locate: pipeline("locate"),
            reduce: pipeline("reduce"),
            gather_slots: pipeline("gather_slots"),
            layout,
        }
    }
}

/// One set of sample buffers on the device (`Source` in the shader): where its arrays start
/// in the shared buffers, and its constants.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Source {
    pub node_base: u32,
    pub leaf_base: u32,
    pub plane_base: u32,
    pub slots: u32,
    pub nodes: u32,
    pub bounded: u32,
    pub offsets_base: u32,
    pub sharp: PixelWindow,
    pub constants: Option<Constants>,
}

impl Default for Source {
    /// No source (the light of a 5D reconstruction).
    fn default() -> Self {
        Source {
            node_base: 0,
            leaf_base: 0,
            plane_base: 0,
            slots: 0,
            nodes: 0,
            bounded: 0,
            offsets_base: 0,
            sharp: PixelWindow::full(0, 0),
            constants: None,
        }
    }
}

impl Source {
    fn words(&self, out: &mut Vec<u32>) {
        let c = self.constants;
        let f = |value: Option<f32>| value.unwrap_or(0.0).to_bits();
        out.extend([
            self.node_base,
            self.leaf_base,
            self.plane_base,
            self.slots,
            self.nodes,
            self.bounded,
            self.offsets_base,
            self.sharp.x,
            self.sharp.y,
            self.sharp.width,
            self.sharp.height,
            f(c.map(|c| c.radius)),
            f(c.map(|c| c.coc.0)),
            f(c.map(|c| c.coc.1)),
            f(c.map(|c| c.neighbourhood.lens)),
            f(c.map(|c| c.neighbourhood.time)),
            f(c.map(|c| c.neighbourhood.tolerance)),
            f(c.map(|c| c.size.0)),
            f(c.map(|c| c.size.1)),
            f(c.map(|c| c.neighbourhood.sharp_lens)),
        ]);
    }
}

/// The arrays of one or two sources, concatenated as the shader reads them.
#[derive(Default)]
pub(crate) struct Arrays {
    pub nodes: Vec<u32>,
    pub leaves: Vec<u32>,
    pub planes: Vec<f32>,
    pub offsets: Vec<u32>,
    pub entries: Vec<[f32; 4]>,
}

impl Arrays {
    /// Appends `tile` with the extra quantities `extra` (each three planes and its sharp
    /// samples) after its radiance; returns its source.
    pub fn push(
        &mut self,
        tile: &TileWork,
        constants: Constants,
        extra: &[(Vec<f32>, tlfr_core::recon::sharp::FlatSharp)],
    ) -> Source {
        let h = &tile.hierarchy;
        let n = tile.slots();
        let source = Source {
            node_base: (self.nodes.len() / NODE_WORDS) as u32,
            leaf_base: (self.leaves.len() / LEAF_WORDS) as u32,
            plane_base: self.planes.len() as u32,
            slots: n as u32,
            nodes: h.node_count() as u32,
            bounded: h.bounded_slots,
            offsets_base: self.offsets.len() as u32,
            sharp: tile.sharp.rect,
            constants: Some(constants),
        };
        self.nodes.extend_from_slice(&h.nodes);
        self.leaves.extend_from_slice(&h.leaves);
        let start = self.planes.len();
        self.planes.extend_from_slice(&tile.samples);
        // Unused slots: behind the camera, so that no gather keeps them.
        for (slot, &index) in h.slots.iter().enumerate() {
            if index == u32::MAX {
                for p in 0..SAMPLE_PLANES {
                    self.planes[start + p * n + slot] = if p == 2 { -1.0 } else { 0.0 };
                }
            }
        }
        self.push_sharp(&tile.sharp);
        for (planes, sharp) in extra {
            self.planes.extend_from_slice(planes);
            self.push_sharp(sharp);
        }
        source
    }

    fn push_sharp(&mut self, sharp: &tlfr_core::recon::sharp::FlatSharp) {
        // Two vectors per entry: its depth and colour, then its position.
        let base = self.entries.len() as u32 / 2;
        self.offsets.extend(sharp.offsets.iter().map(|&o| base + o));
        for (entry, &[x, y]) in sharp.entries.iter().zip(&sharp.positions) {
            self.entries.push(*entry);
            self.entries.push([x, y, 0.0, 0.0]);
        }
    }

    /// The NaN of unused slots of extra planes becomes 0 (never read: no gather keeps them).
    pub fn finish(&mut self) {
        for value in &mut self.planes {
            if value.is_nan() {
                *value = 0.0;
            }
        }
    }

    pub fn bytes(&self) -> [u64; 5] {
        [
            4 * self.nodes.len() as u64,
            4 * self.leaves.len() as u64,
            4 * self.planes.len() as u64,
            4 * self.offsets.len() as u64,
            16 * self.entries.len() as u64,
        ]
    }
}

/// The shader's tables: the locations' reversed Sobol bytes, then the Sobol directions.
fn tables() -> Vec<u32> {
    let mut words: Vec<u32> = reversed_sobol_tables()
        .iter()
        .flat_map(|dim| dim.iter().flat_map(|byte| byte.iter().copied()))
        .collect();
    for dim in 0..SOBOL_DIMENSIONS {
        words.extend((0..32).map(|bit| sobol_bits(1 << bit, dim)));
    }
    words
}

/// What the shader computes for one tile besides the sources: the pattern and, for soft
/// shadows, the light.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Job {
    pub rect: PixelWindow,
    pub pattern: Pattern,
    pub max_doublings: u32,
    pub min_surface: u32,
    pub shadows: Option<crate::shadow::LightWords>,
}

/// The uniform parameters of one dispatch.
fn params(
    camera: &Source,
    light: &Source,
    job: &Job,
    first: u32,
    groups_x: u32,
    sizes: &Sizes,
) -> Vec<u32> {
    let mut w = Vec::with_capacity(PARAM_WORDS);
    camera.words(&mut w);
    light.words(&mut w);
    let at = job.pattern.at.unwrap_or([0.0; 3]);
    w.extend([
        job.rect.x,
        job.rect.y,
        job.rect.width,
        job.rect.height,
        job.pattern.rps,
        job.pattern.seed,
        u32::from(job.pattern.at.is_some()),
        u32::from(job.shadows.is_some()),
        at[0].to_bits(),
        at[1].to_bits(),
        at[2].to_bits(),
        job.max_doublings,
        job.min_surface,
        first,
        sizes.locations,
        groups_x,
        0,
        0,
        sizes.locations,
        u32::from(job.shadows.is_some_and(|s| s.velocity)),
    ]);
    match &job.shadows {
        Some(light) => w.extend(light.words.iter().map(|v| v.to_bits())),
        None => w.extend([0u32; 36]),
    }
    debug_assert_eq!(w.len(), PARAM_WORDS);
    w
}

/// Sizes of one tile's dispatches.
struct Sizes {
    locations: u32,
}

/// The estimates of one tile and what it took.
pub(crate) struct TileResult {
    pub estimates: Vec<Estimate>,
    /// Locations reconstructed on the CPU (their values were merged into the estimates).
    pub on_cpu: Vec<u32>,
}

impl Gpu {
    /// The pipelines, built on first use.
    pub(crate) fn pipelines(&self) -> &Pipelines {
        self.pipelines.get_or_init(|| Pipelines::new(&self.device))
    }

    /// The largest storage binding the device takes, in bytes.
    pub(crate) fn binding_limit(&self) -> u64 {
        (self.limits.max_storage_buffer_binding_size).min(self.limits.max_buffer_size)
    }

    /// Reconstructs the image of `reconstructor` as [`Reconstructor::reconstruct`] does, on
    /// this GPU: the same locations, the same per-location query, the same blend.
    pub fn reconstruct(
        &self,
        reconstructor: &Reconstructor,
        options: &ReconstructOptions,
        settings: &GpuSettings,
    ) -> Result<(Image, ReconstructStats, GpuStats), GpuError> {
        options_valid(options)?;
        let start = Instant::now();
        let constants = reconstructor.constants();
        let pattern = options.pattern();
        let window = reconstructor.window();
        let mut stats = GpuStats {
            device: self.description(),
            ..Default::default()
        };
        let mut estimates = vec![Estimate::default(); (window.width * window.height) as usize];
        let tile_pixels = self.tile_pixels(pattern.rps, settings);
        for rect in tiles(window, tile_pixels) {
            self.reconstruct_rect(
                reconstructor,
                &constants,
                &pattern,
                rect,
                &mut estimates,
                &mut stats,
            )?;
        }
        stats.queries = window.width as u64 * window.height as u64 * pattern.rps as u64;
        let blend = Instant::now();
        let (mut image, nan_pixels) = reconstructor.finish(&estimates, options);
        if options.integrates_lens() {
            lens_integral::apply(&mut image, &estimates, &reconstructor.lens_integrals());
        }
        stats.blend_seconds = blend.elapsed().as_secs_f64();
        let mut recon_stats = reconstructor.preparation_stats();
        recon_stats.queries = stats.queries;
        recon_stats.nan_pixels = nan_pixels;
        recon_stats.reconstruct_seconds = start.elapsed().as_secs_f64();
        Ok((image, recon_stats, stats))
    }

    /// Reconstructs the pixels of `rect`, splitting it where its arrays outgrow the device.
    fn reconstruct_rect(
        &self,
        reconstructor: &Reconstructor,
        constants: &Constants,
        pattern: &Pattern,
        rect: PixelWindow,
        estimates: &mut [Estimate],
        stats: &mut GpuStats,
    ) -> Result<(), GpuError> {
        let flatten = Instant::now();
        let tile = reconstructor.tile_work(rect, pattern);
        let mut arrays = Arrays::default();
        let camera = arrays.push(&tile, *constants, &[]);
        arrays.finish();
        stats.hierarchy_seconds += flatten.elapsed().as_secs_f64();
        if arrays.bytes().iter().any(|&b| b > self.binding_limit()) {
            let parts = split(rect);
            if parts.len() == 1 {
                return Err(GpuError::TooLarge(format!(
                    "the samples one pixel's locations reach ({} MiB) exceed the device's \
                     largest buffer ({} MiB)",
                    arrays.bytes().iter().max().unwrap_or(&0) >> 20,
                    self.binding_limit() >> 20
                )));
            }
            for part in parts {
                self.reconstruct_rect(reconstructor, constants, pattern, part, estimates, stats)?;
            }
            return Ok(());
        }
        let job = Job {
            rect,
            pattern: *pattern,
            max_doublings: constants.max_doublings,
            min_surface: constants.min_surface_samples,
            shadows: None,
        };
        let result = self.run_tile(&arrays, &camera, &Source::default(), &job, stats, |id| {
            cpu_location(reconstructor, pattern, rect, id)
        })?;
        let window = constants.window;
        for (i, e) in result.estimates.iter().enumerate() {
            let (x, y) = (
                rect.x + i as u32 % rect.width,
                rect.y + i as u32 / rect.width,
            );
            estimates[((y - window.y) * window.width + x - window.x) as usize] = *e;
        }
        stats.tiles += 1;
        stats.on_cpu += result.on_cpu.len() as u64;
        Ok(())
    }

    /// Pixels per tile: as many as the device's buffers and the values' budget allow.
    pub(crate) fn tile_pixels(&self, rps: u32, settings: &GpuSettings) -> u32 {
        let per_pixel = rps as u64 * 16;
        let fit = (self.binding_limit().min(VALUES_BUDGET) / per_pixel).clamp(1, u32::MAX as u64);
        settings
            .max_tile_pixels
            .map_or(fit, |m| fit.min(m.max(1) as u64)) as u32
    }

    /// Uploads `arrays`, reconstructs every location of `job.rect`, and downloads each
    /// pixel's estimate; `cpu(id)` reconstructs location `id` of the tile where its hits
    /// outgrow the shader's private memory.
    pub(crate) fn run_tile(
        &self,
        arrays: &Arrays,
        camera: &Source,
        light: &Source,
        job: &Job,
        stats: &mut GpuStats,
        cpu: impl Fn(u32) -> [f32; 3] + Sync,
    ) -> Result<TileResult, GpuError> {
        let device = &self.device;
        let pixels = job.rect.width * job.rect.height;
        let locations = pixels
            .checked_mul(job.pattern.rps)
            .ok_or_else(|| GpuError::TooLarge("too many locations in one tile".into()))?;
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let upload = Instant::now();
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, bytes: &[u8]| -> wgpu::Buffer {
            // Empty bindings are not allowed: at least one word.
            let padded: &[u8] = if bytes.is_empty() { &[0; 16] } else { bytes };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: padded,
                usage: storage,
            })
        };
        let nodes = init("nodes", bytemuck(&arrays.nodes));
        let leaves = init("leaves", bytemuck(&arrays.leaves));
        let planes = init("planes", bytemuck(&arrays.planes));
        let offsets = init("offsets", bytemuck(&arrays.offsets));
        let entries = init("entries", bytemuck(arrays.entries.as_flattened()));
        let tables = init("tables", bytemuck(&tables()));
        let empty = |label: &str, size: u64, extra: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage: storage | extra,
                mapped_at_creation: false,
            })
        };
        let values = empty("values", 16 * locations as u64, wgpu::BufferUsages::empty());
        let counts = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("counts"),
            contents: &[0; 8],
            usage: storage | wgpu::BufferUsages::COPY_SRC,
        });
        let queue_buffer = empty("queue", 4 * locations as u64, wgpu::BufferUsages::COPY_SRC);
        let estimates = empty(
            "estimates",
            ESTIMATE_BYTES * pixels as u64,
            wgpu::BufferUsages::COPY_SRC,
        );
        let pipelines = self.pipelines();
        let bind = |first: u32, groups_x: u32| {
            let sizes = Sizes { locations };
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck(&params(camera, light, job, first, groups_x, &sizes)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let buffers = [
                (binding::PARAMS, &uniform),
                (binding::NODES, &nodes),
                (binding::LEAVES, &leaves),
                (binding::PLANES, &planes),
                (binding::OFFSETS, &offsets),
                (binding::ENTRIES, &entries),
                (binding::TABLES, &tables),
                (binding::VALUES, &values),
                (binding::COUNTS, &counts),
                (binding::QUEUE, &queue_buffer),
                (binding::ESTIMATES, &estimates),
            ];
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .map(|(binding, buffer)| wgpu::BindGroupEntry {
                    binding: *binding,
                    resource: buffer.as_entire_binding(),
                })
                .collect();
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tlfr reconstruction"),
                layout: &pipelines.layout,
                entries: &entries,
            })
        };
        self.wait()?;
        stats.upload_seconds += upload.elapsed().as_secs_f64();

        let queries = Instant::now();
        let dispatch = |pipeline: &wgpu::ComputePipeline,
                        invocations: u32,
                        group: &dyn Fn(u32) -> wgpu::BindGroup| {
            let (x, y) = self.groups(invocations.div_ceil(WORKGROUP));
            let group = group(x);
            let mut encoder = device.create_command_encoder(&Default::default());
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(x, y, 1);
            drop(pass);
            encoder.finish()
        };
        let mut commands = Vec::new();
        let mut first = 0;
        while first < locations {
            let count = (locations - first).min(LOCATIONS_PER_DISPATCH);
            commands.push(dispatch(&pipelines.locate, count, &|x| bind(first, x)));
            first += count;
        }
        self.queue.submit(commands);
        let queued = self.count(&counts, 0)?;
        let mut on_cpu = Vec::new();
        if queued > 0 {
            let ids = self.read(&queue_buffer, 4 * queued as u64)?;
            on_cpu = ids
                .chunks_exact(4)
                .map(|b| u32::from_le_bytes(b.try_into().expect("four bytes")))
                .collect();
            on_cpu.sort_unstable();
            let values_on_cpu: Vec<[f32; 3]> = on_cpu.par_iter().map(|&id| cpu(id)).collect();
            for (&id, value) in on_cpu.iter().zip(&values_on_cpu) {
                let words = [value[0], value[1], value[2], 0.0];
                self.queue
                    .write_buffer(&values, 16 * id as u64, bytemuck(&words));
            }
        }
        let command = dispatch(&pipelines.reduce, pixels, &|x| bind(0, x));
        self.queue.submit([command]);
        self.wait()?;
        stats.query_seconds += queries.elapsed().as_secs_f64();

        let download = Instant::now();
        let bytes = self.read(&estimates, ESTIMATE_BYTES * pixels as u64)?;
        let estimates = bytes
            .chunks_exact(ESTIMATE_BYTES as usize)
            .map(|b| {
                let v: [f32; 8] = std::array::from_fn(|k| {
                    f32::from_le_bytes(b[4 * k..4 * k + 4].try_into().expect("four bytes"))
                });
                Estimate {
                    rgb: [v[0], v[1], v[2]],
                    variance: v[3],
                    half: [v[4], v[5], v[6]],
                }
            })
            .collect();
        stats.download_seconds += download.elapsed().as_secs_f64();
        if let Some(error) = pollster::block_on(memory.pop()) {
            return Err(GpuError::Device(error.to_string()));
        }
        if let Some(error) = pollster::block_on(validation.pop()) {
            return Err(GpuError::Device(error.to_string()));
        }
        Ok(TileResult { estimates, on_cpu })
    }

    /// The samples (indices into the reconstructor's hierarchy) that the shader's gather
    /// finds within `radius` of each location of `queries`, all inside `rect`, from the
    /// arrays of `rect`; `None` for a location with more than [`LOCAL_HITS`] hits. The
    /// gather's own test against the CPU's.
    pub fn gather_slots(
        &self,
        reconstructor: &Reconstructor,
        rect: PixelWindow,
        queries: &[(Location, f32)],
    ) -> Result<Vec<Option<Vec<u32>>>, GpuError> {
        let constants = reconstructor.constants();
        let pattern = Pattern {
            rps: 1,
            at: None,
            seed: 0,
        };
        let tile = reconstructor.tile_work(rect, &pattern);
        let mut arrays = Arrays::default();
        let camera = arrays.push(&tile, constants, &[]);
        arrays.finish();
        let device = &self.device;
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let n = queries.len() as u32;
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::UNIFORM;
        let init = |bytes: &[u8]| {
            let padded: &[u8] = if bytes.is_empty() { &[0; 16] } else { bytes };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: padded,
                usage: storage,
            })
        };
        let inputs: Vec<f32> = queries
            .iter()
            .flat_map(|(q, r)| [q.x, q.y, q.u, q.v, q.t, *r, 0.0, 0.0])
            .collect();
        let zeros = |bytes: u64| init(&vec![0u8; bytes.max(16) as usize]);
        let job = Job {
            rect,
            pattern,
            max_doublings: constants.max_doublings,
            min_surface: constants.min_surface_samples,
            shadows: None,
        };
        let (x, y) = self.groups(n.div_ceil(WORKGROUP));
        let sizes = Sizes { locations: n };
        let buffers = [
            init(bytemuck(&params(
                &camera,
                &Source::default(),
                &job,
                0,
                x,
                &sizes,
            ))),
            init(bytemuck(&arrays.nodes)),
            init(bytemuck(&arrays.leaves)),
            init(bytemuck(&arrays.planes)),
            init(bytemuck(&arrays.offsets)),
            init(bytemuck(arrays.entries.as_flattened())),
            init(bytemuck(&tables())),
            init(bytemuck(&inputs)),
            zeros(8),
            zeros(4 * (LOCAL_HITS as u64) * n as u64),
            zeros(16 * n as u64),
        ];
        let pipelines = self.pipelines();
        let layout = &pipelines.layout;
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries: &buffers
                .iter()
                .enumerate()
                .map(|(b, buffer)| wgpu::BindGroupEntry {
                    binding: b as u32,
                    resource: buffer.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        });
        let _ = binding::PARAMS;
        let mut encoder = device.create_command_encoder(&Default::default());
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipelines.gather_slots);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(x, y, 1);
        drop(pass);
        self.queue.submit([encoder.finish()]);
        let counts = self.read(&buffers[binding::ESTIMATES as usize], 16 * n as u64)?;
        let slots = self.read(
            &buffers[binding::QUEUE as usize],
            4 * LOCAL_HITS as u64 * n as u64,
        )?;
        if let Some(error) = pollster::block_on(validation.pop()) {
            return Err(GpuError::Device(error.to_string()));
        }
        let word = |bytes: &[u8], i: usize| {
            u32::from_le_bytes(bytes[4 * i..4 * i + 4].try_into().expect("four bytes"))
        };
        Ok((0..n as usize)
            .map(|i| {
                let count = f32::from_bits(word(&counts, 4 * i));
                (count >= 0.0).then(|| {
                    (0..count as usize)
                        .map(|j| tile.hierarchy.slots[word(&slots, LOCAL_HITS * i + j) as usize])
                        .collect()
                })
            })
            .collect())
    }

    /// Entry `index` of the counts (after the work submitted so far).
    fn count(&self, counts: &wgpu::Buffer, index: u64) -> Result<u32, GpuError> {
        let bytes = self.read_at(counts, 4 * index, 4)?;
        Ok(u32::from_le_bytes(
            bytes[..4].try_into().expect("four bytes"),
        ))
    }

    /// A dispatch of `groups` workgroups as a grid within the device's limits.
    fn groups(&self, groups: u32) -> (u32, u32) {
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        let x = groups.clamp(1, max);
        (x, groups.div_ceil(x).max(1))
    }

    /// Waits for the device to finish its work.
    fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Device(e.to_string()))
    }

    /// The first `size` bytes of `buffer`.
    fn read(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
        self.read_at(buffer, 0, size)
    }

    /// `size` bytes of `buffer` from `offset`.
    fn read_at(&self, buffer: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>, GpuError> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("download"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, offset, &staging, 0, size);
        self.queue.submit([encoder.finish()]);
        let (sender, receiver) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |result| {
            let _ = sender.send(result);
        });
        self.wait()?;
        receiver
            .recv()
            .map_err(|e| GpuError::Device(e.to_string()))?
            .map_err(|e| GpuError::Device(e.to_string()))?;
        let bytes = staging
            .get_mapped_range(..)
            .map_err(|e| GpuError::Device(e.to_string()))?
            .to_vec();
        staging.unmap();
        Ok(bytes)
    }
}

/// The bytes of a slice of plain 32-bit values.
pub(crate) fn bytemuck<T: bytemuck::Pod>(values: &[T]) -> &[u8] {
    bytemuck::cast_slice(values)
}

/// Location `id` of `rect` (pixel `id / rps` row-major, index `id % rps`) reconstructed on
/// the CPU.
fn cpu_location(
    reconstructor: &Reconstructor,
    pattern: &Pattern,
    rect: PixelWindow,
    id: u32,
) -> [f32; 3] {
    let (pixel, index) = (id / pattern.rps, id % pattern.rps);
    let (px, py) = (rect.x + pixel % rect.width, rect.y + pixel / rect.width);
    let q: Location = pattern.location(&pattern.pixel(px, py), index);
    reconstructor.reconstruct_location(&q, &mut Scratch::default())
}

/// The tiles of at most `pixels` pixels that cover `window`, row by row: squares, or
/// whole rows where those fit.
pub(crate) fn tiles(window: PixelWindow, pixels: u32) -> Vec<PixelWindow> {
    let pixels = pixels.max(1) as u64;
    let (width, height) = (window.width as u64, window.height as u64);
    let (tw, th) = if width * height <= pixels {
        (width, height)
    } else if width <= pixels {
        (width, (pixels / width).max(1))
    } else {
        let side = ((pixels as f64).sqrt() as u64).max(1);
        (side, side)
    };
    let mut out = Vec::new();
    for y in (0..height).step_by(th as usize) {
        for x in (0..width).step_by(tw as usize) {
            out.push(PixelWindow {
                x: window.x + x as u32,
                y: window.y + y as u32,
                width: tw.min(width - x) as u32,
                height: th.min(height - y) as u32,
            });
        }
    }
    out
}

/// `rect` in four (or two, or one for a single pixel).
fn split(rect: PixelWindow) -> Vec<PixelWindow> {
    let halves = |start: u32, size: u32| -> Vec<(u32, u32)> {
        if size > 1 {
            vec![(start, size / 2), (start + size / 2, size - size / 2)]
        } else {
            vec![(start, size)]
        }
    };
    let mut out = Vec::new();
    for (y, height) in halves(rect.y, rect.height) {
        for &(x, width) in &halves(rect.x, rect.width) {
            out.push(PixelWindow {
                x,
                y,
                width,
                height,
            });
        }
    }
    out
}

/// The checks of [`Reconstructor::reconstruct`], before any upload.
pub(crate) fn options_valid(options: &ReconstructOptions) -> Result<(), GpuError> {
    // The CPU back end's validation, run on an empty pattern is not exposed; repeat it.
    if options.rps == 0 || options.rps > tlfr_core::recon::MAX_RPS {
        return Err(GpuError::Core(tlfr_core::Error::Invalid(format!(
            "locations per pixel must be in 1..={}, got {}",
            tlfr_core::recon::MAX_RPS,
            options.rps
        ))));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_window_once() {
        let window = PixelWindow {
            x: 3,
            y: 5,
            width: 37,
            height: 23,
        };
        for pixels in [1, 7, 64, 200, 37 * 4, 10_000] {
            let tiles = tiles(window, pixels);
            let mut covered = vec![0u8; 37 * 23];
            for t in &tiles {
                assert!(t.width * t.height <= pixels.max(1) || pixels >= 37 * 23);
                for y in t.y..t.y + t.height {
                    for x in t.x..t.x + t.width {
                        covered[((y - 5) * 37 + x - 3) as usize] += 1;
                    }
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "{pixels} pixels per tile");
        }
        assert_eq!(split(PixelWindow::full(1, 1)).len(), 1);
        assert_eq!(split(PixelWindow::full(5, 3)).len(), 4);
    }

    #[test]
    fn the_tables_hold_the_locations_and_the_directions() {
        let words = tables();
        assert_eq!(words.len(), 5 * 4 * 256 + SOBOL_DIMENSIONS * 32);
        assert_eq!(words[5120 + 32 + 3], sobol_bits(8, 1));
    }
}
