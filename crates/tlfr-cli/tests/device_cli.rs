//! `--device` end to end: `tlfr reconstruct` and `tlfr bench` on a GPU adapter (lavapipe
//! serves) agree with the CPU, and without an adapter `gpu` fails cleanly while `auto` takes
//! the CPU.

mod common;

use common::{path_str, stderr};

use std::path::Path;
use std::process::{Command, Output};

fn tlfr(args: &[&str], backend: Option<&str>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_tlfr"));
    command.args(args);
    if let Some(backend) = backend {
        command.env("WGPU_BACKEND", backend);
    }
    command.output().expect("the tlfr binary runs")
}

fn ok(output: Output) -> Output {
    assert!(output.status.success(), "tlfr failed: {}", stderr(&output));
    output
}

fn render(dir: &Path) -> std::path::PathBuf {
    let input = dir.join("chairs.tlfr");
    ok(tlfr(
        &[
            "render",
            "chairs",
            "--spp",
            "2",
            "--width",
            "40",
            "--height",
            "24",
            "-q",
            "-o",
            path_str(&input),
        ],
        None,
    ));
    input
}

#[test]
fn gpu_reconstruction_agrees_with_the_cpu_and_names_its_device() {
    let dir = tempfile::tempdir().unwrap();
    let input = render(dir.path());
    let (gpu, cpu) = (dir.path().join("gpu.pfm"), dir.path().join("cpu.pfm"));
    let run = |device: &str, out: &Path| {
        ok(tlfr(
            &[
                "reconstruct",
                path_str(&input),
                "-o",
                path_str(out),
                "--rps",
                "8",
                "--device",
                device,
            ],
            None,
        ))
    };
    let on_gpu = stderr(&run("gpu", &gpu));
    assert!(
        on_gpu.contains("on GPU") && on_gpu.contains("GPU stages"),
        "{on_gpu}"
    );
    assert!(stderr(&run("cpu", &cpu)).contains("on CPU"));
    let compared = ok(tlfr(
        &["compare", path_str(&gpu), path_str(&cpu), "--json"],
        None,
    ));
    let json: serde_json::Value = serde_json::from_slice(&compared.stdout).unwrap();
    let psnr = json["psnr"].as_f64().unwrap_or(f64::INFINITY);
    assert!(psnr >= 60.0, "GPU against CPU: {psnr} dB");
    let bench = ok(tlfr(
        &[
            "bench", "--scene", "chairs", "--spp", "2", "--width", "32", "--height", "18", "--rps",
            "4", "--device", "gpu", "-q",
        ],
        None,
    ));
    let report = String::from_utf8_lossy(&bench.stdout);
    assert!(
        report.contains("GPU queries") && report.contains("queries per second"),
        "{report}"
    );
}

#[test]
fn without_an_adapter_gpu_fails_cleanly_and_auto_takes_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let input = render(dir.path());
    let out = dir.path().join("out.pfm");
    let absent = if cfg!(target_os = "macos") {
        "dx12"
    } else {
        "metal"
    };
    let args = |device| {
        [
            "reconstruct",
            path_str(&input),
            "-o",
            path_str(&out),
            "--rps",
            "2",
            "--device",
            device,
        ]
    };
    let failed = tlfr(&args("gpu"), Some(absent));
    let err = stderr(&failed);
    assert_eq!(failed.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("no GPU adapter found"),
        "{err}"
    );
    assert!(!err.contains("panicked") && !out.exists(), "{err}");
    let fallback = stderr(&ok(tlfr(&args("auto"), Some(absent))));
    assert!(fallback.contains("on CPU"), "{fallback}");
    let bad = tlfr(&args("cuda"), None);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        stderr(&bad).contains("cpu, gpu or auto"),
        "{}",
        stderr(&bad)
    );
}
