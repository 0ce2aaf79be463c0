//! Analytic test scenes: textured fronto-parallel layers (planes and discs) at several depths,
//! some moving sideways or in depth, seen through a thin lens. Every sample and every
//! reference pixel follows from closed-form reprojection, so slopes are exact.

#![allow(dead_code)]

use tlfr_core::camera::{Camera, CocCoefficients};
use tlfr_core::image::Image;
use tlfr_core::sample::{channel_names, Channel, Sample, SampleBuffer};
use tlfr_core::sampling::{hash_words, sample, square_to_disk};

/// One layer: the points whose mid-shutter pinhole positions lie in a disc (or everywhere),
/// all at one depth and moving rigidly.
#[derive(Clone, Debug)]
pub struct Layer {
    /// Depth at mid-shutter.
    pub depth: f32,
    /// Homogeneous pixel-space motion over the shutter (mv_x, mv_y, mv_w).
    pub motion: [f32; 3],
    /// Disc centre and radius in mid-shutter pinhole pixels; `None`: an infinite plane.
    pub disc: Option<([f32; 2], f32)>,
    /// Texture frequency (radians per pixel) and base colour.
    pub frequency: f32,
    /// Base colour.
    pub colour: [f32; 3],
}

impl Layer {
    /// Colour of the point with mid-shutter pinhole position `(x0, y0)`.
    pub fn texture(&self, x0: f32, y0: f32) -> [f32; 3] {
        let f = self.frequency;
        let pattern = 0.5 + 0.45 * (f * x0).sin() * (f * 0.8 * y0 + 0.3).cos();
        let checker = if ((x0 / 7.0).floor() + (y0 / 7.0).floor()) as i32 % 2 == 0 {
            1.0
        } else {
            0.6
        };
        self.colour.map(|c| c * pattern * checker)
    }

    /// Albedo of the point with mid-shutter pinhole position `(x0, y0)`: the checker of the
    /// texture in the base colour (the texture's wave pattern stands for shading).
    pub fn albedo(&self, x0: f32, y0: f32) -> [f32; 3] {
        let checker = if ((x0 / 7.0).floor() + (y0 / 7.0).floor()) as i32 % 2 == 0 {
            1.0
        } else {
            0.6
        };
        self.colour.map(|c| c * checker)
    }
}

/// The features of a surface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Features {
    /// Albedo.
    pub albedo: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Camera-space depth.
    pub depth: f32,
}

/// The normal of layer `i`, one direction per layer (the layers are drawn as fronto-parallel,
/// but their normals tell them apart).
pub fn layer_normal(i: usize) -> [f32; 3] {
    unit([(i as f32).sin(), 0.3, (i as f32).cos()])
}

/// `v` made unit length (zero stays zero).
pub fn unit(v: [f32; 3]) -> [f32; 3] {
    let length = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if length > 0.0 {
        v.map(|c| c / length)
    } else {
        v
    }
}

/// A scene of layers seen by a thin-lens camera.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Circle of confusion.
    pub coc: CocCoefficients,
    /// The layers.
    pub layers: Vec<Layer>,
}

impl Scene {
    /// The radiance, depth and layer index seen at `(x, y)` through lens point `(u, v)` at `t`.
    pub fn trace(&self, x: f32, y: f32, u: f32, v: f32, t: f32) -> Option<([f32; 3], f32, usize)> {
        self.hit(x, y, u, v, t)
            .map(|(i, x0, y0, w)| (self.layers[i].texture(x0, y0), w, i))
    }

    /// The albedo, normal and depth seen at `(x, y)` through lens point `(u, v)` at `t`.
    pub fn features(&self, x: f32, y: f32, u: f32, v: f32, t: f32) -> Option<Features> {
        self.hit(x, y, u, v, t).map(|(i, x0, y0, w)| Features {
            albedo: self.layers[i].albedo(x0, y0),
            normal: layer_normal(i),
            depth: w,
        })
    }

    /// The layer index, mid-shutter pinhole position and depth of the front-most layer seen
    /// at `(x, y)` through lens point `(u, v)` at `t`.
    fn hit(&self, x: f32, y: f32, u: f32, v: f32, t: f32) -> Option<(usize, f32, f32, f32)> {
        let s = t - 0.5;
        let mut best: Option<(usize, f32, f32, f32)> = None;
        for (i, layer) in self.layers.iter().enumerate() {
            let w = layer.depth + s * layer.motion[2];
            if w <= 0.0 {
                continue;
            }
            let k = self.coc.coc(w);
            let x0 = ((x - k * u) * w - s * layer.motion[0]) / layer.depth;
            let y0 = ((y - k * v) * w - s * layer.motion[1]) / layer.depth;
            let inside = match layer.disc {
                None => true,
                Some((c, r)) => (x0 - c[0]).powi(2) + (y0 - c[1]).powi(2) <= r * r,
            };
            if inside && best.is_none_or(|b| w < b.3) {
                best = Some((i, x0, y0, w));
            }
        }
        best
    }

    /// [`Scene::buffer`] with `albedo` and `normal` channels.
    pub fn buffer_with_features(&self, spp: u32, seed: u32) -> SampleBuffer {
        let mut buffer = self.buffer(spp, seed);
        let (mut albedo, mut normal) = (Vec::new(), Vec::new());
        for s in &buffer.samples {
            let f = self
                .features(s.x, s.y, s.u, s.v, s.t)
                .expect("a sample sees a layer");
            albedo.extend(f.albedo);
            normal.extend(f.normal);
        }
        for (name, data) in [
            (channel_names::ALBEDO, albedo),
            (channel_names::NORMAL, normal),
        ] {
            buffer.channels.push(Channel {
                name: name.to_string(),
                components: 3,
                data,
            });
        }
        buffer
    }

    /// The box-filtered albedo, normal (the mean made unit length) and depth (in all three
    /// channels) from `spp` samples per pixel (references when `spp` is large).
    pub fn render_features(&self, spp: u32, seed: u32) -> [Image; 3] {
        let mut images = [0; 3].map(|_| Image::new(self.width, self.height));
        for py in 0..self.height {
            for px in 0..self.width {
                let pixel_seed = hash_words(&[px, py, seed, 0xa5]);
                let mut sums = [[0.0f64; 3]; 3];
                for i in 0..spp {
                    let x = px as f32 + sample(i, 0, pixel_seed);
                    let y = py as f32 + sample(i, 1, pixel_seed);
                    let (u, v) = square_to_disk(sample(i, 2, pixel_seed), sample(i, 3, pixel_seed));
                    let t = sample(i, 4, pixel_seed);
                    if let Some(f) = self.features(x, y, u, v, t) {
                        for (sum, value) in sums.iter_mut().zip([f.albedo, f.normal, [f.depth; 3]])
                        {
                            for c in 0..3 {
                                sum[c] += value[c] as f64;
                            }
                        }
                    }
                }
                let at = (py * self.width + px) as usize;
                for (image, sum) in images.iter_mut().zip(sums) {
                    image.pixels[at] = sum.map(|s| (s / spp as f64) as f32);
                }
                images[1].pixels[at] = unit(images[1].pixels[at]);
            }
        }
        images
    }

    /// A sample buffer with `spp` stratified samples per pixel.
    pub fn buffer(&self, spp: u32, seed: u32) -> SampleBuffer {
        let camera = Camera {
            coc: self.coc,
            ..Default::default()
        };
        let mut buffer = SampleBuffer::new(self.width, self.height, camera);
        for py in 0..self.height {
            for px in 0..self.width {
                let pixel_seed = hash_words(&[px, py, seed, 0x5a]);
                for i in 0..spp {
                    let x = px as f32 + sample(i, 0, pixel_seed);
                    let y = py as f32 + sample(i, 1, pixel_seed);
                    let (u, v) = square_to_disk(sample(i, 2, pixel_seed), sample(i, 3, pixel_seed));
                    let t = sample(i, 4, pixel_seed);
                    if let Some((radiance, w, layer)) = self.trace(x, y, u, v, t) {
                        buffer.samples.push(Sample {
                            x,
                            y,
                            u,
                            v,
                            t,
                            w,
                            radiance,
                            motion: self.layers[layer].motion,
                            ..Default::default()
                        });
                    }
                }
            }
        }
        buffer
    }

    /// The box-filtered image from `spp` samples per pixel (a reference when `spp` is large).
    pub fn render(&self, spp: u32, seed: u32) -> Image {
        let mut image = Image::new(self.width, self.height);
        for py in 0..self.height {
            for px in 0..self.width {
                let pixel_seed = hash_words(&[px, py, seed, 0xa5]);
                let mut sum = [0.0f64; 3];
                for i in 0..spp {
                    let x = px as f32 + sample(i, 0, pixel_seed);
                    let y = py as f32 + sample(i, 1, pixel_seed);
                    let (u, v) = square_to_disk(sample(i, 2, pixel_seed), sample(i, 3, pixel_seed));
                    let t = sample(i, 4, pixel_seed);
                    if let Some((radiance, _, _)) = self.trace(x, y, u, v, t) {
                        for c in 0..3 {
                            sum[c] += radiance[c] as f64;
                        }
                    }
                }
                image.pixels[(py * self.width + px) as usize] =
                    sum.map(|s| (s / spp as f64) as f32);
            }
        }
        image
    }
}

/// A small scene with all the method's cases: a sharp static background, a defocused disc in
/// front, a disc moving sideways, and a disc moving towards the camera.
pub fn mixed_scene(width: u32, height: u32) -> Scene {
    let (w, h) = (width as f32, height as f32);
    Scene {
        width,
        height,
        // In focus at depth 5, strongly defocused near the camera.
        coc: CocCoefficients { c0: -20.0, c1: 4.0 },
        layers: vec![
            Layer {
                depth: 5.0,
                motion: [0.0; 3],
                disc: None,
                frequency: 0.9,
                colour: [0.9, 0.8, 0.6],
            },
            Layer {
                depth: 2.0,
                motion: [0.0; 3],
                disc: Some(([0.3 * w, 0.4 * h], 0.18 * h)),
                frequency: 0.5,
                colour: [0.3, 0.6, 1.0],
            },
            Layer {
                depth: 4.0,
                motion: [0.3 * w * 4.0, 0.05 * h * 4.0, 0.0],
                disc: Some(([0.65 * w, 0.3 * h], 0.15 * h)),
                frequency: 0.7,
                colour: [1.0, 0.3, 0.2],
            },
            Layer {
                depth: 3.0,
                motion: [0.0, -0.1 * h * 3.0, -2.0],
                disc: Some(([0.7 * w, 0.75 * h], 0.14 * h)),
                frequency: 0.6,
                colour: [0.4, 1.0, 0.4],
            },
        ],
    }
}
