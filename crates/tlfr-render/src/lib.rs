//! Built-in distribution ray tracer.
