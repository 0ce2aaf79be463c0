//! `tlfr refocus IN --from D1 --to D2 --frames N -o DIR`: a focus pull reconstructed after the
//! fact from one sample buffer, and the focus options `tlfr reconstruct` shares.

use super::device::{Backend, DeviceArgs};
use super::finite_f32;
use crate::progress::{should_draw, with_threads};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tlfr_core::camera::focus_pull;
use tlfr_core::image::Image;
use tlfr_core::image::{self, WriteOptions};
use tlfr_core::recon::{ReconstructOptions, ReconstructStats, MAX_RPS};
use tlfr_core::refocus::{self, focus_buffer_at, refocus_buffer};
use tlfr_core::shadow::{ShadowBuffer, ShadowedBuffer};
use tlfr_core::{files, format, Camera, Refocus, SampleBuffer};

/// Focus and aperture options of `tlfr reconstruct` (method `tlfr`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct FocusArgs {
    /// Refocus at this distance (camera-space units) before reconstructing.
    #[arg(long, conflicts_with_all = ["focus_scale", "aperture_scale"])]
    pub focus_distance: Option<f64>,
    /// Lens radius (camera-space units) to reconstruct with; 0 gives a pinhole.
    #[arg(long, conflicts_with_all = ["focus_scale", "aperture_scale"])]
    pub aperture: Option<f64>,
    /// Multiply the focus distance by this factor before reconstructing.
    #[arg(long)]
    pub focus_scale: Option<f64>,
    /// Multiply the aperture by this factor before reconstructing; 0 gives a pinhole.
    #[arg(long)]
    pub aperture_scale: Option<f64>,
}

impl FocusArgs {
    /// Whether any focus option was given.
    pub fn is_set(&self) -> bool {
        self.refocus().is_some()
    }

    /// The requested change of focus, if any.
    pub fn refocus(&self) -> Option<Refocus> {
        if self.focus_scale.is_some() || self.aperture_scale.is_some() {
            return Some(Refocus::Scale {
                focus_scale: self.focus_scale.unwrap_or(1.0),
                aperture_scale: self.aperture_scale.unwrap_or(1.0),
            });
        }
        if self.focus_distance.is_some() || self.aperture.is_some() {
            return Some(Refocus::ThinLens {
                focus_distance: self.focus_distance,
                aperture: self.aperture,
            });
        }
        None
    }

    /// `buffer` with the requested focus, its samples moved accordingly; an absolute
    /// distance without a thin lens is taken relative to the coefficients' own focus distance.
    pub fn apply(&self, buffer: SampleBuffer) -> anyhow::Result<SampleBuffer> {
        let refocused = match self.refocus() {
            None => return Ok(buffer),
            Some(Refocus::ThinLens {
                focus_distance: Some(distance),
                aperture,
            }) => focus_buffer_at(&buffer, distance, aperture),
            Some(refocus) => refocus_buffer(&buffer, refocus),
        };
        refocused.context("cannot refocus")
    }
}

/// What `tlfr reconstruct` reconstructs: camera samples, with the shadow light field of
/// their area light when the file has one (7D reconstruction).
pub struct Input {
    /// Camera samples.
    pub camera: SampleBuffer,
    /// The shadow light field, if any and not disabled.
    pub shadow: Option<ShadowBuffer>,
    /// Whether the samples are still those of their own lens (refocused at most, see
    /// [`refocus::keeps_rays`]), so that their box estimate may be blended in.
    pub keeps_rays: bool,
    /// A note when refocusing moved samples further than the buffer's guard band reaches.
    pub guard_band_note: Option<String>,
}

impl Input {
    /// Loads `path`, with its shadow light field unless `no_shadows`, refocused as `focus`
    /// asks (the camera samples only: the light's "lens" does not change).
    pub fn load(path: &Path, focus: &FocusArgs, no_shadows: bool) -> anyhow::Result<Input> {
        let (camera, shadow) = if no_shadows {
            (format::load(path)?, None)
        } else {
            format::load_with_shadow(path)?
        };
        let rendered = camera.camera.clone();
        let band = refocus::guard_band(&camera);
        let camera = focus.apply(camera)?;
        // Without a focus option nothing moved: no pass over the samples for a note.
        let guard_band_note = focus
            .is_set()
            .then(|| refocus::largest_shift(&camera, &rendered, &camera.camera))
            .and_then(|shift| guard_band_note(shift, band));
        Ok(Input {
            keeps_rays: refocus::keeps_rays(&rendered, &camera.camera),
            guard_band_note,
            camera,
            shadow,
        })
    }

    /// Reconstructs `camera` (this input's samples, possibly refocused) on `backend`, with
    /// soft shadows when this input has a shadow light field.
    pub fn reconstruct(
        &self,
        camera: SampleBuffer,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
        backend: &Backend,
    ) -> anyhow::Result<(Image, ReconstructStats)> {
        Ok(match &self.shadow {
            None => {
                let (image, stats, _) = backend.reconstruct(camera, options, progress)?;
                (image, stats)
            }
            Some(shadow) => {
                let shadowed = ShadowedBuffer {
                    camera,
                    shadow: shadow.clone(),
                };
                let (image, stats, _) =
                    backend.reconstruct_shadowed(&shadowed, options, progress)?;
                (image, stats)
            }
        })
    }
}

/// Refocused samples may move by this many pixels more than the guard band before the
/// border's missing rays are worth a note (foliage at 160x90, refocused with a change of 1 px,
/// came out no worse without a band than with one; with 2 px and more, worse).
const NEGLIGIBLE_SHIFT: f64 = 1.0;

/// A note for a refocus that moves samples seen through the lens edge by up to `shift`
/// pixels when the buffer's guard band is `band` pixels: the image's border then lacks the
/// rays from beyond the film. `None` when the band covers the shift.
pub fn guard_band_note(shift: f64, band: u32) -> Option<String> {
    let needed = shift.ceil() as u32;
    (shift > band as f64 + NEGLIGIBLE_SHIFT).then(|| {
        format!(
            "note: the new focus moves samples by up to {needed} px but the buffer's guard \
             band is {band} px, so the image's outer {} px lack the rays from beyond it \
             (tlfr render --overscan {needed} supplies them)",
            needed - band
        )
    })
}

/// Arguments of `tlfr refocus`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to reconstruct from (.bin, .txt or .tlfr).
    pub input: PathBuf,
    /// Focus distance of the first frame (camera-space units).
    #[arg(long)]
    pub from: f64,
    /// Focus distance of the last frame (camera-space units).
    #[arg(long)]
    pub to: f64,
    /// Number of frames, evenly spaced in inverse focus distance.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub frames: u32,
    /// Lens radius of every frame (camera-space units; default: the buffer's own).
    #[arg(long)]
    pub aperture: Option<f64>,
    /// Directory for the frames `frame_NNNN.exr` and `frame_NNNN.png` (created if missing).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Reconstructed locations per pixel, 1 to 65536.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..=MAX_RPS as i64))]
    pub rps: u32,
    /// Seed of the reconstruction locations, the same for every frame.
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// Worker threads (default: all cores). The frames do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// Exposure in stops applied to the PNG frames.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite_f32)]
    pub exposure: f32,
    /// Print neither progress nor the closing summary.
    #[arg(long, short)]
    pub quiet: bool,
    /// The device that reconstructs.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Reconstructs every frame of the focus pull independently from the same samples and seed
/// (with soft shadows when the input holds a shadow light field).
pub fn run(args: &Args) -> anyhow::Result<()> {
    let distances = focus_pull(args.from, args.to, args.frames)?;
    if args.output.is_file() {
        bail!("{}: is a file, expected a directory", args.output.display());
    }
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create {}", args.output.display()))?;
    files::check_output(&args.output.join("frame_0000.exr"))?;
    let threads = args.threads.map(|n| n as usize);
    with_threads(threads, || -> anyhow::Result<()> {
        let input = Input::load(&args.input, &FocusArgs::default(), false)?;
        let backend = Backend::open(&args.device)?;
        let buffer = &input.camera;
        // Check every frame's focus before the first long reconstruction.
        let cameras = distances
            .iter()
            .map(|&d| {
                buffer
                    .camera
                    .focused_at(buffer.width, buffer.height, d, args.aperture)
            })
            .collect::<tlfr_core::Result<Vec<Camera>>>()
            .context("cannot refocus")?;
        let shift = cameras
            .iter()
            .map(|camera| refocus::largest_shift(buffer, &buffer.camera, camera))
            .fold(0.0, f64::max);
        let band = refocus::guard_band(buffer);
        if let Some(note) = guard_band_note(shift, band).filter(|_| !args.quiet) {
            eprintln!("{note}");
        }
        let bar = progress_bar(args.frames as u64, args.quiet);
        let start = Instant::now();
        let mut queries = 0u64;
        let write = WriteOptions {
            exposure: args.exposure,
        };
        for (index, camera) in cameras.into_iter().enumerate() {
            let options = ReconstructOptions {
                rps: args.rps,
                at: None,
                seed: args.seed,
                blend_with_box: refocus::keeps_rays(&buffer.camera, &camera),
                lens_integral: false,
            };
            let (frame, stats) = input.reconstruct(
                refocus::with_camera(buffer, camera),
                &options,
                &|_, _| (),
                &backend,
            )?;
            queries += stats.queries;
            let stem = args.output.join(format!("frame_{index:04}"));
            image::write(
                &frame,
                &stem.with_extension("exr"),
                &WriteOptions::default(),
            )?;
            image::write(&frame, &stem.with_extension("png"), &write)?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        if !args.quiet {
            eprintln!("{}", summary(args, queries, start.elapsed().as_secs_f64()));
        }
        Ok(())
    })?
}

/// The line printed once every frame is written (whether or not stderr is a terminal).
fn summary(args: &Args, queries: u64, seconds: f64) -> String {
    format!(
        "refocus: {} frames, focus {} to {}, written to {} in {seconds:.2} s ({:.2} M queries/s)",
        args.frames,
        args.from,
        args.to,
        args.output.display(),
        queries as f64 / seconds.max(1e-9) * 1e-6
    )
}

fn progress_bar(total: u64, quiet: bool) -> ProgressBar {
    let target = if should_draw(quiet) {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(total), target);
    let style = ProgressStyle::with_template("{bar:40} {pos}/{len} frames [{elapsed} / {eta}]")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_flags_win_and_default_to_one() {
        let args = FocusArgs {
            aperture_scale: Some(0.5),
            ..Default::default()
        };
        assert_eq!(
            args.refocus(),
            Some(Refocus::Scale {
                focus_scale: 1.0,
                aperture_scale: 0.5
            })
        );
        assert!(!FocusArgs::default().is_set());
    }

    #[test]
    fn a_shift_past_the_guard_band_gets_a_note_naming_the_band_it_needs() {
        assert_eq!(guard_band_note(0.0, 0), None);
        assert_eq!(guard_band_note(6.5, 6), None);
        let note = guard_band_note(6.4, 0).expect("6.4 px without a band");
        assert!(
            note.contains("--overscan 7") && note.contains("outer 7 px"),
            "{note}"
        );
        let note = guard_band_note(12.2, 6).expect("12.2 px with a 6 px band");
        assert!(
            note.contains("--overscan 13") && note.contains("outer 7 px"),
            "{note}"
        );
    }
}
