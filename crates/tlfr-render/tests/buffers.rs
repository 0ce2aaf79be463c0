//! Sample buffers: v1.3 and native round trips, camera constants, determinism.

use tlfr_core::format::{native, tile_index, v13};
use tlfr_core::ThinLens;
use tlfr_render::{load_scene, render_samples, render_to_native, RenderOptions};

fn options(extra_channels: bool) -> RenderOptions {
    RenderOptions {
        width: 12,
        height: 7,
        spp: 4,
        seed: 3,
        extra_channels,
        overscan: 0,
        ..Default::default()
    }
}

fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn v13_binary_reads_back_with_header_and_thin_lens_coc() {
    let scene = load_scene("butterflies").unwrap();
    let o = options(false);
    let buffer = render_samples(&scene, &o, &|_| {}).unwrap();
    assert_eq!(buffer.find_invalid_sample(), None);
    assert_eq!(buffer.spp_range(), (4, 4));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.bin");
    v13::write(&buffer, &path, v13::Encoding::Binary).unwrap();
    let header = v13::read_header(&path).unwrap();
    assert_eq!(
        (header.width, header.height, header.samples_per_pixel),
        (12, 7, 4)
    );
    assert_eq!(header.encoding, v13::Encoding::Binary);
    // C0, C1 from the thin-lens formula, computed here from the scene's camera.
    let cam = &scene.camera;
    let (fov, focus, radius) = (
        (cam.fov_y_deg as f64).to_radians(),
        cam.focus_distance as f64,
        cam.lens_radius as f64,
    );
    let f = 1.0 / (1.0 + 1.0 / focus);
    let c1 = radius * f / (focus - f) * 7.0 / (2.0 * (fov / 2.0).tan());
    assert!(
        (header.coc.c1 - c1).abs() < 1e-6 * c1.abs().max(1.0),
        "{} vs {c1}",
        header.coc.c1
    );
    assert!((header.coc.c0 + c1 * focus).abs() < 1e-5);
    let lens = ThinLens {
        fov_y: fov,
        focus_distance: focus,
        lens_radius: radius,
    };
    assert!((buffer.camera.coc.c1 - lens.coc(12, 7).c1).abs() < 1e-9);
    // 64-byte records in pixel order.
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), 12 * 7 * 4 * 64);
    let field = |record: usize, i: usize| {
        let at = record * 64 + i * 4;
        f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
    };
    for (index, s) in buffer.samples.iter().enumerate() {
        assert_eq!(index / 4, s.y as usize * 12 + s.x as usize);
        assert_eq!(field(index, 0), s.x);
        assert_eq!(field(index, 3), s.w);
        assert_eq!(field(index, 13), s.motion[2]);
        assert_eq!(field(index, 15), s.dwdy);
    }
    let back = v13::read(&path).unwrap();
    assert_eq!(back.samples, buffer.samples);
    assert_eq!(back.camera.coc, buffer.camera.coc);
}

#[test]
fn native_streaming_matches_the_in_memory_buffer_with_channels() {
    let scene = load_scene("shadows").unwrap();
    let o = options(true);
    let buffer = render_samples(&scene, &o, &|_| {}).unwrap();
    assert_eq!(buffer.channels.len(), 4);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.tlfr");
    render_to_native(&scene, &o, &path, &|_| {}).unwrap();
    let back = native::read(&path).unwrap();
    // The file stores the samples tile by tile, with its spatial index.
    assert!(native::read_index(&path).unwrap().is_some());
    let buffer = native::sorted_by_tile(&buffer, tile_index::DEFAULT_TILE_SIZE).unwrap();
    assert_eq!(back.samples, buffer.samples);
    for c in &buffer.channels {
        assert_eq!(back.channel(&c.name).unwrap().data, c.data, "{}", c.name);
    }
    // Radiance = indirect + direct where the light is visible, else indirect.
    let (direct, indirect) = (
        buffer.channel("direct").unwrap(),
        buffer.channel("indirect").unwrap(),
    );
    let lit = buffer.samples.iter().enumerate().filter(|(i, s)| {
        let d = direct.get(*i);
        let n = indirect.get(*i);
        (s.radiance[0] - (n[0] + d[0])).abs() < 1e-5
    });
    assert!(lit.count() > buffer.len() / 4);
}

#[test]
fn same_seed_gives_the_same_bytes_on_one_and_two_threads() {
    let scene = load_scene("chairs").unwrap();
    let o = options(false);
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.bin"), dir.path().join("b.bin"));
    let one = with_threads(1, || render_samples(&scene, &o, &|_| {}).unwrap());
    let two = with_threads(2, || render_samples(&scene, &o, &|_| {}).unwrap());
    v13::write(&one, &a, v13::Encoding::Binary).unwrap();
    v13::write(&two, &b, v13::Encoding::Binary).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let other = render_samples(&scene, &RenderOptions { seed: 4, ..o }, &|_| {}).unwrap();
    assert_ne!(other.samples, one.samples);
}

#[test]
fn bad_options_are_errors() {
    let scene = load_scene("shadows").unwrap();
    let o = RenderOptions {
        spp: 0,
        ..options(false)
    };
    assert!(render_samples(&scene, &o, &|_| {}).is_err());
    let huge = RenderOptions {
        width: 100_000,
        height: 100_000,
        ..options(false)
    };
    assert!(render_samples(&scene, &huge, &|_| {}).is_err());
}
