//! `tlfr reconstruct --aux`: the albedo, normal and depth of every pixel, reconstructed with
//! the visibility of its colour, written beside the image.

use super::refuse_to_overwrite;
use crate::progress::should_draw;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use tlfr_core::image::{self, ExrLayer, Image, WriteOptions};
use tlfr_core::recon::features::{FeatureReconstructor, Features};
use tlfr_core::recon::ReconstructOptions;
use tlfr_core::sample::channel_names::{ALBEDO, NORMAL};
use tlfr_core::{files, SampleBuffer};

/// The features: the name of each (its EXR layer and the suffix of its PFM file) and its
/// channels.
const LAYERS: [(&str, &[&str]); 3] = [
    ("albedo", &["R", "G", "B"]),
    ("normal", &["X", "Y", "Z"]),
    ("depth", &["Z"]),
];

/// Whether `path` names a PFM file.
fn is_pfm(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("pfm"))
}

/// The files the features of an image written to `output` go to besides `output` itself:
/// `OUT.albedo.pfm`, `OUT.normal.pfm` and `OUT.depth.pfm` beside a .pfm, none beside an .exr
/// (which holds them as layers).
pub fn side_paths(output: &Path) -> Vec<PathBuf> {
    if !is_pfm(output) {
        return Vec::new();
    }
    LAYERS
        .iter()
        .map(|(name, _)| output.with_extension(format!("{name}.pfm")))
        .collect()
}

/// Fails, before any long work, unless the features can be written with `output`: an .exr
/// or .pfm output, and side files that can be written and are not `input`.
pub fn check_outputs(input: &Path, output: &Path) -> anyhow::Result<()> {
    let exr = output
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if !exr && !is_pfm(output) {
        bail!(
            "{}: --aux writes float features, as layers of an .exr or as .pfm files beside a \
             .pfm; a .png holds only a colour preview",
            output.display()
        );
    }
    for path in side_paths(output) {
        files::check_output(&path)?;
        refuse_to_overwrite(input, &path)?;
    }
    Ok(())
}

/// Fails unless `buffer` (read from `input`) carries the channels the features need,
/// naming those it lacks.
pub fn ensure_channels(buffer: &SampleBuffer, input: &Path) -> anyhow::Result<()> {
    let missing: Vec<String> = [ALBEDO, NORMAL]
        .iter()
        .filter(|name| buffer.channel(name).is_none())
        .map(|name| format!("`{name}`"))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{}: --aux needs the samples' `albedo` and `normal` channels, and the buffer has no \
             {} channel (depth, from the samples' w, is always there); `tlfr render \
             --extra-channels` stores them",
            input.display(),
            missing.join(" or ")
        );
    }
    Ok(())
}

/// The features of `buffer` at the locations of `options`, on the CPU, with a progress bar
/// unless `quiet` or not on a terminal.
pub fn reconstruct(
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
    quiet: bool,
) -> anyhow::Result<Features> {
    let bar = ProgressBar::with_draw_target(
        None,
        if should_draw(quiet) {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    if let Ok(style) = ProgressStyle::with_template("features {bar:40} {pos}/{len} rows [{eta}]") {
        bar.set_style(style);
    }
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let features = FeatureReconstructor::new(buffer)?.reconstruct(options, &progress);
    bar.finish_and_clear();
    Ok(features?)
}

/// Writes `image` to `output` with its `features`: as layers of an .exr, else as .pfm files
/// beside it ([`side_paths`]). Returns the files written besides `output`.
pub fn write(
    image: &Image,
    features: &Features,
    output: &Path,
    options: &WriteOptions,
) -> anyhow::Result<Vec<PathBuf>> {
    let albedo = features
        .albedo
        .as_ref()
        .context("no albedo reconstructed")?;
    let normal = features
        .normal
        .as_ref()
        .context("no normal reconstructed")?;
    let images = [albedo, normal, &features.depth];
    let sides = side_paths(output);
    if sides.is_empty() {
        let layers: Vec<ExrLayer> = LAYERS
            .iter()
            .zip(images)
            .map(|(&(name, channels), image)| ExrLayer {
                name,
                channels,
                image,
            })
            .collect();
        image::write_exr_with_layers(image, &layers, output)?;
        return Ok(sides);
    }
    image::write(image, output, options)?;
    for ((path, feature), (_, channels)) in sides.iter().zip(images).zip(LAYERS) {
        if channels.len() == 1 {
            image::write_grey_pfm(feature, path)?;
        } else {
            image::write(feature, path, options)?;
        }
    }
    Ok(sides)
}
