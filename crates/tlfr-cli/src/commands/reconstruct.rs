//! `tlfr reconstruct IN -o OUT`: turn a sample buffer into an image.

use super::device::{Backend, DeviceArgs};
use super::features;
use super::refocus::{FocusArgs, Input};
use super::tiled::{self, Plan};
use super::{finite_f32, refuse_to_overwrite};
use crate::progress::{should_draw, spinner, with_threads, Timer};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use tlfr_core::camera::CocCoefficients;
use tlfr_core::format::{native, FormatKind};
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::recon::preprocess::MAX_RADIANCE;
use tlfr_core::recon::{DroppedCounts, ReconstructOptions, ReconstructStats, MAX_RPS};
use tlfr_core::shadow::SHADOW_SECTION;
use tlfr_core::{box_filter, files, tent_filter, SampleBuffer};
use tlfr_gpu::{DeviceChoice, GpuStats};

/// Arguments of `tlfr reconstruct`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to reconstruct from (.bin, .txt or .tlfr).
    pub input: PathBuf,
    /// Image to write; .exr and .pfm store float radiance, .png an 8-bit sRGB preview.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Reconstruction method: `box` averages the samples of each pixel, `tent` weights the
    /// samples near each pixel by a tent, `tlfr` reconstructs the temporal light field.
    #[arg(long, value_enum, default_value_t = Method::Tlfr)]
    pub method: Method,
    /// Reconstructed locations per pixel (method `tlfr`). Their average integrates the
    /// reconstructed light field over the pixel: inputs of 64 spp and more gain from more
    /// (512 cut the error of 64-spp `chairs` 2.4x). 1 to 65536.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..=MAX_RPS as i64))]
    pub rps: u32,
    /// Seed of the per-pixel scrambling of the reconstructed locations (method `tlfr`):
    /// another seed gives another, equally good, integration of the same light field.
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// Worker threads (default: all cores). The image does not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// Render the image seen through one lens position at one instant instead of integrating
    /// over lens and shutter: `u,v,t` with (u, v) in the unit disk and t in [0, 1]
    /// (method `tlfr`).
    #[arg(long, value_name = "U,V,T", allow_hyphen_values = true)]
    pub at: Option<LensTime>,
    /// Exposure in stops applied to PNG output (float formats store radiance unchanged).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite_f32)]
    pub exposure: f32,
    /// Print neither progress nor timing.
    #[arg(long, short)]
    pub quiet: bool,
    /// Refocusing after the fact (method `tlfr`).
    #[command(flatten)]
    pub focus: FocusArgs,
    /// Ignore the shadow light field of a .tlfr file: reconstruct the camera samples' own
    /// radiance instead of soft shadows (for `render --shadow-spp` buffers, whose camera
    /// samples trace no shadow rays, an image without shadows).
    #[arg(long)]
    pub no_shadows: bool,
    /// Keep the mean of the reconstructed locations as it is, without combining it with each
    /// pixel's box estimate (a blend by the two estimates' variances, then a correction of
    /// the local bias that box reveals; method `tlfr`).
    #[arg(long)]
    pub no_box_blend: bool,
    /// Radius of the tent in pixels (method `tent`).
    #[arg(long, default_value_t = tent_filter::DEFAULT_RADIUS)]
    pub tent_radius: f32,
    /// The device that reconstructs (method `tlfr`).
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Also reconstruct the albedo, shading normal and depth of every pixel with the
    /// visibility of its colour, for a denoiser (method `tlfr`, on the CPU; the samples need
    /// `albedo` and `normal` channels). An .exr output holds them as the layers `albedo.R/G/B`,
    /// `normal.X/Y/Z` and `depth.Z`; a .pfm output gets OUT.albedo.pfm, OUT.normal.pfm and
    /// OUT.depth.pfm beside it.
    #[arg(long)]
    pub aux: bool,
    /// Keep every pixel as its locations reconstruct it, without blending the pixels that
    /// see one still surface far out of focus (a circle of confusion over 2 px) towards that
    /// surface's integral over the circle from all of its samples (method `tlfr`; soft
    /// shadows and `--at` never use it).
    #[arg(long)]
    pub no_lens_integral: bool,
    /// Memory the reconstruction may take, e.g. `8G` or `512M` (default: the memory available
    /// now). A .tlfr buffer that would need more is reconstructed tile by tile, reading each
    /// tile's samples through the file's spatial index, with the same image.
    #[arg(long, value_name = "SIZE", value_parser = super::tiled::parse_size)]
    pub memory_limit: Option<u64>,
    /// Reconstruct a .tlfr buffer tile by tile in tiles of this many pixels (a multiple of
    /// 16), whatever the memory.
    #[arg(long, value_name = "PIXELS")]
    pub tile_size: Option<u32>,
}

/// How a sample buffer becomes an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Per-pixel mean of the samples that fall in the pixel.
    Box,
    /// Mean of the samples within `--tent-radius` of the pixel centre, weighted by
    /// 1 - distance / radius.
    Tent,
    /// Temporal light field reconstruction.
    Tlfr,
}

impl Method {
    /// Whether the method only filters the samples where they were taken, so that it can
    /// neither move them to another lens position, time or focus nor trace shadows.
    fn filters_in_place(&self) -> bool {
        matches!(self, Method::Box | Method::Tent)
    }

    /// The name `--method` takes.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Box => "box",
            Method::Tent => "tent",
            Method::Tlfr => "tlfr",
        }
    }
}

/// A fixed lens position and time, `--at u,v,t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LensTime {
    /// Horizontal lens coordinate.
    pub u: f32,
    /// Vertical lens coordinate.
    pub v: f32,
    /// Time in the shutter interval.
    pub t: f32,
}

impl FromStr for LensTime {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        let [u, v, t] = parts[..] else {
            return Err(format!("expected three numbers `u,v,t`, got `{text}`"));
        };
        let number = |name: &str, part: &str| -> Result<f32, String> {
            match part.parse::<f32>() {
                Ok(value) if value.is_finite() => Ok(value),
                _ => Err(format!("{name} = `{part}` is not a finite number")),
            }
        };
        let at = LensTime {
            u: number("u", u)?,
            v: number("v", v)?,
            t: number("t", t)?,
        };
        // A little slack so that points written with a few decimals on the rim pass.
        if at.u * at.u + at.v * at.v > 1.0 + 1e-6 {
            return Err(format!(
                "(u, v) = ({}, {}) is outside the unit lens disk",
                at.u, at.v
            ));
        }
        if !(0.0..=1.0).contains(&at.t) {
            return Err(format!(
                "t = {} is outside the shutter interval [0, 1]",
                at.t
            ));
        }
        Ok(at)
    }
}

/// Loads the buffer, reconstructs with the chosen method and writes the image (and its
/// features with `--aux`).
pub fn run(args: &Args) -> anyhow::Result<()> {
    ensure_image_extension(&args.output)?;
    files::check_output(&args.output)?;
    ensure_method_options(args)?;
    refuse_to_overwrite(&args.input, &args.output)?;
    if args.aux {
        features::check_outputs(&args.input, &args.output)?;
    }
    let threads = args.threads.map(|n| n as usize);
    // Loading is parallel too, so it runs on the requested pool as well.
    let (image, features) = with_threads(threads, || -> anyhow::Result<_> {
        if let Plan::Tiled(plan) = memory_plan(args)? {
            let options = tlfr_options(args, !args.no_box_blend);
            let timer = Timer::start("tlfr reconstruction", args.quiet);
            let image = tiled::reconstruct(&args.input, &plan, &options, args.quiet)?;
            timer.report();
            return Ok((image, None));
        }
        let progress = spinner(&format!("reading {}", args.input.display()), args.quiet);
        let input = Input::load(&args.input, &args.focus, args.no_shadows)?;
        progress.finish_and_clear();
        if let Some(note) = input.guard_band_note.as_ref().filter(|_| !args.quiet) {
            eprintln!("{note}");
        }
        if args.aux {
            features::ensure_channels(&input.camera, &args.input)?;
        }
        let backend = match args.method {
            Method::Box | Method::Tent => Backend::Cpu,
            Method::Tlfr => Backend::open(&args.device)?,
        };
        let timer = Timer::start(
            &format!("{} reconstruction", args.method.name()),
            args.quiet,
        );
        let features = match args.aux {
            true => Some(
                features::reconstruct(&input.camera, &tlfr_options(args, false), args.quiet)
                    .with_context(|| args.input.display().to_string())?,
            ),
            false => None,
        };
        let image = match input.shadow {
            Some(_) => reconstruct_shadowed(input, args, &backend)?,
            None => reconstruct(input.camera, input.keeps_rays, args, &backend)?,
        };
        timer.report();
        Ok((image, features))
    })??;
    let options = WriteOptions {
        exposure: args.exposure,
    };
    match &features {
        Some(features) => {
            let written = features::write(&image, features, &args.output, &options)?;
            if !args.quiet && !written.is_empty() {
                let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
                eprintln!("features written to {}", names.join(", "));
            }
        }
        None => image::write(&image, &args.output, &options)?,
    }
    Ok(())
}

/// The options of a `tlfr` reconstruction as `args` ask, combined with box integration when
/// `blend_with_box`.
fn tlfr_options(args: &Args, blend_with_box: bool) -> ReconstructOptions {
    ReconstructOptions {
        rps: args.rps,
        at: args.at.map(|at| [at.u, at.v, at.t]),
        seed: args.seed,
        blend_with_box,
        lens_integral: !args.no_lens_integral,
    }
}

/// Whether `args` reconstruct in memory or tile by tile: tiles when asked for, or when the
/// buffer would need more than `--memory-limit` (default: the memory available).
fn memory_plan(args: &Args) -> anyhow::Result<Plan> {
    let has_shadow = !args.no_shadows
        && FormatKind::from_path(&args.input)? == FormatKind::Native
        && native::section_names(&args.input)?
            .iter()
            .any(|name| name == SHADOW_SECTION);
    let why_not = if args.method != Method::Tlfr {
        Some("with a box or tent filter")
    } else if args.focus.is_set() {
        Some("with refocusing")
    } else if has_shadow {
        Some("with soft shadows (pass --no-shadows to reconstruct the camera samples alone)")
    } else if args.device.device != DeviceChoice::Cpu {
        Some("on a GPU")
    } else if args.aux {
        Some("with --aux")
    } else {
        None
    };
    let explicit = args.memory_limit.is_some() || args.tile_size.is_some();
    let limit = args.memory_limit.or_else(tiled::available_memory);
    match tiled::choose(&args.input, limit, args.tile_size, why_not) {
        // Only a limit the user gave is a reason to refuse: the memory available is a guess.
        Err(e) if !explicit => {
            if !args.quiet {
                eprintln!("note: {e:#}; reconstructing in memory");
            }
            Ok(Plan::InCore)
        }
        other => other,
    }
}

/// Fails early, before a long load, on options the chosen method cannot honour.
fn ensure_method_options(args: &Args) -> anyhow::Result<()> {
    let name = args.method.name();
    if args.method.filters_in_place() && args.at.is_some() {
        bail!(
            "--at needs --method tlfr: a {name} filter can only integrate over the lens and shutter"
        );
    }
    if args.method.filters_in_place() && args.focus.is_set() {
        bail!("refocusing needs --method tlfr: a {name} filter cannot move samples");
    }
    if args.method == Method::Tent {
        tent_filter::check_radius(args.tent_radius)?;
    }
    if args.method.filters_in_place() && args.aux {
        bail!(
            "--aux needs --method tlfr: the features are reconstructed with the visibility of \
             tlfr's colour"
        );
    }
    Ok(())
}

/// Soft shadows from the camera samples and the shadow light field.
fn reconstruct_shadowed(input: Input, args: &Args, backend: &Backend) -> anyhow::Result<Image> {
    if args.method.filters_in_place() {
        bail!(
            "{}: the samples were rendered for soft-shadow reconstruction and traced no shadow \
             rays, so {} filtering would show no shadows; use --method tlfr, or \
             --no-shadows to filter them anyway",
            args.input.display(),
            args.method.name()
        );
    }
    let options = tlfr_options(args, true);
    let bar = ProgressBar::with_draw_target(
        None,
        if should_draw(args.quiet) {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let camera = input.camera.clone();
    let result = input.reconstruct(camera, &options, &progress, backend);
    bar.finish_and_clear();
    let (image, stats) = result.with_context(|| args.input.display().to_string())?;
    if !args.quiet {
        eprintln!("{}", summary(&stats, &backend.describe()));
    }
    Ok(image)
}

/// `buffer` reconstructed as `args` ask; its box estimate is combined in unless asked not to
/// or the samples no longer carry their own lens's rays (`keeps_rays`).
fn reconstruct(
    buffer: SampleBuffer,
    keeps_rays: bool,
    args: &Args,
    backend: &Backend,
) -> anyhow::Result<Image> {
    match args.method {
        Method::Box => Ok(box_filter::box_integrate(&buffer)),
        Method::Tent => Ok(tent_filter::tent_filter(&buffer, args.tent_radius)?),
        Method::Tlfr => {
            let options = tlfr_options(args, keeps_rays && !args.no_box_blend);
            let (image, _) = tlfr_with_progress(buffer, &options, args.quiet, backend)
                .with_context(|| args.input.display().to_string())?;
            Ok(image)
        }
    }
}

/// Temporal light field reconstruction on `backend` with a progress bar (unless quiet or not
/// on a terminal), then a summary on stderr unless quiet: the device, time per stage,
/// queries per second and the samples dropped behind the camera. The buffer's samples are
/// freed once pre-processed.
pub fn tlfr_with_progress(
    buffer: SampleBuffer,
    options: &ReconstructOptions,
    quiet: bool,
    backend: &Backend,
) -> anyhow::Result<(Image, ReconstructStats)> {
    let bar = ProgressBar::with_draw_target(
        None,
        if should_draw(quiet) {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    if let Ok(style) =
        ProgressStyle::with_template("reconstructing {bar:40} {pos}/{len} tiles [{elapsed}<{eta}]")
    {
        bar.set_style(style);
    }
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let facts = BufferFacts::of(&buffer);
    let result = backend.reconstruct(buffer, options, &progress);
    bar.finish_and_clear();
    let (image, stats, gpu_stats) = result?;
    // Not silenced by --quiet: they say the image lacks or changed something.
    for warning in warnings(&stats, &facts) {
        eprintln!("{warning}");
    }
    if !quiet {
        eprintln!("{}", summary(&stats, &backend.describe()));
        if let Some(gpu) = &gpu_stats {
            eprintln!("{}", gpu_stages(gpu));
        }
        if let Some(hint) = locations_hint(stats.nominal_spp, options.rps) {
            eprintln!("{hint}");
        }
    }
    Ok((image, stats))
}

/// Locations per pixel, per input sample per pixel, below which the locations' own
/// integration noise outweighs the reconstruction's error (measured on `chairs` at 64 spp:
/// 128 / 512 / 2048 locations give 3.9e-5 / 1.7e-5 / 1.1e-5).
const LOCATIONS_PER_SAMPLE: u32 = 8;

/// A note for inputs dense enough that `rps` locations per pixel limit the result, naming
/// the `--rps` that suits them; `None` when `rps` already does.
fn locations_hint(nominal_spp: u32, rps: u32) -> Option<String> {
    let suited = nominal_spp.saturating_mul(LOCATIONS_PER_SAMPLE);
    (rps < suited).then(|| {
        format!(
            "note: {rps} locations per pixel add integration noise to a {nominal_spp}-spp input; \
             --rps {suited} integrates it (the time grows in proportion)"
        )
    })
}

/// What the warnings of a reconstruction say of its buffer, kept once its samples are freed.
pub struct BufferFacts {
    /// Number of samples.
    pub samples: usize,
    /// Circle-of-confusion coefficients.
    pub coc: CocCoefficients,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl BufferFacts {
    /// The facts of `buffer`.
    pub fn of(buffer: &SampleBuffer) -> BufferFacts {
        BufferFacts {
            samples: buffer.len(),
            coc: buffer.camera.coc,
            width: buffer.width,
            height: buffer.height,
        }
    }
}

/// A line for each thing a reconstruction of `buffer` left out or changed: samples behind
/// the camera or out of range, radiance clamped, pixels that were not a number.
pub fn warnings(stats: &ReconstructStats, buffer: &BufferFacts) -> Vec<String> {
    let dropped = DroppedCounts {
        behind_camera: stats.dropped_behind_camera,
        out_of_range: stats.dropped_out_of_range,
    };
    let mut lines = Vec::new();
    if dropped.total() > 0 {
        lines.push(format!(
            "warning: {} of {} samples left out: {}",
            dropped.total(),
            buffer.samples,
            dropped.reasons(&buffer.coc, buffer.width, buffer.height)
        ));
    }
    if stats.clamped_radiance > 0 {
        lines.push(format!(
            "warning: {} samples have a radiance beyond {MAX_RADIANCE:e} in magnitude, clamped \
             to it",
            stats.clamped_radiance
        ));
    }
    if stats.nan_pixels > 0 {
        lines.push(format!(
            "warning: {} pixels came out not a number and were written black",
            stats.nan_pixels
        ));
    }
    lines
}

/// One line about a reconstruction: device, stages, throughput, dropped samples.
pub fn summary(stats: &ReconstructStats, device: &str) -> String {
    let rate = stats.queries as f64 / stats.reconstruct_seconds.max(1e-9);
    format!(
        "tlfr: {} queries in {:.3} s ({:.2} M queries/s) on {device}, hierarchy {:.3} s; \
         {} spp assumed, radius {} px; {} samples dropped behind the camera, {} out of range",
        stats.queries,
        stats.reconstruct_seconds,
        rate * 1e-6,
        stats.hierarchy_seconds,
        stats.nominal_spp,
        stats.radius,
        stats.dropped_behind_camera,
        stats.dropped_out_of_range,
    )
}

/// One line of a GPU reconstruction's stages.
pub fn gpu_stages(gpu: &GpuStats) -> String {
    format!(
        "tlfr: GPU stages: hierarchy {:.3} s, upload {:.3} s, queries {:.3} s, download {:.3} s, \
         blend {:.3} s; {} tiles, {} locations on the CPU",
        gpu.hierarchy_seconds,
        gpu.upload_seconds,
        gpu.query_seconds,
        gpu.download_seconds,
        gpu.blend_seconds,
        gpu.tiles,
        gpu.on_cpu,
    )
}

/// Fails early, before a long load, when the output's extension names no image format.
fn ensure_image_extension(path: &Path) -> anyhow::Result<()> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("exr" | "pfm" | "png") => Ok(()),
        _ => bail!(
            "{}: unknown image extension (expected .exr, .pfm or .png)",
            path.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lens_time() {
        let at: LensTime = "-0.5, 0.25,1".parse().unwrap();
        assert_eq!(
            at,
            LensTime {
                u: -0.5,
                v: 0.25,
                t: 1.0
            }
        );
    }

    #[test]
    fn rejects_bad_lens_time() {
        for bad in [
            "0,0",
            "0,0,0,0",
            "a,0,0",
            "0.9,0.9,0.5",
            "0,0,1.5",
            "0,nan,0",
        ] {
            assert!(bad.parse::<LensTime>().is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn dense_inputs_are_pointed_to_more_locations() {
        assert_eq!(locations_hint(16, 128), None);
        assert_eq!(locations_hint(64, 512), None);
        let hint = locations_hint(64, 128).expect("128 locations are too few at 64 spp");
        assert!(hint.contains("--rps 512"), "{hint}");
        assert!(locations_hint(u32::MAX, 1 << 16).is_some());
    }

    #[test]
    fn pixels_that_were_not_a_number_are_reported() {
        let facts = BufferFacts {
            samples: 4,
            coc: CocCoefficients { c0: 0.0, c1: 0.0 },
            width: 2,
            height: 2,
        };
        let clean = ReconstructStats::default();
        assert!(warnings(&clean, &facts).is_empty());
        let faulty = ReconstructStats {
            nan_pixels: 3,
            ..Default::default()
        };
        let lines = warnings(&faulty, &facts);
        assert_eq!(lines.len(), 1);
        assert!(lines[0].starts_with("warning: 3 pixels"), "{}", lines[0]);
    }

    #[test]
    fn image_extensions() {
        assert!(ensure_image_extension(Path::new("a.EXR")).is_ok());
        assert!(ensure_image_extension(Path::new("a.jpg")).is_err());
        assert!(ensure_image_extension(Path::new("a")).is_err());
    }
}
