//! The fuzz targets, one per reader: what an input becomes on disk, which reader opens it and
//! what an accepted input goes on to.

use crate::exercise::{self, assert_finite, is_small};
use crate::framing::{self, File};
use crate::watchdog::stage;
use std::path::{Path, PathBuf};
use tlfr_core::format;
use tlfr_core::image;
use tlfr_render::generators::GeneratorDesc;
use tlfr_render::scene::{parse_scene, SceneDesc, ShapeDesc};
use tlfr_render::shadow_field::{render_shadowed, ShadowOptions};
use tlfr_render::texture::{Texture, TextureDesc};
use tlfr_render::{load_scene, render_image, render_samples, RenderOptions};

/// A reader under test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Target {
    /// v1.3 binary data and its header (`tlfr_core::format::v13`).
    V13Binary,
    /// v1.3 text data and its header.
    V13Text,
    /// The native `.tlfr` format, with its optional shadow section.
    Native,
    /// EXR images (`tlfr compare`'s reader).
    Exr,
    /// PFM images.
    Pfm,
    /// PNG textures of scene files.
    Png,
    /// Scene files (JSON) of `tlfr render`.
    Scene,
}

/// What the reader made of an input.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Read, and every later stage kept its invariants.
    Accepted,
    /// Refused with this message.
    Refused(String),
}

/// Name of the file each target's reader opens.
const INPUT_STEM: &str = "input";

impl Target {
    /// Every target.
    pub const ALL: [Target; 7] = [
        Target::V13Binary,
        Target::V13Text,
        Target::Native,
        Target::Exr,
        Target::Pfm,
        Target::Png,
        Target::Scene,
    ];

    /// The target's name on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Target::V13Binary => "v13-binary",
            Target::V13Text => "v13-text",
            Target::Native => "native",
            Target::Exr => "exr",
            Target::Pfm => "pfm",
            Target::Png => "png",
            Target::Scene => "scene",
        }
    }

    /// The target called `name`.
    pub fn from_name(name: &str) -> Option<Target> {
        Target::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Extension of the file the reader opens.
    fn extension(&self) -> &'static str {
        match self {
            Target::V13Binary => "bin",
            Target::V13Text => "txt",
            Target::Native => "tlfr",
            Target::Exr => "exr",
            Target::Pfm => "pfm",
            Target::Png => "png",
            Target::Scene => "json",
        }
    }

    /// Name of the file the reader opens.
    pub fn file_name(&self) -> String {
        format!("{INPUT_STEM}.{}", self.extension())
    }

    /// The files an input becomes (the one the reader opens first), repaired as its framing
    /// says ([`framing`]).
    pub fn files(&self, input: &[u8]) -> Vec<File> {
        let name = self.file_name();
        let single = |bytes: Vec<u8>| {
            vec![File {
                name: name.clone(),
                bytes,
            }]
        };
        match self {
            Target::V13Binary | Target::V13Text => framing::v13_files(input, &name),
            Target::Native => single(framing::native_file(input)),
            Target::Png => single(framing::png_file(input)),
            Target::Exr | Target::Pfm | Target::Scene => single(input.to_vec()),
        }
    }

    /// Writes the input's files into `dir`, reads them and exercises what was accepted.
    /// Panics (or aborts, past a time or memory limit) on a finding.
    pub fn run(&self, input: &[u8], dir: &Path) -> Outcome {
        for file in self.files(input) {
            let path = dir.join(&file.name);
            std::fs::write(&path, &file.bytes)
                .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
        }
        let path = dir.join(self.file_name());
        let outcome = stage("input", || match self {
            Target::V13Binary | Target::V13Text | Target::Native => sample_buffer(&path, dir),
            Target::Exr | Target::Pfm => image_file(&path, dir),
            Target::Png => texture(&path, dir),
            Target::Scene => scene(&path, dir),
        });
        if let Outcome::Refused(message) = &outcome {
            check_refusal(self, message);
        }
        outcome
    }
}

/// A refusal must be a clear message naming the file (scene files are named by the command
/// that loads them, so their building errors need not).
fn check_refusal(target: &Target, message: &str) {
    assert!(
        !message.trim().is_empty(),
        "a refusal with an empty message"
    );
    let names_file = message.contains(INPUT_STEM) || message.contains("texture.png");
    if *target != Target::Scene && !names_file {
        panic!("the refusal `{message}` does not name the file");
    }
}

fn sample_buffer(path: &Path, dir: &Path) -> Outcome {
    match format::load_with_shadow(path) {
        Err(e) => Outcome::Refused(e.to_string()),
        Ok((buffer, shadow)) => {
            exercise::sample_buffer(&buffer, shadow.as_ref());
            let again: PathBuf = dir.join(format!("again.{}", path_extension(path)));
            exercise::round_trip(&buffer, shadow.as_ref(), &again);
            Outcome::Accepted
        }
    }
}

fn path_extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn image_file(path: &Path, dir: &Path) -> Outcome {
    match image::read(path) {
        Err(e) => Outcome::Refused(e.to_string()),
        Ok(decoded) => {
            exercise::image(
                &decoded,
                &dir.join(format!("again.{}", path_extension(path))),
            );
            Outcome::Accepted
        }
    }
}

/// Texture coordinates a texture is evaluated at: inside, on the edges, far outside.
const TEXTURE_UVS: [[f32; 2]; 6] = [
    [0.0, 0.0],
    [0.5, 0.5],
    [0.999_999, 1.0],
    [1.0, 0.0],
    [-3.25, 7.5],
    [-1e30, 1e30],
];

fn texture(path: &Path, dir: &Path) -> Outcome {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
    let desc = TextureDesc::Image {
        path: name.unwrap_or_default(),
        scale: 1.0,
    };
    match Texture::load(&desc, dir) {
        Err(e) => Outcome::Refused(e.to_string()),
        Ok(texture) => {
            for uv in TEXTURE_UVS {
                let colour = texture.eval(uv);
                assert!(
                    colour.is_finite(),
                    "texture value {colour:?} at {uv:?} is not finite"
                );
            }
            Outcome::Accepted
        }
    }
}

/// The tiny film every accepted scene is rendered to: a guard band, extra channels.
const SCENE_FILM: RenderOptions = RenderOptions {
    width: 4,
    height: 3,
    spp: 1,
    seed: 1,
    extra_channels: true,
    overscan: 1,
    sampler: tlfr_render::Sampler::Sobol,
};

/// Files a scene may refer to, written beside it: a 2x2 PNG texture and a one-triangle OBJ.
fn scene_assets(dir: &Path) {
    let texture =
        ::image::RgbImage::from_fn(2, 2, |x, y| ::image::Rgb([x as u8 * 200, y as u8 * 90, 40]));
    texture
        .save(dir.join("texture.png"))
        .unwrap_or_else(|e| panic!("cannot write the scene's texture: {e}"));
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n";
    std::fs::write(dir.join("mesh.obj"), obj)
        .unwrap_or_else(|e| panic!("cannot write the scene's mesh: {e}"));
}

/// Scenes generating more leaves than this are only parsed: building them is bounded by the
/// scene limits ([`tlfr_render::generators::MAX_LEAVES`], [`tlfr_render::scene::MAX_TRIANGLES`])
/// but takes seconds and up to gigabytes, as such a scene should.
const SMALL_SCENE_LEAVES: u64 = 4096;

/// Leaves the generators of a scene description place.
fn generated_leaves(desc: &SceneDesc) -> u64 {
    desc.objects
        .iter()
        .map(|o| match &o.shape {
            ShapeDesc::Generator(GeneratorDesc::Leaves { count, .. }) => *count as u64,
            _ => 0,
        })
        .sum()
}

fn scene(path: &Path, dir: &Path) -> Outcome {
    scene_assets(dir);
    let text = std::fs::read_to_string(path).unwrap_or_default();
    if let Ok(desc) = parse_scene(&text, path) {
        if generated_leaves(&desc) > SMALL_SCENE_LEAVES {
            return Outcome::Accepted;
        }
    }
    let loaded = stage("scene build", || load_scene(&path.to_string_lossy()));
    let scene = match loaded {
        Err(e) => return Outcome::Refused(e.to_string()),
        Ok(scene) => scene,
    };
    let buffer = stage("render", || render_samples(&scene, &SCENE_FILM, &|_| {}));
    if let Ok(buffer) = buffer {
        if let Some((index, field, problem)) = buffer.find_invalid_sample() {
            panic!("the renderer wrote sample {index} with field `{field}` {problem}");
        }
        exercise::sample_buffer(&buffer, None);
    }
    let reference = RenderOptions {
        overscan: 0,
        ..SCENE_FILM
    };
    if let Ok(image) = stage("render image", || render_image(&scene, &reference, &|_| {})) {
        assert_finite("rendered image", &image);
    }
    if scene.light.is_some() {
        let grid = ShadowOptions {
            width: 4,
            height: 4,
            spp: 1,
        };
        let shadowed = stage("render shadow light field", || {
            render_shadowed(&scene, &reference, &grid, &|_| {})
        });
        if let Ok((shadowed, _)) = shadowed {
            if let Err(e) = shadowed.shadow.validate() {
                panic!("the renderer wrote an invalid shadow light field: {e}");
            }
            if is_small(&shadowed.camera) {
                exercise::sample_buffer(&shadowed.camera, Some(&shadowed.shadow));
            }
        }
    }
    Outcome::Accepted
}
