//! The sample model: one record per camera sample plus optional named channels.
//!
//! Samples are stored as an array of fixed-size records ([`Sample`]) because every consumer
//! walks them linearly and touches all core fields of a sample together: validation, format
//! conversion, box integration and the reconstruction's pre-processing (which in turn builds
//! its own compact, hierarchy-ordered records). Optional channels (albedo, normal, direct
//! light, ...) are stored beside them as separate arrays, since most buffers lack them and
//! the hot paths never read them.

use crate::camera::Camera;
use serde::{Deserialize, Serialize};

/// One camera sample of the temporal light field.
///
/// docs/INTEGRATION.md is the reference for what each field means, its unit and range, and
/// how a renderer computes it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Sample {
    /// Horizontal pixel coordinate where the sample was taken, sub-pixel offset included.
    pub x: f32,
    /// Vertical pixel coordinate (row 0 at the top).
    pub y: f32,
    /// Horizontal lens coordinate: the lens point is `lens_radius (u, v)`, on the unit disk
    /// (readers accept the square [-1, 1]).
    pub u: f32,
    /// Vertical lens coordinate, along increasing y (see `u`).
    pub v: f32,
    /// Time in [0, 1] over the shutter.
    pub t: f32,
    /// Camera-space depth (Z along the view axis, not the distance along the ray) at time
    /// `t`, positive in front of the camera.
    pub w: f32,
    /// Linear RGB radiance.
    pub radiance: [f32; 3],
    /// Motion over the whole shutter in homogeneous pixel space, `(mv_x, mv_y, mv_w)`:
    /// `(x w, y w, w)` moves by this vector from t = 0 to t = 1.
    pub motion: [f32; 3],
    /// Screen-space gradient of `w` along x (kept and validated; reconstruction does not
    /// use it).
    pub dwdx: f32,
    /// Screen-space gradient of `w` along y (see `dwdx`).
    pub dwdy: f32,
}

impl Sample {
    /// Camera-space depth of the sample's surface point at time `time`.
    #[inline]
    pub fn depth_at(&self, time: f32) -> f32 {
        self.w + (time - self.t) * self.motion[2]
    }

    /// Whether the surface point is behind the camera over the whole shutter, so that the
    /// method drops the sample (w <= 0 at t = 0.5, 0 and 1).
    pub fn is_behind_camera(&self) -> bool {
        [0.5, 0.0, 1.0].iter().all(|&t| self.depth_at(t) <= 0.0)
    }

    /// The pixel `(column, row)` the sample falls in, in a `width` x `height` image (see
    /// [`pixel_of`]).
    #[inline]
    pub fn pixel_in(&self, width: u32, height: u32) -> Option<(u32, u32)> {
        pixel_of(self.x, self.y, width, height)
    }

    /// Whether the sample lies exactly on the far edge of a `width` x `height` image
    /// (`x = width` or `y = height`), where float32 rounding puts positions taken just
    /// inside it; it counts as a sample of the last column or row.
    #[inline]
    pub fn on_far_edge(&self, width: u32, height: u32) -> bool {
        self.x == width as f32 || self.y == height as f32
    }
}

/// The pixel `(column, row)` of position `(x, y)` in a `width` x `height` image, `None`
/// outside it (NaN included). The far edges belong to the last column and row: a renderer
/// writing float32 positions rounds a position just inside the edge onto it.
#[inline]
pub fn pixel_of(x: f32, y: f32, width: u32, height: u32) -> Option<(u32, u32)> {
    let inside = x >= 0.0 && y >= 0.0 && x <= width as f32 && y <= height as f32;
    let (px, py) = (
        (x as u32).min(width.wrapping_sub(1)),
        (y as u32).min(height.wrapping_sub(1)),
    );
    (inside && width > 0 && height > 0).then_some((px, py))
}

/// Images of at most this many pixels (64 x 64) are accepted whatever their number of
/// samples.
pub const FREE_PIXELS: u64 = 1 << 12;

/// Larger images may have at most this many pixels per sample (half a sample per pixel).
/// Reconstruction keeps data for every pixel and reconstructs locations in each, so an
/// image much larger than its samples would cost memory and time out of all proportion to
/// them, and leave most pixels empty: the method needs about a sample per pixel (its gather
/// radius is tabulated from 1 spp up).
pub const MAX_PIXELS_PER_SAMPLE: u64 = 2;

/// Bytes of per-pixel data that reconstruction keeps, about (for messages).
pub const PIXEL_BYTES: u64 = 128;

/// Checks that a `width` x `height` image is in proportion to its `samples` (see
/// [`MAX_PIXELS_PER_SAMPLE`]); the error says what the image would need.
pub fn check_image_size(width: u32, height: u32, samples: u64) -> Result<(), String> {
    let pixels = width as u64 * height as u64;
    let allowed = FREE_PIXELS.max(samples.saturating_mul(MAX_PIXELS_PER_SAMPLE));
    if pixels <= allowed {
        return Ok(());
    }
    Err(format!(
        "{width}x{height} pixels ({} of per-pixel data) for {samples} samples: at most \
         {MAX_PIXELS_PER_SAMPLE} pixels per sample, or {FREE_PIXELS} pixels in all, are accepted",
        human_bytes(pixels.saturating_mul(PIXEL_BYTES))
    ))
}

/// `bytes` in binary units, one decimal.
fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

/// Well-known names of optional channels.
pub mod channel_names {
    /// The v1.3 `z/w` field, unused by the method; kept for exact round trips.
    pub const Z_OVER_W: &str = "z_over_w";
    /// The v1.3 `a` field, unused by the method; kept for exact round trips.
    pub const ALPHA: &str = "alpha";
    /// Surface albedo, 3 components.
    pub const ALBEDO: &str = "albedo";
    /// Shading normal, 3 components.
    pub const NORMAL: &str = "normal";
    /// Unoccluded direct radiance from the area light, 3 components.
    pub const DIRECT: &str = "direct";
    /// Radiance from everything but the area light, 3 components.
    pub const INDIRECT: &str = "indirect";
}

/// An optional per-sample channel of `components` float32 values per sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// Channel name (see [`channel_names`]).
    pub name: String,
    /// Number of float32 values per sample.
    pub components: u32,
    /// `components * sample_count` values, sample-major.
    #[serde(skip)]
    pub data: Vec<f32>,
}

impl Channel {
    /// The values of sample `index`.
    pub fn get(&self, index: usize) -> &[f32] {
        let c = self.components as usize;
        &self.data[index * c..(index + 1) * c]
    }
}

/// A buffer of camera samples with the constants needed to reconstruct from them.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SampleBuffer {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera constants.
    pub camera: Camera,
    /// The samples, in storage order.
    pub samples: Vec<Sample>,
    /// Optional channels, each with one entry per sample.
    pub channels: Vec<Channel>,
}

impl SampleBuffer {
    /// An empty buffer for a `width` x `height` image.
    pub fn new(width: u32, height: u32, camera: Camera) -> Self {
        SampleBuffer {
            width,
            height,
            camera,
            samples: Vec::new(),
            channels: Vec::new(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the buffer holds no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The channel named `name`, if present.
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }

    /// Samples per pixel: `(min, max)` over all pixels, `(0, 0)` for an empty image. Memory
    /// in proportion to the samples, however large the image.
    pub fn spp_range(&self) -> (u32, u32) {
        let pixels = self.width as u64 * self.height as u64;
        if pixels <= self.len() as u64 {
            let counts = self.samples_per_pixel();
            let min = counts.iter().copied().min().unwrap_or(0);
            let max = counts.iter().copied().max().unwrap_or(0);
            return (min, max);
        }
        // More pixels than samples: some pixel is empty; the fullest is found by sorting.
        let mut taken: Vec<u64> = self
            .samples
            .iter()
            .filter_map(|s| self.pixel_index(s))
            .collect();
        taken.sort_unstable();
        let max = taken
            .chunk_by(|a, b| a == b)
            .map(|run| run.len())
            .max()
            .unwrap_or(0);
        (0, max as u32)
    }

    /// Number of samples falling in each pixel, row-major (one entry per pixel: see
    /// [`check_image_size`] before calling this on an untrusted size).
    pub fn samples_per_pixel(&self) -> Vec<u32> {
        let mut counts = vec![0u32; self.width as usize * self.height as usize];
        for s in &self.samples {
            if let Some(i) = self.pixel_index(s) {
                counts[i as usize] += 1;
            }
        }
        counts
    }

    /// Row-major index of the pixel `s` falls in, if it falls in one.
    fn pixel_index(&self, s: &Sample) -> Option<u64> {
        let (px, py) = s.pixel_in(self.width, self.height)?;
        Some(py as u64 * self.width as u64 + px as u64)
    }

    /// Number of samples exactly on the far edge of the image, counted in its last column
    /// or row (see [`Sample::on_far_edge`]).
    pub fn far_edge_count(&self) -> usize {
        let (width, height) = (self.width, self.height);
        self.samples
            .iter()
            .filter(|s| s.on_far_edge(width, height))
            .count()
    }

    /// Checks that the image is in proportion to the samples (see [`check_image_size`]).
    pub fn check_size(&self) -> Result<(), String> {
        check_image_size(self.width, self.height, self.len() as u64)
    }

    /// Number of samples behind the camera over the whole shutter, which reconstruction drops.
    pub fn behind_camera_count(&self) -> usize {
        self.samples.iter().filter(|s| s.is_behind_camera()).count()
    }

    /// Checks every sample; the first problem found is returned as `(index, field, problem)`.
    pub fn find_invalid_sample(&self) -> Option<(usize, &'static str, String)> {
        self.samples.iter().enumerate().find_map(|(i, s)| {
            validate_sample(s, self.width, self.height).map(|(field, problem)| (i, field, problem))
        })
    }
}

/// Checks one sample against the rules every reader enforces: finite values, x and y inside
/// the image (its far edges included, see [`pixel_of`]), u and v in [-1, 1], t in [0, 1].
/// Returns the offending field's v1.3 name and the problem, or `None` when the sample is
/// valid.
pub fn validate_sample(s: &Sample, width: u32, height: u32) -> Option<(&'static str, String)> {
    let fields: [(&'static str, f32); 14] = [
        ("x", s.x),
        ("y", s.y),
        ("u", s.u),
        ("v", s.v),
        ("t", s.t),
        ("w", s.w),
        ("r", s.radiance[0]),
        ("g", s.radiance[1]),
        ("b", s.radiance[2]),
        ("mv_x", s.motion[0]),
        ("mv_y", s.motion[1]),
        ("mv_w", s.motion[2]),
        ("dwdx", s.dwdx),
        ("dwdy", s.dwdy),
    ];
    if let Some((name, value)) = fields.iter().find(|(_, v)| !v.is_finite()) {
        return Some((name, format!("is not finite ({value})")));
    }
    let ranges: [(&'static str, f32, f32, f32); 5] = [
        ("x", s.x, 0.0, width as f32),
        ("y", s.y, 0.0, height as f32),
        ("u", s.u, -1.0, 1.0),
        ("v", s.v, -1.0, 1.0),
        ("t", s.t, 0.0, 1.0),
    ];
    for (name, value, lo, hi) in ranges {
        if !(value >= lo && value <= hi) {
            return Some((name, format!("is {value}, outside [{lo}, {hi}]")));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valid() -> Sample {
        Sample {
            x: 1.5,
            y: 0.25,
            w: 2.0,
            t: 0.5,
            ..Default::default()
        }
    }

    #[test]
    fn valid_sample_passes() {
        assert_eq!(validate_sample(&valid(), 4, 4), None);
    }

    type Mutation = fn(&mut Sample);

    #[test]
    fn each_rule_names_its_field() {
        let cases: [(Mutation, &str); 6] = [
            (|s| s.x = 4.0001, "x"),
            (|s| s.y = -0.1, "y"),
            (|s| s.u = 1.5, "u"),
            (|s| s.v = -1.01, "v"),
            (|s| s.t = 1.2, "t"),
            (|s| s.radiance[1] = f32::NAN, "g"),
        ];
        for (mutate, field) in cases {
            let mut s = valid();
            mutate(&mut s);
            assert_eq!(validate_sample(&s, 4, 4).unwrap().0, field);
        }
    }

    #[test]
    fn the_far_edge_is_the_last_pixel_and_no_further() {
        let mut s = valid();
        s.x = 4.0;
        s.y = 3.0;
        assert_eq!(validate_sample(&s, 4, 3), None);
        assert_eq!(s.pixel_in(4, 3), Some((3, 2)));
        assert!(s.on_far_edge(4, 3));
        s.y = f32::from_bits(3.0f32.to_bits() + 1);
        assert_eq!(validate_sample(&s, 4, 3).unwrap().0, "y");
        assert_eq!(s.pixel_in(4, 3), None);
        assert_eq!(pixel_of(-0.0, 0.5, 4, 3), Some((0, 0)));
        assert_eq!(pixel_of(f32::NAN, 0.5, 4, 3), None);
    }

    #[test]
    fn images_out_of_proportion_to_their_samples_are_refused() {
        assert!(check_image_size(64, 64, 0).is_ok());
        assert!(check_image_size(1280, 720, 1280 * 720 / 2).is_ok());
        assert!(check_image_size(1280, 720, 1280 * 720 / 2 - 1).is_err());
        let err = check_image_size(1 << 20, 1 << 20, 12).unwrap_err();
        assert!(err.contains("1048576x1048576 pixels (128.0 TiB"), "{err}");
        assert!(err.contains("for 12 samples"), "{err}");
    }

    #[test]
    fn spp_range_of_a_sparse_image_needs_no_per_pixel_counts() {
        let mut buffer = SampleBuffer::new(1 << 20, 1 << 20, Camera::default());
        buffer.samples = vec![valid(), valid(), Sample { x: 7.5, ..valid() }];
        assert_eq!(buffer.spp_range(), (0, 2));
        let mut dense = SampleBuffer::new(2, 1, Camera::default());
        dense.samples = vec![
            valid(),
            Sample { x: 0.5, ..valid() },
            Sample { x: 2.0, ..valid() },
        ];
        assert_eq!(dense.spp_range(), (1, 2));
        assert_eq!(dense.far_edge_count(), 1);
    }

    #[test]
    fn behind_camera_needs_all_three_times() {
        let mut s = valid();
        s.w = -1.0;
        s.motion[2] = 0.0;
        assert!(s.is_behind_camera());
        s.motion[2] = 3.0; // depth becomes positive at t = 1
        assert!(!s.is_behind_camera());
    }
}
