//! Renders each named preset (default: all) to `<name>.png` in the current directory.
//!
//! `cargo run --release -p tlfr-render --example preview -- [SPP] [WIDTH] [HEIGHT] [NAMES...]`

use tlfr_core::image::{write, WriteOptions};
use tlfr_render::{load_scene, preset_names, render_image, RenderOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let number =
        |i: usize, default: u32| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let options = RenderOptions {
        spp: number(0, 64),
        width: number(1, 320),
        height: number(2, 180),
        ..Default::default()
    };
    let names: Vec<String> = if args.len() > 3 {
        args[3..].to_vec()
    } else {
        preset_names().iter().map(|s| s.to_string()).collect()
    };
    for name in names {
        let scene = load_scene(&name)?;
        let start = std::time::Instant::now();
        let image = render_image(&scene, &options, &|_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let samples = options.width as f64 * options.height as f64 * options.spp as f64;
        println!(
            "{name}: {} triangles, {} spheres, {:.2} s, {:.3} M samples/s",
            scene.triangle_count(),
            scene.sphere_count(),
            seconds,
            samples / seconds / 1e6
        );
        write(
            &image,
            std::path::Path::new(&format!("{name}.png")),
            &WriteOptions::default(),
        )?;
    }
    Ok(())
}
