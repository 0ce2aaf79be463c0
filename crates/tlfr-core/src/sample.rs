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

    /// The pixel `(column, row)` the sample falls in.
    #[inline]
    pub fn pixel(&self) -> (u32, u32) {
        (self.x as u32, self.y as u32)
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

    /// Samples per pixel: `(min, max)` over all pixels, `(0, 0)` for an empty image.
    pub fn spp_range(&self) -> (u32, u32) {
        let counts = self.samples_per_pixel();
        let min = counts.iter().copied().min().unwrap_or(0);
        let max = counts.iter().copied().max().unwrap_or(0);
        (min, max)
    }

    /// Number of samples falling in each pixel, row-major.
    pub fn samples_per_pixel(&self) -> Vec<u32> {
        let mut counts = vec![0u32; self.width as usize * self.height as usize];
        for s in &self.samples {
            let (px, py) = s.pixel();
            if px < self.width && py < self.height {
                counts[py as usize * self.width as usize + px as usize] += 1;
            }
        }
        counts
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
/// the image, u and v in [-1, 1] (the square around the unit lens disk), t in [0, 1]. Returns the offending field's v1.3 name and the
/// problem, or `None` when the sample is valid.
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
        let inside = if name == "x" || name == "y" {
            value >= lo && value < hi
        } else {
            value >= lo && value <= hi
        };
        if !inside {
            let bracket = if name == "x" || name == "y" { ")" } else { "]" };
            return Some((name, format!("is {value}, outside [{lo}, {hi}{bracket}")));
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
            (|s| s.x = 4.0, "x"),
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
    fn behind_camera_needs_all_three_times() {
        let mut s = valid();
        s.w = -1.0;
        s.motion[2] = 0.0;
        assert!(s.is_behind_camera());
        s.motion[2] = 3.0; // depth becomes positive at t = 1
        assert!(!s.is_behind_camera());
    }
}
