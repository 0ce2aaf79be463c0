//! `tlfr bench`: renders an input buffer, then times the reconstruction stage by stage and
//! reports throughput and peak memory against the size of the sample buffer.

use super::device::{Backend, DeviceArgs};
use super::{print_stdout, render_input};
use crate::progress::{spinner, with_threads};
use tlfr_core::recon::{ReconstructOptions, Reconstructor};
use tlfr_core::Sample;

/// Arguments of `tlfr bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Preset to render.
    #[arg(long, default_value = "butterflies")]
    pub scene: String,
    /// Input samples per pixel.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub spp: u32,
    /// Image width in pixels.
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// Reconstructed locations per pixel.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub rps: u32,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// Print no progress.
    #[arg(long, short)]
    pub quiet: bool,
    /// The device that reconstructs.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Renders the input, reconstructs it and prints the measurements.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let report = with_threads(args.threads.map(|n| n as usize), || measure(args))??;
    print_stdout(&report)
}

fn measure(args: &Args) -> anyhow::Result<String> {
    let (_, _, buffer, render_seconds) =
        render_input(&args.scene, args.width, args.height, args.spp, args.quiet)?;
    let after_render = peak_memory_bytes();

    let backend = Backend::open(&args.device)?;
    let samples = buffer.len();
    let step = spinner("building the hierarchy", args.quiet);
    // As `tlfr reconstruct` does: the decoded samples are freed once pre-processed.
    let reconstructor = Reconstructor::from_buffer(buffer)?;
    step.finish_and_clear();
    let step = spinner(&format!("reconstructing at {} rps", args.rps), args.quiet);
    let recon_options = ReconstructOptions {
        rps: args.rps,
        ..Default::default()
    };
    let (_, stats, gpu) =
        backend.reconstruct_prepared(&reconstructor, &recon_options, &|_, _| {})?;
    step.finish_and_clear();
    let peak = peak_memory_bytes();

    let threads = rayon::current_num_threads();
    let stages = gpu.map_or(String::new(), |g| {
        let line = |label: &str, seconds: f64| format!("{label:<34} {seconds:>10.3} s\n");
        [
            line("  GPU hierarchy (flattening tiles)", g.hierarchy_seconds),
            line("  GPU upload", g.upload_seconds),
            line("  GPU queries", g.query_seconds),
            line("  GPU download", g.download_seconds),
            line("  GPU blend (CPU)", g.blend_seconds),
            format!(
                "{:<34} {:>10} ({} locations on the CPU)\n",
                "  GPU tiles", g.tiles, g.on_cpu
            ),
        ]
        .concat()
    });
    let buffer_bytes = (samples * std::mem::size_of::<Sample>()) as f64;
    let rate = stats.queries as f64 / stats.reconstruct_seconds.max(1e-9);
    let mib = |bytes: f64| bytes / (1024.0 * 1024.0);
    let memory = |label: &str, bytes: Option<u64>| match bytes {
        Some(b) => format!(
            "{label:<34} {:>10.1} MiB ({:.2}x the sample buffer)\n",
            mib(b as f64),
            b as f64 / buffer_bytes
        ),
        None => format!("{label:<34} {:>10} (no /proc/self/status)\n", "unknown"),
    };
    let total = stats.hierarchy_seconds + stats.reconstruct_seconds;
    // The GPU back end counts neither candidates nor regathers.
    let per_query = |count: u64, digits: usize| match backend {
        Backend::Cpu => format!("{:.digits$}", count as f64 / stats.queries.max(1) as f64),
        Backend::Gpu(_) => "n/a".to_string(),
    };
    Ok(format!(
        "{scene} {w}x{h}, {spp} spp, {rps} rps, {threads} threads, on {device}\n\
         {:<34} {:>10.3} s\n\
         {:<34} {:>10.3} s\n\
         {:<34} {:>10.3} s\n\
         {stages}\
         {:<34} {:>10.3} s\n\
         {:<34} {:>10.3} M/s ({:.3} M/s per thread)\n\
         {:<34} {:>10}\n\
         {:<34} {:>10}\n\
         {:<34} {:>10}\n\
         {:<34} {:>10}\n\
         {:<34} {:>10} ({} unbounded trajectories)\n\
         {:<34} {:>10.1} MiB ({} samples)\n\
         {:<34} {:>10.1} MiB\n\
         {}{}",
        "render (not part of reconstruction)",
        render_seconds,
        "pre-processing + hierarchy",
        stats.hierarchy_seconds,
        "reconstruction",
        stats.reconstruct_seconds,
        "total reconstruction",
        total,
        "queries per second",
        rate * 1e-6,
        rate * 1e-6 / threads as f64,
        "queries",
        stats.queries,
        "candidates reprojected per query",
        per_query(stats.candidates, 1),
        "regathers per query",
        per_query(stats.regathers, 4),
        "samples dropped behind the camera",
        stats.dropped_behind_camera,
        "gather radius (px)",
        stats.radius,
        stats.unbounded_samples,
        "sample buffer",
        mib(buffer_bytes),
        samples,
        "hierarchy + pre-processed samples",
        mib(stats.hierarchy_bytes as f64),
        memory("peak memory after rendering", after_render),
        memory("peak memory (VmHWM)", peak),
        scene = args.scene,
        w = args.width,
        h = args.height,
        spp = args.spp,
        rps = args.rps,
        device = backend.describe(),
    ))
}

/// The process's peak resident memory (VmHWM), when the platform reports it.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
