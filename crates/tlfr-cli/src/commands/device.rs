//! `--device cpu|gpu|auto`: which back end reconstructs, shared by `tlfr reconstruct`,
//! `tlfr refocus` and `tlfr bench`.

use tlfr_core::image::Image;
use tlfr_core::recon::shadow::ShadowReconstructor;
use tlfr_core::recon::{ReconstructOptions, ReconstructStats, Reconstructor};
use tlfr_core::shadow::ShadowedBuffer;
use tlfr_core::SampleBuffer;
use tlfr_gpu::{DeviceChoice, Gpu, GpuSettings, GpuStats};

/// The `--device` option.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct DeviceArgs {
    /// Device that reconstructs: `cpu`, `gpu` (any GPU adapter, a CPU software rasteriser
    /// such as lavapipe included; an error without one) or `auto` (a hardware GPU when
    /// there is one, else the CPU). The GPU's image agrees with the CPU's to within 60 dB
    /// PSNR, and is the same for the same seed.
    #[arg(long, default_value_t = DeviceChoice::Cpu)]
    pub device: DeviceChoice,
}

/// The back end a command reconstructs with, opened once.
pub enum Backend {
    /// The CPU back end on the current thread pool.
    Cpu,
    /// A GPU adapter.
    Gpu(Box<Gpu>),
}

impl Backend {
    /// The back end `args` ask for.
    pub fn open(args: &DeviceArgs) -> anyhow::Result<Backend> {
        Ok(match Gpu::open(args.device)? {
            Some(gpu) => Backend::Gpu(Box::new(gpu)),
            None => Backend::Cpu,
        })
    }

    /// What reconstructs, for timing lines: the CPU and its threads, or the adapter.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu => format!("CPU, {} threads", rayon::current_num_threads()),
            Backend::Gpu(gpu) => format!("GPU {}", gpu.description()),
        }
    }

    /// Reconstructs `buffer`, whose samples are freed once pre-processed; `progress(done,
    /// total)` is called by the CPU back end.
    pub fn reconstruct(
        &self,
        buffer: SampleBuffer,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> anyhow::Result<(Image, ReconstructStats, Option<GpuStats>)> {
        let reconstructor = Reconstructor::from_buffer(buffer)?;
        self.reconstruct_prepared(&reconstructor, options, progress)
    }

    /// Reconstructs from an already prepared reconstructor.
    pub fn reconstruct_prepared(
        &self,
        reconstructor: &Reconstructor,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> anyhow::Result<(Image, ReconstructStats, Option<GpuStats>)> {
        Ok(match self {
            Backend::Cpu => {
                let (image, stats) = reconstructor.reconstruct(options, progress)?;
                (image, stats, None)
            }
            Backend::Gpu(gpu) => {
                let (image, stats, gpu_stats) =
                    gpu.reconstruct(reconstructor, options, &GpuSettings::default())?;
                (image, stats, Some(gpu_stats))
            }
        })
    }

    /// Reconstructs soft shadows; `progress(done, total)` is called by the CPU back end.
    pub fn reconstruct_shadowed(
        &self,
        shadowed: &ShadowedBuffer,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> anyhow::Result<(Image, ReconstructStats, Option<GpuStats>)> {
        let reconstructor = ShadowReconstructor::new(shadowed)?;
        Ok(match self {
            Backend::Cpu => {
                let (image, stats) = reconstructor.reconstruct(options, progress)?;
                (image, stats, None)
            }
            Backend::Gpu(gpu) => {
                let (image, gpu_stats) =
                    gpu.reconstruct_shadowed(&reconstructor, options, &GpuSettings::default())?;
                let stats = ReconstructStats {
                    nan_pixels: gpu_stats.nan_pixels,
                    ..reconstructor.stats(options, gpu_stats.total_seconds())
                };
                (image, stats, Some(gpu_stats))
            }
        })
    }
}
