//! Textures: procedural patterns and PNG images, evaluated at surface texture coordinates.

use crate::error::RenderError;
use crate::math::Vec3;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// A texture as a scene file describes it; `uv` coordinates are multiplied by `scale` first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum TextureDesc {
    /// One colour everywhere.
    Constant {
        /// Linear RGB colour.
        color: Vec3,
    },
    /// Squares alternating between `a` and `b`, one unit of scaled uv wide.
    Checker {
        /// First colour.
        a: Vec3,
        /// Second colour.
        b: Vec3,
        /// Squares per uv unit.
        scale: f32,
    },
    /// Bands of `a` and `b` across u, `width` the fraction taken by `b`; with a
    /// `wave_amplitude` they wave along v: each band is shifted across u by
    /// `wave_amplitude * sin(2 pi wave_scale v)` stripe periods.
    Stripes {
        /// Background colour.
        a: Vec3,
        /// Stripe colour.
        b: Vec3,
        /// Stripes per uv unit.
        scale: f32,
        /// Fraction of each period taken by the stripe, in (0, 1).
        width: f32,
        /// Amplitude of the bands' waving, in stripe periods (0: straight bands).
        #[serde(default)]
        wave_amplitude: f32,
        /// Waves per uv unit along v.
        #[serde(default)]
        wave_scale: f32,
    },
    /// Fractal value noise blending `a` (low) to `b` (high).
    Noise {
        /// Colour at low noise values.
        a: Vec3,
        /// Colour at high noise values.
        b: Vec3,
        /// Noise cells per uv unit at the coarsest octave.
        scale: f32,
        /// Number of octaves (1-8).
        octaves: u32,
        /// Pattern seed.
        #[serde(default)]
        seed: u32,
    },
    /// A leaf: `a` blade with `b` veins, for uv in [0, 1]^2 along and across the leaf.
    Leaf {
        /// Blade colour.
        a: Vec3,
        /// Vein colour.
        b: Vec3,
    },
    /// A PNG image (sRGB decoded to linear), tiled over uv.
    Image {
        /// Path of the PNG, relative to the scene file.
        path: String,
        /// Tiles per uv unit.
        #[serde(default = "one")]
        scale: f32,
    },
}

fn one() -> f32 {
    1.0
}

/// A texture ready for evaluation.
#[derive(Clone, Debug)]
pub enum Texture {
    /// A procedural pattern.
    Procedural(TextureDesc),
    /// Decoded image texels, linear RGB, row 0 at v = 1.
    Image {
        /// Width in texels.
        width: u32,
        /// Height in texels.
        height: u32,
        /// Texels, row-major.
        texels: Arc<Vec<Vec3>>,
        /// Tiles per uv unit.
        scale: f32,
    },
}

impl Texture {
    /// Prepares `desc`, loading images relative to `base_dir`.
    pub fn load(desc: &TextureDesc, base_dir: &Path) -> Result<Texture, RenderError> {
        match desc {
            TextureDesc::Image { path, scale } => {
                let full = base_dir.join(path);
                tlfr_core::files::check_input(&full)?;
                let img = image::open(&full)
                    .map_err(|e| RenderError::Parse {
                        path: full.clone(),
                        message: format!("cannot decode texture image: {e}"),
                    })?
                    .to_rgb8();
                let texels = img
                    .pixels()
                    .map(|p| Vec3::new(srgb(p[0]), srgb(p[1]), srgb(p[2])))
                    .collect();
                Ok(Texture::Image {
                    width: img.width(),
                    height: img.height(),
                    texels: Arc::new(texels),
                    scale: *scale,
                })
            }
            TextureDesc::Noise { octaves, .. } if !(1..=8).contains(octaves) => Err(
                RenderError::Invalid(format!("noise texture: octaves {octaves} not in 1..=8")),
            ),
            other => Ok(Texture::Procedural(other.clone())),
        }
    }

    /// The colour at texture coordinates `uv`.
    pub fn eval(&self, uv: [f32; 2]) -> Vec3 {
        match self {
            Texture::Procedural(desc) => eval_procedural(desc, uv),
            Texture::Image {
                width,
                height,
                texels,
                scale,
            } => {
                let fu = (uv[0] * scale).rem_euclid(1.0);
                let fv = 1.0 - (uv[1] * scale).rem_euclid(1.0);
                let x = ((fu * *width as f32) as u32).min(width - 1);
                let y = ((fv * *height as f32) as u32).min(height - 1);
                texels[y as usize * *width as usize + x as usize]
            }
        }
    }
}

fn srgb(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn eval_procedural(desc: &TextureDesc, uv: [f32; 2]) -> Vec3 {
    match *desc {
        TextureDesc::Constant { color } => color,
        TextureDesc::Checker { a, b, scale } => {
            let (i, j) = (
                (uv[0] * scale).floor() as i64,
                (uv[1] * scale).floor() as i64,
            );
            if (i + j).rem_euclid(2) == 0 {
                a
            } else {
                b
            }
        }
        TextureDesc::Stripes {
            a,
            b,
            scale,
            width,
            wave_amplitude,
            wave_scale,
        } => {
            let wave = wave_amplitude * (std::f32::consts::TAU * wave_scale * uv[1]).sin();
            if (uv[0] * scale + wave).rem_euclid(1.0) < width {
                b
            } else {
                a
            }
        }
        TextureDesc::Noise {
            a,
            b,
            scale,
            octaves,
            seed,
        } => a.lerp(b, fbm(uv[0] * scale, uv[1] * scale, octaves, seed)),
        TextureDesc::Leaf { a, b } => {
            let (along, across) = (uv[0], uv[1] - 0.5);
            let midrib = across.abs() < 0.02;
            // Side veins run diagonally from the midrib towards the tip.
            let side = ((along - across.abs() * 1.2) * 9.0).rem_euclid(1.0) < 0.08;
            let shade = 0.85 + 0.3 * fbm(along * 6.0, uv[1] * 6.0, 2, 11);
            if midrib || side {
                b
            } else {
                a * shade
            }
        }
        TextureDesc::Image { .. } => Vec3::splat(1.0),
    }
}

fn lattice(x: i32, y: i32, seed: u32) -> f32 {
    // One hash per lattice point: noise is evaluated for every camera sample.
    let key = (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841) ^ seed;
    let h = tlfr_core::sampling::hash_u32(key);
    (h >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i32, yf as i32);
    let smooth = |f: f32| f * f * (3.0 - 2.0 * f);
    let (sx, sy) = (smooth(x - xf), smooth(y - yf));
    let top = lattice(xi, yi, seed) * (1.0 - sx) + lattice(xi + 1, yi, seed) * sx;
    let bottom = lattice(xi, yi + 1, seed) * (1.0 - sx) + lattice(xi + 1, yi + 1, seed) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// Fractal sum of `octaves` value-noise octaves, normalised to [0, 1].
pub fn fbm(x: f32, y: f32, octaves: u32, seed: u32) -> f32 {
    let (mut sum, mut amp, mut norm, mut freq) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += amp * value_noise(x * freq, y * freq, seed.wrapping_add(o * 7919));
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_alternates() {
        let t = Texture::Procedural(TextureDesc::Checker {
            a: Vec3::splat(0.0),
            b: Vec3::splat(1.0),
            scale: 2.0,
        });
        assert_eq!(t.eval([0.1, 0.1]), Vec3::splat(0.0));
        assert_eq!(t.eval([0.6, 0.1]), Vec3::splat(1.0));
        assert_eq!(t.eval([-0.1, 0.1]), Vec3::splat(1.0));
    }

    #[test]
    fn stripes_wave_along_v() {
        let stripes = |wave_amplitude| {
            Texture::Procedural(TextureDesc::Stripes {
                a: Vec3::splat(0.0),
                b: Vec3::splat(1.0),
                scale: 1.0,
                width: 0.5,
                wave_amplitude,
                wave_scale: 1.0,
            })
        };
        // At v = 0.25 the bands are shifted by the full amplitude, at v = 0 not at all.
        assert_eq!(stripes(0.0).eval([0.25, 0.25]), Vec3::splat(1.0));
        assert_eq!(stripes(0.5).eval([0.25, 0.25]), Vec3::splat(0.0));
        assert_eq!(stripes(0.5).eval([0.25, 0.0]), Vec3::splat(1.0));
    }

    #[test]
    fn noise_stays_between_its_colours() {
        for i in 0..100 {
            let v = fbm(i as f32 * 0.37, i as f32 * 0.11, 4, 3);
            assert!((0.0..=1.0).contains(&v));
        }
    }

    #[test]
    fn image_textures_decode_srgb_and_tile() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = image::RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([255, 0, 0]));
        img.put_pixel(1, 0, image::Rgb([0, 0, 188]));
        img.save(dir.path().join("t.png")).unwrap();
        let desc = TextureDesc::Image {
            path: "t.png".into(),
            scale: 1.0,
        };
        let tex = Texture::load(&desc, dir.path()).unwrap();
        assert_eq!(tex.eval([0.25, 0.5]), Vec3::new(1.0, 0.0, 0.0));
        let blue = tex.eval([1.75, 0.5]).z;
        assert!((blue - 0.5).abs() < 0.01, "{blue}");
    }

    #[test]
    fn bad_octaves_and_missing_images_are_errors() {
        let noise = TextureDesc::Noise {
            a: Vec3::ZERO,
            b: Vec3::ZERO,
            scale: 1.0,
            octaves: 0,
            seed: 0,
        };
        assert!(Texture::load(&noise, Path::new(".")).is_err());
        let img = TextureDesc::Image {
            path: "no/such.png".into(),
            scale: 1.0,
        };
        let err = Texture::load(&img, Path::new("/nonexistent")).unwrap_err();
        assert!(err.to_string().contains("such.png"));
    }
}
