//! Images: EXR, PFM and PNG.
