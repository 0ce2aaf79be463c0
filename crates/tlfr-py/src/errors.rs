//! Mapping of tlfr errors onto Python exceptions.

use pyo3::exceptions::{PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyValueError};
use pyo3::PyErr;
use tlfr_render::RenderError;

/// A core error as the matching Python exception: missing files raise `FileNotFoundError`,
/// directories `IsADirectoryError`, other I/O failures `OSError`, malformed files and bad
/// values `ValueError`.
pub fn core_error(error: tlfr_core::Error) -> PyErr {
    match &error {
        tlfr_core::Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(error.to_string())
        }
        tlfr_core::Error::Io { source, .. }
            if source.kind() == std::io::ErrorKind::IsADirectory =>
        {
            PyIsADirectoryError::new_err(error.to_string())
        }
        tlfr_core::Error::Io { .. } => PyOSError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}

/// A GPU back end error: invalid input or options raise `ValueError`, a missing or failing
/// device `RuntimeError`.
pub fn gpu_error(error: tlfr_gpu::GpuError) -> PyErr {
    match error {
        tlfr_gpu::GpuError::Core(inner) => core_error(inner),
        other => pyo3::exceptions::PyRuntimeError::new_err(other.to_string()),
    }
}

/// A renderer error as the matching Python exception.
pub fn render_error(error: RenderError) -> PyErr {
    match error {
        RenderError::Core(inner) => core_error(inner),
        RenderError::Io { .. } => PyOSError::new_err(error.to_string()),
        _ => PyValueError::new_err(error.to_string()),
    }
}
