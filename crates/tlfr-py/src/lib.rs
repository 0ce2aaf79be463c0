//! Python bindings of tlfr (the `tlfr._tlfr` extension module).
//!
//! Thin wrappers over `tlfr_core` and `tlfr_render`: sample buffers move between Rust and
//! numpy as whole arrays, and every heavy operation (loading, saving, reconstruction,
//! rendering) runs with the interpreter detached so other Python threads keep running.
//! The Python package `tlfr` re-exports these under clean names and adds the pure-Python
//! parts (metrics with FLIP, the Mitsuba adapter, the evaluation report).

mod arrays;
mod buffer;
mod errors;
mod functions;
mod tiles;

use pyo3::prelude::*;

/// The extension module: `SampleBuffer` and the functions the `tlfr` package wraps.
#[pymodule]
fn _tlfr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<buffer::PySampleBuffer>()?;
    functions::register(m)?;
    tiles::register(m)?;
    Ok(())
}
