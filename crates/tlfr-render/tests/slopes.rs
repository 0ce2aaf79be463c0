//! Slope consistency: every sample's stored depth, circle of confusion and motion vector,
//! reprojected per the method to another lens position and time, land where its surface
//! point really appears there, and a ray traced there sees the same surface point.

use tlfr_core::Sample;
use tlfr_render::camera::RenderCamera;
use tlfr_render::integrator::{sample_point, shade};
use tlfr_render::{load_scene, preset_names, Scene};

const WIDTH: u32 = 48;
const HEIGHT: u32 = 27;
const SPP: u32 = 2;
const TOLERANCE_PX: f32 = 0.01;

/// The method's reprojection of sample `s` to lens (u, v) and time t.
fn reproject(
    s: &Sample,
    coc: &tlfr_core::CocCoefficients,
    u: f32,
    v: f32,
    t: f32,
) -> Option<(f32, f32)> {
    let r = coc.coc(s.w);
    let p = (s.x - r * s.u, s.y - r * s.v);
    let k = 0.5 - s.t;
    let p0 = [
        p.0 * s.w + k * s.motion[0],
        p.1 * s.w + k * s.motion[1],
        s.w + k * s.motion[2],
    ];
    let k = t - 0.5;
    let q = [
        p0[0] + k * s.motion[0],
        p0[1] + k * s.motion[1],
        p0[2] + k * s.motion[2],
    ];
    if q[2] <= 0.0 {
        return None;
    }
    let r = coc.coc(q[2]);
    Some((q[0] / q[2] + r * u, q[1] / q[2] + r * v))
}

/// Where the surface point (prim, b1, b2) appears through lens (u, v) at time t.
fn appears_at(
    scene: &Scene,
    camera: &RenderCamera,
    prim: u32,
    b: (f32, f32),
    u: f32,
    v: f32,
    t: f32,
) -> (f32, f32) {
    let p = scene.surface_point(prim, b.0, b.1, t).unwrap();
    camera.project_through_lens(camera.to_camera(p), u, v)
}

fn distance(a: (f32, f32), b: (f32, f32)) -> f32 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

#[derive(Default, Debug)]
struct Tally {
    checked: usize,
    moving: usize,
    defocused: usize,
    same_surface: usize,
    occluded: usize,
}

fn check_preset(name: &str) -> Tally {
    let scene = load_scene(name).unwrap();
    let camera = RenderCamera::new(&scene.camera, WIDTH, HEIGHT).unwrap();
    let coc = camera.coc();
    let mut tally = Tally::default();
    for py in 0..HEIGHT {
        for px in 0..WIDTH {
            for i in 0..SPP {
                let sp = sample_point(px, py, i, 7);
                let s = shade(&scene, &camera, &sp, None);
                let ray = camera.generate_ray(sp.x, sp.y, sp.u, sp.v, sp.t);
                let Some(hit) = scene.trace(&ray, 0.0) else {
                    continue;
                };
                // The stored position and depth describe the hit point.
                let here = appears_at(&scene, &camera, hit.prim, (hit.b1, hit.b2), s.u, s.v, s.t);
                assert!(
                    distance(here, (s.x, s.y)) < TOLERANCE_PX,
                    "{name}: sample at {:?} appears at {here:?}",
                    (s.x, s.y)
                );
                // Targets: another lens corner and the other end of the shutter, and mid-way.
                let targets = [
                    (-s.u * 0.9, 0.8 - s.v * 0.5, 1.0 - s.t),
                    (0.5 * s.v, -0.6 * s.u, 0.5 * s.t + 0.2),
                ];
                for (u, v, t) in targets {
                    let Some(xy) = reproject(&s, &coc, u, v, t) else {
                        continue;
                    };
                    let truth = appears_at(&scene, &camera, hit.prim, (hit.b1, hit.b2), u, v, t);
                    assert!(
                        distance(xy, truth) < TOLERANCE_PX,
                        "{name}: sample {s:?} reprojects to {xy:?}, its point appears at {truth:?}"
                    );
                    tally.checked += 1;
                    tally.moving += (s.motion.iter().any(|m| m.abs() > 1e-3)) as usize;
                    tally.defocused += (coc.coc(s.w).abs() > 0.5) as usize;
                    let inside =
                        xy.0 >= 0.0 && xy.1 >= 0.0 && xy.0 < WIDTH as f32 && xy.1 < HEIGHT as f32;
                    if !inside {
                        continue;
                    }
                    let ray2 = camera.generate_ray(xy.0, xy.1, u, v, t);
                    match scene.trace(&ray2, 0.0) {
                        Some(h2) if h2.prim == hit.prim => {
                            let seen =
                                appears_at(&scene, &camera, h2.prim, (h2.b1, h2.b2), u, v, t);
                            assert!(
                                distance(seen, truth) < TOLERANCE_PX,
                                "{name}: retraced point at {seen:?}, expected {truth:?}"
                            );
                            tally.same_surface += 1;
                        }
                        _ => tally.occluded += 1,
                    }
                }
            }
        }
    }
    tally
}

#[test]
fn reprojected_samples_see_the_same_surface_point_in_every_preset() {
    for name in preset_names() {
        let t = check_preset(name);
        println!("{name}: {t:?}");
        assert!(t.checked > 1000, "{name}: {t:?}");
        assert!(t.same_surface > t.occluded, "{name}: {t:?}");
    }
}

#[test]
fn presets_exercise_motion_and_defocus() {
    for name in ["butterflies", "chairs", "foliage", "excavator"] {
        let t = check_preset(name);
        assert!(
            t.defocused * 10 > t.checked,
            "{name}: too little defocus {t:?}"
        );
        if name != "foliage" {
            assert!(t.moving * 50 > t.checked, "{name}: too little motion {t:?}");
        }
    }
}

/// The scene files kept out of all tuning, `scenes/held_out/*.json`, sorted.
fn held_out_scenes() -> Vec<String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/held_out");
    let mut paths: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|e| e == "json"))
        .map(|path| path.to_string_lossy().into_owned())
        .collect();
    paths.sort();
    paths
}

#[test]
fn reprojected_samples_see_the_same_surface_point_in_the_held_out_scenes() {
    let scenes = held_out_scenes();
    assert_eq!(scenes.len(), 3, "{scenes:?}");
    for path in &scenes {
        let t = check_preset(path);
        println!("{path}: {t:?}");
        assert!(t.checked > 1000, "{path}: {t:?}");
        assert!(t.same_surface > t.occluded, "{path}: {t:?}");
    }
}

/// Whether `scene` (a preset name or a scene file's path) has the share of defocused and of
/// moving samples (at the test's low resolution) its kind asks: strong defocus and nothing
/// moving (`defocus_*`), a pinhole and motion (`texture_*`), or both (`dof_motion_*`).
fn check_kind(scene: &str) {
    let t = check_preset(scene);
    let stem = std::path::Path::new(scene)
        .file_stem()
        .unwrap()
        .to_string_lossy();
    let (defocused, moving) = (t.defocused * 100 / t.checked, t.moving * 100 / t.checked);
    match stem.split('_').next() {
        Some("defocus") => assert!(defocused > 60 && t.moving == 0, "{scene}: {t:?}"),
        Some("texture") => assert!(t.defocused == 0 && moving >= 2, "{scene}: {t:?}"),
        Some("dof") => assert!(defocused >= 10 && moving >= 2, "{scene}: {t:?}"),
        _ => panic!("{scene}: not a scene of the three kinds"),
    }
}

#[test]
fn scenes_of_each_kind_have_its_defocus_and_motion() {
    let presets = [
        "defocus_spheres",
        "defocus_pebbles",
        "texture_checker",
        "texture_waves",
        "dof_motion_toys",
    ];
    for scene in presets
        .iter()
        .map(|s| s.to_string())
        .chain(held_out_scenes())
    {
        check_kind(&scene);
    }
}

#[test]
fn depth_gradient_matches_neighbouring_pinhole_rays() {
    let scene = load_scene("shadows").unwrap();
    let camera = RenderCamera::new(&scene.camera, WIDTH, HEIGHT).unwrap();
    let mut compared = 0;
    for py in (1..HEIGHT - 1).step_by(3) {
        for px in (1..WIDTH - 1).step_by(3) {
            let sp = sample_point(px, py, 0, 1);
            let pin = tlfr_render::integrator::SamplePoint {
                u: 0.0,
                v: 0.0,
                ..sp
            };
            let s = shade(&scene, &camera, &pin, None);
            let depth = |dx: f32, dy: f32| {
                let ray = camera.generate_ray(sp.x + dx, sp.y + dy, 0.0, 0.0, sp.t);
                scene
                    .trace(&ray, 0.0)
                    .map(|h| (h.prim, camera.to_camera(ray.origin + ray.dir * h.s).z))
            };
            let (Some(c), Some(x), Some(y)) = (depth(0.0, 0.0), depth(0.01, 0.0), depth(0.0, 0.01))
            else {
                continue;
            };
            let prim = scene.triangle_count() as u32;
            if c.0 != x.0 || c.0 != y.0 || c.0 >= prim {
                continue;
            }
            let (gx, gy) = ((x.1 - c.1) / 0.01, (y.1 - c.1) / 0.01);
            let scale = 1e-2 * (1.0 + gx.abs() + gy.abs());
            assert!(
                (gx - s.dwdx).abs() < scale && (gy - s.dwdy).abs() < scale,
                "({gx}, {gy}) vs ({}, {})",
                s.dwdx,
                s.dwdy
            );
            compared += 1;
        }
    }
    assert!(compared > 50);
}
