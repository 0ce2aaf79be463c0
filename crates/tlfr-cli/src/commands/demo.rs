//! `tlfr demo [--out DIR]`: renders a scene at 4 samples per pixel, reconstructs it and
//! compares box filtering and reconstruction with a high-spp reference.

use super::reconstruct::tlfr_with_progress;
use super::{print_stdout, render_input};
use crate::progress::spinner;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tlfr_core::box_filter::box_integrate;
use tlfr_core::files;
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::psnr;
use tlfr_core::recon::ReconstructOptions;
use tlfr_render::{render_image, RenderOptions};

/// Arguments of `tlfr demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Directory to write the images into (created if missing).
    #[arg(long, default_value = "tlfr-demo")]
    pub out: PathBuf,
    /// Preset to render.
    #[arg(long, default_value = "butterflies")]
    pub scene: String,
    /// Image width in pixels.
    #[arg(long, default_value_t = 320, value_parser = clap::value_parser!(u32).range(1..=8192))]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 180, value_parser = clap::value_parser!(u32).range(1..=8192))]
    pub height: u32,
    /// Input samples per pixel.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub spp: u32,
    /// Samples per pixel of the reference image (one shadow ray each).
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(1..))]
    pub reference_spp: u32,
    /// Print neither progress nor timing details.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Renders, reconstructs, writes the images and prints the comparison table.
pub fn run(args: &Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    files::check_output(&args.out.join("side_by_side.png"))?;
    let (scene, options, buffer, render_seconds) =
        render_input(&args.scene, args.width, args.height, args.spp, args.quiet)?;

    let start = Instant::now();
    let boxed = box_integrate(&buffer);
    let box_seconds = start.elapsed().as_secs_f64();
    let samples = buffer.len();
    let (reconstruction, stats) = tlfr_with_progress(
        buffer,
        &ReconstructOptions::default(),
        args.quiet,
        &super::device::Backend::Cpu,
    )?;
    let tlfr_seconds = stats.hierarchy_seconds + stats.reconstruct_seconds;

    let reference_options = RenderOptions {
        spp: args.reference_spp,
        seed: 1000,
        ..options
    };
    let step = spinner(
        &format!("rendering the {}-spp reference", args.reference_spp),
        args.quiet,
    );
    // Its camera samples trace one shadow ray each, whatever the scene asks of the input:
    // the same expected image, and at 1024 spp the scene's extra shadow rays would cost
    // several times the rest of the demo.
    let mut reference_scene = scene;
    if let Some(light) = &mut reference_scene.light {
        light.samples = 1;
    }
    let start = Instant::now();
    let reference = render_image(&reference_scene, &reference_options, &|_| {})?;
    let reference_seconds = start.elapsed().as_secs_f64();
    step.finish_and_clear();

    for (name, image) in [
        ("input_box", &boxed),
        ("reconstruction", &reconstruction),
        ("reference", &reference),
    ] {
        write_both(&args.out, name, image)?;
    }
    let side = Image::side_by_side(&[&boxed, &reconstruction, &reference], 4);
    image::write(
        &side,
        &args.out.join("side_by_side.png"),
        &WriteOptions::default(),
    )?;

    let table = format!(
        "{scene} {w}x{h}, {spp} spp input ({samples} samples), images in {dir}\n\
         {:<28} {:>10} {:>10}\n\
         {:<28} {:>10.2} {:>10.3}\n\
         {:<28} {:>10.2} {:>10.3}\n\
         {:<28} {:>10} {:>10.3}\n\
         {:<28} {:>10} {:>10.3}\n",
        "image",
        "PSNR (dB)",
        "time (s)",
        format!("box filter, {} spp", args.spp),
        psnr(&boxed, &reference)?,
        box_seconds,
        format!(
            "tlfr, {} spp -> {} rps",
            args.spp,
            ReconstructOptions::default().rps
        ),
        psnr(&reconstruction, &reference)?,
        tlfr_seconds,
        format!("rendering the {} spp input", args.spp),
        "",
        render_seconds,
        format!("reference, {} spp", args.reference_spp),
        "",
        reference_seconds,
        scene = args.scene,
        w = args.width,
        h = args.height,
        spp = args.spp,
        dir = args.out.display(),
    );
    print_stdout(&table)
}

/// Writes `image` as `DIR/NAME.exr` (radiance) and `DIR/NAME.png` (preview).
fn write_both(dir: &Path, name: &str, image: &Image) -> anyhow::Result<()> {
    for extension in ["exr", "png"] {
        image::write(
            image,
            &dir.join(format!("{name}.{extension}")),
            &WriteOptions::default(),
        )?;
    }
    Ok(())
}
