//! Image formats, error metrics and box integration, tested through the public API.

use std::path::{Path, PathBuf};
use tlfr_core::box_filter::{box_integrate, BoxAccumulator};
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::metrics::{mse, psnr, relmse, ssim, tile_mse};
use tlfr_core::{Camera, Error, Sample, SampleBuffer};

/// Values that a lossy or careless writer would not keep: signs, huge, tiny, subnormal,
/// negative zero.
const AWKWARD: [f32; 10] = [
    -1.5, 3.0e38, -2.5e-38, 1.0e-42, -0.0, 0.1, 65504.0, 70000.0, 1.0e-7, -123456.79,
];

fn awkward_image() -> Image {
    Image::from_fn(7, 5, |x, y| {
        let i = (x + 3 * y) as usize;
        [
            AWKWARD[i % 10],
            AWKWARD[(i + 3) % 10],
            x as f32 * 0.25 - y as f32,
        ]
    })
}

fn bits(image: &Image) -> Vec<[u32; 3]> {
    image.pixels.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn assert_bit_exact(a: &Image, b: &Image) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    assert_eq!(bits(a), bits(b));
}

fn write_default(image: &Image, path: &Path) {
    image::write(image, path, &WriteOptions::default()).unwrap();
}

fn assert_error_names_file(result: tlfr_core::Result<Image>, path: &Path) -> String {
    let error = result.expect_err("malformed file was accepted");
    let message = error.to_string();
    let name = path.file_name().unwrap().to_str().unwrap();
    assert!(message.contains(name), "`{message}` does not name {name}");
    message
}

fn temp_path(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

// ---------------------------------------------------------------------------------------
// Formats

#[test]
fn exr_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "awkward.exr");
    let original = awkward_image();
    write_default(&original, &path);
    assert_bit_exact(&image::read(&path).unwrap(), &original);
}

#[test]
fn pfm_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "awkward.pfm");
    let original = awkward_image();
    write_default(&original, &path);
    assert_bit_exact(&image::read(&path).unwrap(), &original);
}

#[test]
fn uppercase_extension_is_recognised() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "upper.PFM");
    write_default(&awkward_image(), &path);
    assert_bit_exact(&image::read(&path).unwrap(), &awkward_image());
}

#[test]
fn pfm_is_written_bottom_row_first_little_endian() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "rows.pfm");
    let top = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
    let bottom = [[7.0, 8.0, 9.0], [10.0, 11.0, 12.0]];
    let image = Image::from_fn(2, 2, |x, y| if y == 0 { top } else { bottom }[x as usize]);
    write_default(&image, &path);

    let bytes = std::fs::read(&path).unwrap();
    let header = b"PF\n2 2\n-1.0\n";
    assert_eq!(&bytes[..header.len()], header);
    let floats: Vec<f32> = bytes[header.len()..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let expected: Vec<f32> = bottom.iter().chain(&top).flatten().copied().collect();
    assert_eq!(floats, expected);
    assert_eq!(image::read(&path).unwrap(), image);
}

fn pfm_bytes(header: &str, values: &[f32], big_endian: bool) -> Vec<u8> {
    let mut bytes = header.as_bytes().to_vec();
    for v in values {
        let raw = if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        };
        bytes.extend_from_slice(&raw);
    }
    bytes
}

#[test]
fn big_endian_pfm_written_by_hand_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "big.pfm");
    // 2x2, bottom row first: bottom = (1,2,3) (4,5,6), top = (-7,8,9) (10,11,1e-40).
    let values = [
        1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -7.0, 8.0, 9.0, 10.0, 11.0, 1e-40,
    ];
    std::fs::write(&path, pfm_bytes("PF\n2 2\n1.0\n", &values, true)).unwrap();
    let image = image::read(&path).unwrap();
    assert_eq!(image.get(0, 0), [-7.0, 8.0, 9.0]);
    assert_eq!(image.get(1, 0), [10.0, 11.0, 1e-40]);
    assert_eq!(image.get(0, 1), [1.0, 2.0, 3.0]);
    assert_eq!(image.get(1, 1), [4.0, 5.0, 6.0]);
}

#[test]
fn greyscale_pfm_is_replicated_in_both_byte_orders() {
    let dir = tempfile::tempdir().unwrap();
    for (big_endian, header) in [(false, "Pf\n3 2\n-1\n"), (true, "Pf 3 2 4.0\n")] {
        let path = temp_path(&dir, "grey.pfm");
        let values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        std::fs::write(&path, pfm_bytes(header, &values, big_endian)).unwrap();
        let image = image::read(&path).unwrap();
        assert_eq!((image.width, image.height), (3, 2));
        assert_eq!(image.get(0, 0), [4.0; 3]);
        assert_eq!(image.get(2, 1), [3.0; 3]);
    }
}

#[test]
fn malformed_pfm_files_are_rejected_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let twelve = [0.5f32; 12];
    let cases: [(&str, Vec<u8>, &str); 10] = [
        (
            "truncated.pfm",
            pfm_bytes("PF\n2 2\n-1.0\n", &twelve[..11], false),
            "bytes",
        ),
        (
            "trailing.pfm",
            pfm_bytes("PF\n1 1\n-1.0\n", &twelve[..4], false),
            "bytes",
        ),
        (
            "magic.pfm",
            pfm_bytes("P6\n2 2\n-1.0\n", &twelve, false),
            "magic",
        ),
        (
            "absurd.pfm",
            pfm_bytes("PF\n100000000 100000000\n-1.0\n", &twelve, false),
            "100000000",
        ),
        (
            "zero.pfm",
            pfm_bytes("PF\n0 2\n-1.0\n", &[], false),
            "width",
        ),
        (
            "negative.pfm",
            pfm_bytes("PF\n2 -2\n-1.0\n", &twelve, false),
            "height",
        ),
        (
            "scale.pfm",
            pfm_bytes("PF\n2 2\nnan\n", &twelve, false),
            "scale",
        ),
        ("empty.pfm", Vec::new(), "magic"),
        ("header_only.pfm", b"PF\n2 2".to_vec(), "scale"),
        // 2^31 x 2^31 x 4 bytes wraps to 0 in 64-bit arithmetic: no data must not pass.
        (
            "wrapping.pfm",
            b"Pf 2147483648 2147483648 -1.0\n".to_vec(),
            "more than 2^64 bytes",
        ),
    ];
    for (name, bytes, mentions) in cases {
        let path = temp_path(&dir, name);
        std::fs::write(&path, bytes).unwrap();
        let message = assert_error_names_file(image::read(&path), &path);
        assert!(
            message.contains(mentions),
            "{name}: `{message}` lacks `{mentions}`"
        );
    }
}

/// Overwrites the four i32 of the `name` box2i attribute of an EXR header.
fn patch_box_attribute(bytes: &mut [u8], name: &str, values: [i32; 4]) {
    let key = [name.as_bytes(), b"\0box2i\0"].concat();
    let at = bytes
        .windows(key.len())
        .position(|w| w == key.as_slice())
        .expect("attribute present")
        + key.len()
        + 4; // attribute byte size
    for (i, v) in values.iter().enumerate() {
        bytes[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
    }
}

#[test]
fn malformed_exr_files_are_rejected_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    let good = temp_path(&dir, "good.exr");
    write_default(
        &Image::from_fn(40, 40, |x, y| [x as f32, y as f32, 0.5]),
        &good,
    );
    let bytes = std::fs::read(&good).unwrap();

    let mut absurd = bytes.clone();
    patch_box_attribute(&mut absurd, "dataWindow", [0, 0, 99_999_999, 99_999_999]);
    patch_box_attribute(&mut absurd, "displayWindow", [0, 0, 99_999_999, 99_999_999]);
    let mut garbage = bytes.clone();
    let body = garbage.len() / 2;
    garbage[body..].iter_mut().for_each(|b| *b = 0xA5);
    let cases = [
        ("truncated.exr", bytes[..bytes.len() / 2].to_vec(), "EXR"),
        ("header_cut.exr", bytes[..30].to_vec(), "EXR"),
        (
            "not_exr.exr",
            b"PF\n1 1\n-1.0\n\0\0\0\0\0\0\0\0\0\0\0\0".to_vec(),
            "identifier",
        ),
        ("absurd.exr", absurd, "100000000x100000000"),
        ("garbage.exr", garbage, "EXR"),
        // Found by the fuzzer: a 775-byte file whose tiles would take 1.3 GB each.
        (
            "huge_blocks.exr",
            include_bytes!("data/huge_blocks.exr").to_vec(),
            "EXR blocks of",
        ),
        ("empty.exr", Vec::new(), "EXR"),
    ];
    for (name, bytes, mentions) in cases {
        let path = temp_path(&dir, name);
        std::fs::write(&path, bytes).unwrap();
        let message = assert_error_names_file(image::read(&path), &path);
        assert!(
            message.contains(mentions),
            "{name}: `{message}` lacks `{mentions}`"
        );
    }
}

#[test]
fn missing_files_and_unknown_extensions_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = temp_path(&dir, "missing.exr");
    assert!(matches!(image::read(&missing), Err(Error::Io { .. })));
    let folder = temp_path(&dir, "folder.pfm");
    std::fs::create_dir(&folder).unwrap();
    let message = assert_error_names_file(image::read(&folder), &folder);
    assert!(message.ends_with("is a directory"), "{message}");
    let unknown = temp_path(&dir, "picture.tiff");
    let image = Image::new(2, 2);
    let error = image::write(&image, &unknown, &WriteOptions::default()).unwrap_err();
    assert!(error.to_string().contains("picture.tiff"));
    assert!(image::read(&unknown).is_err());
    let error = image::write(
        &Image::new(0, 3),
        &temp_path(&dir, "e.pfm"),
        &Default::default(),
    );
    assert!(matches!(error, Err(Error::Invalid(_))));
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut data = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut data).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    data.truncate(info.buffer_size());
    (info.width, info.height, data)
}

#[test]
fn png_holds_srgb_8_bit_values_with_exposure() {
    let dir = tempfile::tempdir().unwrap();
    let path = temp_path(&dir, "preview.png");
    let row = [[0.0, 0.5, 1.0], [0.18, 0.001, 7.0], [-1.0, 0.05, f32::NAN]];
    let image = Image::from_fn(3, 2, |x, y| {
        let p = row[x as usize];
        if y == 0 {
            p
        } else {
            p.map(|v| v * 0.25)
        }
    });
    write_default(&image, &path);
    let (width, height, data) = decode_png(&path);
    assert_eq!((width, height), (3, 2));
    assert_eq!(&data[..9], &[0, 188, 255, 118, 3, 255, 0, 63, 0]);

    // Two stops up: the darker second row becomes the first.
    let options = WriteOptions { exposure: 2.0 };
    image::write(&image, &path, &options).unwrap();
    let (_, _, data) = decode_png(&path);
    assert_eq!(&data[9..], &[0, 188, 255, 118, 3, 255, 0, 63, 0]);
}

// ---------------------------------------------------------------------------------------
// Metrics

fn constant(width: u32, height: u32, value: f32) -> Image {
    Image::from_fn(width, height, |_, _| [value; 3])
}

/// A deterministic pattern in [0, 1]: `((x a + y b + c d) mod m) / (m - 1)`.
fn pattern(width: u32, height: u32, coefficients: [u32; 3], modulus: u32) -> Image {
    let [a, b, d] = coefficients;
    Image::from_fn(width, height, |x, y| {
        [0, 1, 2].map(|c| ((x * a + y * b + c * d) % modulus) as f32 / (modulus - 1) as f32)
    })
}

/// Deterministic noise in [-amplitude, amplitude].
fn noisy(image: &Image, amplitude: f32, seed: u32) -> Image {
    let mut state = (seed as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) + 1;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    Image {
        pixels: image
            .pixels
            .iter()
            .map(|p| p.map(|v| v + amplitude * next()))
            .collect(),
        ..image.clone()
    }
}

#[test]
fn psnr_of_a_constant_difference() {
    let reference = constant(8, 6, 0.5);
    let psnr_01 = psnr(&constant(8, 6, 0.6), &reference).unwrap();
    assert!((psnr_01 - 20.0).abs() < 1e-5, "{psnr_01}");
    // 0.25 is exact in f32: MSE 1/16 exactly.
    let psnr_quarter = psnr(&constant(8, 6, 0.75), &reference).unwrap();
    assert_eq!(psnr_quarter, 10.0 * 16f64.log10());
    assert_eq!(mse(&constant(8, 6, 0.75), &reference).unwrap(), 0.0625);
    assert_eq!(psnr(&reference, &reference).unwrap(), f64::INFINITY);
}

#[test]
fn psnr_clips_but_mse_does_not() {
    let reference = Image::from_fn(2, 1, |x, _| [[1.0, 0.0, 0.5], [0.0, 1.0, 0.25]][x as usize]);
    let test = Image::from_fn(2, 1, |x, _| {
        [[1.5, -3.0, 0.5], [-0.5, 9.0, 0.25]][x as usize]
    });
    assert_eq!(psnr(&test, &reference).unwrap(), f64::INFINITY);
    assert_eq!(
        mse(&test, &reference).unwrap(),
        (0.25 + 9.0 + 0.25 + 64.0) / 6.0
    );
    // Clipped: 2.0 -> 1.0 against 0.5 leaves a difference of 0.5 in every channel.
    let psnr_clipped = psnr(&constant(1, 1, 2.0), &constant(1, 1, 0.5)).unwrap();
    assert_eq!(psnr_clipped, -10.0 * 0.25f64.log10());
}

#[test]
fn relmse_closed_form() {
    let reference = Image::from_fn(3, 1, |x, _| [[1.0; 3], [0.0; 3], [0.0; 3]][x as usize]);
    let test = Image::from_fn(3, 1, |x, _| [[3.0; 3], [0.0; 3], [-0.5; 3]][x as usize]);
    let expected = (4.0 / 1.01 + 0.0 + 0.25 / 0.01) / 3.0;
    let got = relmse(&test, &reference).unwrap();
    assert!(
        (got - expected).abs() < 1e-12 * expected,
        "{got} vs {expected}"
    );
    // Not symmetric: the reference's value sets the scale.
    assert!((relmse(&reference, &test).unwrap() - (4.0 / 9.01 + 0.25 / 0.26) / 3.0).abs() < 1e-12);
}

#[test]
fn ssim_of_identical_images_is_one_and_symmetric_otherwise() {
    let reference = pattern(40, 30, [7, 3, 5], 11);
    assert_eq!(ssim(&reference, &reference).unwrap(), 1.0);
    let light = noisy(&reference, 0.05, 1);
    let heavy = noisy(&reference, 0.3, 2);
    let s_light = ssim(&light, &reference).unwrap();
    let s_heavy = ssim(&heavy, &reference).unwrap();
    assert!(
        s_light < 1.0 && s_heavy < s_light && s_heavy > 0.0,
        "{s_light} {s_heavy}"
    );
    assert_eq!(ssim(&reference, &light).unwrap(), s_light);
}

#[test]
fn ssim_of_constant_images_is_the_luminance_term() {
    let (a, b) = (0.2f32, 0.6f32);
    let (a64, b64) = (a as f64, b as f64);
    let c1 = 1e-4;
    let expected = (2.0 * a64 * b64 + c1) / (a64 * a64 + b64 * b64 + c1);
    let got = ssim(&constant(15, 12, a), &constant(15, 12, b)).unwrap();
    assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
}

#[test]
fn ssim_matches_an_independent_reference_value() {
    // Computed with NumPy by direct 2D weighting of every valid 11x11 window (Gaussian
    // sigma 1.5, C1 = 0.01^2, C2 = 0.03^2), averaged per channel then over channels.
    let reference = pattern(16, 13, [7, 3, 5], 11);
    let test = pattern(16, 13, [5, 11, 3], 13);
    let got = ssim(&test, &reference).unwrap();
    assert!((got - 0.074_819_785_990_426_53).abs() < 1e-12, "{got}");
}

#[test]
fn ssim_clips_to_unit_range_and_rejects_small_images() {
    let reference = pattern(12, 12, [7, 3, 5], 11);
    let over = Image {
        pixels: reference
            .pixels
            .iter()
            .map(|p| {
                p.map(|v| {
                    if v == 1.0 {
                        4.0
                    } else if v == 0.0 {
                        -2.0
                    } else {
                        v
                    }
                })
            })
            .collect(),
        ..reference.clone()
    };
    assert_ne!(over, reference);
    assert_eq!(ssim(&over, &reference).unwrap(), 1.0);
    assert!(matches!(
        ssim(&constant(10, 20, 0.5), &constant(10, 20, 0.5)),
        Err(Error::Invalid(_))
    ));
}

#[test]
fn metrics_refuse_mismatched_sizes() {
    let (a, b) = (constant(4, 3, 0.5), constant(3, 4, 0.5));
    assert!(matches!(mse(&a, &b), Err(Error::Invalid(_))));
    assert!(matches!(psnr(&a, &b), Err(Error::Invalid(_))));
    assert!(matches!(relmse(&a, &b), Err(Error::Invalid(_))));
    assert!(matches!(ssim(&a, &b), Err(Error::Invalid(_))));
    assert!(matches!(tile_mse(&a, &b, 2), Err(Error::Invalid(_))));
    assert!(matches!(tile_mse(&a, &a, 0), Err(Error::Invalid(_))));
    assert!(matches!(
        mse(&Image::new(0, 0), &Image::new(0, 0)),
        Err(Error::Invalid(_))
    ));
}

#[test]
fn tile_mse_partitions_the_image() {
    let reference = pattern(10, 7, [7, 3, 5], 11);
    let test = noisy(&reference, 0.2, 3);
    let tiles = tile_mse(&test, &reference, 4).unwrap();
    let layout: Vec<_> = tiles
        .iter()
        .map(|t| (t.x0, t.y0, t.width, t.height))
        .collect();
    assert_eq!(
        layout,
        [
            (0, 0, 4, 4),
            (4, 0, 4, 4),
            (8, 0, 2, 4),
            (0, 4, 4, 3),
            (4, 4, 4, 3),
            (8, 4, 2, 3)
        ]
    );
    let weighted: f64 = tiles
        .iter()
        .map(|t| t.mse * (t.width * t.height) as f64)
        .sum::<f64>()
        / 70.0;
    let global = mse(&test, &reference).unwrap();
    assert!(
        (weighted - global).abs() < 1e-12 * global,
        "{weighted} vs {global}"
    );
    let corner = &tiles[5];
    let expected = mse(&test.crop(8, 4, 2, 3), &reference.crop(8, 4, 2, 3)).unwrap();
    assert_eq!(corner.mse, expected);
}

// ---------------------------------------------------------------------------------------
// Box integration

/// A buffer of `count` pseudo-random samples over a `width` x `height` image, in no
/// particular order; pixel (0, 0) and the whole last row are left empty.
fn scattered_buffer(width: u32, height: u32, count: usize) -> SampleBuffer {
    let mut buffer = SampleBuffer::new(width, height, Camera::default());
    let mut state = 12345u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    while buffer.samples.len() < count {
        let x = next() * width as f32;
        let y = next() * (height - 1) as f32;
        if x < 1.0 && y < 1.0 {
            continue;
        }
        buffer.samples.push(Sample {
            x,
            y,
            w: 1.0,
            radiance: [next() * 10.0, next(), next() - 0.5],
            ..Default::default()
        });
    }
    buffer
}

/// The same samples stably sorted by pixel (the v1.3 storage order).
fn sorted_by_pixel(buffer: &SampleBuffer) -> SampleBuffer {
    let mut sorted = buffer.clone();
    sorted.samples.sort_by_key(|s| (s.y as u32, s.x as u32));
    sorted
}

fn per_pixel_mean(buffer: &SampleBuffer, px: u32, py: u32) -> Option<[f64; 3]> {
    let inside: Vec<&Sample> = buffer
        .samples
        .iter()
        .filter(|s| s.x.floor() == px as f32 && s.y.floor() == py as f32)
        .collect();
    if inside.is_empty() {
        return None;
    }
    let n = inside.len() as f64;
    Some([0, 1, 2].map(|c| inside.iter().map(|s| s.radiance[c] as f64).sum::<f64>() / n))
}

#[test]
fn box_integrate_is_the_per_pixel_mean() {
    let buffer = scattered_buffer(9, 6, 400);
    let image = box_integrate(&buffer);
    assert_eq!((image.width, image.height), (9, 6));
    let mut empty = 0;
    for py in 0..6 {
        for px in 0..9 {
            let got = image.get(px, py);
            match per_pixel_mean(&buffer, px, py) {
                Some(mean) => {
                    for (got, mean) in got.iter().zip(mean) {
                        let tolerance = 1e-6 * mean.abs().max(1e-3);
                        assert!((*got as f64 - mean).abs() < tolerance, "({px}, {py})");
                    }
                }
                None => {
                    empty += 1;
                    assert_eq!(got, [0.0; 3]);
                }
            }
        }
    }
    assert!(empty >= 10, "pixel (0, 0) and the last row are empty");
}

#[test]
fn box_integrate_handles_sorted_and_scattered_storage_alike() {
    let scattered = scattered_buffer(40, 30, 150_000);
    let sorted = sorted_by_pixel(&scattered);
    assert_ne!(scattered.samples, sorted.samples);
    // More samples than one bucketing chunk (65536). A stable sort keeps each pixel's
    // samples in the same relative order.
    let image = box_integrate(&scattered);
    assert_bit_exact(&image, &box_integrate(&sorted));
    let mut streamed = BoxAccumulator::new(40, 30);
    scattered.samples.iter().for_each(|s| streamed.add(s));
    assert_bit_exact(&image, &streamed.into_image());
}

#[test]
fn box_integrate_ignores_samples_outside_the_image() {
    let mut buffer = scattered_buffer(5, 4, 100);
    let expected = box_integrate(&buffer);
    let beyond = |edge: f32| f32::from_bits(edge.to_bits() + 1);
    for (x, y) in [
        (-0.5, 1.0),
        (beyond(5.0), 1.0),
        (1.0, beyond(4.0)),
        (f32::NAN, 0.5),
    ] {
        let mut outside = buffer.samples[0];
        (outside.x, outside.y) = (x, y);
        buffer.samples.push(outside);
    }
    assert_bit_exact(&box_integrate(&buffer), &expected);
    assert_eq!(
        box_integrate(&SampleBuffer::new(3, 2, Camera::default())),
        Image::new(3, 2)
    );
    // Exactly on the far edges: the last column's and row's samples (float32 rounding puts
    // positions taken just inside the edge there).
    let mut corner = SampleBuffer::new(5, 4, Camera::default());
    corner.samples = vec![buffer.samples[0]];
    (corner.samples[0].x, corner.samples[0].y) = (5.0, 4.0);
    assert_eq!(box_integrate(&corner).get(4, 3), corner.samples[0].radiance);
}

fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    for buffer in [
        scattered_buffer(64, 48, 150_000),
        sorted_by_pixel(&scattered_buffer(64, 48, 150_000)),
    ] {
        let one = on_threads(1, || box_integrate(&buffer));
        let four = on_threads(4, || box_integrate(&buffer));
        assert_bit_exact(&one, &four);
    }
    let reference = pattern(150, 90, [7, 3, 5], 11);
    let test = noisy(&reference, 0.1, 4);
    let metrics = |threads| {
        on_threads(threads, || {
            (
                ssim(&test, &reference).unwrap().to_bits(),
                mse(&test, &reference).unwrap().to_bits(),
                relmse(&test, &reference).unwrap().to_bits(),
            )
        })
    };
    assert_eq!(metrics(1), metrics(4));
}

#[test]
fn box_accumulator_matches_box_integrate() {
    let buffer = scattered_buffer(11, 8, 700);
    let mut streamed = BoxAccumulator::new(11, 8);
    for s in &buffer.samples {
        streamed.add(s);
    }
    streamed.add_at(f32::from_bits(11.0f32.to_bits() + 1), 0.0, [1.0; 3]);
    assert_eq!(streamed.outside_count(), 1);
    assert_bit_exact(&streamed.into_image(), &box_integrate(&buffer));

    // Halves merged: the same means up to rounding of the split sums.
    let (first, second) = buffer.samples.split_at(300);
    let mut merged = BoxAccumulator::new(11, 8);
    first.iter().for_each(|s| merged.add(s));
    let mut other = BoxAccumulator::new(11, 8);
    second
        .iter()
        .for_each(|s| other.add_at(s.x, s.y, s.radiance));
    merged.merge(other);
    let merged = merged.into_image();
    let direct = box_integrate(&buffer);
    for (a, b) in merged
        .pixels
        .iter()
        .flatten()
        .zip(direct.pixels.iter().flatten())
    {
        assert!((a - b).abs() <= 1e-6 * b.abs().max(1e-3), "{a} vs {b}");
    }
}
