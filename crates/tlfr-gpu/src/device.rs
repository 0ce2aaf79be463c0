//! Which device reconstructs: the CPU, or a GPU adapter found through wgpu.
//!
//! `auto` takes a GPU adapter when one exists, never a CPU software rasteriser (lavapipe,
//! llvmpipe, SwiftShader, WARP) unless `gpu` asks for a GPU explicitly, where any adapter
//! serves, a hardware one first.

use crate::GpuError;
use std::fmt;
use std::str::FromStr;

/// The device a reconstruction runs on, as `--device` and `device=` name it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DeviceChoice {
    /// The CPU back end of tlfr-core.
    #[default]
    Cpu,
    /// A GPU adapter (a CPU software rasteriser too, when it is the only one); an error
    /// without any.
    Gpu,
    /// A hardware GPU adapter when there is one, else the CPU.
    Auto,
}

impl DeviceChoice {
    /// The name the option takes.
    pub fn name(&self) -> &'static str {
        match self {
            DeviceChoice::Cpu => "cpu",
            DeviceChoice::Gpu => "gpu",
            DeviceChoice::Auto => "auto",
        }
    }
}

impl FromStr for DeviceChoice {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        match text.to_ascii_lowercase().as_str() {
            "cpu" => Ok(DeviceChoice::Cpu),
            "gpu" => Ok(DeviceChoice::Gpu),
            "auto" => Ok(DeviceChoice::Auto),
            _ => Err(format!(
                "unknown device `{text}` (expected cpu, gpu or auto)"
            )),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A GPU device ready for reconstruction.
pub struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    pub(crate) limits: wgpu::Limits,
    pub(crate) pipelines: std::sync::OnceLock<crate::recon::Pipelines>,
}

/// Whether an adapter renders on the CPU (a software rasteriser).
fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || ["llvmpipe", "lavapipe", "swiftshader", "softpipe", "warp"]
            .iter()
            .any(|s| name.contains(s))
}

/// The backends looked through: wgpu's primary ones (Vulkan, Metal, DX12), or those
/// `WGPU_BACKEND` names.
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

impl Gpu {
    /// The device `choice` asks for: `Ok(None)` for the CPU (`cpu`, or `auto` without a
    /// hardware GPU adapter); for `gpu` without any adapter, an error naming the backends
    /// looked through and the adapters found.
    pub fn open(choice: DeviceChoice) -> Result<Option<Gpu>, GpuError> {
        match choice {
            DeviceChoice::Cpu => Ok(None),
            DeviceChoice::Auto => Gpu::select(false).map(Some).or_else(|e| match e {
                GpuError::NoAdapter { .. } => Ok(None),
                other => Err(other),
            }),
            DeviceChoice::Gpu => Gpu::select(true).map(Some),
        }
    }

    /// The best adapter: a hardware one (discrete first), else, when `software` allows, a
    /// software rasteriser.
    fn select(software: bool) -> Result<Gpu, GpuError> {
        let backends = backends();
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let found: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
        let rank = |a: &wgpu::Adapter| {
            let info = a.get_info();
            match (is_software(&info), info.device_type) {
                (false, wgpu::DeviceType::DiscreteGpu) => 0,
                (false, wgpu::DeviceType::IntegratedGpu) => 1,
                (false, _) => 2,
                (true, _) => 3,
            }
        };
        let best = adapters
            .into_iter()
            .filter(|a| software || !is_software(&a.get_info()))
            .filter(|a| {
                a.get_downlevel_capabilities()
                    .flags
                    .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
            })
            .min_by_key(rank);
        let Some(adapter) = best else {
            return Err(GpuError::NoAdapter {
                backends: format!("{backends:?}"),
                found,
                software,
            });
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tlfr"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(format!("{}: {e}", describe(&info))))?;
        Ok(Gpu {
            device,
            queue,
            info,
            limits,
            pipelines: std::sync::OnceLock::new(),
        })
    }

    /// The adapter's name, kind and backend, for timing lines.
    pub fn description(&self) -> String {
        describe(&self.info)
    }

    /// Whether the adapter is a CPU software rasteriser.
    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }
}

/// `name (kind, backend)` of an adapter.
fn describe(info: &wgpu::AdapterInfo) -> String {
    let kind = match (is_software(info), info.device_type) {
        (true, _) => "CPU software rasteriser",
        (false, wgpu::DeviceType::DiscreteGpu) => "discrete GPU",
        (false, wgpu::DeviceType::IntegratedGpu) => "integrated GPU",
        (false, wgpu::DeviceType::VirtualGpu) => "virtual GPU",
        (false, _) => "GPU",
    };
    format!("{} ({kind}, {:?})", info.name, info.backend)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_names_parse_and_print() {
        for choice in [DeviceChoice::Cpu, DeviceChoice::Gpu, DeviceChoice::Auto] {
            assert_eq!(choice.name().parse::<DeviceChoice>(), Ok(choice));
            assert_eq!(choice.to_string(), choice.name());
        }
        assert_eq!("GPU".parse::<DeviceChoice>(), Ok(DeviceChoice::Gpu));
        assert!("cuda"
            .parse::<DeviceChoice>()
            .unwrap_err()
            .contains("cpu, gpu or auto"));
    }

    #[test]
    fn software_rasterisers_are_recognised_by_name_or_kind() {
        let info = |name: &str, device_type| wgpu::AdapterInfo {
            name: name.into(),
            device_type,
            ..wgpu::AdapterInfo::new(wgpu::DeviceType::Other, wgpu::Backend::Vulkan)
        };
        assert!(is_software(&info(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            wgpu::DeviceType::Cpu
        )));
        assert!(is_software(&info("lavapipe", wgpu::DeviceType::Other)));
        assert!(!is_software(&info(
            "NVIDIA H100 80GB HBM3",
            wgpu::DeviceType::DiscreteGpu
        )));
    }
}
