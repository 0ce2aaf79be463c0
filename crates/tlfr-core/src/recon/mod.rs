//! Reconstruction.
