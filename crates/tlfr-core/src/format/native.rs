//! The native `.tlfr` format.
