//! `tlfr render SCENE`: render a preset or scene file with the built-in ray tracer, to a
//! sample buffer (`-o`, format by extension) or a box-filtered image (`--image`).

use super::check_buffer_output;
use super::frame_names::FrameNames;
use crate::progress::{should_draw, with_threads};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tlfr_core::files;
use tlfr_core::format::{self, native, FormatKind};
use tlfr_core::image::{self, WriteOptions};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::{
    load_scene_frame, pilot_rate, render_image, render_samples, render_to_native, RenderOptions,
    Sampler, Scene,
};

/// Arguments of `tlfr render`.
#[derive(clap::Args)]
pub struct Args {
    /// Preset name (butterflies, chairs, foliage, shadows, excavator, defocus_spheres,
    /// defocus_pebbles, texture_checker, texture_waves, dof_motion_toys) or scene JSON file.
    pub scene: String,
    /// Samples per pixel.
    #[arg(long)]
    pub spp: u32,
    /// Image width in pixels.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 180)]
    pub height: u32,
    /// Seed of the sampling patterns.
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// How samples are placed in each pixel: `sobol` (Owen-scrambled Sobol, stratified) or
    /// `independent` (uniform random numbers, as many renderers' default samplers give).
    #[arg(long, default_value = "sobol", value_parser = ["sobol", "independent"])]
    pub sampler: String,
    /// Sample buffer to write (.tlfr, .bin or .txt); .tlfr is streamed to disk.
    #[arg(
        short,
        long,
        conflicts_with = "image",
        required_unless_present = "image"
    )]
    pub output: Option<PathBuf>,
    /// Box-filtered image to write instead (.exr, .pfm or .png), in constant memory.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Also store albedo, normal, direct and indirect channels (.tlfr only).
    #[arg(long)]
    pub extra_channels: bool,
    /// Also render the shadow light field of the area light at this many light-space rays
    /// per grid pixel on average, for soft-shadow reconstruction (.tlfr only; the camera
    /// samples then trace no shadow rays and carry direct, indirect, position and normal
    /// channels). The rays are concentrated where the camera samples look the light field up,
    /// on the receivers near the camera.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub shadow_spp: Option<u32>,
    /// Grid of the shadow light field, `WIDTHxHEIGHT` (default: the image size, guard band
    /// included).
    #[arg(long, value_name = "WxH", requires = "shadow_spp")]
    pub shadow_grid: Option<String>,
    /// Guard band of extra pixels rendered on each side of the image (sample buffers only).
    /// The buffer records the image as its display window: reconstruction writes only the
    /// image, but refocusing and strong blur near the edges use the band's samples. Refocus
    /// needs about the largest change of circle-of-confusion radius, in pixels.
    #[arg(long, default_value_t = 0, value_name = "PIXELS")]
    pub overscan: u32,
    /// Render an animation of this many frames, frame k's shutter being [k, k+1] of the
    /// scene's motion. `-o` or `--image` then names each frame with `{frame}` or `{frame:04}`
    /// (e.g. `out_{frame:04}.tlfr`). Every frame has the same sampling patterns (`--seed`),
    /// so a static pixel gets the same samples in every frame.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub frames: Option<u32>,
    /// The first frame rendered (alone, or the first of `--frames`).
    #[arg(long, default_value_t = 0)]
    pub first_frame: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print neither progress nor statistics.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Renders the scene as asked and reports the sample rate.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let options = RenderOptions {
        width: args.width,
        height: args.height,
        spp: args.spp,
        seed: args.seed,
        extra_channels: args.extra_channels,
        overscan: args.overscan,
        sampler: Sampler::from_name(&args.sampler).expect("clap checked the name"),
    };
    let frames = frame_numbers(args)?;
    // Check output names before the (possibly long) render.
    let targets = frames
        .clone()
        .map(|frame| target(args, frame))
        .collect::<anyhow::Result<Vec<Target>>>()?;
    let first = &targets[0];
    let native_output = matches!(first, Target::Samples(FormatKind::Native, _));
    if args.overscan > 0 && !native_output {
        bail!(
            "--overscan needs a .tlfr sample buffer output (images have no guard band, v1.3 \
             cannot record the display window)"
        );
    }
    if args.extra_channels && !native_output {
        bail!("--extra-channels needs a .tlfr output (v1.3 and images have no channels)");
    }
    let shadow = shadow_options(args)?;
    if shadow.is_some() && !native_output {
        bail!("--shadow-spp needs a .tlfr output, which stores the shadow light field");
    }
    let animated = args.frames.is_some();
    for (frame, target) in frames.zip(&targets) {
        let scene = load_scene_frame(&args.scene, frame)
            .with_context(|| format!("cannot load scene `{}`", args.scene))?;
        if animated && !args.quiet {
            eprintln!("frame {frame} -> {}", target.path().display());
        }
        match (&shadow, target) {
            (Some(shadow), Target::Samples(_, path)) => {
                render_with_shadows(&scene, &options, shadow, path, args)?
            }
            _ => render_frame(&scene, &options, target, args)?,
        }
    }
    Ok(())
}

/// The frames to render: `--first-frame` and the `--frames` after it.
fn frame_numbers(args: &Args) -> anyhow::Result<std::ops::Range<u32>> {
    let count = args.frames.unwrap_or(1);
    match args.first_frame.checked_add(count) {
        Some(end) => Ok(args.first_frame..end),
        None => bail!(
            "--first-frame {} and --frames {count} go past frame {}",
            args.first_frame,
            u32::MAX
        ),
    }
}

/// Where frame `frame` goes, its name checked: `-o`'s or `--image`'s name with the frame's
/// number in its placeholders.
fn target(args: &Args, frame: u32) -> anyhow::Result<Target> {
    let (given, samples) = match (&args.output, &args.image) {
        (Some(out), None) => (out, true),
        (None, Some(img)) => (img, false),
        _ => bail!("give exactly one of -o/--output and --image"),
    };
    let path = if args.frames.is_some() {
        let names = FrameNames::parse(given)?;
        if args.frames > Some(1) && !names.has_placeholder() {
            bail!(
                "{}: --frames renders several frames; put `{{frame}}` or `{{frame:04}}` in the \
                 name so that each frame has its own file",
                given.display()
            );
        }
        names.name(frame)
    } else {
        given.clone()
    };
    if samples {
        let kind = FormatKind::from_path(&path)?;
        check_buffer_output(&path, kind)?;
        Ok(Target::Samples(kind, path))
    } else {
        let path = check_image_name(&path)?;
        files::check_output(&path)?;
        Ok(Target::Image(path))
    }
}

/// Renders one frame of camera samples, or its image, with progress, and reports the rate.
fn render_frame(
    scene: &Scene,
    options: &RenderOptions,
    target: &Target,
    args: &Args,
) -> anyhow::Result<()> {
    let total = film_samples(options);
    if !args.quiet {
        let threads = args
            .threads
            .unwrap_or_else(rayon::current_num_threads)
            .max(1);
        if let Some(note) = long_render_note(scene, options, total, threads)? {
            eprintln!("{note}");
        }
    }
    let bar = progress_bar(total, args.quiet);
    let start = Instant::now();
    let tick = |n: u64| bar.inc(n);
    with_threads(args.threads, || render(scene, options, target, &tick))??;
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    if !args.quiet {
        eprintln!(
            "{}: {total} samples in {seconds:.2} s, {:.3} M samples/s",
            args.scene,
            total as f64 / seconds.max(1e-9) / 1e6
        );
    }
    Ok(())
}

/// Renders expected to take longer than this get a note with the estimate first.
const LONG_RENDER_SECONDS: f64 = 60.0;

/// Renders of fewer camera samples than this are not estimated (they take seconds at most).
const ESTIMATED_FROM_SAMPLES: u64 = 1 << 20;

/// A note with the estimated time of a long render, from a pilot of its own samples;
/// `None` for short ones.
fn long_render_note(
    scene: &Scene,
    options: &RenderOptions,
    total: u64,
    threads: usize,
) -> anyhow::Result<Option<String>> {
    if total < ESTIMATED_FROM_SAMPLES {
        return Ok(None);
    }
    let rate = pilot_rate(scene, options)?;
    let seconds = total as f64 / (rate * threads as f64);
    if seconds < LONG_RENDER_SECONDS {
        return Ok(None);
    }
    let shadow_rays = scene.light.map_or(0, |light| light.samples.max(1));
    Ok(Some(format!(
        "note: {:.1} M camera samples with {shadow_rays} shadow ray{} each take about {} on \
         {threads} thread{} (a pilot rendered {:.0} k samples/s per thread); fewer samples \
         per pixel or pixels shorten it",
        total as f64 * 1e-6,
        if shadow_rays == 1 { "" } else { "s" },
        duration(seconds),
        if threads == 1 { "" } else { "s" },
        rate * 1e-3
    )))
}

/// `seconds` in words: `45 s`, `13 min`, `2.5 h`.
fn duration(seconds: f64) -> String {
    if seconds < 90.0 {
        format!("{seconds:.0} s")
    } else if seconds < 5400.0 {
        format!("{:.0} min", seconds / 60.0)
    } else {
        format!("{:.1} h", seconds / 3600.0)
    }
}

/// Samples of the whole film (image and guard band), saturating: the renderer refuses sizes
/// whose count would not fit.
fn film_samples(options: &RenderOptions) -> u64 {
    let film = |side: u32| side as u64 + 2 * options.overscan as u64;
    film(options.width)
        .saturating_mul(film(options.height))
        .saturating_mul(options.spp as u64)
}

/// The shadow light field's options, when `--shadow-spp` asks for one.
fn shadow_options(args: &Args) -> anyhow::Result<Option<ShadowOptions>> {
    let Some(spp) = args.shadow_spp else {
        return Ok(None);
    };
    let (width, height) = match &args.shadow_grid {
        None => (
            args.width.saturating_add(args.overscan.saturating_mul(2)),
            args.height.saturating_add(args.overscan.saturating_mul(2)),
        ),
        Some(text) => parse_grid(text)?,
    };
    Ok(Some(ShadowOptions { width, height, spp }))
}

fn parse_grid(text: &str) -> anyhow::Result<(u32, u32)> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse::<u32>().ok()?, h.trim().parse::<u32>().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 && w <= 1 << 16 && h <= 1 << 16 => Ok((w, h)),
        _ => bail!("--shadow-grid `{text}`: expected WIDTHxHEIGHT, each in 1..=65536"),
    }
}

/// Renders camera samples and the shadow light field into one `.tlfr` file.
fn render_with_shadows(
    scene: &Scene,
    options: &RenderOptions,
    shadow: &ShadowOptions,
    path: &Path,
    args: &Args,
) -> anyhow::Result<()> {
    let light_rays = (shadow.width as u64 * shadow.height as u64).saturating_mul(shadow.spp as u64);
    let total = film_samples(options).saturating_add(light_rays);
    let bar = progress_bar(total, args.quiet);
    let start = Instant::now();
    let tick = |n: u64| bar.inc(n);
    let (shadowed, rays) = with_threads(args.threads, || {
        render_shadowed(scene, options, shadow, &tick)
    })??;
    bar.finish_and_clear();
    native::write_with_shadow(&shadowed.camera, Some(&shadowed.shadow), path)?;
    if !args.quiet {
        let film = |side: u32| side as f64 + 2.0 * options.overscan as f64;
        let pixels = film(options.width) * film(options.height);
        eprintln!(
            "{}: {} camera rays + {} light-space rays ({:.1} rays per rendered pixel) in {:.2} s",
            args.scene,
            rays.camera,
            rays.light,
            (rays.camera + rays.light) as f64 / pixels,
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

enum Target {
    Samples(FormatKind, PathBuf),
    Image(PathBuf),
}

impl Target {
    fn path(&self) -> &Path {
        match self {
            Target::Samples(_, path) | Target::Image(path) => path,
        }
    }
}

fn check_image_name(path: &Path) -> anyhow::Result<PathBuf> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("exr" | "pfm" | "png") => Ok(path.to_path_buf()),
        _ => bail!(
            "{}: unknown image extension (expected .exr, .pfm or .png)",
            path.display()
        ),
    }
}

fn render(
    scene: &Scene,
    options: &RenderOptions,
    target: &Target,
    tick: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<()> {
    match target {
        Target::Samples(FormatKind::Native, path) => render_to_native(scene, options, path, tick)?,
        Target::Samples(_, path) => {
            let buffer = render_samples(scene, options, tick)?;
            format::save(&buffer, path)?;
        }
        Target::Image(path) => {
            let img = render_image(scene, options, tick)?;
            image::write(&img, path, &WriteOptions::default())?;
        }
    }
    Ok(())
}

fn progress_bar(total: u64, quiet: bool) -> ProgressBar {
    let target = if should_draw(quiet) {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total), target);
    let style = ProgressStyle::with_template(
        "{bar:40} {percent:>3}% {human_pos}/{human_len} samples, {per_sec} [{elapsed} / {eta}]",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_naturally() {
        assert_eq!(duration(45.2), "45 s");
        assert_eq!(duration(780.0), "13 min");
        assert_eq!(duration(9000.0), "2.5 h");
    }

    #[test]
    fn short_renders_get_no_note() {
        let scene = tlfr_render::load_scene("shadows").unwrap();
        let options = RenderOptions {
            width: 32,
            height: 18,
            spp: 4,
            ..RenderOptions::default()
        };
        assert_eq!(long_render_note(&scene, &options, 2304, 2).unwrap(), None);
    }
}
