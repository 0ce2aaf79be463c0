//! End-to-end tests of the `tlfr` binary: each test writes its own inputs, runs the real
//! executable and checks its output files, stdout, stderr and exit status.

mod common;

use common::{assert_clean_error, assert_success, path_str, stderr, stdout, tlfr};

#[path = "../../tlfr-core/tests/common/malformed_corpus.rs"]
mod corpus;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A small xorshift generator, so the tests make the same samples on every run.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

const WIDTH: u32 = 5;
const HEIGHT: u32 = 4;
const SPP: u32 = 3;

/// The 16 v1.3 floats of every sample of a `WIDTH` x `HEIGHT` image, pixel by pixel, with
/// arbitrary full-precision values in every field (`z/w` and `a` included).
fn make_records() -> Vec<[f32; 16]> {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut records = Vec::new();
    for py in 0..HEIGHT {
        for px in 0..WIDTH {
            for _ in 0..SPP {
                let (u, v) = loop {
                    let (u, v) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                    if u * u + v * v <= 1.0 {
                        break (u, v);
                    }
                };
                records.push([
                    px as f32 + rng.range(0.0, 0.999),
                    py as f32 + rng.range(0.0, 0.999),
                    rng.unit(),
                    rng.range(0.5, 20.0),
                    u,
                    v,
                    rng.unit(),
                    rng.range(0.0, 3.0),
                    rng.range(0.0, 3.0),
                    rng.range(0.0, 3.0),
                    rng.unit(),
                    rng.range(-4.0, 4.0),
                    rng.range(-4.0, 4.0),
                    rng.range(-0.1, 0.1),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ]);
            }
        }
    }
    records
}

/// Writes `records` as a v1.3 binary buffer `NAME` with its `NAME.header`.
fn write_v13_binary(path: &Path, records: &[[f32; 16]]) {
    let header = format!(
        "Version 1.3\nWidth {WIDTH}\nHeight {HEIGHT}\nSamples per pixel {SPP}\n\
         Motion model: affine\nCoC coefficients (coc radius = C0/w+C1): -15.242497,19.053122\n\
         Encoding = binary\nx,y,z/w,w,u,v,t,r,g,b,a,mv_x,mv_y,mv_w,dwdx,dwdy\n"
    );
    std::fs::write(header_path(path), header).unwrap();
    let bytes: Vec<u8> = records
        .iter()
        .flat_map(|r| r.iter().flat_map(|f| f.to_le_bytes()))
        .collect();
    std::fs::write(path, bytes).unwrap();
}

fn header_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".header");
    PathBuf::from(name)
}

/// A `(width, height, rows top to bottom)` image read from a colour PFM.
fn read_pfm(path: &Path) -> (usize, usize, Vec<[f32; 3]>) {
    let bytes = std::fs::read(path).unwrap();
    // Header: three whitespace-separated tokens after "PF", then one whitespace byte.
    let mut tokens = Vec::new();
    let mut pos = 0;
    while tokens.len() < 4 {
        while bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        tokens.push(String::from_utf8(bytes[start..pos].to_vec()).unwrap());
    }
    let data = &bytes[pos + 1..];
    assert_eq!(tokens[0], "PF");
    let width: usize = tokens[1].parse().unwrap();
    let height: usize = tokens[2].parse().unwrap();
    let little_endian = tokens[3].parse::<f32>().unwrap() < 0.0;
    assert_eq!(data.len(), width * height * 12);
    let floats: Vec<f32> = data
        .chunks_exact(4)
        .map(|b| {
            let b = [b[0], b[1], b[2], b[3]];
            if little_endian {
                f32::from_le_bytes(b)
            } else {
                f32::from_be_bytes(b)
            }
        })
        .collect();
    // PFM rows run bottom to top.
    let mut pixels = Vec::with_capacity(width * height);
    for row in (0..height).rev() {
        for col in 0..width {
            let i = 3 * (row * width + col);
            pixels.push([floats[i], floats[i + 1], floats[i + 2]]);
        }
    }
    (width, height, pixels)
}

/// Writes a little-endian colour PFM from top-to-bottom rows.
fn write_pfm(path: &Path, width: usize, height: usize, pixel: impl Fn(usize, usize) -> [f32; 3]) {
    let mut bytes = format!("PF\n{width} {height}\n-1.0\n").into_bytes();
    for row in (0..height).rev() {
        for col in 0..width {
            for c in pixel(col, row) {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn box_reconstruction_is_the_per_pixel_mean() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    let output = dir.path().join("box.pfm");
    let records = make_records();
    write_v13_binary(&input, &records);

    let run = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&output),
        "--method",
        "box",
        "--threads",
        "2",
    ]);
    assert_success(&run);
    assert!(stderr(&run).contains("took"), "no timing: {}", stderr(&run));

    let mut sums = vec![[0f64; 3]; (WIDTH * HEIGHT) as usize];
    let mut counts = vec![0u32; sums.len()];
    for r in &records {
        let pixel = r[1] as usize * WIDTH as usize + r[0] as usize;
        for c in 0..3 {
            sums[pixel][c] += f64::from(r[7 + c]);
        }
        counts[pixel] += 1;
    }
    let (width, height, pixels) = read_pfm(&output);
    assert_eq!((width, height), (WIDTH as usize, HEIGHT as usize));
    for (i, pixel) in pixels.iter().enumerate() {
        for c in 0..3 {
            let expected = sums[i][c] / f64::from(counts[i]);
            let got = f64::from(pixel[c]);
            assert!(
                (got - expected).abs() <= 1e-6 * expected.abs().max(1.0),
                "pixel {i} channel {c}: {got} != {expected}"
            );
        }
    }
}

#[test]
fn tent_reconstruction_weights_the_samples_near_each_pixel_centre() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    let output = dir.path().join("tent.pfm");
    let records = make_records();
    write_v13_binary(&input, &records);
    let radius = 1.5f64;
    let run = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&output),
        "--method",
        "tent",
        "--tent-radius",
        "1.5",
    ]);
    assert_success(&run);
    let (width, height, pixels) = read_pfm(&output);
    assert_eq!((width, height), (WIDTH as usize, HEIGHT as usize));
    for (i, pixel) in pixels.iter().enumerate() {
        let centre = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
        let (mut sum, mut total) = ([0f64; 3], 0f64);
        for r in &records {
            let d = (f64::from(r[0]) - centre.0).hypot(f64::from(r[1]) - centre.1);
            let weight = 1.0 - d / radius;
            if weight > 0.0 {
                for c in 0..3 {
                    sum[c] += weight * f64::from(r[7 + c]);
                }
                total += weight;
            }
        }
        for c in 0..3 {
            let expected = sum[c] / total;
            let got = f64::from(pixel[c]);
            assert!(
                (got - expected).abs() <= 1e-5 * expected.abs().max(1.0),
                "pixel {i} channel {c}: {got} != {expected}"
            );
        }
    }
    let refocus = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&output),
        "--method",
        "tent",
        "--focus-scale",
        "2",
    ]);
    assert_clean_error(&refocus, "refocusing needs --method tlfr: a tent filter");
    let no_radius = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&dir.path().join("none.pfm")),
        "--method",
        "tent",
        "--tent-radius",
        "0",
    ]);
    assert_clean_error(&no_radius, "tent radius 0");
}

#[test]
fn conversions_round_trip_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("original.bin");
    write_v13_binary(&original, &make_records());
    let text = dir.path().join("copy.txt");
    let native = dir.path().join("copy.tlfr");
    let back = dir.path().join("back.bin");
    for (from, to) in [(&original, &text), (&text, &native), (&native, &back)] {
        assert_success(&tlfr(&["convert", "-q", path_str(from), path_str(to)]));
    }
    assert_eq!(
        std::fs::read(&back).unwrap(),
        std::fs::read(&original).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(header_path(&back)).unwrap(),
        std::fs::read_to_string(header_path(&original)).unwrap()
    );
}

#[test]
fn convert_refuses_to_overwrite_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("a.bin");
    write_v13_binary(&input, &make_records());
    let before = std::fs::read(&input).unwrap();
    let same = dir.path().join(".").join("a.bin");
    assert_clean_error(
        &tlfr(&["convert", path_str(&input), path_str(&same)]),
        "refusing to overwrite",
    );
    assert_eq!(std::fs::read(&input).unwrap(), before);
}

#[test]
fn info_reports_counts_and_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    let records = make_records();
    write_v13_binary(&input, &records);

    let run = tlfr(&["info", "--json", path_str(&input)]);
    assert_success(&run);
    let info: serde_json::Value = serde_json::from_str(&stdout(&run)).unwrap();
    assert_eq!(info["width"], WIDTH);
    assert_eq!(info["height"], HEIGHT);
    assert_eq!(info["samples"], records.len());
    assert_eq!(info["spp_min"], SPP);
    assert_eq!(info["spp_max"], SPP);
    assert_eq!(info["behind_camera"], 0);
    assert_eq!(info["far_edge"], 0);
    assert_eq!(info["camera"]["c0"], -15.242497);
    let w_min = records.iter().map(|r| r[3]).fold(f32::INFINITY, f32::min);
    assert_eq!(
        info["ranges"]["w"]["min"].as_f64().unwrap(),
        w_min.to_string().parse::<f64>().unwrap()
    );

    let text = tlfr(&["info", path_str(&input)]);
    assert_success(&text);
    assert!(
        stdout(&text).contains("samples         60"),
        "{}",
        stdout(&text)
    );
}

#[test]
fn compare_json_has_the_three_scores() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("ref.pfm");
    let test = dir.path().join("test.pfm");
    let gradient = |x: usize, y: usize| [x as f32 / 16.0, y as f32 / 12.0, 0.5];
    write_pfm(&reference, 16, 12, gradient);
    write_pfm(&test, 16, 12, |x, y| {
        let [r, g, b] = gradient(x, y);
        [r + 0.05 * ((x + y) % 2) as f32, g, b]
    });

    let identical = tlfr(&[
        "compare",
        "--json",
        path_str(&reference),
        path_str(&reference),
    ]);
    assert_success(&identical);
    let scores: serde_json::Value = serde_json::from_str(&stdout(&identical)).unwrap();
    let keys: Vec<&String> = scores.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["psnr", "relmse", "ssim"]);
    assert_eq!(scores["ssim"].as_f64(), Some(1.0));
    assert_eq!(scores["relmse"].as_f64(), Some(0.0));
    assert!(scores["psnr"].is_null(), "infinite PSNR is null");

    let different = tlfr(&["compare", "--json", path_str(&test), path_str(&reference)]);
    assert_success(&different);
    let scores: serde_json::Value = serde_json::from_str(&stdout(&different)).unwrap();
    let psnr = scores["psnr"].as_f64().unwrap();
    assert!(psnr > 20.0 && psnr < 40.0, "psnr {psnr}");
    assert!(scores["ssim"].as_f64().unwrap() < 1.0);

    // Smaller than SSIM's window: the other scores, and no SSIM.
    let (tiny, tiny_reference) = (dir.path().join("tiny.pfm"), dir.path().join("tiny_ref.pfm"));
    write_pfm(&tiny, 4, 3, gradient);
    write_pfm(&tiny_reference, 4, 3, |x, y| gradient(y, x));
    let small = tlfr(&[
        "compare",
        "--json",
        path_str(&tiny),
        path_str(&tiny_reference),
    ]);
    assert_success(&small);
    let scores: serde_json::Value = serde_json::from_str(&stdout(&small)).unwrap();
    assert!(scores["ssim"].is_null() && scores["psnr"].as_f64().is_some());
}

#[test]
fn runtime_errors_exit_1_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.bin");
    assert_clean_error(&tlfr(&["info", path_str(&missing)]), "missing.bin");

    let input = dir.path().join("scene.bin");
    write_v13_binary(&input, &make_records());
    let out = dir.path().join("out.pfm");
    let box_at = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&out),
        "--method",
        "box",
        "--at",
        "0,0,0.5",
    ]);
    assert_clean_error(&box_at, "--at needs --method tlfr");
    let bad_extension = dir.path().join("out.jpg");
    assert_clean_error(
        &tlfr(&[
            "reconstruct",
            path_str(&input),
            "-o",
            path_str(&bad_extension),
        ]),
        "unknown image extension",
    );
}

#[test]
fn usage_errors_exit_2() {
    let cases: [&[&str]; 12] = [
        &[],
        &["frobnicate"],
        &["info"],
        &["reconstruct", "a.bin"],
        &["reconstruct", "a.bin", "-o", "a.pfm", "--method", "nope"],
        &["reconstruct", "a.bin", "-o", "a.pfm", "--at", "0.9,0.9,0.5"],
        &["reconstruct", "a.bin", "-o", "a.pfm", "--rps", "0"],
        &["reconstruct", "a.bin", "-o", "a.pfm", "--rps", "65537"],
        &["reconstruct", "a.bin", "-o", "a.png", "--exposure", "nan"],
        &["reconstruct", "a.bin", "-o", "a.png", "--exposure", "inf"],
        &[
            "refocus",
            "a.bin",
            "--from",
            "1",
            "--to",
            "2",
            "-o",
            "d",
            "--exposure",
            "-inf",
        ],
        &[
            "refocus", "a.bin", "--from", "1", "--to", "2", "-o", "d", "--rps", "70000",
        ],
    ];
    for args in cases {
        let run = tlfr(args);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {}", stderr(&run));
        assert!(!stderr(&run).contains("panicked"));
    }
}

#[test]
fn reconstruction_does_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.txt");
    let binary = dir.path().join("scene.bin");
    write_v13_binary(&binary, &make_records());
    assert_success(&tlfr(&[
        "convert",
        "-q",
        path_str(&binary),
        path_str(&input),
    ]));
    let mut images = Vec::new();
    for threads in ["1", "3"] {
        let output = dir.path().join(format!("box{threads}.exr"));
        let run = tlfr(&[
            "reconstruct",
            path_str(&input),
            "-o",
            path_str(&output),
            "--method",
            "box",
            "--threads",
            threads,
            "--quiet",
        ]);
        assert_success(&run);
        assert!(stderr(&run).is_empty(), "--quiet printed: {}", stderr(&run));
        images.push(std::fs::read(&output).unwrap());
    }
    assert_eq!(images[0], images[1]);
}

#[test]
fn the_location_seed_changes_the_image_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let binary = dir.path().join("scene.bin");
    write_v13_binary(&binary, &make_records());
    let reconstruct = |seed: &[&str], name: &str| {
        let output = dir.path().join(name);
        let mut args = vec!["reconstruct", path_str(&binary), "-o", path_str(&output)];
        args.extend(["--rps", "8", "--quiet"]);
        args.extend(seed);
        assert_success(&tlfr(&args));
        read_pfm(&output).2
    };
    let default = reconstruct(&[], "default.pfm");
    assert_eq!(default, reconstruct(&["--seed", "0"], "seed0.pfm"));
    let other = reconstruct(&["--seed", "7"], "seed7.pfm");
    assert_ne!(default, other);
    // Another integration of the same light field: the image's mean barely moves.
    let mean =
        |image: &[[f32; 3]]| image.iter().map(|p| p[0] as f64).sum::<f64>() / image.len() as f64;
    assert!((mean(&default) - mean(&other)).abs() < 0.05 * mean(&default).abs().max(1e-3));
}

#[test]
fn convert_rejects_unknown_extensions_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    write_v13_binary(&input, &make_records());
    let output = dir.path().join("scene.csv");
    assert_clean_error(
        &tlfr(&["convert", path_str(&input), path_str(&output)]),
        "scene.csv",
    );
    assert!(!output.exists());
}

#[test]
fn info_refuses_every_malformed_file_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let cases = corpus::write_corpus(dir.path());
    assert!(!cases.is_empty());
    let mut failures = Vec::new();
    for case in &cases {
        let run = tlfr(&["info", path_str(&case.path)]);
        let err = stderr(&run);
        let clean = run.status.code() == Some(1)
            && err.starts_with("error: ")
            && !err.contains("panicked")
            && err.contains(case.expected);
        if !clean {
            failures.push(format!(
                "{}: status {:?}, stderr `{}` (expected `{}`)",
                case.name,
                run.status.code(),
                err.trim_end(),
                case.expected
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Runs `tlfr` with `args`, killing it and failing the test if it runs past `seconds`.
fn tlfr_within(args: &[&str], seconds: u64) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tlfr"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the tlfr binary runs");
    let start = std::time::Instant::now();
    while child.try_wait().expect("waiting for tlfr").is_none() {
        if start.elapsed().as_secs() >= seconds {
            let _ = child.kill();
            panic!("tlfr {args:?} still runs after {seconds} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().expect("tlfr output")
}

#[cfg(unix)]
#[test]
fn inputs_that_are_not_regular_files_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("folder.tlfr");
    std::fs::create_dir(&folder).unwrap();
    let fifo = dir.path().join("pipe.bin");
    let made = Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo runs");
    assert!(made.success());
    std::fs::write(header_path(&fifo), "Version 1.3\n").unwrap();
    let image_folder = dir.path().join("folder.exr");
    std::fs::create_dir(&image_folder).unwrap();
    let out = dir.path().join("out.pfm");
    let (converted, rendered) = (dir.path().join("c.bin"), dir.path().join("r.tlfr"));
    let (folder, fifo) = (path_str(&folder), path_str(&fifo));
    let cases: [(&[&str], &str); 6] = [
        (&["info", folder], "folder.tlfr: is a directory"),
        (&["info", fifo], "pipe.bin: is not a regular file"),
        (
            &["reconstruct", fifo, "-o", path_str(&out)],
            "is not a regular file",
        ),
        (&["convert", folder, path_str(&converted)], "is a directory"),
        (
            &["compare", path_str(&image_folder), path_str(&out)],
            "folder.exr: is a directory",
        ),
        (
            &["render", folder, "--spp", "1", "-o", path_str(&rendered)],
            "is a directory",
        ),
    ];
    for (args, fragment) in cases {
        let run = tlfr_within(args, 20);
        assert_clean_error(&run, fragment);
        assert_eq!(
            stderr(&run).lines().count(),
            1,
            "{args:?}: {}",
            stderr(&run)
        );
    }
}

#[test]
fn outputs_are_checked_before_any_work_and_errors_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    write_v13_binary(&input, &make_records());
    let input = path_str(&input);
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let missing = dir.path().join("missing").join("out.exr");
    let below_file = file.join("out.tlfr");
    let folder = dir.path().join("folder.exr");
    std::fs::create_dir(&folder).unwrap();
    let (missing, below_file) = (path_str(&missing), path_str(&below_file));
    let cases: [(&[&str], &str); 6] = [
        (
            &["reconstruct", input, "-o", missing],
            "missing does not exist",
        ),
        (
            &["reconstruct", input, "-o", path_str(&folder)],
            "is a directory",
        ),
        (
            &["convert", input, below_file],
            "plain-file is not a directory",
        ),
        (
            &["render", "chairs", "--spp", "1", "-o", below_file],
            "is not a directory",
        ),
        (
            &["render", "chairs", "--spp", "1", "--image", missing],
            "does not exist",
        ),
        (
            &[
                "refocus", input, "--from", "1", "--to", "2", "-o", below_file,
            ],
            "plain-file",
        ),
    ];
    for (args, fragment) in cases {
        let run = tlfr(args);
        assert_clean_error(&run, fragment);
        let err = stderr(&run);
        // One line, the fault said once, and nothing done before it.
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert_eq!(err.matches(fragment).count(), 1, "{args:?}: {err}");
        assert!(!err.contains("took"), "{args:?} worked first: {err}");
    }
}

#[test]
fn info_notes_positions_on_the_far_edge() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("edge.bin");
    let mut records = make_records();
    // The last pixel's first sample, as a float32 writer rounds a y just below the height.
    let last = records.len() - SPP as usize;
    records[last][1] = HEIGHT as f32;
    write_v13_binary(&input, &records);
    let run = tlfr(&["info", "--json", path_str(&input)]);
    assert_success(&run);
    let info: serde_json::Value = serde_json::from_str(&stdout(&run)).unwrap();
    assert_eq!(info["far_edge"], 1);
    assert_eq!(info["spp_min"], SPP);
    let text = stdout(&tlfr(&["info", path_str(&input)]));
    assert!(
        text.contains("far edge        1 samples at x = 5 or y = 4"),
        "{text}"
    );
    records[last][1] = f32::from_bits((HEIGHT as f32).to_bits() + 1);
    write_v13_binary(&input, &records);
    assert_clean_error(&tlfr(&["info", path_str(&input)]), "field `y` is 4.0000005");
}

#[test]
fn convert_refuses_to_lose_data_unless_lossy() {
    let dir = tempfile::tempdir().unwrap();
    let native = dir.path().join("shadows.tlfr");
    let render = [
        "render",
        "shadows",
        "--spp",
        "1",
        "--width",
        "8",
        "--height",
        "6",
        "--shadow-spp",
        "1",
        "-q",
        "-o",
    ];
    assert_success(&tlfr(&[&render[..], &[path_str(&native)]].concat()));
    let v13 = dir.path().join("shadows.bin");
    let refused = tlfr(&["convert", path_str(&native), path_str(&v13)]);
    assert_clean_error(&refused, "v1.3 binary cannot hold the thin lens");
    for lost in ["`direct`", "the shadow light field", "--lossy"] {
        assert!(
            stderr(&refused).contains(lost),
            "{lost}: {}",
            stderr(&refused)
        );
    }
    assert!(!v13.exists(), "nothing is written");

    let lossy = tlfr(&[
        "convert",
        "--lossy",
        "-q",
        path_str(&native),
        path_str(&v13),
    ]);
    assert_success(&lossy);
    assert!(
        stderr(&lossy).starts_with("note: dropped the thin lens"),
        "{}",
        stderr(&lossy)
    );
    assert!(v13.exists());

    // Native to native keeps everything, the shadow light field included.
    let copy = dir.path().join("copy.tlfr");
    let kept = tlfr(&["convert", "-q", path_str(&native), path_str(&copy)]);
    assert_success(&kept);
    assert!(stderr(&kept).is_empty(), "{}", stderr(&kept));
    assert_eq!(
        std::fs::read(&copy).unwrap(),
        std::fs::read(&native).unwrap()
    );
}

#[test]
fn samples_left_out_are_reported_and_a_buffer_with_none_left_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.bin");
    let out = dir.path().join("out.pfm");
    let run = |records: &[[f32; 16]]| {
        write_v13_binary(&input, records);
        tlfr(&[
            "reconstruct",
            path_str(&input),
            "-o",
            path_str(&out),
            "--quiet",
            "--rps",
            "4",
        ])
    };
    let mut behind = make_records();
    for r in &mut behind {
        (r[3], r[13]) = (-1.0, 0.0);
    }
    assert_clean_error(
        &run(&behind),
        "scene.bin: nothing to reconstruct: all 60 samples are left out (60 behind the camera",
    );
    // Three of them: a warning, even with --quiet, and an image.
    let mut some = make_records();
    some[..3].clone_from_slice(&behind[..3]);
    let partly = run(&some);
    assert_success(&partly);
    assert!(
        stderr(&partly).contains("warning: 3 of 60 samples left out: 3 behind the camera"),
        "{}",
        stderr(&partly)
    );
    // Absurd coefficients: every circle of confusion is out of range.
    write_v13_binary(&input, &make_records());
    let header = std::fs::read_to_string(header_path(&input)).unwrap();
    std::fs::write(header_path(&input), header.replace("-15.242497", "-1e30")).unwrap();
    let absurd = tlfr(&["reconstruct", path_str(&input), "-o", path_str(&out)]);
    assert_clean_error(&absurd, "60 with a circle of confusion over 1024 px");
    let info = tlfr(&["info", "--json", path_str(&input)]);
    let info: serde_json::Value = serde_json::from_str(&stdout(&info)).unwrap();
    assert_eq!(info["out_of_range"], 60);
}

#[test]
fn huge_radiance_gives_a_finite_image_and_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("bright.bin");
    let out = dir.path().join("bright.pfm");
    let mut records = make_records();
    for r in records.iter_mut().step_by(2) {
        r[7..10].copy_from_slice(&[3.0e38, -3.0e38, f32::MAX]);
    }
    write_v13_binary(&input, &records);
    let run = tlfr(&[
        "reconstruct",
        path_str(&input),
        "-o",
        path_str(&out),
        "-q",
        "--rps",
        "8",
    ]);
    assert_success(&run);
    assert!(stderr(&run).contains("warning: 30 samples have a radiance beyond 1e15"));
    let (_, _, pixels) = read_pfm(&out);
    assert!(pixels.iter().flatten().all(|v| v.is_finite()));
}
