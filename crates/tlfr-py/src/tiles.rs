//! Tile-by-tile reconstruction of `.tlfr` files in pieces that may run in other processes:
//! `plan_tiles` once, `reconstruct_tile` for each tile (anywhere the file can be read),
//! `assemble_tiles` on the parts. Plans and parts pickle (a plan as JSON, a part as its
//! compact byte encoding), so they travel between the processes of a cluster.

use crate::arrays::image_to_numpy;
use crate::errors::core_error;
use crate::functions::{on_pool, stats_dict, Options};
use numpy::PyArray3;
use pyo3::exceptions::{PyIndexError, PyRuntimeWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use std::ffi::CString;
use std::path::PathBuf;
use tlfr_core::out_of_core::{self, TilePart, TilePlan};
use tlfr_core::PixelWindow;

/// Adds the classes and functions to the extension module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTilePlan>()?;
    m.add_class::<PyTilePart>()?;
    m.add_function(wrap_pyfunction!(plan_tiles, m)?)?;
    m.add_function(wrap_pyfunction!(check_tile_options, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct_tile, m)?)?;
    m.add_function(wrap_pyfunction!(assemble_tiles, m)?)?;
    Ok(())
}

/// A window as the tuple `(x, y, width, height)`.
type Window = (u32, u32, u32, u32);

fn window_tuple(w: PixelWindow) -> Window {
    (w.x, w.y, w.width, w.height)
}

fn pixel_window((x, y, width, height): Window) -> PixelWindow {
    PixelWindow {
        x,
        y,
        width,
        height,
    }
}

/// What the tile-by-tile reconstruction of one `.tlfr` file needs from the whole file (its
/// samples per pixel, the grouping of every block, the guard band read around each tile),
/// and its tiles. Pickles as JSON.
#[pyclass(name = "TilePlan", module = "tlfr", frozen)]
pub struct PyTilePlan {
    inner: TilePlan,
}

#[pymethods]
impl PyTilePlan {
    /// The plan as JSON text.
    fn to_json(&self) -> String {
        serde_json::to_string(&self.inner).expect("a plan serialises")
    }

    /// The plan `to_json` wrote; a `ValueError` when the text is not one.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<PyTilePlan> {
        let inner = serde_json::from_str(text)
            .map_err(|e| PyValueError::new_err(format!("not a tile plan: {e}")))?;
        Ok(PyTilePlan { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let rebuild = slf.get_type().getattr("from_json")?;
        (rebuild, (slf.get().to_json(),)).into_pyobject(slf.py())
    }

    /// Image width of the samples, in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }

    /// Image height of the samples, in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    /// The pixels reconstructed, `(x, y, width, height)`: the display window or the image.
    #[getter]
    fn window(&self) -> Window {
        window_tuple(self.inner.window)
    }

    /// Pixels per side of a tile.
    #[getter]
    fn tile_size(&self) -> u32 {
        self.inner.tile_size
    }

    /// The widest guard band read around any tile, in pixels.
    #[getter]
    fn guard(&self) -> u32 {
        self.inner.guard
    }

    /// The pixels whose samples the tile `(x, y, width, height)` (one of `tiles`) reads, as
    /// `(x, y, width, height)`: the tile and as far around it as the blur near it reaches.
    fn region(&self, tile: Window) -> Window {
        window_tuple(self.inner.region(pixel_window(tile)))
    }

    /// The whole file's samples per pixel, as reconstruction assumes it.
    #[getter]
    fn nominal_spp(&self) -> u32 {
        self.inner.nominal_spp
    }

    /// Samples in the file.
    #[getter]
    fn sample_count(&self) -> u64 {
        self.inner.sample_count
    }

    /// Seconds the pass over the file took.
    #[getter]
    fn plan_seconds(&self) -> f64 {
        self.inner.plan_seconds
    }

    /// The tiles, row-major, each `(x, y, width, height)`.
    #[getter]
    fn tiles(&self) -> Vec<Window> {
        self.inner.tiles().into_iter().map(window_tuple).collect()
    }

    /// About how many bytes of memory reconstructing one tile takes.
    #[getter]
    fn tile_bytes(&self) -> u64 {
        self.inner.tile_bytes(self.inner.tile_size)
    }

    /// The number of tiles.
    fn __len__(&self) -> usize {
        self.inner.tiles().len()
    }

    fn __repr__(&self) -> String {
        let (_, _, w, h) = window_tuple(self.inner.window);
        format!(
            "TilePlan({w}x{h}, {} tiles of {} px, guard band up to {} px)",
            self.inner.tiles().len(),
            self.inner.tile_size,
            self.inner.guard
        )
    }
}

/// One reconstructed tile: each pixel's estimate and box moment, the samples read, the
/// stats of its reconstruction. Pickles as a compact byte encoding (32 bytes a pixel).
#[pyclass(name = "TilePart", module = "tlfr", frozen)]
pub struct PyTilePart {
    inner: TilePart,
}

#[pymethods]
impl PyTilePart {
    /// The part as bytes (`TLFRPART`, a JSON header, fifteen little-endian float32 a pixel).
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_bytes())
    }

    /// The part `to_bytes` encoded; a `ValueError` when the bytes are not one.
    #[staticmethod]
    fn from_bytes(bytes: &[u8]) -> PyResult<PyTilePart> {
        let inner = TilePart::from_bytes(bytes).map_err(core_error)?;
        Ok(PyTilePart { inner })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let rebuild = slf.get_type().getattr("from_bytes")?;
        (rebuild, (slf.get().to_bytes(py),)).into_pyobject(py)
    }

    /// The tile, `(x, y, width, height)`.
    #[getter]
    fn tile(&self) -> Window {
        window_tuple(self.inner.tile)
    }

    /// Samples read for the tile: its own and its guard band's.
    #[getter]
    fn samples_read(&self) -> u64 {
        self.inner.samples_read
    }

    /// What the tile's reconstruction did, as `reconstruct(..., stats=True)` reports it.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, &self.inner.stats)
    }

    fn __repr__(&self) -> String {
        let t = self.inner.tile;
        format!(
            "TilePart({}x{} at ({}, {}), {} samples read)",
            t.width, t.height, t.x, t.y, self.inner.samples_read
        )
    }
}

/// Plans the tile-by-tile reconstruction of the `.tlfr` file at `path` in tiles of `tile`
/// pixels (a multiple of 16): one pass over its samples in bounded memory.
#[pyfunction]
#[pyo3(signature = (path, tile=512))]
fn plan_tiles(py: Python<'_>, path: PathBuf, tile: u32) -> PyResult<PyTilePlan> {
    let inner = py
        .detach(|| TilePlan::new(&path, tile))
        .map_err(core_error)?;
    Ok(PyTilePlan { inner })
}

/// Checks that the options of `reconstruct` can be honoured tile by tile: a `ValueError`
/// says why not (method `box` or `tent`, refocusing, a device other than the CPU).
#[pyfunction]
#[pyo3(signature = (
    rps=128, method="tlfr", threads=None, focus_distance=None, aperture=None, seed=0,
    box_blend=true, tent_radius=tlfr_core::tent_filter::DEFAULT_RADIUS, device="cpu"
))]
#[allow(clippy::too_many_arguments)]
fn check_tile_options(
    rps: u32,
    method: &str,
    threads: Option<usize>,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
    seed: u32,
    box_blend: bool,
    tent_radius: f32,
    device: &str,
) -> PyResult<()> {
    Options::parse(
        rps,
        method,
        threads,
        focus_distance,
        aperture,
        seed,
        box_blend,
        tent_radius,
        device,
    )?
    .tiled()
    .map(|_| ())
}

/// The tile `tile` names: an index into `plan.tiles`, or a window `(x, y, width, height)`.
fn chosen_tile(plan: &TilePlan, tile: &Bound<'_, PyAny>) -> PyResult<PixelWindow> {
    if let Ok(index) = tile.extract::<usize>() {
        let tiles = plan.tiles();
        return tiles.get(index).copied().ok_or_else(|| {
            PyIndexError::new_err(format!(
                "tile index {index} out of range: the plan has {} tiles",
                tiles.len()
            ))
        });
    }
    let window: Window = tile.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "tile must be an index into plan.tiles or a window (x, y, width, height), got {tile}"
        ))
    })?;
    Ok(pixel_window(window))
}

/// Reconstructs one tile of the `.tlfr` file at `path` with `plan` (from `plan_tiles` on the
/// same file), reading only the samples of the tile and its guard band through the file's
/// spatial index. `tile` is an index into `plan.tiles` or one of its windows; the options
/// are `reconstruct`'s (those that cannot be honoured tile by tile raise `ValueError`).
#[pyfunction]
#[pyo3(signature = (
    path, plan, tile, rps=128, method="tlfr", threads=None, focus_distance=None, aperture=None,
    seed=0, box_blend=true, tent_radius=tlfr_core::tent_filter::DEFAULT_RADIUS, device="cpu"
))]
#[allow(clippy::too_many_arguments)]
fn reconstruct_tile(
    py: Python<'_>,
    path: PathBuf,
    plan: &PyTilePlan,
    tile: &Bound<'_, PyAny>,
    rps: u32,
    method: &str,
    threads: Option<usize>,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
    seed: u32,
    box_blend: bool,
    tent_radius: f32,
    device: &str,
) -> PyResult<PyTilePart> {
    let options = Options::parse(
        rps,
        method,
        threads,
        focus_distance,
        aperture,
        seed,
        box_blend,
        tent_radius,
        device,
    )?
    .tiled()?;
    let plan = &plan.inner;
    let window = chosen_tile(plan, tile)?;
    let inner = py
        .detach(|| {
            on_pool(threads, || {
                out_of_core::reconstruct_tile(&path, plan, window, &options)
            })
        })?
        .map_err(core_error)?;
    Ok(PyTilePart { inner })
}

/// The image of `plan`'s window, a `(height, width, 3)` float32 array, from its parts: every
/// tile's once, in any order, reconstructed with the same options as given here. Bit for bit
/// the image `reconstruct` gives of the whole file.
#[pyfunction]
#[pyo3(signature = (
    plan, parts, rps=128, method="tlfr", threads=None, focus_distance=None, aperture=None,
    seed=0, box_blend=true, tent_radius=tlfr_core::tent_filter::DEFAULT_RADIUS, device="cpu"
))]
#[allow(clippy::too_many_arguments)]
fn assemble_tiles<'py>(
    py: Python<'py>,
    plan: &PyTilePlan,
    parts: Vec<Bound<'py, PyTilePart>>,
    rps: u32,
    method: &str,
    threads: Option<usize>,
    focus_distance: Option<f64>,
    aperture: Option<f64>,
    seed: u32,
    box_blend: bool,
    tent_radius: f32,
    device: &str,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let options = Options::parse(
        rps,
        method,
        threads,
        focus_distance,
        aperture,
        seed,
        box_blend,
        tent_radius,
        device,
    )?
    .tiled()?;
    let plan = &plan.inner;
    let parts: Vec<&TilePart> = parts.iter().map(|p| &p.get().inner).collect();
    let (image, nan_pixels) = py
        .detach(|| on_pool(threads, || out_of_core::assemble(plan, &parts, &options)))?
        .map_err(core_error)?;
    if nan_pixels > 0 {
        let message = format!("{nan_pixels} pixels came out not a number and were made black");
        PyErr::warn(
            py,
            &py.get_type::<PyRuntimeWarning>(),
            &CString::new(message)?,
            1,
        )?;
    }
    image_to_numpy(py, image)
}
