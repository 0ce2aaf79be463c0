//! `tlfr info FILE`: describe a sample buffer.

use super::print_stdout;
use anyhow::Context;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tlfr_core::format::{self, native, FormatKind};
use tlfr_core::recon::preprocess::coc_limit;
use tlfr_core::recon::DroppedCounts;
use tlfr_core::shadow::{ShadowBuffer, SHADOW_SECTION};
use tlfr_core::{Camera, Sample, SampleBuffer};

/// Arguments of `tlfr info`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to describe (.bin, .txt or .tlfr).
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Loads the buffer and prints its description.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let kind = FormatKind::from_path(&args.file)?;
    let buffer = format::load(&args.file)?;
    let file_size = std::fs::metadata(&args.file)
        .with_context(|| format!("{}: cannot read its size", args.file.display()))?
        .len();
    let summary = Summary::of(&args.file, kind.name(), file_size, &buffer);
    let sections = match kind {
        FormatKind::Native => Some(Sections::of(&args.file)?),
        _ => None,
    };
    let text = if args.json {
        let mut value = summary.to_json();
        if let (Some(sections), Some(object)) = (&sections, value.as_object_mut()) {
            object.insert("sections".into(), sections.to_json());
        }
        format!("{value:#}\n")
    } else {
        let mut text = summary.to_text();
        if let Some(sections) = &sections {
            text.push_str(&sections.to_text());
        }
        text
    };
    print_stdout(&text)
}

/// The sections of a `.tlfr` file and, when present, its shadow light field.
struct Sections {
    names: Vec<String>,
    shadow: Option<ShadowBuffer>,
}

impl Sections {
    fn of(path: &Path) -> anyhow::Result<Sections> {
        let names = native::section_names(path)?;
        let shadow = if names.iter().any(|n| n == SHADOW_SECTION) {
            native::read_with_shadow(path)?.1
        } else {
            None
        };
        Ok(Sections { names, shadow })
    }

    fn to_text(&self) -> String {
        let mut out = format!("{:<16}{}\n", "sections", self.names.join(", "));
        if let Some(shadow) = &self.shadow {
            let p = &shadow.projection;
            let (min, max) = shadow.samples.spp_range();
            let _ = writeln!(
                out,
                "{:<16}corner {:?}, edges {:?} and {:?}, radiance {:?}",
                "area light", p.light.corner, p.light.edge_u, p.light.edge_v, p.light.radiance
            );
            let _ = writeln!(
                out,
                "{:<16}{} x {} grid, virtual plane at depth {:.4}, {} samples ({min} .. {max} per pixel)",
                "shadow field",
                shadow.samples.width,
                shadow.samples.height,
                p.plane_depth,
                shadow.samples.len()
            );
        }
        out
    }

    fn to_json(&self) -> Value {
        let shadow = self.shadow.as_ref().map(|s| {
            json!({
                "light": s.projection.light,
                "plane_depth": s.projection.plane_depth,
                "width": s.samples.width,
                "height": s.samples.height,
                "sample_count": s.samples.len(),
            })
        });
        json!({ "names": self.names, "shadow": shadow })
    }
}

/// The v1.3 names of the numeric fields whose ranges are reported, in record order.
const FIELD_NAMES: [&str; 14] = [
    "x", "y", "w", "u", "v", "t", "r", "g", "b", "mv_x", "mv_y", "mv_w", "dwdx", "dwdy",
];

fn fields(s: &Sample) -> [f32; 14] {
    [
        s.x,
        s.y,
        s.w,
        s.u,
        s.v,
        s.t,
        s.radiance[0],
        s.radiance[1],
        s.radiance[2],
        s.motion[0],
        s.motion[1],
        s.motion[2],
        s.dwdx,
        s.dwdy,
    ]
}

/// Per-field `(min, max)`, in the order of [`FIELD_NAMES`].
type Ranges = [(f32, f32); 14];

fn ranges(samples: &[Sample]) -> Option<Ranges> {
    let empty = [(f32::INFINITY, f32::NEG_INFINITY); 14];
    let merge = |mut a: Ranges, b: Ranges| {
        for (a, b) in a.iter_mut().zip(b) {
            *a = (a.0.min(b.0), a.1.max(b.1));
        }
        a
    };
    let ranges = samples
        .par_iter()
        .fold(
            || empty,
            |acc, s| merge(acc, fields(s).map(|value| (value, value))),
        )
        .reduce(|| empty, merge);
    (!samples.is_empty()).then_some(ranges)
}

/// Everything `tlfr info` reports about one buffer.
struct Summary<'a> {
    path: &'a Path,
    format: &'static str,
    file_size: u64,
    width: u32,
    height: u32,
    sample_count: usize,
    spp: (u32, u32),
    camera: &'a Camera,
    ranges: Option<Ranges>,
    channels: Vec<(String, u32)>,
    behind_camera: usize,
    out_of_range: u64,
    far_edge: usize,
}

impl<'a> Summary<'a> {
    fn of(path: &'a Path, format: &'static str, file_size: u64, buffer: &'a SampleBuffer) -> Self {
        Summary {
            path,
            format,
            file_size,
            width: buffer.width,
            height: buffer.height,
            sample_count: buffer.len(),
            spp: buffer.spp_range(),
            camera: &buffer.camera,
            ranges: ranges(&buffer.samples),
            channels: buffer
                .channels
                .iter()
                .map(|c| (c.name.clone(), c.components))
                .collect(),
            behind_camera: buffer.behind_camera_count(),
            out_of_range: DroppedCounts::of(buffer).out_of_range,
            far_edge: buffer.far_edge_count(),
        }
    }

    fn to_text(&self) -> String {
        let camera = self.camera;
        let mut out = String::new();
        let mut line = |label: &str, value: String| {
            let _ = writeln!(out, "{label:<16}{value}");
        };
        line("file", self.path.display().to_string());
        line("format", self.format.to_string());
        line("file size", format_bytes(self.file_size));
        line("image", format!("{} x {} pixels", self.width, self.height));
        if let Some(w) = camera.display_window {
            line(
                "display window",
                format!(
                    "{} x {} pixels at ({}, {}): overscan",
                    w.width, w.height, w.x, w.y
                ),
            );
        }
        line("samples", self.sample_count.to_string());
        line("spp", format!("{} .. {}", self.spp.0, self.spp.1));
        line(
            "CoC",
            format!(
                "C0 = {}, C1 = {} (coc radius = C0/w + C1 pixels)",
                camera.coc.c0, camera.coc.c1
            ),
        );
        line(
            "focus (implied)",
            match camera.coc.focus_distance() {
                _ if camera.coc.is_pinhole() => "none: pinhole".to_string(),
                Some(focus) => format!("{focus} (-C0/C1)"),
                None => "none: C1 = 0".to_string(),
            },
        );
        line(
            "thin lens",
            match &camera.thin_lens {
                Some(lens) => format!(
                    "fov_y {:.4} deg, focus distance {}, lens radius {}",
                    lens.fov_y.to_degrees(),
                    lens.focus_distance,
                    lens.lens_radius
                ),
                None => "unknown".to_string(),
            },
        );
        match &camera.pixel_to_camera {
            Some(matrix) => {
                for (i, row) in matrix.iter().enumerate() {
                    let label = if i == 0 { "pixel to camera" } else { "" };
                    line(label, format!("{row:?}"));
                }
            }
            None => line("pixel to camera", "unknown".to_string()),
        }
        line(
            "shutter",
            format!("[{}, {}]", camera.shutter[0], camera.shutter[1]),
        );
        line("motion model", camera.motion_model.name().to_string());
        line(
            "channels",
            if self.channels.is_empty() {
                "none".to_string()
            } else {
                let names: Vec<String> = self
                    .channels
                    .iter()
                    .map(|(name, components)| format!("{name} ({components})"))
                    .collect();
                names.join(", ")
            },
        );
        line(
            "behind camera",
            format!("{} samples (dropped by reconstruction)", self.behind_camera),
        );
        if self.out_of_range > 0 {
            line(
                "out of range",
                format!(
                    "{} samples with a circle of confusion over {} px at their depth or a \
                     position out of range (dropped by reconstruction)",
                    self.out_of_range,
                    coc_limit(self.width, self.height)
                ),
            );
        }
        if self.far_edge > 0 {
            line(
                "far edge",
                format!(
                    "{} samples at x = {} or y = {} (float32 rounding), counted in the last \
                     column or row",
                    self.far_edge, self.width, self.height
                ),
            );
        }
        match &self.ranges {
            Some(ranges) => {
                line("value ranges", "min .. max".to_string());
                for (name, (min, max)) in FIELD_NAMES.iter().zip(ranges) {
                    line(&format!("  {name}"), format!("{min} .. {max}"));
                }
            }
            None => line("value ranges", "none: no samples".to_string()),
        }
        out
    }

    fn to_json(&self) -> Value {
        let camera = self.camera;
        let ranges: serde_json::Map<String, Value> = match &self.ranges {
            Some(ranges) => FIELD_NAMES
                .iter()
                .zip(ranges)
                .map(|(name, &(min, max))| {
                    (
                        name.to_string(),
                        json!({"min": shortest(min), "max": shortest(max)}),
                    )
                })
                .collect(),
            None => serde_json::Map::new(),
        };
        let thin_lens = camera.thin_lens.map(|lens| {
            json!({
                "fov_y_radians": lens.fov_y,
                "focus_distance": lens.focus_distance,
                "lens_radius": lens.lens_radius,
            })
        });
        let channels: Vec<Value> = self
            .channels
            .iter()
            .map(|(name, components)| json!({"name": name, "components": components}))
            .collect();
        json!({
            "file": self.path.display().to_string(),
            "format": self.format,
            "file_size": self.file_size,
            "width": self.width,
            "height": self.height,
            "samples": self.sample_count,
            "spp_min": self.spp.0,
            "spp_max": self.spp.1,
            "camera": {
                "c0": camera.coc.c0,
                "c1": camera.coc.c1,
                "focus_distance_implied": camera.coc.focus_distance(),
                "thin_lens": thin_lens,
                "pixel_to_camera": camera.pixel_to_camera,
                "shutter": camera.shutter,
                "motion_model": camera.motion_model.name(),
                "display_window": camera.display_window,
            },
            "ranges": ranges,
            "channels": channels,
            "behind_camera": self.behind_camera,
            "out_of_range": self.out_of_range,
            "far_edge": self.far_edge,
        })
    }
}

/// The f64 whose shortest decimal form is that of `value`, so JSON shows `0.1`, not
/// `0.10000000149011612`.
fn shortest(value: f32) -> f64 {
    value.to_string().parse().unwrap_or(f64::from(value))
}

fn format_bytes(bytes: u64) -> String {
    const MIB: f64 = 1024.0 * 1024.0;
    if bytes as f64 >= MIB {
        format!("{:.1} MiB ({bytes} bytes)", bytes as f64 / MIB)
    } else {
        format!("{bytes} bytes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_every_sample() {
        let a = Sample {
            w: 2.0,
            u: -0.5,
            ..Default::default()
        };
        let b = Sample {
            w: -1.0,
            u: 0.25,
            ..Default::default()
        };
        let ranges = ranges(&[a, b]).unwrap();
        assert_eq!(ranges[2], (-1.0, 2.0));
        assert_eq!(ranges[3], (-0.5, 0.25));
        assert!(super::ranges(&[]).is_none());
    }

    #[test]
    fn shortest_keeps_the_f32_decimal_form() {
        assert_eq!(shortest(0.1).to_string(), "0.1");
    }
}
