//! `tlfr reconstruct --memory-limit SIZE`: a `.tlfr` buffer too large for the memory given
//! is reconstructed tile by tile, with the image the whole buffer gives in memory.

use crate::progress::should_draw;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::Path;
use tlfr_core::format::{native, FormatKind};
use tlfr_core::image::Image;
use tlfr_core::out_of_core::{self, TilePlan};
use tlfr_core::recon::dense::BLOCK;
use tlfr_core::recon::ReconstructOptions;

/// Tile sizes tried, largest first, for the largest that fits the memory limit.
const TILE_SIZES: [u32; 7] = [1024, 512, 256, 128, 64, 32, 16];

/// Parses a memory size: bytes, or a number with `K`, `M`, `G` or `T` (powers of 1024,
/// optionally followed by `B` or `iB`), e.g. `8G`, `512M`, `1.5G`.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let trimmed = text.trim();
    let upper = trimmed.to_ascii_uppercase();
    let number = upper.trim_end_matches("IB").trim_end_matches('B');
    let (digits, scale) = match number.chars().last() {
        Some('K') => (&number[..number.len() - 1], 1u64 << 10),
        Some('M') => (&number[..number.len() - 1], 1 << 20),
        Some('G') => (&number[..number.len() - 1], 1 << 30),
        Some('T') => (&number[..number.len() - 1], 1 << 40),
        _ => (number, 1),
    };
    match digits.trim().parse::<f64>() {
        Ok(value) if value.is_finite() && value > 0.0 && value * (scale as f64) < 1.8e19 => {
            Ok((value * scale as f64) as u64)
        }
        _ => Err(format!(
            "`{text}` is not a memory size (e.g. 8G, 512M, 1.5G or a number of bytes)"
        )),
    }
}

/// The memory available now, from `/proc/meminfo`'s `MemAvailable`; `None` where it cannot
/// be read.
pub fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// How a buffer is to be reconstructed under a memory limit.
pub enum Plan {
    /// Whole, in memory.
    InCore,
    /// Tile by tile with this plan.
    Tiled(TilePlan),
}

/// Decides how to reconstruct `input` within `limit` bytes (`None`: no limit), or in tiles
/// of `tile_size` pixels when given; `tileable` says whether the options allow tiles at all
/// (`why_not` says why not).
pub fn choose(
    input: &Path,
    limit: Option<u64>,
    tile_size: Option<u32>,
    why_not: Option<&str>,
) -> anyhow::Result<Plan> {
    let native = FormatKind::from_path(input)? == FormatKind::Native;
    if tile_size.is_none() && limit.is_none() {
        return Ok(Plan::InCore);
    }
    let summary = match native {
        true => Some(native::summary(input)?),
        false => None,
    };
    let fits = match (&summary, limit) {
        (Some(s), Some(limit)) => out_of_core::in_core_bytes(s) <= limit,
        (None, _) => true,
        (_, None) => true,
    };
    if fits && tile_size.is_none() {
        return Ok(Plan::InCore);
    }
    if let Some(reason) = why_not {
        bail!(
            "{}: cannot reconstruct tile by tile {reason}",
            input.display()
        );
    }
    if summary.is_none() {
        bail!(
            "{}: only .tlfr buffers are reconstructed tile by tile; `tlfr convert` writes one \
             with the spatial index that lets each tile read only its samples",
            input.display()
        );
    }
    if let Some(size) = tile_size {
        return Ok(Plan::Tiled(TilePlan::new(input, size)?));
    }
    let limit = limit.unwrap_or(u64::MAX);
    let plan = TilePlan::new(input, BLOCK)?;
    let size = TILE_SIZES
        .iter()
        .copied()
        .find(|&size| plan.tile_bytes(size) <= limit)
        .with_context(|| {
            format!(
                "{}: even tiles of {BLOCK} pixels need about {} MB, over the memory limit of {} MB",
                input.display(),
                plan.tile_bytes(BLOCK) >> 20,
                limit >> 20
            )
        })?;
    Ok(Plan::Tiled(TilePlan {
        tile_size: size,
        ..plan
    }))
}

/// Reconstructs `input` tile by tile with `plan`, drawing tiles done and the time left.
pub fn reconstruct(
    input: &Path,
    plan: &TilePlan,
    options: &ReconstructOptions,
    quiet: bool,
) -> anyhow::Result<Image> {
    let tiles = plan.tiles().len();
    if !quiet {
        eprintln!(
            "reconstructing tile by tile: {tiles} tiles of {} px, guard band up to {} px, \
             reading {:.2}x the buffer's samples",
            plan.tile_size,
            plan.guard,
            plan.samples_to_read() as f64 / plan.sample_count.max(1) as f64
        );
    }
    let target = if should_draw(quiet) {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(tiles as u64), target);
    if let Ok(style) =
        ProgressStyle::with_template("reconstructing {bar:40} {pos}/{len} tiles [{elapsed}<{eta}]")
    {
        bar.set_style(style);
    }
    let progress = |done: u64, _total: u64| bar.set_position(done);
    let result = out_of_core::reconstruct(input, plan, options, &progress);
    bar.finish_and_clear();
    let (image, stats) = result?;
    if !quiet {
        eprintln!(
            "tlfr: {} queries in {:.3} s over {tiles} tiles; {} spp assumed, radius {} px",
            stats.queries, stats.reconstruct_seconds, stats.nominal_spp, stats.radius
        );
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("8G"), Ok(8 << 30));
        assert_eq!(parse_size("512m"), Ok(512 << 20));
        assert_eq!(parse_size("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_size("4096"), Ok(4096));
        for bad in ["", "G", "-1G", "eightG", "0", "1e30T"] {
            assert!(parse_size(bad).is_err(), "{bad} accepted");
        }
    }
}
