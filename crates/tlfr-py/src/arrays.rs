//! Conversions between numpy arrays and tlfr's columns and images.

use numpy::ndarray::Array3;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use tlfr_core::image::Image;

/// Reads `value` (anything numpy accepts) as a C-contiguous float32 array and checks its
/// shape: `(rows,)` when `components` is 1, else `(rows, components)`. `rows = None` accepts
/// any row count. Errors name `field`.
pub fn column(
    py: Python<'_>,
    field: &str,
    value: &Bound<'_, PyAny>,
    rows: Option<usize>,
    components: usize,
) -> PyResult<Vec<f32>> {
    let numpy = py.import("numpy")?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float32")?)?;
    let converted = numpy
        .call_method("ascontiguousarray", (value,), Some(&kwargs))
        .map_err(|e| PyValueError::new_err(format!("field `{field}`: not a float array ({e})")))?;
    let array = converted.cast::<PyArrayDyn<f32>>()?;
    let shape = array.shape().to_vec();
    let expected_ndim = if components == 1 { 1 } else { 2 };
    let rows_ok = rows.is_none_or(|n| shape.first() == Some(&n));
    let shape_ok = shape.len() == expected_ndim
        && rows_ok
        && (components == 1 || shape.get(1) == Some(&components));
    if !shape_ok {
        let want = match (rows, components) {
            (Some(n), 1) => format!("({n},)"),
            (Some(n), c) => format!("({n}, {c})"),
            (None, 1) => "(N,)".to_string(),
            (None, c) => format!("(N, {c})"),
        };
        return Err(PyValueError::new_err(format!(
            "field `{field}`: expected shape {want}, got {shape:?}"
        )));
    }
    Ok(array.readonly().as_slice()?.to_vec())
}

/// A 1-D float32 numpy array.
pub fn vector<'py>(py: Python<'py>, values: Vec<f32>) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_vec(py, values)
}

/// A `(rows, components)` float32 numpy array from sample-major values.
pub fn matrix<'py>(
    py: Python<'py>,
    values: Vec<f32>,
    components: usize,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let rows = values.len() / components.max(1);
    PyArray1::from_vec(py, values).reshape([rows, components])
}

/// An image as a `(height, width, 3)` float32 numpy array.
pub fn image_to_numpy<'py>(py: Python<'py>, image: Image) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let shape = (image.height as usize, image.width as usize, 3);
    let flat: Vec<f32> = image.pixels.into_iter().flatten().collect();
    let array = Array3::from_shape_vec(shape, flat)
        .map_err(|e| PyValueError::new_err(format!("image shape: {e}")))?;
    Ok(array.into_pyarray(py))
}

/// A `(height, width, 3)` array (any float dtype) as an image; errors name `field`.
pub fn numpy_to_image(py: Python<'_>, field: &str, value: &Bound<'_, PyAny>) -> PyResult<Image> {
    let numpy = py.import("numpy")?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float32")?)?;
    let converted = numpy.call_method("ascontiguousarray", (value,), Some(&kwargs))?;
    let array = converted.cast::<PyArrayDyn<f32>>()?;
    let shape = array.shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "`{field}`: expected an (H, W, 3) image, got shape {shape:?}"
        )));
    }
    let readonly = array.readonly();
    let pixels = readonly
        .as_slice()?
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    Ok(Image {
        width: shape[1] as u32,
        height: shape[0] as u32,
        pixels,
    })
}
