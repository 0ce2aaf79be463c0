//! Without an adapter, `gpu` fails with an error that names what was looked for, and `auto`
//! falls back to the CPU. (A test binary of its own: it sets `WGPU_BACKEND` for the process.)

use tlfr_gpu::{DeviceChoice, Gpu};

#[test]
fn without_an_adapter_gpu_names_what_it_looked_for_and_auto_takes_the_cpu() {
    // No adapter of a backend this platform lacks.
    let absent = if cfg!(target_os = "macos") {
        "dx12"
    } else {
        "metal"
    };
    std::env::set_var("WGPU_BACKEND", absent);
    let error = match Gpu::open(DeviceChoice::Gpu) {
        Err(error) => error.to_string(),
        Ok(_) => panic!("an adapter of an absent backend"),
    };
    assert!(error.contains("no GPU adapter found"), "{error}");
    assert!(error.to_ascii_lowercase().contains(absent), "{error}");
    assert!(error.contains("adapters found: none"), "{error}");
    assert!(matches!(Gpu::open(DeviceChoice::Auto), Ok(None)));
    assert!(matches!(Gpu::open(DeviceChoice::Cpu), Ok(None)));
}
