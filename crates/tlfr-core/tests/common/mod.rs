//! Helpers shared by the integration tests.

pub mod malformed_corpus;
