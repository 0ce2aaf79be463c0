//! `tlfr_core::check` on the presets' buffers: every preset as rendered passes, and each
//! deliberately broken variant (the integration mistakes a renderer is likely to make) is
//! caught and named, on presets where the broken field's effect is present.

use std::sync::OnceLock;
use tlfr_core::check::{check, check_with, CheckOptions, CheckReport, Field, Status};
use tlfr_core::SampleBuffer;
use tlfr_render::{load_scene, render_samples, RenderOptions};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 180;
const SPP: u32 = 4;

/// The preset's buffer, rendered once per test process.
fn preset(name: &'static str) -> &'static SampleBuffer {
    static CACHE: OnceLock<std::sync::Mutex<Vec<(&'static str, &'static SampleBuffer)>>> =
        OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    let mut cache = cache.lock().unwrap();
    if let Some((_, buffer)) = cache.iter().find(|(n, _)| *n == name) {
        return buffer;
    }
    let scene = load_scene(name).unwrap();
    let options = RenderOptions {
        width: WIDTH,
        height: HEIGHT,
        spp: SPP,
        seed: 5,
        ..RenderOptions::default()
    };
    let buffer: &'static SampleBuffer =
        Box::leak(Box::new(render_samples(&scene, &options, &|_| {}).unwrap()));
    cache.push((name, buffer));
    buffer
}

fn describe(name: &str, report: &CheckReport) -> String {
    let mut out = format!("{name}:\n");
    for f in &report.fields {
        out += &format!(
            "  {:<7} {:<13} {}\n",
            f.field.name(),
            f.status.name(),
            f.message
        );
        for e in &f.evidence {
            out += &format!(
                "          {:<14} ratio {:.3} z {:.1}\n",
                e.alternative, e.ratio, e.z
            );
        }
    }
    out
}

/// Checks `buffer` and prints the report (shown by `cargo test -- --nocapture`).
fn checked(name: &str, buffer: &SampleBuffer) -> CheckReport {
    let report = check(buffer);
    println!("{}", describe(name, &report));
    report
}

/// Asserts that `field` is the one suspect field and that `alternative` is named for it.
fn assert_caught(name: &str, report: &CheckReport, field: Field, alternative: &str) {
    let text = describe(name, report);
    let f = report.field(field);
    assert_eq!(f.status, Status::Suspect, "{text}");
    assert_eq!(f.alternative, Some(alternative), "{text}");
    for other in &report.fields {
        if other.field != field {
            assert_ne!(other.status, Status::Suspect, "{text}");
        }
    }
    assert!(!report.consistent());
}

fn broken(name: &'static str, mutate: impl FnOnce(&mut SampleBuffer)) -> SampleBuffer {
    let mut buffer = preset(name).clone();
    mutate(&mut buffer);
    buffer
}

fn negate_motion(b: &mut SampleBuffer) {
    b.samples
        .iter_mut()
        .for_each(|s| s.motion = s.motion.map(|m| -m));
}

fn double_motion(b: &mut SampleBuffer) {
    b.samples
        .iter_mut()
        .for_each(|s| s.motion = s.motion.map(|m| 2.0 * m));
}

fn negate_coc(b: &mut SampleBuffer) {
    b.camera.coc.c0 = -b.camera.coc.c0;
    b.camera.coc.c1 = -b.camera.coc.c1;
}

fn double_coc(b: &mut SampleBuffer) {
    b.camera.coc.c0 *= 2.0;
    b.camera.coc.c1 *= 2.0;
}

/// The unit-square lens sample a renderer maps to the disk (the inverse of the concentric
/// map), stored instead of the disk point.
fn square_lens(b: &mut SampleBuffer) {
    use std::f32::consts::FRAC_PI_4;
    for s in &mut b.samples {
        let (x, y) = (s.u, s.v);
        let r = (x * x + y * y).sqrt();
        if r == 0.0 {
            continue;
        }
        // The concentric map sends the square's ring of half-size r to the circle of
        // radius r, each half-axis's quarter of the ring to the quarter of the circle around it.
        let (a, b) = if x.abs() > y.abs() {
            let sx = r.copysign(x);
            (sx, sx * (y / x).atan() / FRAC_PI_4)
        } else {
            let sy = r.copysign(y);
            let angle = y.abs().atan2(x * y.signum());
            (sy * (2.0 - angle / FRAC_PI_4), sy)
        };
        s.u = a.clamp(-1.0, 1.0);
        s.v = b.clamp(-1.0, 1.0);
    }
}

/// Rows counted from the bottom, with v and mv_y left as the renderer computed them.
fn flip_y(b: &mut SampleBuffer) {
    let height = b.height as f32;
    let largest_inside = f32::from_bits(height.to_bits() - 1);
    for s in &mut b.samples {
        s.y = (height - s.y).min(largest_inside);
    }
}

/// Times as a fraction of a frame whose shutter is open for its first half.
fn half_shutter(b: &mut SampleBuffer) {
    b.samples.iter_mut().for_each(|s| s.t *= 0.5);
}

#[test]
fn square_to_disk_inverse_is_exact() {
    let mut b = SampleBuffer::default();
    let points = [
        (0.3f32, 0.9f32),
        (0.95, 0.1),
        (0.1, 0.05),
        (0.6, 0.4),
        (0.02, 0.7),
    ];
    for (a, c) in points {
        let (u, v) = tlfr_core::sampling::square_to_disk(a, c);
        b.samples.push(tlfr_core::Sample {
            u,
            v,
            ..Default::default()
        });
    }
    square_lens(&mut b);
    for ((a, c), s) in points.iter().zip(&b.samples) {
        assert!((s.u - (2.0 * a - 1.0)).abs() < 1e-4, "{a} {c} -> {s:?}");
        assert!((s.v - (2.0 * c - 1.0)).abs() < 1e-4, "{a} {c} -> {s:?}");
    }
}

#[test]
fn every_preset_passes() {
    for name in tlfr_render::preset_names() {
        let report = checked(name, preset(name));
        assert!(report.consistent(), "{}", describe(name, &report));
    }
}

#[test]
fn presets_with_motion_and_defocus_test_both() {
    for name in ["chairs", "butterflies"] {
        let report = checked(name, preset(name));
        for field in [
            Field::Coc,
            Field::Motion,
            Field::YAxis,
            Field::Lens,
            Field::Time,
        ] {
            let f = report.field(field);
            assert_eq!(f.status, Status::Consistent, "{}", describe(name, &report));
        }
    }
}

#[test]
fn static_preset_reports_motion_as_not_testable() {
    let report = checked("shadows", preset("shadows"));
    let motion = report.field(Field::Motion);
    assert_eq!(motion.status, Status::NotTestable);
    assert!(
        motion.message.contains("too little motion"),
        "{}",
        motion.message
    );
}

#[test]
fn negated_motion_is_caught() {
    for name in ["chairs", "excavator"] {
        let report = checked(name, &broken(name, negate_motion));
        assert_caught(name, &report, Field::Motion, "negated");
        assert!(report
            .field(Field::Motion)
            .message
            .contains("motion vectors look negated"));
    }
}

#[test]
fn doubled_motion_is_caught() {
    for name in ["chairs", "excavator"] {
        let report = checked(name, &broken(name, double_motion));
        assert_caught(name, &report, Field::Motion, "2x too large");
    }
}

#[test]
fn negated_coc_is_caught() {
    for name in ["foliage", "butterflies", "excavator"] {
        let report = checked(name, &broken(name, negate_coc));
        assert_caught(name, &report, Field::Coc, "negated");
    }
}

#[test]
fn doubled_coc_is_caught() {
    for name in ["foliage", "chairs", "excavator"] {
        let report = checked(name, &broken(name, double_coc));
        assert_caught(name, &report, Field::Coc, "2x too large");
        assert!(report
            .field(Field::Coc)
            .message
            .contains("CoC looks 2x too large"));
    }
}

#[test]
fn square_lens_coordinates_are_caught() {
    let report = checked("chairs", &broken("chairs", square_lens));
    let lens = report.field(Field::Lens);
    assert_eq!(lens.status, Status::Suspect);
    assert!(lens
        .message
        .contains("lens coordinates cover the square, not the disk"));
}

#[test]
fn flipped_y_is_caught() {
    for name in ["butterflies", "chairs", "excavator"] {
        let report = checked(name, &broken(name, flip_y));
        assert_caught(name, &report, Field::YAxis, "flipped");
        assert!(report
            .field(Field::YAxis)
            .message
            .contains("y looks flipped"));
    }
}

#[test]
fn times_on_half_the_shutter_are_caught() {
    let report = checked("excavator", &broken("excavator", half_shutter));
    let time = report.field(Field::Time);
    assert_eq!(
        time.status,
        Status::Suspect,
        "{}",
        describe("excavator", &report)
    );
    assert!(time.message.contains("t outside the shutter"));
}

/// With the buffer subsampled by tiles, as large buffers are, presets still pass and broken
/// variants are still caught.
#[test]
fn subsampled_buffers_give_the_same_verdicts() {
    let options = CheckOptions {
        max_candidates: 60_000,
        max_tested: 30_000,
    };
    let subsampled = |name: &str, buffer: &SampleBuffer| {
        let report = check_with(buffer, &options);
        println!("{}", describe(&format!("{name}, subsampled"), &report));
        assert!(report.samples_used < 80_000, "{}", report.samples_used);
        report
    };
    for name in ["chairs", "butterflies"] {
        let report = subsampled(name, preset(name));
        assert!(report.consistent(), "{}", describe(name, &report));
    }
    let report = subsampled("chairs", &broken("chairs", double_coc));
    assert_caught("chairs", &report, Field::Coc, "2x too large");
    let report = subsampled("chairs", &broken("chairs", negate_motion));
    assert_caught("chairs", &report, Field::Motion, "negated");
}
