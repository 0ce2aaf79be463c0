//! `tlfr`: inspect, convert and reconstruct temporal light field sample buffers.
//!
//! Each subcommand lives in its own module under `commands/`, with a clap `Args` struct and a
//! `run` function; adding a subcommand means adding one module and one [`Command`] variant.

mod commands;
mod progress;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Temporal light field reconstruction of motion blur and depth of field from sparse samples.
#[derive(Parser)]
#[command(name = "tlfr", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands of `tlfr`.
#[derive(Subcommand)]
enum Command {
    /// Describe a sample buffer: size, sample counts, camera constants and value ranges.
    Info(commands::info::Args),
    /// Test a sample buffer's motion vectors, CoC, lens coordinates, times and y axis against
    /// its own samples (exit status 1 when a field looks wrong).
    Check(commands::check::Args),
    /// Convert a sample buffer between v1.3 binary (.bin), v1.3 text (.txt) and .tlfr.
    Convert(commands::convert::Args),
    /// Turn a sample buffer into an image (EXR, PFM or PNG, by the output's extension).
    Reconstruct(commands::reconstruct::Args),
    /// Compare an image with a reference: PSNR, relMSE and SSIM.
    Compare(commands::compare::Args),
    /// Render a preset or scene file with the built-in ray tracer (samples or reference image).
    Render(commands::render::Args),
    /// Reconstruct a focus pull after the fact: one frame per focus distance, same samples.
    Refocus(commands::refocus::Args),
    /// Render a scene at 4 spp, reconstruct it and compare with box filtering and a reference.
    Demo(commands::demo::Args),
    /// Time the reconstruction of a rendered buffer stage by stage, with peak memory.
    Bench(commands::bench::Args),
}

impl Command {
    fn run(&self) -> anyhow::Result<ExitCode> {
        match self {
            Command::Check(args) => return commands::check::run(args),
            Command::Info(args) => commands::info::run(args),
            Command::Convert(args) => commands::convert::run(args),
            Command::Reconstruct(args) => commands::reconstruct::run(args),
            Command::Compare(args) => commands::compare::run(args),
            Command::Render(args) => commands::render::run(args),
            Command::Refocus(args) => commands::refocus::run(args),
            Command::Demo(args) => commands::demo::run(args),
            Command::Bench(args) => commands::bench::run(args),
        }?;
        Ok(ExitCode::SUCCESS)
    }
}

fn main() -> ExitCode {
    // Usage errors exit with status 2 here, through clap.
    let cli = Cli::parse();
    match cli.command.run() {
        Ok(code) => code,
        Err(error) if commands::is_broken_pipe(&error) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", one_line(&error));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each said once: a cause whose words the message
/// already holds (the operating system's error that a file's error quotes) is not repeated.
fn one_line(error: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn each_cause_is_said_once() {
        let os = std::io::Error::from(std::io::ErrorKind::NotFound);
        let file = tlfr_core::Error::io(std::path::Path::new("out.exr"), os);
        let error = anyhow::Error::from(file);
        let message = one_line(&error);
        assert_eq!(message.matches("not found").count(), 1, "{message}");
        let context = Err::<(), _>(error).context("cannot write").unwrap_err();
        assert!(one_line(&context).starts_with("cannot write: out.exr: "));
    }
}
