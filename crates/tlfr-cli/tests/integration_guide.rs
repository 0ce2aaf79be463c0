//! The C example of docs/INTEGRATION.md: compiled with the system's C compiler, run, and its
//! v1.3 buffer checked by `tlfr check` and reconstructed against a brute-force render of the
//! same analytic scene.

mod common;

use common::{path_str, tlfr};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn docs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs")
}

fn succeed(what: &str, output: Output) -> String {
    assert!(
        output.status.success(),
        "{what} failed: {:?}\n{}{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Compiles docs/examples/write_v13.c into `dir` with `$CC` (default `cc`).
fn compile_example(dir: &Path) -> PathBuf {
    let compiler = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let source = docs().join("examples/write_v13.c");
    let binary = dir.join("write_v13");
    let output = Command::new(&compiler)
        .args(["-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(&binary)
        .arg(&source)
        .arg("-lm")
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "compiling {} needs a C compiler: `{compiler}` cannot run ({e}); \
                 on Debian: apt-get install gcc",
                source.display()
            )
        });
    succeed("cc", output);
    binary
}

fn psnr(test: &Path, reference: &Path) -> f64 {
    let json = succeed(
        "tlfr compare",
        tlfr(&["compare", "--json", path_str(test), path_str(reference)]),
    );
    let value: serde_json::Value = serde_json::from_str(&json).unwrap();
    value["psnr"].as_f64().expect("finite PSNR")
}

#[test]
fn c_example_writes_a_buffer_that_checks_and_reconstructs() {
    let dir = tempfile::tempdir().unwrap();
    let program = compile_example(dir.path());
    let write = |name: &str, spp: &str| {
        let path = dir.path().join(name);
        let output = Command::new(&program)
            .args([path_str(&path), "128", "72", spp])
            .output()
            .unwrap();
        succeed("write_v13", output);
        path
    };
    let input = write("scene.bin", "4");
    let dense = write("dense.bin", "256");

    let header = std::fs::read_to_string(dir.path().join("scene.bin.header")).unwrap();
    assert!(header.starts_with("Version 1.3\n"), "{header}");

    let check = tlfr(&["check", path_str(&input)]);
    let report = succeed("tlfr check", check);
    for field in ["coc", "motion", "y", "lens", "time"] {
        assert!(
            report.contains(&format!("\n{field:<8}consistent")),
            "{field} not consistent:\n{report}"
        );
    }

    let image = |name: &str, source: &Path, method: &str| {
        let path = dir.path().join(name);
        let args = [
            "reconstruct",
            path_str(source),
            "-o",
            path_str(&path),
            "--method",
            method,
            "--quiet",
        ];
        succeed("tlfr reconstruct", tlfr(&args));
        path
    };
    let reference = image("reference.pfm", &dense, "box");
    let reconstructed = image("tlfr.pfm", &input, "tlfr");
    let boxed = image("box.pfm", &input, "box");
    let (tlfr_db, box_db) = (psnr(&reconstructed, &reference), psnr(&boxed, &reference));
    assert!(
        tlfr_db >= 30.0 && tlfr_db >= box_db + 8.0,
        "tlfr {tlfr_db:.2} dB, box {box_db:.2} dB against 256 spp"
    );
}

/// Each code block INTEGRATION.md marks as taken from the C example is a verbatim part of it.
#[test]
fn c_excerpts_of_the_guide_are_from_the_example() {
    let guide = std::fs::read_to_string(docs().join("INTEGRATION.md")).unwrap();
    let source = std::fs::read_to_string(docs().join("examples/write_v13.c")).unwrap();
    let marked: Vec<&str> = guide
        .split("<!-- from examples/write_v13.c -->\n")
        .skip(1)
        .collect();
    assert!(
        marked.len() >= 2,
        "the guide marks {} C excerpts",
        marked.len()
    );
    for block in marked {
        let code = block
            .strip_prefix("```c\n")
            .expect("a marked excerpt is a C block")
            .split("```")
            .next()
            .unwrap();
        assert!(source.contains(code), "not in write_v13.c:\n{code}");
    }
}
