//! Round trips through the v1.3 and native formats, on buffers generated here.

use std::path::Path;
use tlfr_core::format::{self, native, v13, FormatKind};
use tlfr_core::sample::channel_names;
use tlfr_core::{
    Camera, Channel, CocCoefficients, MotionModel, PixelWindow, Sample, SampleBuffer, ThinLens,
};

/// A small deterministic generator, so the tests need no extra dependency.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A value with awkward bits: negative zero, subnormals, huge and tiny magnitudes.
    fn awkward(&mut self) -> f32 {
        match (self.next() * 8.0) as u32 {
            0 => -0.0,
            1 => f32::from_bits(1 + (self.next() * 1000.0) as u32),
            2 => 3.0e38 * (self.next() - 0.5),
            3 => 1.0e-30 * self.next(),
            _ => (self.next() - 0.5) * 200.0,
        }
    }
}

fn camera() -> Camera {
    Camera {
        coc: CocCoefficients {
            c0: -15.242497,
            c1: 19.053122,
        },
        ..Camera::default()
    }
}

/// A sample inside pixel (px, py) with valid lens and time coordinates.
fn sample_in(rng: &mut Lcg, px: u32, py: u32) -> Sample {
    Sample {
        x: px as f32 + rng.next(),
        y: py as f32 + rng.next(),
        u: rng.next() * 2.0 - 1.0,
        v: rng.next() * 2.0 - 1.0,
        t: rng.next(),
        w: rng.awkward(),
        radiance: [rng.awkward(), rng.next(), rng.next() * 10.0],
        motion: [rng.awkward(), rng.awkward(), rng.awkward()],
        dwdx: rng.awkward(),
        dwdy: rng.next(),
    }
}

/// A buffer in v1.3 pixel order with `spp` samples per pixel.
fn pixel_ordered(width: u32, height: u32, spp: u32, seed: u64) -> SampleBuffer {
    let mut rng = Lcg(seed);
    let mut buffer = SampleBuffer::new(width, height, camera());
    for py in 0..height {
        for px in 0..width {
            for _ in 0..spp {
                buffer.samples.push(sample_in(&mut rng, px, py));
            }
        }
    }
    buffer
}

/// Adds non-default `z/w` and `alpha` channels.
fn with_unused_fields(mut buffer: SampleBuffer, seed: u64) -> SampleBuffer {
    let mut rng = Lcg(seed);
    for name in [channel_names::Z_OVER_W, channel_names::ALPHA] {
        let data = (0..buffer.len()).map(|_| rng.awkward()).collect();
        buffer.channels.push(Channel {
            name: name.into(),
            components: 1,
            data,
        });
    }
    buffer
}

fn read_bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

/// Writes `buffer` as v1.3 at `first`, reads it back, writes it again at `second`, and checks
/// that data and header files are byte-identical.
fn assert_byte_identical(buffer: &SampleBuffer, dir: &Path, ext: &str) -> SampleBuffer {
    let first = dir.join(format!("first.{ext}"));
    let second = dir.join(format!("second.{ext}"));
    format::save(buffer, &first).unwrap();
    let read = format::load(&first).unwrap();
    format::save(&read, &second).unwrap();
    assert_eq!(read_bytes(&first), read_bytes(&second));
    assert_eq!(
        read_bytes(&v13::header_path(&first)),
        read_bytes(&v13::header_path(&second))
    );
    read
}

fn bits(buffer: &SampleBuffer) -> Vec<u32> {
    buffer
        .samples
        .iter()
        .flat_map(|s| {
            [s.x, s.y, s.u, s.v, s.t, s.w]
                .into_iter()
                .chain(s.radiance)
                .chain(s.motion)
                .chain([s.dwdx, s.dwdy])
        })
        .map(f32::to_bits)
        .collect()
}

#[test]
fn v13_binary_round_trip_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = pixel_ordered(7, 5, 3, 1);
    let read = assert_byte_identical(&buffer, dir.path(), "bin");
    assert_eq!(bits(&read), bits(&buffer));
    assert_eq!(read.camera, buffer.camera);
    assert!(
        read.channels.is_empty(),
        "default z/w and alpha are dropped"
    );
    let size = std::fs::metadata(dir.path().join("first.bin"))
        .unwrap()
        .len();
    assert_eq!(size, 7 * 5 * 3 * 64);
}

#[test]
fn v13_text_round_trip_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = with_unused_fields(pixel_ordered(4, 6, 2, 2), 3);
    let read = assert_byte_identical(&buffer, dir.path(), "txt");
    assert_eq!(bits(&read), bits(&buffer));
    assert_eq!(read.channels, buffer.channels);
    let header = std::fs::read_to_string(v13::header_path(&dir.path().join("first.txt"))).unwrap();
    assert!(header.contains("Encoding = text\n"));
    assert!(header.contains("CoC coefficients (coc radius = C0/w+C1): -15.242497,19.053122\n"));
}

#[test]
fn v13_unused_fields_survive_binary() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = with_unused_fields(pixel_ordered(3, 3, 4, 4), 5);
    let read = assert_byte_identical(&buffer, dir.path(), "bin");
    assert_eq!(read.channels, buffer.channels);
}

#[test]
fn v13_header_encoding_wins_over_extension() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = pixel_ordered(2, 2, 1, 6);
    let path = dir.path().join("samples.bin");
    v13::write(&buffer, &path, v13::Encoding::Text).unwrap();
    assert_eq!(bits(&format::load(&path).unwrap()), bits(&buffer));
}

#[test]
fn perspective_motion_model_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let mut buffer = pixel_ordered(3, 2, 2, 7);
    buffer.camera.motion_model = MotionModel::Perspective;
    let read = assert_byte_identical(&buffer, dir.path(), "bin");
    assert_eq!(read.camera.motion_model, MotionModel::Perspective);
    let header = std::fs::read_to_string(v13::header_path(&dir.path().join("first.bin"))).unwrap();
    assert!(header.contains("Motion model: perspective\n"));
}

#[test]
fn unordered_uniform_buffer_is_written_stably_sorted() {
    let dir = tempfile::tempdir().unwrap();
    let ordered = pixel_ordered(5, 4, 3, 8);
    // Reverse the pixel order but keep each pixel's samples in their order.
    let mut shuffled = ordered.clone();
    shuffled.samples = ordered
        .samples
        .chunks(3)
        .rev()
        .flat_map(|c| c.iter().copied())
        .collect();
    let path = dir.path().join("sorted.bin");
    format::save(&shuffled, &path).unwrap();
    assert_eq!(bits(&format::load(&path).unwrap()), bits(&ordered));
}

#[test]
fn variable_spp_is_refused_by_v13_with_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    let mut buffer = pixel_ordered(3, 3, 2, 9);
    buffer.samples.pop();
    let err = format::save(&buffer, &dir.path().join("x.bin")).unwrap_err();
    assert!(err.to_string().contains(".tlfr"), "{err}");
}

#[test]
fn format_kind_follows_extension() {
    assert_eq!(
        FormatKind::from_path(Path::new("a/b.BIN")).unwrap(),
        FormatKind::V13Binary
    );
    assert_eq!(
        FormatKind::from_path(Path::new("b.txt")).unwrap(),
        FormatKind::V13Text
    );
    assert_eq!(
        FormatKind::from_path(Path::new("b.tlfr")).unwrap().name(),
        "tlfr native"
    );
    let err = FormatKind::from_path(Path::new("b.exr")).unwrap_err();
    assert!(err.to_string().contains("b.exr"));
}

#[test]
fn v13_to_native_to_v13_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    for (ext, buffer) in [
        ("bin", pixel_ordered(6, 4, 2, 10)),
        ("txt", with_unused_fields(pixel_ordered(3, 5, 3, 11), 12)),
    ] {
        let first = dir.path().join(format!("first.{ext}"));
        let native_path = dir.path().join(format!("middle-{ext}.tlfr"));
        let last = dir.path().join(format!("last.{ext}"));
        format::save(&buffer, &first).unwrap();
        format::save(&format::load(&first).unwrap(), &native_path).unwrap();
        let middle = format::load(&native_path).unwrap();
        assert_eq!(bits(&middle), bits(&buffer));
        format::save(&middle, &last).unwrap();
        assert_eq!(read_bytes(&first), read_bytes(&last), "{ext}");
        assert_eq!(
            read_bytes(&v13::header_path(&first)),
            read_bytes(&v13::header_path(&last))
        );
    }
}

#[test]
fn native_keeps_optional_channels_and_the_whole_camera() {
    let dir = tempfile::tempdir().unwrap();
    let mut buffer = with_unused_fields(pixel_ordered(5, 3, 2, 13), 14);
    let mut rng = Lcg(15);
    let albedo = (0..buffer.len() * 3).map(|_| rng.awkward()).collect();
    buffer.channels.push(Channel {
        name: channel_names::ALBEDO.into(),
        components: 3,
        data: albedo,
    });
    buffer.camera = Camera {
        coc: CocCoefficients {
            c0: -0.1 / 3.0,
            c1: 1.0e-300,
        },
        thin_lens: Some(ThinLens {
            fov_y: 0.7,
            focus_distance: 1.0 / 3.0,
            lens_radius: 0.05,
        }),
        pixel_to_camera: Some([[0.1, 0.2, 0.3, 0.4]; 4]),
        shutter: [0.25, 1.0 / 7.0],
        motion_model: MotionModel::Perspective,
        display_window: Some(PixelWindow {
            x: 1,
            y: 1,
            width: 3,
            height: 2,
        }),
    };
    let path = dir.path().join("all.tlfr");
    native::write(&buffer, &path).unwrap();
    let read = native::read(&path).unwrap();
    assert_eq!(read.camera, buffer.camera);
    assert_eq!(bits(&read), bits(&buffer));
    assert_eq!(read.channels.len(), 3);
    for (a, b) in read.channels.iter().zip(&buffer.channels) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.components, b.components);
        let to_bits = |c: &Channel| c.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(to_bits(a), to_bits(b));
    }
}

#[test]
fn streaming_writer_handles_variable_spp_in_any_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stream.tlfr");
    let mut rng = Lcg(16);
    let (width, height) = (9, 4);
    let mut expected = Vec::new();
    let mut writer =
        native::NativeWriter::create(&path, width, height, &camera(), &[("direct", 3)]).unwrap();
    for i in 0..200u32 {
        // Pixels visited in a scrambled order, with 0 to 3 samples each.
        let pixel = (i * 7919) % (width * height);
        for _ in 0..(i % 4) {
            let s = sample_in(&mut rng, pixel % width, pixel / width);
            let extra = [rng.next(), rng.next(), i as f32];
            writer.push(&s, &extra).unwrap();
            expected.push((s, extra));
        }
    }
    writer.finish().unwrap();
    let read = format::load(&path).unwrap();
    assert_eq!(read.len(), expected.len());
    let (min, max) = read.spp_range();
    assert!(min < max, "spp varies: {min}..{max}");
    let direct = read.channel("direct").unwrap();
    for (i, (s, extra)) in expected.iter().enumerate() {
        assert_eq!(&read.samples[i], s);
        assert_eq!(direct.get(i), extra);
    }
    let err = format::save(&read, &dir.path().join("nope.bin")).unwrap_err();
    assert!(err.to_string().contains(".tlfr"), "{err}");
}

#[test]
fn streaming_writer_refuses_invalid_samples_and_unfinished_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("unfinished.tlfr");
    let mut writer = native::NativeWriter::create(&path, 2, 2, &camera(), &[]).unwrap();
    let good = sample_in(&mut Lcg(17), 1, 1);
    writer.push(&good, &[]).unwrap();
    let bad = Sample { t: 1.5, ..good };
    let err = writer.push(&bad, &[]).unwrap_err().to_string();
    assert!(err.contains("sample 1") && err.contains("`t`"), "{err}");
    assert!(
        writer.push(&good, &[1.0]).is_err(),
        "extra values without channels"
    );
    drop(writer);
    let err = format::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("unfinished.tlfr") && err.contains("incomplete"),
        "{err}"
    );
}

#[test]
fn empty_native_buffer_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.tlfr");
    let buffer = SampleBuffer::new(3, 2, camera());
    format::save(&buffer, &path).unwrap();
    assert_eq!(format::load(&path).unwrap(), buffer);
}

#[test]
fn multi_chunk_reads_are_exact_and_report_the_first_bad_sample_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    // More samples than one decoding chunk holds, so that chunks are combined.
    let buffer = pixel_ordered(200, 110, 2, 18);
    let native_path = dir.path().join("many.tlfr");
    format::save(&buffer, &native_path).unwrap();
    assert_eq!(bits(&format::load(&native_path).unwrap()), bits(&buffer));

    let path = dir.path().join("many.bin");
    format::save(&buffer, &path).unwrap();
    let mut bytes = read_bytes(&path);
    for (index, field) in [(43_000usize, 6usize), (36_000, 4)] {
        bytes[index * 64 + field * 4..][..4].copy_from_slice(&2.0f32.to_le_bytes());
    }
    std::fs::write(&path, bytes).unwrap();
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let err = pool
            .install(|| format::load(&path))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("sample 36000: field `u` is 2"),
            "{threads}: {err}"
        );
    }
}

#[test]
fn v13_refuses_a_buffer_with_a_display_window() {
    let dir = tempfile::tempdir().unwrap();
    let mut buffer = pixel_ordered(6, 4, 2, 21);
    buffer.camera.display_window = Some(PixelWindow {
        x: 1,
        y: 1,
        width: 4,
        height: 2,
    });
    for name in ["window.bin", "window.txt"] {
        let path = dir.path().join(name);
        let error = format::save(&buffer, &path).unwrap_err().to_string();
        assert!(error.contains("display window"), "{error}");
        assert!(!path.exists(), "{name} was written");
    }
    let native_path = dir.path().join("window.tlfr");
    format::save(&buffer, &native_path).unwrap();
    let read = format::load(&native_path).unwrap();
    assert_eq!(read.camera.display_window, buffer.camera.display_window);
}

#[test]
fn positions_on_the_far_edges_are_read_by_every_format_as_the_last_pixel() {
    let dir = tempfile::tempdir().unwrap();
    // The last pixel's samples as a float32 writer rounds them: one on each far edge.
    let mut buffer = pixel_ordered(3, 2, 2, 27);
    let last = buffer.len() - 1;
    buffer.samples[last - 1].x = 3.0;
    buffer.samples[last].y = 2.0;
    for ext in ["bin", "txt", "tlfr"] {
        let path = dir.path().join(format!("edge.{ext}"));
        format::save(&buffer, &path).unwrap();
        let read = format::load(&path).unwrap_or_else(|e| panic!("{ext}: {e}"));
        assert_eq!(bits(&read), bits(&buffer), "{ext}");
        assert_eq!(read.far_edge_count(), 2, "{ext}");
        assert_eq!(read.spp_range(), (2, 2), "{ext}");
    }
}

#[test]
fn native_refuses_to_write_an_image_out_of_proportion_to_its_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bomb.tlfr");
    let mut buffer = pixel_ordered(2, 2, 1, 28);
    buffer.width = 100_000;
    buffer.height = 100_000;
    let err = format::save(&buffer, &path).unwrap_err().to_string();
    assert!(err.contains("100000x100000 pixels"), "{err}");
    let mut writer = native::NativeWriter::create(&path, 100_000, 100_000, &camera(), &[]).unwrap();
    writer.push(&buffer.samples[0], &[]).unwrap();
    assert!(writer.finish().is_err());
    let err = format::load(&path).unwrap_err().to_string();
    assert!(err.contains("incomplete"), "{err}");
}
