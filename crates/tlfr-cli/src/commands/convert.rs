//! `tlfr convert IN OUT`: rewrite a sample buffer in another format.

use super::{check_buffer_output, refuse_to_overwrite};
use crate::progress::{spinner, Timer};
use anyhow::bail;
use std::path::PathBuf;
use tlfr_core::format::{self, native, tile_index, FormatKind};

/// Arguments of `tlfr convert`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to read; its format is chosen by extension (.bin, .txt or .tlfr).
    pub input: PathBuf,
    /// Sample buffer to write; its format is chosen by extension (.bin, .txt or .tlfr).
    pub output: PathBuf,
    /// Convert even when the output format cannot hold everything the input holds (v1.3
    /// has no thin lens, transform, shutter, extra channels or shadow light field), and
    /// print what was dropped.
    #[arg(long)]
    pub lossy: bool,
    /// Pixels per side of the tiles of a .tlfr output's spatial index (its samples are
    /// stored tile by tile, so that a region is read without scanning the file).
    #[arg(long, default_value_t = tile_index::DEFAULT_TILE_SIZE,
          value_parser = clap::value_parser!(u32).range(1..=tile_index::MAX_TILE_SIZE as i64))]
    pub index_tile: u32,
    /// Print neither progress nor timing.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Loads `input` and saves it as `output`, refusing to overwrite the input and, unless
/// `--lossy`, to lose anything.
pub fn run(args: &Args) -> anyhow::Result<()> {
    // Check both names before the (possibly long) load.
    let from = FormatKind::from_path(&args.input)?;
    let to = FormatKind::from_path(&args.output)?;
    refuse_to_overwrite(&args.input, &args.output)?;
    check_buffer_output(&args.output, to)?;
    let timer = Timer::start(&format!("{} -> {}", from.name(), to.name()), args.quiet);
    let progress = spinner(&format!("reading {}", args.input.display()), args.quiet);
    let (mut buffer, shadow, sections) = match from {
        FormatKind::Native => {
            let (buffer, shadow) = native::read_with_shadow(&args.input)?;
            (buffer, shadow, native::section_names(&args.input)?)
        }
        _ => (format::load(&args.input)?, None, Vec::new()),
    };
    let lost = format::losses(&buffer, shadow.as_ref(), &sections, to);
    if !lost.is_empty() {
        progress.finish_and_clear();
        if !args.lossy {
            bail!(
                "{}: {} cannot hold {}; pass --lossy to convert without them",
                args.output.display(),
                to.name(),
                lost.join(", ")
            );
        }
        eprintln!("note: dropped {}", lost.join(", "));
        // v1.3 then holds the whole area the samples cover.
        buffer.camera.display_window = None;
    }
    progress.set_message(format!("writing {}", args.output.display()));
    match to {
        FormatKind::Native if shadow.is_some() => {
            native::write_with_shadow(&buffer, shadow.as_ref(), &args.output)?
        }
        FormatKind::Native => native::write_indexed(&buffer, &args.output, args.index_tile)?,
        _ => format::save(&buffer, &args.output)?,
    }
    progress.finish_and_clear();
    timer.report();
    Ok(())
}
