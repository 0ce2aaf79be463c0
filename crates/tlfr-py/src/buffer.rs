//! `tlfr.SampleBuffer`: a sample buffer with numpy access to its fields.

use crate::arrays::{column, matrix, vector};
use crate::errors::core_error;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use tlfr_core::format::{native, FormatKind};
use tlfr_core::sample::check_image_size;
use tlfr_core::shadow::ShadowBuffer;
use tlfr_core::{Camera, Channel, CocCoefficients, Sample, SampleBuffer, ThinLens};

/// A buffer of camera samples and the camera constants needed to reconstruct from them, with
/// the shadow light field of the scene's area light when the samples were rendered for
/// soft-shadow (7D) reconstruction.
#[pyclass(name = "SampleBuffer", module = "tlfr", frozen)]
pub struct PySampleBuffer {
    /// The wrapped buffer.
    pub inner: SampleBuffer,
    /// The shadow light field, for buffers of `render(..., shadow_spp=N)` or of a `.tlfr`
    /// file that holds one.
    pub shadow: Option<ShadowBuffer>,
}

/// The 1-component fields of a sample, by their Python names.
const SCALAR_FIELDS: [&str; 8] = ["x", "y", "u", "v", "t", "w", "dwdx", "dwdy"];

fn scalar_field(s: &Sample, name: &str) -> f32 {
    match name {
        "x" => s.x,
        "y" => s.y,
        "u" => s.u,
        "v" => s.v,
        "t" => s.t,
        "w" => s.w,
        "dwdx" => s.dwdx,
        _ => s.dwdy,
    }
}

/// Sample columns read from Python, before they are interleaved into records.
struct Columns {
    scalars: Vec<Vec<f32>>,
    radiance: Vec<f32>,
    motion: Option<Vec<f32>>,
}

impl Columns {
    fn sample(&self, i: usize) -> Sample {
        let s = |k: usize| self.scalars[k][i];
        let triple = |v: &[f32]| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
        Sample {
            x: s(0),
            y: s(1),
            u: s(2),
            v: s(3),
            t: s(4),
            w: s(5),
            dwdx: s(6),
            dwdy: s(7),
            radiance: triple(&self.radiance),
            motion: self.motion.as_deref().map_or([0.0; 3], triple),
        }
    }
}

/// The number of samples that every array of `lengths` (name, rows) holds; the error names
/// the arrays that disagree with the most common length.
fn common_length(lengths: &[(&str, usize)]) -> PyResult<usize> {
    let count = |n: usize| lengths.iter().filter(|(_, m)| *m == n).count();
    let Some(&(_, common)) = lengths.iter().max_by_key(|(_, n)| count(*n)) else {
        return Ok(0);
    };
    let odd: Vec<String> = lengths
        .iter()
        .filter(|(_, n)| *n != common)
        .map(|(name, n)| format!("`{name}` has {n}"))
        .collect();
    if odd.is_empty() {
        return Ok(common);
    }
    Err(PyValueError::new_err(format!(
        "the arrays disagree on the number of samples: {} where the others have {common}",
        odd.join(", ")
    )))
}

fn thin_lens_from_dict(value: &Bound<'_, PyAny>) -> PyResult<ThinLens> {
    let get = |key: &str| -> PyResult<f64> {
        value
            .get_item(key)
            .map_err(|_| PyValueError::new_err(format!("thin_lens: missing key `{key}`")))?
            .extract()
    };
    let lens = ThinLens {
        fov_y: get("fov_y")?,
        focus_distance: get("focus_distance")?,
        lens_radius: get("lens_radius")?,
    };
    let valid = lens.fov_y > 0.0
        && lens.fov_y < std::f64::consts::PI
        && lens.focus_distance > 0.0
        && lens.focus_distance.is_finite()
        && lens.lens_radius >= 0.0
        && lens.lens_radius.is_finite();
    if !valid {
        return Err(PyValueError::new_err(format!(
            "thin_lens: unusable parameters {lens:?} (fov_y in (0, pi) radians, focus_distance > 0, lens_radius >= 0)"
        )));
    }
    Ok(lens)
}

impl PySampleBuffer {
    /// Camera samples alone, without a shadow light field.
    pub fn new(inner: SampleBuffer) -> PySampleBuffer {
        PySampleBuffer {
            inner,
            shadow: None,
        }
    }

    fn scalar_column(&self, name: &str) -> Vec<f32> {
        self.inner
            .samples
            .iter()
            .map(|s| scalar_field(s, name))
            .collect()
    }

    fn triple_column(&self, pick: fn(&Sample) -> [f32; 3]) -> Vec<f32> {
        self.inner.samples.iter().flat_map(pick).collect()
    }
}

#[pymethods]
impl PySampleBuffer {
    /// Builds a buffer from per-sample arrays, validating every sample.
    #[staticmethod]
    #[pyo3(signature = (
        width, height, *, x, y, u, v, t, w, radiance, motion=None, dwdx=None, dwdy=None,
        coc=(0.0, 0.0), thin_lens=None, shutter=(0.0, 1.0), albedo=None, normal=None,
        channels=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        py: Python<'_>,
        width: u32,
        height: u32,
        x: &Bound<'_, PyAny>,
        y: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
        t: &Bound<'_, PyAny>,
        w: &Bound<'_, PyAny>,
        radiance: &Bound<'_, PyAny>,
        motion: Option<&Bound<'_, PyAny>>,
        dwdx: Option<&Bound<'_, PyAny>>,
        dwdy: Option<&Bound<'_, PyAny>>,
        coc: (f64, f64),
        thin_lens: Option<&Bound<'_, PyAny>>,
        shutter: (f64, f64),
        albedo: Option<&Bound<'_, PyAny>>,
        normal: Option<&Bound<'_, PyAny>>,
        channels: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PySampleBuffer> {
        if width == 0 || height == 0 {
            return Err(PyValueError::new_err(format!(
                "image size {width}x{height}: width and height must be positive"
            )));
        }
        if !(coc.0.is_finite() && coc.1.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "coc ({}, {}) is not finite",
                coc.0, coc.1
            )));
        }
        // Every array is read before their lengths are compared, so that a mismatch names
        // the array that disagrees with the others.
        let mut scalars = Vec::new();
        let mut lengths = Vec::new();
        for (name, value) in [("x", x), ("y", y), ("u", u), ("v", v), ("t", t), ("w", w)] {
            let values = column(py, name, value, None, 1)?;
            lengths.push((name, values.len()));
            scalars.push(values);
        }
        let mut optional = Vec::new();
        for (name, value) in [("dwdx", dwdx), ("dwdy", dwdy)] {
            let values = value.map(|v| column(py, name, v, None, 1)).transpose()?;
            if let Some(values) = &values {
                lengths.push((name, values.len()));
            }
            optional.push(values);
        }
        let radiance = column(py, "radiance", radiance, None, 3)?;
        lengths.push(("radiance", radiance.len() / 3));
        let motion = motion
            .map(|m| column(py, "motion", m, None, 3))
            .transpose()?;
        if let Some(motion) = &motion {
            lengths.push(("motion", motion.len() / 3));
        }
        let n = common_length(&lengths)?;
        check_image_size(width, height, n as u64)
            .map_err(|m| PyValueError::new_err(format!("image size {m}")))?;
        scalars.extend(
            optional
                .into_iter()
                .map(|v| v.unwrap_or_else(|| vec![0.0; n])),
        );
        let columns = Columns {
            scalars,
            radiance,
            motion,
        };
        let camera = Camera {
            coc: CocCoefficients {
                c0: coc.0,
                c1: coc.1,
            },
            thin_lens: thin_lens.map(thin_lens_from_dict).transpose()?,
            shutter: [shutter.0, shutter.1],
            ..Camera::default()
        };
        let mut buffer = SampleBuffer::new(width, height, camera);
        buffer.samples = (0..n).map(|i| columns.sample(i)).collect();
        if let Some((index, field, problem)) = buffer.find_invalid_sample() {
            return Err(PyValueError::new_err(format!(
                "sample {index}: field `{field}` {problem}"
            )));
        }
        let mut named: Vec<(String, Bound<'_, PyAny>)> = Vec::new();
        for (name, value) in [("albedo", albedo), ("normal", normal)] {
            if let Some(value) = value {
                named.push((name.to_string(), value.clone()));
            }
        }
        if let Some(channels) = channels {
            for (key, value) in channels.iter() {
                named.push((key.extract()?, value));
            }
        }
        for (name, value) in named {
            if buffer.channel(&name).is_some() {
                return Err(PyValueError::new_err(format!(
                    "channel `{name}` given twice"
                )));
            }
            let shape: Vec<usize> = value
                .getattr("shape")
                .and_then(|s| s.extract())
                .unwrap_or_default();
            let components = if shape.len() == 2 { shape[1] } else { 1 };
            if components == 0 || components > 64 {
                return Err(PyValueError::new_err(format!(
                    "channel `{name}`: {components} components per sample (1 to 64 allowed)"
                )));
            }
            let data = column(py, &name, &value, Some(n), components)?;
            if let Some(index) = data.iter().position(|v| !v.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "sample {}: channel `{name}` is not finite ({})",
                    index / components,
                    data[index]
                )));
            }
            buffer.channels.push(Channel {
                name,
                components: components as u32,
                data,
            });
        }
        Ok(PySampleBuffer::new(buffer))
    }

    /// Writes the buffer in the format its extension names (`.bin`, `.txt`, `.tlfr`).
    /// `index_tile=N` gives a `.tlfr` file a spatial index of `N`-pixel tiles, as
    /// `tlfr convert` writes (its samples stored tile by tile, so that a region is read
    /// without scanning the file, e.g. by `reconstruct_tile`). A buffer with a shadow light
    /// field is written, with it, to a `.tlfr` file only, and without a spatial index.
    #[pyo3(signature = (path, index_tile=None))]
    fn save(&self, py: Python<'_>, path: PathBuf, index_tile: Option<u32>) -> PyResult<()> {
        let buffer = &self.inner;
        if let Some(shadow) = &self.shadow {
            return save_with_shadow(py, buffer, shadow, &path, index_tile);
        }
        match index_tile {
            None => py.detach(|| tlfr_core::format::save(buffer, &path)),
            Some(tile) => {
                if FormatKind::from_path(&path).map_err(core_error)? != FormatKind::Native {
                    return Err(PyValueError::new_err(format!(
                        "{}: only .tlfr files hold a spatial index (index_tile)",
                        path.display()
                    )));
                }
                py.detach(|| native::write_indexed(buffer, &path, tile))
            }
        }
        .map_err(core_error)
    }

    /// Whether the buffer holds a shadow light field (`render(..., shadow_spp=N)`), from
    /// which `reconstruct` makes soft shadows.
    #[getter]
    fn has_shadow_field(&self) -> bool {
        self.shadow.is_some()
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    /// Number of samples.
    #[getter]
    fn len(&self) -> usize {
        self.inner.len()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Circle-of-confusion coefficients `(C0, C1)`: `coc(w) = C0 / w + C1` pixels.
    #[getter]
    fn coc(&self) -> (f64, f64) {
        (self.inner.camera.coc.c0, self.inner.camera.coc.c1)
    }

    /// Thin-lens parameters `{fov_y, focus_distance, lens_radius}` when known, else `None`.
    #[getter]
    fn thin_lens<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(lens) = self.inner.camera.thin_lens else {
            return Ok(None);
        };
        let dict = PyDict::new(py);
        dict.set_item("fov_y", lens.fov_y)?;
        dict.set_item("focus_distance", lens.focus_distance)?;
        dict.set_item("lens_radius", lens.lens_radius)?;
        Ok(Some(dict))
    }

    /// Shutter open and close times.
    #[getter]
    fn shutter(&self) -> (f64, f64) {
        let s = self.inner.camera.shutter;
        (s[0], s[1])
    }

    /// The image inside the rendered area, `(x, y, width, height)`, when the samples overscan
    /// it; `None` when the whole `width` x `height` is the image.
    #[getter]
    fn display_window(&self) -> Option<(u32, u32, u32, u32)> {
        self.inner
            .camera
            .display_window
            .map(|w| (w.x, w.y, w.width, w.height))
    }

    /// Samples per pixel, `(min, max)` over the pixels.
    #[getter]
    fn spp_range(&self) -> (u32, u32) {
        self.inner.spp_range()
    }

    /// Names of the optional channels present.
    #[getter]
    fn channel_names(&self) -> Vec<String> {
        self.inner.channels.iter().map(|c| c.name.clone()).collect()
    }

    /// Sample positions x (pixels), as a float32 array of shape (N,).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("x"))
    }

    /// Sample positions y (pixels).
    #[getter]
    fn y<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("y"))
    }

    /// Lens coordinates u.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("u"))
    }

    /// Lens coordinates v.
    #[getter]
    fn v<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("v"))
    }

    /// Sample times t in [0, 1].
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("t"))
    }

    /// Camera-space depths w.
    #[getter]
    fn w<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("w"))
    }

    /// Depth gradients along x.
    #[getter]
    fn dwdx<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("dwdx"))
    }

    /// Depth gradients along y.
    #[getter]
    fn dwdy<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.scalar_column("dwdy"))
    }

    /// Linear RGB radiance, shape (N, 3).
    #[getter]
    fn radiance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        matrix(py, self.triple_column(|s| s.radiance), 3)
    }

    /// Homogeneous pixel-space motion vectors over the shutter, shape (N, 3).
    #[getter]
    fn motion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        matrix(py, self.triple_column(|s| s.motion), 3)
    }

    /// The channel named `name` as an (N, components) array, or `None` when absent.
    fn channel<'py>(
        &self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        self.inner
            .channel(name)
            .map(|c| matrix(py, c.data.clone(), c.components as usize))
            .transpose()
    }

    /// Every field and channel as a dict of numpy arrays.
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        for name in SCALAR_FIELDS {
            dict.set_item(name, vector(py, self.scalar_column(name)))?;
        }
        dict.set_item("radiance", self.radiance(py)?)?;
        dict.set_item("motion", self.motion(py)?)?;
        for c in &self.inner.channels {
            dict.set_item(&c.name, matrix(py, c.data.clone(), c.components as usize)?)?;
        }
        Ok(dict)
    }

    fn __repr__(&self) -> String {
        let (lo, hi) = self.inner.spp_range();
        let coc = self.inner.camera.coc;
        let shadow = match &self.shadow {
            Some(field) => format!(
                ", shadow field {}x{} with {} rays",
                field.samples.width,
                field.samples.height,
                field.samples.len()
            ),
            None => String::new(),
        };
        format!(
            "SampleBuffer({}x{}, {} samples, spp {lo}..{hi}, coc=({}, {}){shadow})",
            self.inner.width,
            self.inner.height,
            self.inner.len(),
            coc.c0,
            coc.c1
        )
    }
}

/// Writes camera samples and their shadow light field to the `.tlfr` file `path`; other
/// formats, and a spatial index, cannot hold the field, and are refused rather than losing it.
fn save_with_shadow(
    py: Python<'_>,
    buffer: &SampleBuffer,
    shadow: &ShadowBuffer,
    path: &std::path::Path,
    index_tile: Option<u32>,
) -> PyResult<()> {
    if FormatKind::from_path(path).map_err(core_error)? != FormatKind::Native {
        return Err(PyValueError::new_err(format!(
            "{}: only .tlfr files hold the buffer's shadow light field",
            path.display()
        )));
    }
    if index_tile.is_some() {
        return Err(PyValueError::new_err(format!(
            "{}: a .tlfr file with a shadow light field has no spatial index (index_tile)",
            path.display()
        )));
    }
    py.detach(|| native::write_with_shadow(buffer, Some(shadow), path))
        .map_err(core_error)
}
