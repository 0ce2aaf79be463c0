//! `tlfr check FILE`: test a sample buffer's conventions against its own samples.

use super::print_stdout;
use crate::progress::{spinner, Timer};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use tlfr_core::check::{check, CheckReport, Status};
use tlfr_core::format;

/// Arguments of `tlfr check`.
#[derive(clap::Args)]
pub struct Args {
    /// Sample buffer to check (.bin, .txt or .tlfr).
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Print neither progress nor timing.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Loads the buffer, checks it and prints the findings; exit status 1 when a field is suspect.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let progress = spinner(&format!("reading {}", args.file.display()), args.quiet);
    let buffer = format::load(&args.file)?;
    progress.set_message("checking");
    let timer = Timer::start("check", true);
    let report = check(&buffer);
    let seconds = timer.report();
    progress.finish_and_clear();
    let text = if args.json {
        format!("{:#}\n", to_json(&args.file, &report, seconds))
    } else {
        to_text(&args.file, &report)
    };
    print_stdout(&text)?;
    if !args.quiet {
        eprintln!("check took {seconds:.3} s");
    }
    Ok(if report.consistent() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn to_text(file: &std::path::Path, report: &CheckReport) -> String {
    let mut out = format!(
        "{:<8}{} ({} samples compared)\n",
        "file",
        file.display(),
        report.samples_tested
    );
    for f in &report.fields {
        let _ = writeln!(out, "{:<8}{}", f.field.name(), f.message);
    }
    let suspects = report
        .fields
        .iter()
        .filter(|f| f.status == Status::Suspect)
        .count();
    let verdict = match suspects {
        0 => "consistent".to_string(),
        1 => "1 suspect field".to_string(),
        n => format!("{n} suspect fields"),
    };
    let _ = writeln!(out, "{:<8}{verdict}", "result");
    out
}

fn to_json(file: &std::path::Path, report: &CheckReport, seconds: f64) -> Value {
    let mut value = report.to_json();
    if let Some(object) = value.as_object_mut() {
        object.insert("file".into(), json!(file.display().to_string()));
        object.insert("seconds".into(), json!(seconds));
    }
    value
}
