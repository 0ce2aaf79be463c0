//! `tlfr convert IN OUT`: rewrite a sample buffer in another format.

use super::{check_buffer_output, refuse_to_overwrite};
use crate::progress::{spinner, Timer};
use std::path::PathBuf;
use tlfr_core::format::{self, FormatKind};

/// Arguments of `tlfr convert`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to read; its format is chosen by extension (.bin, .txt or .tlfr).
    pub input: PathBuf,
    /// Sample buffer to write; its format is chosen by extension (.bin, .txt or .tlfr).
    pub output: PathBuf,
    /// Print neither progress nor timing.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Loads `input` and saves it as `output`, refusing to overwrite the input.
pub fn run(args: &Args) -> anyhow::Result<()> {
    // Check both names before the (possibly long) load.
    let from = FormatKind::from_path(&args.input)?;
    let to = FormatKind::from_path(&args.output)?;
    refuse_to_overwrite(&args.input, &args.output)?;
    check_buffer_output(&args.output, to)?;
    let timer = Timer::start(&format!("{} -> {}", from.name(), to.name()), args.quiet);
    let progress = spinner(&format!("reading {}", args.input.display()), args.quiet);
    let buffer = format::load(&args.input)?;
    progress.set_message(format!("writing {}", args.output.display()));
    format::save(&buffer, &args.output)?;
    progress.finish_and_clear();
    timer.report();
    Ok(())
}
