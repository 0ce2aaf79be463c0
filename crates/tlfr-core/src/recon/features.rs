//! Auxiliary features: each pixel's albedo, shading normal and depth, reconstructed with the
//! visibility of its colour.
//!
//! A denoiser that takes feature images expects them to show what the colour shows: the same
//! surfaces, with the same defocus and motion blur. Averaged from each pixel's own samples
//! they are as noisy as the samples are sparse. Here every location of a pixel finds its
//! covering surface as the colour's reconstruction does
//! ([`Reconstructor::cover_location`]) and filters the samples' albedo, normal and depth over
//! that surface with the colour's weights ([`Reconstructor::filter_payload`]). A pixel's
//! feature is the mean over its locations (never combined with box integration); its normal
//! is that mean made unit length. On request the same locations also measure the shading
//! noise the colour keeps ([`super::shading_noise`]).

use super::location::Scratch;
use super::shading_noise::{shading_noise, NoisePayloads, NoiseSum, ShadingNoise};
use super::shadow::with_radiance;
use super::{validate_options, Payload, ReconstructOptions, Reconstructor};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::sample::channel_names::{ALBEDO, NORMAL};
use crate::sample::SampleBuffer;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The feature images of a reconstruction, each of the reconstructed window's size.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    /// Albedo, when the samples carry an `albedo` channel.
    pub albedo: Option<Image>,
    /// Unit shading normal (zero where the samples' normals are), when the samples carry a
    /// `normal` channel.
    pub normal: Option<Image>,
    /// Camera-space depth `w` of the samples, the same in the three channels (0 where no
    /// sample lies within the largest gather radius).
    pub depth: Image,
    /// The shading noise of the samples and of the colour ([`super::shading_noise`]), when
    /// asked for and the samples carry an `albedo` channel.
    pub shading_noise: Option<ShadingNoise>,
}

/// A sample buffer prepared for the reconstruction of its colour and its features.
pub struct FeatureReconstructor {
    colour: Reconstructor,
    albedo: Option<Payload>,
    normal: Option<Payload>,
    depth: Payload,
    noise: Option<NoisePayloads>,
}

/// What one location or one pixel adds up: albedo, normal, depth, shading noise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct FeatureSum {
    albedo: [f64; 3],
    normal: [f64; 3],
    depth: f64,
    noise: NoiseSum,
}

impl FeatureReconstructor {
    /// Pre-processes `buffer`'s samples and builds their hierarchy, as
    /// [`Reconstructor::new`], and prepares their `albedo` and `normal` channels (where
    /// present) and depths for filtering over the same surfaces.
    pub fn new(buffer: &SampleBuffer) -> Result<FeatureReconstructor> {
        FeatureReconstructor::build(buffer, false)
    }

    /// As [`FeatureReconstructor::new`], and prepares the measure of the colour's shading
    /// noise too (where the samples carry an `albedo` channel).
    pub fn with_shading_noise(buffer: &SampleBuffer) -> Result<FeatureReconstructor> {
        FeatureReconstructor::build(buffer, true)
    }

    fn build(buffer: &SampleBuffer, measure_noise: bool) -> Result<FeatureReconstructor> {
        let albedo = feature_channel(buffer, ALBEDO)?;
        let normal = feature_channel(buffer, NORMAL)?;
        let (colour, order) = Reconstructor::new_with_order(buffer)?;
        let payload = |values: &[f32]| colour.payload(&order, &with_radiance(buffer, values, None));
        let depths: Vec<f32> = buffer.samples.iter().flat_map(|s| [s.w; 3]).collect();
        let noise = match albedo {
            Some(albedo) if measure_noise => {
                Some(NoisePayloads::new(&colour, &order, buffer, albedo)?)
            }
            _ => None,
        };
        Ok(FeatureReconstructor {
            albedo: albedo.map(payload).transpose()?,
            normal: normal.map(payload).transpose()?,
            depth: payload(&depths)?,
            noise,
            colour,
        })
    }

    /// The reconstructor of the buffer's colour, whose surfaces the features are filtered
    /// over: its image and [`FeatureReconstructor::reconstruct`]'s features see the same
    /// surfaces at the same locations.
    pub fn colour(&self) -> &Reconstructor {
        &self.colour
    }

    /// Reconstructs the features of the colour's window: the mean over `options.rps`
    /// locations per pixel (the colour's locations for the same options), in parallel over
    /// rows on the current rayon pool; `progress(done, total)` counts rows. `blend_with_box`
    /// is ignored: features are never combined with box integration.
    pub fn reconstruct(
        &self,
        options: &ReconstructOptions,
        progress: &(dyn Fn(u64, u64) + Sync),
    ) -> Result<Features> {
        validate_options(options)?;
        let window = self.colour.window();
        let pattern = options.pattern();
        let done = AtomicU64::new(0);
        let total = window.height as u64;
        let rows: Vec<Vec<FeatureSum>> = (window.y..window.y + window.height)
            .into_par_iter()
            .map_init(Scratch::default, |scratch, y| {
                let row = (window.x..window.x + window.width)
                    .map(|x| {
                        let mut sum = FeatureSum::default();
                        pattern.locations(&pattern.pixel(x, y), |q| {
                            sum.add(&self.location(&q, scratch));
                        });
                        sum
                    })
                    .collect();
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                row
            })
            .collect();
        let sums: Vec<FeatureSum> = rows.into_iter().flatten().collect();
        Ok(self.images(&sums, options.rps, window.width, window.height))
    }

    /// The features at location `q`: filtered over its covering surface, zero where no
    /// sample lies within the largest radius (as the colour is black there).
    fn location(&self, q: &super::gather::Location, scratch: &mut Scratch) -> FeatureSum {
        let Some(covering) = self.colour.cover_location(q, scratch) else {
            return FeatureSum::default();
        };
        let filter = |payload: &Payload| {
            let value = self.colour.filter_payload(payload, &covering, q, scratch);
            value.map(f64::from)
        };
        let albedo = self.albedo.as_ref().map_or([0.0; 3], filter);
        FeatureSum {
            albedo,
            normal: self.normal.as_ref().map_or([0.0; 3], filter),
            depth: filter(&self.depth)[0],
            noise: self.noise.as_ref().map_or_else(NoiseSum::default, |noise| {
                noise.location(&self.colour, &covering, q, scratch, albedo)
            }),
        }
    }

    /// The feature images from each pixel's sum over `rps` locations (row-major).
    fn images(&self, sums: &[FeatureSum], rps: u32, width: u32, height: u32) -> Features {
        let n = rps as f64;
        let image = |value: &dyn Fn(&FeatureSum) -> [f32; 3]| {
            let mut image = Image::new(width, height);
            for (pixel, sum) in image.pixels.iter_mut().zip(sums) {
                *pixel = value(sum);
            }
            super::ensure_finite(&mut image);
            image
        };
        let albedo = self
            .albedo
            .as_ref()
            .map(|_| image(&|s| s.albedo.map(|c| (c / n) as f32)));
        let shading_noise = (albedo.as_ref())
            .filter(|_| self.noise.is_some())
            .map(|albedo| {
                let noise_sums: Vec<NoiseSum> = sums.iter().map(|s| s.noise).collect();
                shading_noise(&noise_sums, albedo, rps)
            });
        Features {
            albedo,
            normal: self.normal.as_ref().map(|_| image(&|s| unit(s.normal))),
            depth: image(&|s| [(s.depth / n) as f32; 3]),
            shading_noise,
        }
    }
}

impl FeatureSum {
    fn add(&mut self, other: &FeatureSum) {
        for c in 0..3 {
            self.albedo[c] += other.albedo[c];
            self.normal[c] += other.normal[c];
        }
        self.depth += other.depth;
        self.noise.add(&other.noise);
    }
}

/// `v` scaled to unit length; zero when `v` is zero (or not finite).
fn unit(v: [f64; 3]) -> [f32; 3] {
    let length = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if length > 0.0 && length.is_finite() {
        v.map(|c| (c / length) as f32)
    } else {
        [0.0; 3]
    }
}

/// The values of `buffer`'s 3-component channel `name`, `None` when the buffer has no such
/// channel; an error naming the channel when it has another shape or a non-finite value.
fn feature_channel<'a>(buffer: &'a SampleBuffer, name: &str) -> Result<Option<&'a [f32]>> {
    let Some(channel) = buffer.channel(name) else {
        return Ok(None);
    };
    if channel.components != 3 || channel.data.len() != 3 * buffer.len() {
        return Err(Error::Invalid(format!(
            "channel `{name}` has {} components and {} values for {} samples; features need \
             3 components per sample",
            channel.components,
            channel.data.len(),
            buffer.len()
        )));
    }
    if let Some(i) = channel.data.iter().position(|v| !v.is_finite()) {
        return Err(Error::Invalid(format!(
            "sample {}: channel `{name}` is not finite ({})",
            i / 3,
            channel.data[i]
        )));
    }
    Ok(Some(&channel.data))
}

/// Reconstructs `buffer`'s features (see [`FeatureReconstructor::reconstruct`]).
pub fn reconstruct_features(
    buffer: &SampleBuffer,
    options: &ReconstructOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Features> {
    validate_options(options)?;
    FeatureReconstructor::new(buffer)?.reconstruct(options, progress)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, CocCoefficients};
    use crate::sample::{Channel, Sample};
    use crate::sampling::{hash_words, sample, square_to_disk};

    const SIZE: u32 = 24;

    /// A defocused disc (depth 2, normal +x) over a sharp plane (depth 5, normal +z), 4
    /// samples per pixel: the disc's albedo 0.2, the plane's a stripe pattern; radiance is
    /// the albedo when `radiance_is_albedo`, else a constant, so that only the features carry
    /// the scene's layout.
    fn disc_over_plane(radiance_is_albedo: bool) -> SampleBuffer {
        let coc = CocCoefficients { c0: -20.0, c1: 4.0 };
        let camera = Camera {
            coc,
            ..Default::default()
        };
        let mut buffer = SampleBuffer::new(SIZE, SIZE, camera);
        let (mut albedo, mut normal) = (Vec::new(), Vec::new());
        for py in 0..SIZE {
            for px in 0..SIZE {
                let seed = hash_words(&[px, py, 3]);
                for i in 0..4 {
                    let x = px as f32 + sample(i, 0, seed);
                    let y = py as f32 + sample(i, 1, seed);
                    let (u, v) = square_to_disk(sample(i, 2, seed), sample(i, 3, seed));
                    // The disc's pinhole position through this lens point.
                    let (dx, dy) = (x - coc.coc(2.0) * u, y - coc.coc(2.0) * v);
                    let centre = 0.5 * SIZE as f32;
                    let on_disc = (dx - centre).powi(2) + (dy - centre).powi(2) < 81.0;
                    let (w, a, n) = if on_disc {
                        (2.0, [0.2; 3], [1.0, 0.0, 0.0])
                    } else {
                        let stripe = if (x / 3.0) as u32 % 2 == 0 { 0.9 } else { 0.4 };
                        (5.0, [stripe, 0.5, 0.1], [0.0, 0.0, 1.0])
                    };
                    buffer.samples.push(Sample {
                        x,
                        y,
                        u,
                        v,
                        t: sample(i, 4, seed),
                        w,
                        radiance: if radiance_is_albedo { a } else { [1.0; 3] },
                        ..Default::default()
                    });
                    albedo.extend(a);
                    normal.extend(n);
                }
            }
        }
        for (name, data) in [(ALBEDO, albedo), (NORMAL, normal)] {
            buffer.channels.push(Channel {
                name: name.to_string(),
                components: 3,
                data,
            });
        }
        buffer
    }

    /// The features are the means of the locations: the colour too, without the blend with
    /// box or the lens integral.
    fn options(rps: u32) -> ReconstructOptions {
        ReconstructOptions {
            rps,
            blend_with_box: false,
            lens_integral: false,
            ..Default::default()
        }
    }

    #[test]
    fn albedo_equal_to_the_radiance_reconstructs_as_the_colour_does() {
        let buffer = disc_over_plane(true);
        let features = FeatureReconstructor::new(&buffer).unwrap();
        let colour = features.colour().reconstruct(&options(16), &|_, _| {});
        let albedo = features
            .reconstruct(&options(16), &|_, _| {})
            .unwrap()
            .albedo;
        let (colour, albedo) = (colour.unwrap().0, albedo.unwrap());
        let largest = colour
            .pixels
            .iter()
            .zip(&albedo.pixels)
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
            .fold(0.0f32, f32::max);
        // Summed in another precision, otherwise the same values.
        assert!(largest < 1e-5, "largest difference {largest}");
    }

    #[test]
    fn features_follow_the_surfaces_not_the_radiance() {
        let features = reconstruct_features(&disc_over_plane(false), &options(32), &|_, _| {});
        let features = features.unwrap();
        let (albedo, normal) = (features.albedo.unwrap(), features.normal.unwrap());
        let centre = SIZE / 2;
        // Inside the disc, far from its edge: its albedo, normal and depth alone.
        assert!((albedo.get(centre, centre)[0] - 0.2).abs() < 1e-5);
        assert_eq!(normal.get(centre, centre), [1.0, 0.0, 0.0]);
        assert!((features.depth.get(centre, centre)[0] - 2.0).abs() < 1e-5);
        // A corner sees the plane only.
        assert_eq!(normal.get(0, 0), [0.0, 0.0, 1.0]);
        assert!((features.depth.get(0, 0)[0] - 5.0).abs() < 1e-5);
        // Across the disc's blurred edge the normals mix, and stay unit length.
        let mixed = (0..SIZE)
            .map(|x| normal.get(x, centre))
            .filter(|n| n[0] > 0.05 && n[2] > 0.05)
            .collect::<Vec<_>>();
        assert!(!mixed.is_empty());
        for n in mixed {
            let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((length - 1.0).abs() < 1e-5, "{n:?}");
        }
    }

    #[test]
    fn texture_is_not_shading_noise() {
        let largest = |radiance_is_albedo| {
            let buffer = disc_over_plane(radiance_is_albedo);
            let features = FeatureReconstructor::with_shading_noise(&buffer).unwrap();
            let noise = features.reconstruct(&options(16), &|_, _| {}).unwrap();
            let noise = noise.shading_noise.unwrap();
            let pixels = noise.colour.pixels.iter().chain(&noise.locations.pixels);
            pixels.flatten().fold(0.0f32, |a, &b| a.max(b))
        };
        // Colour equal to the albedo: the shading is 1 everywhere, however textured and
        // defocused. Even colour over the disc's and the plane's albedos: the shading differs
        // across the disc's defocused edge, and the locations there disagree.
        let (textured, shaded) = (largest(true), largest(false));
        assert!(textured < 1e-9, "{textured}");
        assert!(shaded > 1e-4, "{shaded}");
    }

    #[test]
    fn features_do_not_depend_on_the_thread_count() {
        let buffer = disc_over_plane(false);
        let on = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| reconstruct_features(&buffer, &options(8), &|_, _| {}).unwrap())
        };
        assert_eq!(on(1), on(3));
    }

    #[test]
    fn missing_channels_leave_only_the_depth() {
        let mut buffer = disc_over_plane(false);
        buffer.channels.clear();
        let features = reconstruct_features(&buffer, &options(4), &|_, _| {}).unwrap();
        assert_eq!((features.albedo, features.normal), (None, None));
        assert!(features.depth.pixels.iter().all(|d| d[0] >= 2.0 - 1e-4));
    }

    #[test]
    fn malformed_channels_are_refused_by_name() {
        let mut short = disc_over_plane(false);
        short.channels[1].data.pop();
        let mut non_finite = disc_over_plane(false);
        non_finite.channels[0].data[7] = f32::NAN;
        for (buffer, expected) in [
            (short, "channel `normal` has 3 components and"),
            (non_finite, "sample 2: channel `albedo` is not finite"),
        ] {
            let error = FeatureReconstructor::new(&buffer)
                .err()
                .unwrap()
                .to_string();
            assert!(error.contains(expected), "{error}");
        }
    }
}
