//! Helpers shared by the command-line tests: run `tlfr`, check its status, name files.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `tlfr` binary under test with `args`.
pub fn tlfr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tlfr"))
        .args(args)
        .output()
        .expect("cannot run tlfr")
}

/// Fails the test, with tlfr's error output, unless `output` is a success.
pub fn assert_success(output: &Output) {
    assert!(
        output.status.success(),
        "tlfr failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `dir/name` as a string argument.
pub fn path(dir: &Path, name: &str) -> String {
    dir.join(name).to_string_lossy().into_owned()
}
