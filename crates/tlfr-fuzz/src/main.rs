//! `tlfr-fuzz`: seed corpora, the smoke campaign, and replay of single inputs.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tlfr_fuzz::budget::{self, Budget};
use tlfr_fuzz::campaign::{self, SmokeOptions};
use tlfr_fuzz::{init_process, seeds, watchdog, Outcome, Target, Workdir};

#[global_allocator]
static HEAP: Budget = Budget;

/// Fuzzing of tlfr's readers (docs/FUZZING.md).
#[derive(Parser)]
#[command(name = "tlfr-fuzz", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Writes every target's seeds to DIR/TARGET/ and its AFL++ dictionary to DIR/TARGET.dict.
    Seeds {
        /// Directory to write into (created if missing).
        dir: PathBuf,
    },
    /// Runs the deterministic smoke campaign; exits with status 1 on any finding.
    Smoke {
        /// Mutated inputs per target, after its seeds.
        #[arg(long, default_value_t = 1000)]
        execs: usize,
        /// Targets to run (default: all): v13-binary, v13-text, native, exr, pfm, png, scene.
        #[arg(long = "target", value_parser = parse_target)]
        targets: Vec<Target>,
        /// Seed of the mutations.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Directory for the inputs of findings.
        #[arg(long, default_value = "target/fuzz-findings")]
        findings: PathBuf,
        /// Time limit of each stage of an input, in seconds.
        #[arg(long, default_value_t = watchdog::DEFAULT_LIMIT.as_secs_f64())]
        stage_limit: f64,
        /// Heap limit of each input, in MiB.
        #[arg(long, default_value_t = tlfr_fuzz::HEAP_LIMIT >> 20)]
        heap_limit: usize,
    },
    /// Runs inputs (AFL++ queue or crash files, saved findings) in this process and prints
    /// each outcome, time and peak heap; a finding panics or aborts as it did when found.
    Run {
        /// The target the inputs are for.
        #[arg(value_parser = parse_target)]
        target: Target,
        /// Input files.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Do not abort stages past their time limit (to measure how long they take).
        #[arg(long)]
        no_time_limits: bool,
        /// Print the time of every stage.
        #[arg(long)]
        trace: bool,
    },
    /// Writes the files an input becomes (checksums and lengths repaired), to open them with
    /// `tlfr` or keep them as a regression case.
    Materialize {
        /// The target the input is for.
        #[arg(value_parser = parse_target)]
        target: Target,
        /// The input file.
        input: PathBuf,
        /// Directory to write the files into (created if missing).
        dir: PathBuf,
    },
    /// Serves inputs on stdin to the smoke campaign (internal).
    #[command(hide = true)]
    Worker {
        #[arg(value_parser = parse_target)]
        target: Target,
    },
}

fn parse_target(name: &str) -> Result<Target, String> {
    Target::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Target::ALL.iter().map(Target::name).collect();
        format!(
            "unknown target `{name}` (expected one of {})",
            names.join(", ")
        )
    })
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Seeds { dir } => {
            let count = seeds::write_all(&dir)
                .with_context(|| format!("cannot write seeds into {}", dir.display()))?;
            println!("{count} seeds written to {}", dir.display());
        }
        Command::Smoke {
            execs,
            targets,
            seed,
            findings,
            stage_limit,
            heap_limit,
        } => {
            let options = SmokeOptions {
                execs,
                targets: if targets.is_empty() {
                    Target::ALL.to_vec()
                } else {
                    targets
                },
                seed,
                findings_dir: Some(findings),
                stage_limit: Duration::try_from_secs_f64(stage_limit)
                    .context("--stage-limit must be a positive number of seconds")?,
                heap_limit: heap_limit.saturating_mul(1 << 20),
                hang_limit: Duration::from_secs(30).max(Duration::from_secs_f64(stage_limit * 4.0)),
            };
            smoke(&options)?
        }
        Command::Run {
            target,
            inputs,
            no_time_limits,
            trace,
        } => {
            if trace {
                watchdog::trace();
            }
            replay(target, &inputs, no_time_limits)?
        }
        Command::Materialize { target, input, dir } => {
            let bytes = std::fs::read(&input)
                .with_context(|| format!("cannot read {}", input.display()))?;
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            for file in target.files(&bytes) {
                let path = dir.join(&file.name);
                std::fs::write(&path, &file.bytes)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                println!("{}", path.display());
            }
        }
        Command::Worker { target } => campaign::serve(target)?,
    }
    Ok(())
}

fn smoke(options: &SmokeOptions) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("cannot find the tlfr-fuzz executable")?;
    let start = Instant::now();
    let reports = campaign::smoke(&exe, options).context("cannot run the smoke campaign")?;
    print!("{}", campaign::summary(&reports));
    if let Some(dir) = &options.findings_dir {
        for r in &reports {
            for (what, input) in [("slowest", &r.slowest.1), ("heaviest", &r.peak.1)] {
                if let Some(path) = campaign::save_input(dir, r.target, input) {
                    println!("{} {what} input: {}", r.target.name(), path.display());
                }
            }
        }
    }
    let findings: usize = reports.iter().map(|r| r.findings.len()).sum();
    let execs: usize = reports.iter().map(|r| r.execs).sum();
    println!(
        "smoke: {execs} inputs in {:.1} s, {findings} finding(s)",
        start.elapsed().as_secs_f64()
    );
    if findings > 0 {
        eprintln!("error: the smoke campaign found {findings} problem(s)");
        std::process::exit(1);
    }
    Ok(())
}

fn replay(target: Target, inputs: &[PathBuf], no_time_limits: bool) -> anyhow::Result<()> {
    if no_time_limits {
        watchdog::disable();
    }
    init_process();
    let workdir = Workdir::for_process();
    for path in inputs {
        let input =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        budget::reset_peak();
        let start = Instant::now();
        let outcome = workdir.run(target, &input);
        let what = match outcome {
            Outcome::Accepted => "accepted".to_string(),
            Outcome::Refused(message) => format!("refused: {message}"),
        };
        println!(
            "{}: {what} ({:.1} ms, peak heap {:.1} MiB)",
            path.display(),
            start.elapsed().as_secs_f64() * 1e3,
            budget::peak() as f64 / (1u64 << 20) as f64
        );
    }
    Ok(())
}
