//! Module-level functions: loading, reconstruction with refocusing, rendering, metrics.

use crate::arrays::{image_to_numpy, numpy_to_image, vector};
use crate::buffer::PySampleBuffer;
use crate::errors::{core_error, gpu_error, render_error};
use numpy::{PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::borrow::Cow;
use std::path::PathBuf;
use tlfr_core::image::{Image, WriteOptions};
use tlfr_core::recon::features::FeatureReconstructor;
use tlfr_core::recon::shadow::ShadowReconstructor;
use tlfr_core::recon::{ReconstructOptions, ReconstructStats, Reconstructor};
use tlfr_core::refocus::focus_buffer_at;
use tlfr_core::shadow::{ShadowBuffer, ShadowedBuffer};
use tlfr_core::SampleBuffer;
use tlfr_gpu::{DeviceChoice, Gpu, GpuSettings};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::{RenderOptions, Sampler};

/// Adds the functions to the extension module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct_features, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(render_reference, m)?)?;
    m.add_function(wrap_pyfunction!(preset_names, m)?)?;
    m.add_function(wrap_pyfunction!(psnr, m)?)?;
    m.add_function(wrap_pyfunction!(relmse, m)?)?;
    m.add_function(wrap_pyfunction!(ssim, m)?)?;
    m.add_function(wrap_pyfunction!(write_image, m)?)?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    Ok(())
}

/// Reads and validates a sample buffer (`.bin`, `.txt` v1.3 or `.tlfr`), with the shadow
/// light field a `.tlfr` file holds.
#[pyfunction]
fn load(py: Python<'_>, path: PathBuf) -> PyResult<PySampleBuffer> {
    let (inner, shadow) = py
        .detach(|| tlfr_core::format::load_with_shadow(&path))
        .map_err(core_error)?;
    Ok(PySampleBuffer { inner, shadow })
}

/// Tests the buffer's conventions against its own samples, as `tlfr check` does: a dict
/// with `consistent` (no field suspect), `samples_used`, `samples_tested` and `fields`, one
/// dict per field (`lens`, `time`, `coc`, `motion`, `y`) with `status` ("consistent",
/// "suspect" or "not testable"), `message`, `alternative` and `evidence`.
#[pyfunction]
fn check<'py>(py: Python<'py>, buffer: &PySampleBuffer) -> PyResult<Bound<'py, PyAny>> {
    let source = &buffer.inner;
    let text = py.detach(|| tlfr_core::check::check(source).to_json().to_string());
    py.import("json")?.call_method1("loads", (text,))
}

/// Runs `work` on a rayon pool of `threads` threads, or on the global pool.
pub fn on_pool<T: Send>(threads: Option<usize>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    match threads {
        None => Ok(work()),
        Some(0) => Err(PyValueError::new_err("threads must be at least 1")),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyRuntimeError::new_err(format!("thread pool: {e}")))?;
            Ok(pool.install(work))
        }
    }
}

/// `buffer` as seen through a lens focused at `focus_distance` and/or with lens radius
/// `aperture`: the samples move to where the new lens puts them (`tlfr_core::refocus`).
///
/// A new focus distance alone works from the coefficients when the thin lens is unknown; a new
/// aperture needs the buffer's thin-lens parameters.
pub fn refocused(
    buffer: &SampleBuffer,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
) -> PyResult<SampleBuffer> {
    let distance = match (focus_distance, buffer.camera.thin_lens) {
        (Some(distance), _) => distance,
        (None, Some(lens)) => lens.focus_distance,
        (None, None) => {
            return Err(PyValueError::new_err(
                "aperture: the buffer carries no thin-lens parameters, so a new lens radius \
                 cannot be related to its circle of confusion",
            ))
        }
    };
    focus_buffer_at(buffer, distance, aperture).map_err(core_error)
}

/// A reconstruction's stats as a dict.
pub fn stats_dict<'py>(py: Python<'py>, stats: &ReconstructStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("queries", stats.queries)?;
    d.set_item("dropped_behind_camera", stats.dropped_behind_camera)?;
    d.set_item("dropped_out_of_range", stats.dropped_out_of_range)?;
    d.set_item("clamped_radiance", stats.clamped_radiance)?;
    d.set_item("hierarchy_seconds", stats.hierarchy_seconds)?;
    d.set_item("reconstruct_seconds", stats.reconstruct_seconds)?;
    d.set_item("nominal_spp", stats.nominal_spp)?;
    d.set_item("radius", stats.radius)?;
    d.set_item("regathers", stats.regathers)?;
    d.set_item("uncovered", stats.uncovered)?;
    d.set_item("empty", stats.empty)?;
    d.set_item("nan_pixels", stats.nan_pixels)?;
    Ok(d)
}

/// A reconstruction method, as `method=` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Temporal light field reconstruction.
    Tlfr,
    /// Per-pixel mean of the samples.
    Box,
    /// Tent-weighted mean of the samples near each pixel centre.
    Tent,
}

/// The options of `reconstruct`, which the tile functions take too, parsed and checked.
pub struct Options {
    /// Reconstructed locations per pixel.
    pub rps: u32,
    /// The method.
    pub method: Method,
    /// Threads of the rayon pool that reconstructs (`None`: the global pool).
    pub threads: Option<usize>,
    /// A new focus distance.
    pub focus_distance: Option<f64>,
    /// A new lens radius.
    pub aperture: Option<f64>,
    /// Seed of the per-pixel scrambling of the locations.
    pub seed: u32,
    /// Whether tlfr's estimate is blended with box integration.
    pub box_blend: bool,
    /// Radius of the tent, in pixels.
    pub tent_radius: f32,
    /// The device asked for.
    pub device: DeviceChoice,
    /// Whether pixels that see one still surface far out of focus are blended towards its
    /// lens integral.
    pub lens_integral: bool,
}

impl Options {
    /// Parses the options as `reconstruct` takes them; a `ValueError` names a bad method or
    /// device.
    #[allow(clippy::too_many_arguments)]
    pub fn parse(
        rps: u32,
        method: &str,
        threads: Option<usize>,
        focus_distance: Option<f64>,
        aperture: Option<f64>,
        seed: u32,
        box_blend: bool,
        tent_radius: f32,
        device: &str,
    ) -> PyResult<Options> {
        let method = match method {
            "tlfr" => Method::Tlfr,
            "box" => Method::Box,
            "tent" => Method::Tent,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown method {other:?}: expected \"tlfr\", \"box\" or \"tent\""
                )))
            }
        };
        Ok(Options {
            rps,
            method,
            threads,
            focus_distance,
            aperture,
            seed,
            box_blend,
            tent_radius,
            device: device.parse().map_err(PyValueError::new_err)?,
            lens_integral: true,
        })
    }

    /// Whether the samples are refocused first.
    fn refocuses(&self) -> bool {
        self.focus_distance.is_some() || self.aperture.is_some()
    }

    /// The options of a `tlfr` reconstruction, blended with box when asked for and the
    /// samples still carry their own lens's rays (`keeps_rays`), towards the lens integral
    /// when asked for and the samples are not refocused.
    pub fn tlfr(&self, keeps_rays: bool) -> ReconstructOptions {
        ReconstructOptions {
            rps: self.rps,
            seed: self.seed,
            blend_with_box: self.box_blend && keeps_rays,
            lens_integral: self.lens_integral && !self.refocuses(),
            ..Default::default()
        }
    }

    /// The options of a tile-by-tile reconstruction; a `ValueError` says why these options
    /// cannot be honoured tile by tile (another method, refocusing, a GPU).
    pub fn tiled(&self) -> PyResult<ReconstructOptions> {
        let why_not = if self.method != Method::Tlfr {
            Some("with a box or tent filter (only method=\"tlfr\" is tiled)")
        } else if self.refocuses() {
            Some("with refocusing (focus_distance, aperture)")
        } else if self.device != DeviceChoice::Cpu {
            Some("on a GPU (tiles are reconstructed with device=\"cpu\")")
        } else {
            None
        };
        match why_not {
            Some(reason) => Err(PyValueError::new_err(format!(
                "cannot reconstruct tile by tile {reason}"
            ))),
            None => Ok(self.tlfr(true)),
        }
    }
}

/// Reconstructs an image from a sample buffer.
///
/// Returns a `(height, width, 3)` float32 array, or `(image, stats)` with `stats=True`.
/// `box_blend=False` keeps the mean of the reconstructed locations without combining it with
/// each pixel's box estimate (a blend by their variances, then a correction of the local bias
/// box reveals; never after a change of aperture). `method="tent"` weights the samples within
/// `tent_radius` pixels of each pixel centre by `1 - distance / tent_radius`. `device` is
/// `"cpu"`, `"gpu"` (any GPU adapter, a CPU software rasteriser included; an error without
/// one) or `"auto"` (a hardware GPU when there is one, else the CPU); `stats["device"]` names
/// what reconstructed.
///
/// `lens_integral=False` keeps every pixel as its locations reconstruct it, without blending
/// the pixels that see one still surface far out of focus towards that surface integrated
/// over its circle of confusion from all of its samples (`tlfr reconstruct
/// --no-lens-integral`; refocusing and soft shadows never use it).
///
/// A buffer with a shadow light field (`buffer.has_shadow_field`) is reconstructed in 7D:
/// soft shadows from the camera samples and the light-space rays (never blended with box).
/// `shadows=False` reconstructs its camera samples alone, an image without shadows; box and
/// tent filters need it, as those samples traced no shadow rays.
#[pyfunction]
#[pyo3(signature = (
    buffer, rps=128, method="tlfr", threads=None, focus_distance=None, aperture=None, seed=0,
    stats=false, box_blend=true, tent_radius=tlfr_core::tent_filter::DEFAULT_RADIUS, device="cpu",
    shadows=true, lens_integral=true
))]
#[allow(clippy::too_many_arguments)]
fn reconstruct<'py>(
    py: Python<'py>,
    buffer: &PySampleBuffer,
    rps: u32,
    method: &str,
    threads: Option<usize>,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
    seed: u32,
    stats: bool,
    box_blend: bool,
    tent_radius: f32,
    device: &str,
    shadows: bool,
    lens_integral: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let options = Options {
        lens_integral,
        ..Options::parse(
            rps,
            method,
            threads,
            focus_distance,
            aperture,
            seed,
            box_blend,
            tent_radius,
            device,
        )?
    };
    let source = &buffer.inner;
    let target: Cow<'_, SampleBuffer> = if options.refocuses() {
        Cow::Owned(py.detach(|| refocused(source, focus_distance, aperture))?)
    } else {
        Cow::Borrowed(source)
    };
    let target = target.as_ref();
    let shadow = buffer.shadow.as_ref().filter(|_| shadows);
    if shadow.is_some() && options.method != Method::Tlfr {
        return Err(PyValueError::new_err(format!(
            "the samples were rendered for soft-shadow reconstruction and traced no shadow \
             rays, so method={:?} would show no shadows; use method=\"tlfr\", or \
             shadows=False to filter them anyway",
            method
        )));
    }
    let (image, run_stats, used): (Image, ReconstructStats, String) = match options.method {
        Method::Tlfr => {
            let keeps_rays = tlfr_core::refocus::keeps_rays(&source.camera, &target.camera);
            let tlfr = options.tlfr(keeps_rays);
            let choice = options.device;
            py.detach(|| {
                on_pool(options.threads, || match shadow {
                    None => reconstruct_on(choice, target, &tlfr),
                    Some(shadow) => reconstruct_shadowed_on(choice, target, shadow, &tlfr),
                })
            })??
        }
        Method::Box => {
            let image = py.detach(|| {
                on_pool(options.threads, || {
                    tlfr_core::box_filter::box_integrate(target)
                })
            })?;
            (image, ReconstructStats::default(), "cpu".to_string())
        }
        Method::Tent => {
            let image = py
                .detach(|| {
                    on_pool(options.threads, || {
                        tlfr_core::tent_filter::tent_filter(target, options.tent_radius)
                    })
                })?
                .map_err(core_error)?;
            (image, ReconstructStats::default(), "cpu".to_string())
        }
    };
    let array = image_to_numpy(py, image)?.into_any();
    if stats {
        let dict = stats_dict(py, &run_stats)?;
        dict.set_item("device", used)?;
        Ok((array, dict).into_pyobject(py)?.into_any())
    } else {
        Ok(array)
    }
}

/// Reconstructs the auxiliary features of a sample buffer with the visibility of its colour:
/// every location of `tlfr.reconstruct` (same `rps`, `seed` and refocusing) filters the
/// samples' albedo, normal and depth over the surface its colour comes from, and each pixel
/// takes the mean of its locations (never blended with box; normals made unit length).
///
/// Returns a dict: `depth`, a `(height, width)` float32 array of camera-space depth, always;
/// `albedo` and `normal`, `(height, width, 3)` float32 arrays, when the samples carry those
/// channels (`tlfr.render(..., extra_channels=True)` stores them). With `shading_noise=True`
/// and an `albedo` channel, also `(height, width, 3)` float32 arrays of variances:
/// `shading_noise`, what the colour keeps from the noise of the samples' own shading;
/// `sample_noise`, one sample's; `location_noise`, what the colour keeps from how its
/// locations integrate shading. On the CPU.
#[pyfunction]
#[pyo3(signature = (buffer, rps=128, threads=None, focus_distance=None, aperture=None, seed=0,
                    shading_noise=false))]
#[allow(clippy::too_many_arguments)]
fn reconstruct_features<'py>(
    py: Python<'py>,
    buffer: &PySampleBuffer,
    rps: u32,
    threads: Option<usize>,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
    seed: u32,
    shading_noise: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let source = &buffer.inner;
    let target: Cow<'_, SampleBuffer> = if focus_distance.is_some() || aperture.is_some() {
        Cow::Owned(py.detach(|| refocused(source, focus_distance, aperture))?)
    } else {
        Cow::Borrowed(source)
    };
    let options = ReconstructOptions {
        rps,
        seed,
        blend_with_box: false,
        ..Default::default()
    };
    let target = target.as_ref();
    let features = py
        .detach(|| {
            on_pool(threads, || {
                let features = if shading_noise {
                    FeatureReconstructor::with_shading_noise(target)
                } else {
                    FeatureReconstructor::new(target)
                };
                features?.reconstruct(&options, &|_, _| {})
            })
        })?
        .map_err(core_error)?;
    let d = PyDict::new(py);
    if let Some(albedo) = features.albedo {
        d.set_item("albedo", image_to_numpy(py, albedo)?)?;
    }
    if let Some(normal) = features.normal {
        d.set_item("normal", image_to_numpy(py, normal)?)?;
    }
    if let Some(noise) = features.shading_noise {
        d.set_item("shading_noise", image_to_numpy(py, noise.colour)?)?;
        d.set_item("sample_noise", image_to_numpy(py, noise.sample)?)?;
        d.set_item("location_noise", image_to_numpy(py, noise.locations)?)?;
    }
    let (height, width) = (
        features.depth.height as usize,
        features.depth.width as usize,
    );
    let depth: Vec<f32> = features.depth.pixels.iter().map(|p| p[0]).collect();
    d.set_item("depth", vector(py, depth).reshape([height, width])?)?;
    Ok(d)
}

/// Reconstructs `buffer` on the device `choice` asks for; also names the device used.
fn reconstruct_on(
    choice: DeviceChoice,
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
) -> PyResult<(Image, ReconstructStats, String)> {
    match Gpu::open(choice).map_err(gpu_error)? {
        None => {
            let (image, stats) =
                tlfr_core::recon::reconstruct(buffer, options, &|_, _| {}).map_err(core_error)?;
            Ok((image, stats, "cpu".to_string()))
        }
        Some(gpu) => {
            let reconstructor = Reconstructor::new(buffer).map_err(core_error)?;
            let (image, stats, _) = gpu
                .reconstruct(&reconstructor, options, &GpuSettings::default())
                .map_err(gpu_error)?;
            Ok((image, stats, format!("gpu: {}", gpu.description())))
        }
    }
}

/// Reconstructs soft shadows from `camera` and the light field `shadow` on the device
/// `choice` asks for; also names the device used.
fn reconstruct_shadowed_on(
    choice: DeviceChoice,
    camera: &SampleBuffer,
    shadow: &ShadowBuffer,
    options: &ReconstructOptions,
) -> PyResult<(Image, ReconstructStats, String)> {
    let shadowed = ShadowedBuffer {
        camera: camera.clone(),
        shadow: shadow.clone(),
    };
    let reconstructor = ShadowReconstructor::new(&shadowed).map_err(core_error)?;
    match Gpu::open(choice).map_err(gpu_error)? {
        None => {
            let (image, stats) = reconstructor
                .reconstruct(options, &|_, _| {})
                .map_err(core_error)?;
            Ok((image, stats, "cpu".to_string()))
        }
        Some(gpu) => {
            let (image, gpu_stats) = gpu
                .reconstruct_shadowed(&reconstructor, options, &GpuSettings::default())
                .map_err(gpu_error)?;
            let stats = ReconstructStats {
                nan_pixels: gpu_stats.nan_pixels,
                ..reconstructor.stats(options, gpu_stats.total_seconds())
            };
            Ok((image, stats, format!("gpu: {}", gpu.description())))
        }
    }
}

fn render_options(
    spp: u32,
    width: u32,
    height: u32,
    seed: u32,
    extra_channels: bool,
) -> RenderOptions {
    RenderOptions {
        width,
        height,
        spp,
        seed,
        extra_channels,
        overscan: 0,
        sampler: Sampler::Sobol,
    }
}

/// Renders a sample buffer of a built-in preset or a JSON scene file with the built-in ray
/// tracer; `extra_channels` adds albedo, normal, direct and indirect channels; `overscan`
/// renders a guard band of that many pixels around the image (its display window);
/// `sampler` is `"sobol"` (stratified, the default) or `"independent"` (uniform random);
/// `frame` renders that frame of the scene's animation (its shutter is `[frame, frame + 1]`
/// of the scene's motion), with the same sampling patterns in every frame.
///
/// `shadow_spp=N` renders for soft-shadow (7D) reconstruction, as `tlfr render --shadow-spp`
/// does: camera samples that trace no shadow rays (with the channels that reconstruction
/// shades with, albedo and normal among them, whatever `extra_channels` says) and the shadow
/// light field of the scene's area light: a grid the size of the rendered film, or
/// `shadow_grid=(width, height)`, with `N` light-space rays per cell on average, concentrated
/// where the camera samples look the light field up.
#[pyfunction]
#[pyo3(signature = (
    scene, spp, width=320, height=180, seed=0, extra_channels=false, threads=None, overscan=0,
    sampler="sobol", frame=0, shadow_spp=None, shadow_grid=None
))]
#[allow(clippy::too_many_arguments)]
fn render(
    py: Python<'_>,
    scene: &str,
    spp: u32,
    width: u32,
    height: u32,
    seed: u32,
    extra_channels: bool,
    threads: Option<usize>,
    overscan: u32,
    sampler: &str,
    frame: u32,
    shadow_spp: Option<u32>,
    shadow_grid: Option<(u32, u32)>,
) -> PyResult<PySampleBuffer> {
    let sampler = Sampler::from_name(sampler).ok_or_else(|| {
        PyValueError::new_err(format!(
            "sampler must be \"sobol\" or \"independent\", got {sampler:?}"
        ))
    })?;
    let options = RenderOptions {
        overscan,
        sampler,
        ..render_options(spp, width, height, seed, extra_channels)
    };
    let shadow = shadow_options(&options, shadow_spp, shadow_grid)?;
    let (inner, shadow) = py
        .detach(|| {
            on_pool(threads, || {
                let scene = tlfr_render::load_scene_frame(scene, frame)?;
                match &shadow {
                    None => Ok((
                        tlfr_render::render_samples(&scene, &options, &|_| {})?,
                        None,
                    )),
                    Some(shadow) => {
                        let (shadowed, _) = render_shadowed(&scene, &options, shadow, &|_| {})?;
                        Ok((shadowed.camera, Some(shadowed.shadow)))
                    }
                }
            })
        })?
        .map_err(render_error)?;
    Ok(PySampleBuffer { inner, shadow })
}

/// The shadow light field `render` is asked for: `spp` rays per cell of `grid`, by default
/// the rendered film (the image and its guard band).
fn shadow_options(
    options: &RenderOptions,
    spp: Option<u32>,
    grid: Option<(u32, u32)>,
) -> PyResult<Option<ShadowOptions>> {
    let Some(spp) = spp else {
        return match grid {
            Some(_) => Err(PyValueError::new_err(
                "shadow_grid needs shadow_spp: the light-space rays per grid cell",
            )),
            None => Ok(None),
        };
    };
    let film = |side: u32| side.saturating_add(options.overscan.saturating_mul(2));
    let (width, height) = grid.unwrap_or((film(options.width), film(options.height)));
    Ok(Some(ShadowOptions { width, height, spp }))
}

/// Renders a box-filtered image at `spp` samples per pixel without keeping the samples (for
/// high-spp references), as a `(height, width, 3)` float32 array.
#[pyfunction]
#[pyo3(signature = (scene, spp, width=320, height=180, seed=0, threads=None))]
fn render_reference<'py>(
    py: Python<'py>,
    scene: &str,
    spp: u32,
    width: u32,
    height: u32,
    seed: u32,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let options = render_options(spp, width, height, seed, false);
    let image = py
        .detach(|| {
            on_pool(threads, || {
                let scene = tlfr_render::load_scene(scene)?;
                tlfr_render::render_image(&scene, &options, &|_| {})
            })
        })?
        .map_err(render_error)?;
    image_to_numpy(py, image)
}

/// Names of the built-in scenes.
#[pyfunction]
fn preset_names() -> Vec<&'static str> {
    tlfr_render::preset_names().to_vec()
}

fn compare(
    py: Python<'_>,
    test: &Bound<'_, PyAny>,
    reference: &Bound<'_, PyAny>,
    metric: fn(&Image, &Image) -> tlfr_core::Result<f64>,
) -> PyResult<f64> {
    let test = numpy_to_image(py, "test", test)?;
    let reference = numpy_to_image(py, "reference", reference)?;
    py.detach(|| metric(&test, &reference)).map_err(core_error)
}

/// Writes a `(height, width, 3)` image in the format its extension names, as
/// `tlfr reconstruct -o` does: `.exr` (float32 RGB), `.pfm` (float32 RGB) or `.png` (an
/// 8-bit sRGB preview, scaled by `2^exposure` first).
#[pyfunction]
#[pyo3(signature = (path, image, exposure=0.0))]
fn write_image(
    py: Python<'_>,
    path: PathBuf,
    image: &Bound<'_, PyAny>,
    exposure: f32,
) -> PyResult<()> {
    let image = numpy_to_image(py, "image", image)?;
    let options = WriteOptions { exposure };
    py.detach(|| tlfr_core::image::write(&image, &path, &options))
        .map_err(core_error)
}

/// Reads an `.exr` (its first RGB layer) or `.pfm` image as a `(height, width, 3)` float32
/// array.
#[pyfunction]
fn read_image<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let image = py
        .detach(|| tlfr_core::image::read(&path))
        .map_err(core_error)?;
    image_to_numpy(py, image)
}

/// Peak signal-to-noise ratio in dB of `test` against `reference` (peak 1).
#[pyfunction]
fn psnr(py: Python<'_>, test: &Bound<'_, PyAny>, reference: &Bound<'_, PyAny>) -> PyResult<f64> {
    compare(py, test, reference, tlfr_core::metrics::psnr)
}

/// Relative mean squared error of `test` against `reference`.
#[pyfunction]
fn relmse(py: Python<'_>, test: &Bound<'_, PyAny>, reference: &Bound<'_, PyAny>) -> PyResult<f64> {
    compare(py, test, reference, tlfr_core::metrics::relmse)
}

/// Structural similarity of `test` against `reference`.
#[pyfunction]
fn ssim(py: Python<'_>, test: &Bound<'_, PyAny>, reference: &Bound<'_, PyAny>) -> PyResult<f64> {
    compare(py, test, reference, tlfr_core::metrics::ssim)
}
