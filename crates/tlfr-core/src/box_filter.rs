//! Box integration.
