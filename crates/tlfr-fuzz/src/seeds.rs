//! Seed corpora, made from the built-in presets at tiny sizes so that every seed is accepted
//! and goes on through the whole pipeline, and the tokens of each format for mutators and
//! AFL++ dictionaries.

use crate::framing;
use crate::target::Target;
use exr::prelude::{f16, Encoding, SpecificChannels, Vec2, WritableImage};
use std::io::Cursor;
use std::path::Path;
use tlfr_core::format::{self, native};
use tlfr_core::image::{self, Image, WriteOptions};
use tlfr_core::{box_filter, SampleBuffer};
use tlfr_render::presets::{preset_names, preset_text};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::{load_scene, render_samples, RenderOptions};

/// One seed: a name and the input.
pub struct Seed {
    /// Short description, used as the file name.
    pub name: String,
    /// The input, framed for its target.
    pub input: Vec<u8>,
}

/// A small buffer of a preset.
fn preset_buffer(
    scene: &str,
    width: u32,
    height: u32,
    spp: u32,
    options: RenderOptions,
) -> SampleBuffer {
    let loaded = load_scene(scene).unwrap_or_else(|e| panic!("preset {scene}: {e}"));
    let options = RenderOptions {
        width,
        height,
        spp,
        seed: 7,
        ..options
    };
    render_samples(&loaded, &options, &|_| {}).unwrap_or_else(|e| panic!("preset {scene}: {e}"))
}

/// The sample buffers of the sample-format seeds: `(name, buffer)`.
fn buffers() -> Vec<(&'static str, SampleBuffer)> {
    let plain = RenderOptions::default();
    vec![
        (
            "butterflies-8x6-2spp",
            preset_buffer("butterflies", 8, 6, 2, plain),
        ),
        ("foliage-4x3-4spp", preset_buffer("foliage", 4, 3, 4, plain)),
        (
            "excavator-6x4-1spp",
            preset_buffer("excavator", 6, 4, 1, plain),
        ),
    ]
}

/// Reads back the file(s) `save` wrote at `dir/name`.
fn saved(dir: &Path, name: &str, save: impl FnOnce(&Path)) -> Vec<u8> {
    let path = dir.join(name);
    save(&path);
    std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read seed {}: {e}", path.display()))
}

fn v13_seeds(dir: &Path, extension: &str) -> Vec<Seed> {
    buffers()
        .into_iter()
        .map(|(name, buffer)| {
            let file = format!("{name}.{extension}");
            let data = saved(dir, &file, |path| {
                format::save(&buffer, path).unwrap_or_else(|e| panic!("seed {name}: {e}"))
            });
            let header = std::fs::read(dir.join(format!("{file}.header")))
                .unwrap_or_else(|e| panic!("seed {name}: {e}"));
            Seed {
                name: name.to_string(),
                input: framing::v13_input(&header, &data),
            }
        })
        .collect()
}

fn native_seeds(dir: &Path) -> Vec<Seed> {
    let mut seeds: Vec<Seed> = buffers()
        .into_iter()
        .map(|(name, buffer)| Seed {
            name: name.to_string(),
            input: framing::native_input(&saved(dir, &format!("{name}.tlfr"), |path| {
                native::write(&buffer, path).unwrap_or_else(|e| panic!("seed {name}: {e}"))
            })),
        })
        .collect();
    let overscan = RenderOptions {
        extra_channels: true,
        overscan: 2,
        ..Default::default()
    };
    let chairs = preset_buffer("chairs", 4, 3, 2, overscan);
    seeds.push(Seed {
        name: "chairs-overscan-channels".into(),
        input: framing::native_input(&saved(dir, "chairs.tlfr", |path| {
            native::write(&chairs, path).unwrap_or_else(|e| panic!("seed chairs: {e}"))
        })),
    });
    let scene = load_scene("shadows").unwrap_or_else(|e| panic!("preset shadows: {e}"));
    let options = RenderOptions {
        width: 6,
        height: 4,
        spp: 2,
        seed: 7,
        ..Default::default()
    };
    let grid = ShadowOptions {
        width: 4,
        height: 4,
        spp: 2,
    };
    let (shadowed, _) = render_shadowed(&scene, &options, &grid, &|_| {})
        .unwrap_or_else(|e| panic!("preset shadows: {e}"));
    seeds.push(Seed {
        name: "shadows-with-light-field".into(),
        input: framing::native_input(&saved(dir, "shadows.tlfr", |path| {
            native::write_with_shadow(&shadowed.camera, Some(&shadowed.shadow), path)
                .unwrap_or_else(|e| panic!("seed shadows: {e}"))
        })),
    });
    seeds
}

/// Box-filtered images of the seed buffers.
fn images() -> Vec<(&'static str, Image)> {
    buffers()
        .into_iter()
        .map(|(name, buffer)| (name, box_filter::box_integrate(&buffer)))
        .collect()
}

/// An EXR of `image` written by the `exr` crate with another encoding and sample type.
fn exr_bytes(image: &Image, encoding: Encoding, half: bool) -> Vec<u8> {
    let width = image.width as usize;
    let size = (width, image.height as usize);
    let pixel = |Vec2(x, y): Vec2<usize>| image.pixels[y * width + x];
    let mut out = Cursor::new(Vec::new());
    let written = if half {
        let channels = SpecificChannels::rgba(|at| {
            let [r, g, b] = pixel(at);
            (
                f16::from_f32(r),
                f16::from_f32(g),
                f16::from_f32(b),
                f16::ONE,
            )
        });
        exr::image::Image::from_encoded_channels(size, encoding, channels)
            .write()
            .to_buffered(&mut out)
    } else {
        let channels = SpecificChannels::rgb(|at| {
            let [r, g, b] = pixel(at);
            (r, g, b)
        });
        exr::image::Image::from_encoded_channels(size, encoding, channels)
            .write()
            .to_buffered(&mut out)
    };
    written.unwrap_or_else(|e| panic!("cannot encode an EXR seed: {e}"));
    out.into_inner()
}

fn image_seeds(dir: &Path, extension: &str) -> Vec<Seed> {
    let options = WriteOptions::default();
    let mut seeds: Vec<Seed> = images()
        .into_iter()
        .map(|(name, decoded)| Seed {
            name: name.to_string(),
            input: saved(dir, &format!("{name}.{extension}"), |path| {
                image::write(&decoded, path, &options)
                    .unwrap_or_else(|e| panic!("seed {name}: {e}"))
            }),
        })
        .collect();
    let (_, first) = &images()[0];
    if extension == "exr" {
        for (name, encoding, half) in [
            ("rle-tiles-half-rgba", Encoding::FAST_LOSSLESS, true),
            ("piz-tiles-float", Encoding::SMALL_FAST_LOSSLESS, false),
            ("uncompressed-half-rgba", Encoding::UNCOMPRESSED, true),
        ] {
            seeds.push(Seed {
                name: name.into(),
                input: exr_bytes(first, encoding, half),
            });
        }
    } else {
        // Greyscale, big endian (positive scale), 3x2.
        let mut grey = b"Pf\n3 2\n1.0\n".to_vec();
        for v in [0.0f32, 0.25, 0.5, 1.0, 2.0, 0.125] {
            grey.extend_from_slice(&v.to_be_bytes());
        }
        seeds.push(Seed {
            name: "grey-big-endian".into(),
            input: grey,
        });
    }
    seeds
}

fn png_seeds(dir: &Path) -> Vec<Seed> {
    let mut seeds: Vec<Seed> = image_seeds_as_png(dir);
    let encoded = |name: &str, img: ::image::DynamicImage| {
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, ::image::ImageFormat::Png)
            .unwrap_or_else(|e| panic!("cannot encode PNG seed {name}: {e}"));
        Seed {
            name: name.to_string(),
            input: framing::png_input(&out.into_inner()),
        }
    };
    let grey = ::image::GrayImage::from_fn(3, 2, |x, y| ::image::Luma([(x * 80 + y * 30) as u8]));
    seeds.push(encoded("grey8-3x2", grey.into()));
    let rgba16 = ::image::ImageBuffer::<::image::Rgba<u16>, _>::from_fn(2, 3, |x, y| {
        ::image::Rgba([x as u16 * 30000, y as u16 * 20000, 500, 65535])
    });
    seeds.push(encoded(
        "rgba16-2x3",
        ::image::DynamicImage::ImageRgba16(rgba16),
    ));
    let grey_alpha = ::image::ImageBuffer::<::image::LumaA<u8>, _>::from_fn(2, 2, |x, _| {
        ::image::LumaA([x as u8 * 255, 128])
    });
    seeds.push(encoded(
        "grey-alpha-2x2",
        ::image::DynamicImage::ImageLumaA8(grey_alpha),
    ));
    seeds
}

fn image_seeds_as_png(dir: &Path) -> Vec<Seed> {
    images()
        .into_iter()
        .take(1)
        .map(|(name, decoded)| Seed {
            name: format!("{name}-preview"),
            input: framing::png_input(&saved(dir, &format!("{name}.png"), |path| {
                image::write(&decoded, path, &WriteOptions::default())
                    .unwrap_or_else(|e| panic!("seed {name}: {e}"))
            })),
        })
        .collect()
}

/// A scene using every kind of shape, both kinds of texture, motion and an area light, with
/// the texture and mesh files that the targets write beside scene inputs.
const SMALL_SCENE: &str = r#"{
  "camera": {"position": [0, 1, 6], "look_at": [0, 0.5, 0], "fov_y_deg": 35,
             "focus_distance": 5.5, "lens_radius": 0.2},
  "light": {"corner": [-1, 4, -1], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
            "radiance": [4, 4, 4], "samples": 2},
  "materials": [
    {"name": "grey", "albedo": {"type": "constant", "color": [0.5, 0.5, 0.5]}},
    {"name": "picture", "albedo": {"type": "image", "path": "texture.png", "scale": 2}},
    {"name": "cloud", "albedo": {"type": "noise", "a": [0.1, 0.2, 0.3], "b": [0.9, 0.8, 0.7],
                                 "scale": 3, "octaves": 3}}
  ],
  "objects": [
    {"shape": {"type": "sphere", "centre": [0, 0.5, 0], "radius": 0.5}, "material": "picture",
     "motion": {"translate": [0.3, 0, 0]}},
    {"shape": {"type": "cuboid", "min": [-2, -0.5, -2], "max": [2, 0, 2]}, "material": "grey"},
    {"shape": {"type": "obj", "path": "mesh.obj", "scale": 0.7, "translate": [1, 0, 1]},
     "material": "cloud",
     "motion": {"rotate": {"axis": [0, 1, 0], "degrees": 20, "pivot": [1, 0, 1]}}},
    {"shape": {"type": "mesh", "positions": [[-1.5, 0, 0], [-1, 0, 0], [-1, 1, 0]],
               "indices": [[0, 1, 2]]}, "material": "grey"}
  ]
}
"#;

fn scene_seeds() -> Vec<Seed> {
    let mut seeds: Vec<Seed> = preset_names()
        .iter()
        .filter_map(|name| {
            preset_text(name).map(|text| Seed {
                name: (*name).to_string(),
                input: text.as_bytes().to_vec(),
            })
        })
        .collect();
    seeds.push(Seed {
        name: "small-every-shape".into(),
        input: SMALL_SCENE.as_bytes().to_vec(),
    });
    seeds
}

/// The seeds of `target`, made in the scratch directory `dir`.
pub fn seeds(target: Target, dir: &Path) -> Vec<Seed> {
    match target {
        Target::V13Binary => v13_seeds(dir, "bin"),
        Target::V13Text => v13_seeds(dir, "txt"),
        Target::Native => native_seeds(dir),
        Target::Exr => image_seeds(dir, "exr"),
        Target::Pfm => image_seeds(dir, "pfm"),
        Target::Png => png_seeds(dir),
        Target::Scene => scene_seeds(),
    }
}

/// Words a mutator inserts into inputs of `target`: keys, keywords and numbers of the format.
pub fn tokens(target: Target) -> Vec<Vec<u8>> {
    let words: &[&str] = match target {
        Target::V13Binary | Target::V13Text => &[
            "Version 1.3\n",
            "Width ",
            "Height ",
            "Samples per pixel ",
            "Motion model: affine",
            "Motion model: perspective",
            "CoC coefficients (coc radius = C0/w+C1): ",
            "Encoding = binary",
            "Encoding = text",
            "x,y,z/w,w,u,v,t,r,g,b,a,mv_x,mv_y,mv_w,dwdx,dwdy",
            "\n",
            ",",
        ],
        Target::Native => &[
            "\"sections\"",
            "\"camera\"",
            "\"shadow\"",
            "\"samples\"",
            "\"name\"",
            "\"kind\"",
            "\"width\"",
            "\"height\"",
            "\"record_bytes\"",
            "\"fields\"",
            "\"sample_count\"",
            "\"data_offset\"",
            "\"data_bytes\"",
            "\"data_crc32\"",
            "\"light_projection\"",
            "\"display_window\"",
            "\"thin_lens\"",
            "\"pixel_to_camera\"",
            "\"components\"",
            "\"offset\"",
            "\"type\":\"f32\"",
            "null",
            "[]",
            "{}",
        ],
        Target::Exr => &[
            "channels\0chlist\0",
            "compression\0compression\0",
            "dataWindow\0box2i\0",
            "displayWindow\0box2i\0",
            "lineOrder\0lineOrder\0",
            "tiles\0tiledesc\0",
            "R\0",
            "G\0",
            "B\0",
            "A\0",
        ],
        Target::Pfm => &["PF", "Pf", "\n", " ", "-1.0", "1.0"],
        Target::Png => &[
            "IHDR", "IDAT", "IEND", "PLTE", "tRNS", "gAMA", "iCCP", "sRGB",
        ],
        Target::Scene => &[
            "\"type\": \"sphere\"",
            "\"type\": \"mesh\"",
            "\"type\": \"obj\"",
            "\"type\": \"image\"",
            "\"generator\": \"leaves\"",
            "\"motion\"",
            "\"rotate\"",
            "\"light\"",
            "\"samples\"",
            "\"count\"",
            "\"lens_radius\"",
            "\"focus_distance\"",
            "\"fov_y_deg\"",
            "\"path\": \"mesh.obj\"",
            "\"path\": \"texture.png\"",
            "\"path\": \"/dev/zero\"",
            "\"path\": \".\"",
            "[0, 0, 0]",
            "null",
        ],
    };
    let mut tokens: Vec<Vec<u8>> = words.iter().map(|w| w.as_bytes().to_vec()).collect();
    tokens.extend(
        crate::mutate::INTERESTING_NUMBERS
            .iter()
            .map(|n| n.as_bytes().to_vec()),
    );
    tokens
}

/// Writes every target's seeds to `dir/TARGET/NAME` and its tokens as an AFL++ dictionary
/// `dir/TARGET.dict`; returns the number of seeds written.
pub fn write_all(dir: &Path) -> std::io::Result<usize> {
    let scratch = dir.join(".scratch");
    std::fs::create_dir_all(&scratch)?;
    let mut written = 0;
    for target in Target::ALL {
        let target_dir = dir.join(target.name());
        std::fs::create_dir_all(&target_dir)?;
        for seed in seeds(target, &scratch) {
            std::fs::write(target_dir.join(&seed.name), &seed.input)?;
            written += 1;
        }
        let dict: String = tokens(target)
            .iter()
            .enumerate()
            .map(|(i, token)| format!("token_{i}=\"{}\"\n", afl_escape(token)))
            .collect();
        std::fs::write(dir.join(format!("{}.dict", target.name())), dict)?;
    }
    std::fs::remove_dir_all(&scratch)?;
    Ok(written)
}

/// A token as an AFL++ dictionary string: printable ASCII as is, the rest as `\xNN`.
fn afl_escape(token: &[u8]) -> String {
    token
        .iter()
        .map(|&b| match b {
            b'"' | b'\\' => format!("\\{}", b as char),
            0x20..=0x7e => (b as char).to_string(),
            _ => format!("\\x{b:02x}"),
        })
        .collect()
}
