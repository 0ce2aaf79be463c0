//! The authors' v1.3 interchange format.
