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

/// What `output` printed on stderr.
pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// What `output` printed on stdout.
pub fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Fails the test, with tlfr's status and error output, unless `output` is a success.
pub fn assert_success(output: &Output) {
    assert!(
        output.status.success(),
        "tlfr failed: {:?}\n{}",
        output.status,
        stderr(output)
    );
}

/// Checks a clean failure: exit status 1, an `error:` line naming `fragment`, no panic.
pub fn assert_clean_error(output: &Output, fragment: &str) {
    let err = stderr(output);
    assert_eq!(output.status.code(), Some(1), "stderr: {err}");
    assert!(err.starts_with("error: "), "stderr: {err}");
    assert!(!err.contains("panicked"), "stderr: {err}");
    assert!(err.contains(fragment), "`{fragment}` not in stderr: {err}");
}

/// `path` as a string argument.
pub fn path_str(path: &Path) -> &str {
    path.to_str().expect("temporary paths are UTF-8")
}

/// `dir/name` as a string argument.
pub fn path(dir: &Path, name: &str) -> String {
    dir.join(name).to_string_lossy().into_owned()
}
