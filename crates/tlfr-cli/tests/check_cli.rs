//! `tlfr check`: exit status, text and JSON output on a rendered buffer and on a copy with
//! negated motion vectors.

mod common;

use common::{path_str, tlfr};

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn check_passes_a_rendered_buffer_and_names_negated_motion() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("chairs.bin");
    let render = tlfr(&[
        "render",
        "chairs",
        "--spp",
        "4",
        "--width",
        "240",
        "--height",
        "135",
        "--quiet",
        "-o",
        path_str(&good),
    ]);
    assert!(render.status.success(), "{}", text(&render.stderr));

    let passed = tlfr(&["check", path_str(&good)]);
    let out = text(&passed.stdout);
    assert_eq!(
        passed.status.code(),
        Some(0),
        "{out}{}",
        text(&passed.stderr)
    );
    assert!(out.contains("motion  consistent"), "{out}");
    assert!(out.contains("result  consistent"), "{out}");

    let mut buffer = tlfr_core::format::load(&good).unwrap();
    buffer
        .samples
        .iter_mut()
        .for_each(|s| s.motion = s.motion.map(|m| -m));
    let bad = dir.path().join("negated.bin");
    tlfr_core::format::save(&buffer, &bad).unwrap();

    let failed = tlfr(&["check", path_str(&bad)]);
    let out = text(&failed.stdout);
    assert_eq!(failed.status.code(), Some(1), "{out}");
    assert!(out.contains("motion vectors look negated"), "{out}");
    assert!(out.contains("result  1 suspect field"), "{out}");
    assert!(
        !text(&failed.stderr).contains("error"),
        "{}",
        text(&failed.stderr)
    );

    let json = tlfr(&["check", "--json", "--quiet", path_str(&bad)]);
    assert_eq!(json.status.code(), Some(1));
    let value: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(value["consistent"], false);
    let motion = value["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["field"] == "motion")
        .unwrap();
    assert_eq!(motion["status"], "suspect");
    assert_eq!(motion["alternative"], "negated");
    assert!(json.stderr.is_empty(), "{}", text(&json.stderr));
}

#[test]
fn check_reports_an_unreadable_file_as_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.tlfr");
    let output = tlfr(&["check", path_str(&missing)]);
    assert_eq!(output.status.code(), Some(1));
    let err = text(&output.stderr);
    assert!(
        err.starts_with("error: ") && err.contains("missing.tlfr"),
        "{err}"
    );
}
