//! The subcommands, one module each, and the helpers they share.

pub mod bench;
pub mod check;
pub mod compare;
pub mod convert;
pub mod demo;
pub mod device;
pub mod features;
pub mod frame_names;
pub mod info;
pub mod reconstruct;
pub mod refocus;
pub mod render;
pub mod tiled;

use anyhow::{bail, Context};
use std::io::Write;
use std::path::Path;
use std::time::Instant;
use tlfr_core::format::{v13, FormatKind};
use tlfr_core::{files, SampleBuffer};
use tlfr_render::{load_scene, render_samples, RenderOptions, Scene};

use crate::progress::spinner;

/// Fails when writing `output` would overwrite `input` (same path, link or hard link).
pub fn refuse_to_overwrite(input: &Path, output: &Path) -> anyhow::Result<()> {
    if !output.exists() {
        return Ok(());
    }
    let same = match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b || same_inode(&a, &b),
        _ => false,
    };
    if same {
        bail!(
            "{}: refusing to overwrite the input file {}",
            output.display(),
            input.display()
        );
    }
    Ok(())
}

#[cfg(unix)]
fn same_inode(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (a.metadata(), b.metadata()) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_inode(_: &Path, _: &Path) -> bool {
    false
}

/// Parses a finite number, for options where NaN or an infinity would silently give
/// garbage (`--exposure nan`).
pub fn finite_f32(text: &str) -> Result<f32, String> {
    match text.trim().parse::<f32>() {
        Ok(value) if value.is_finite() => Ok(value),
        Ok(value) => Err(format!("{value} is not a finite number")),
        Err(e) => Err(format!("`{text}`: {e}")),
    }
}

/// Fails unless a sample buffer of format `kind` can be written at `path` (and, for v1.3,
/// its header beside it): checked before any long work.
pub fn check_buffer_output(path: &Path, kind: FormatKind) -> anyhow::Result<()> {
    files::check_output(path)?;
    if matches!(kind, FormatKind::V13Binary | FormatKind::V13Text) {
        files::check_output(&v13::header_path(path))?;
    }
    Ok(())
}

/// Writes `text` to stdout, returning write failures (such as a closed pipe) as errors rather
/// than panicking as `println!` would.
pub fn print_stdout(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to standard output")
}

/// Whether `error` comes from writing into a closed pipe (`tlfr info x | head`), which is not
/// worth reporting.
pub fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Renders `scene` with the built-in ray tracer at `spp` as the input of a measurement (seed 1),
/// behind a spinner; returns the scene, the options used, the samples and the seconds taken.
pub fn render_input(
    scene_name: &str,
    width: u32,
    height: u32,
    spp: u32,
    quiet: bool,
) -> anyhow::Result<(Scene, RenderOptions, SampleBuffer, f64)> {
    let scene = load_scene(scene_name)?;
    let options = RenderOptions {
        width,
        height,
        spp,
        seed: 1,
        ..RenderOptions::default()
    };
    let step = spinner(&format!("rendering {scene_name} at {spp} spp"), quiet);
    let start = Instant::now();
    let buffer = render_samples(&scene, &options, &|_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    step.finish_and_clear();
    Ok((scene, options, buffer, seconds))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_same_file_through_another_spelling() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("a.bin");
        std::fs::write(&input, b"x").unwrap();
        let other_spelling = dir.path().join(".").join("a.bin");
        assert!(refuse_to_overwrite(&input, &other_spelling).is_err());
        assert!(refuse_to_overwrite(&input, &dir.path().join("b.bin")).is_ok());
    }

    #[cfg(unix)]
    #[test]
    fn refuses_hard_link_to_input() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("a.bin");
        std::fs::write(&input, b"x").unwrap();
        let link = dir.path().join("b.bin");
        std::fs::hard_link(&input, &link).unwrap();
        assert!(refuse_to_overwrite(&input, &link).is_err());
    }
}
