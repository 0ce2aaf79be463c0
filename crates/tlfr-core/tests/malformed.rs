//! Every file of the malformed corpus is refused with a message naming the file and the rule.

mod common;

use common::malformed_corpus::write_corpus;
use tlfr_core::format;

#[test]
fn every_malformed_file_is_refused_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let cases = write_corpus(dir.path());
    assert!(cases.len() >= 24, "only {} cases", cases.len());
    let mut failures = Vec::new();
    for case in &cases {
        let file_name = case
            .path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        match format::load(&case.path) {
            Ok(_) => failures.push(format!("{}: accepted", case.name)),
            Err(e) => {
                let message = e.to_string();
                if !message.contains(&file_name) || !message.contains(case.expected) {
                    failures.push(format!(
                        "{}: `{message}` lacks `{file_name}` or `{}`",
                        case.name, case.expected
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn corpus_names_are_unique() {
    let dir = tempfile::tempdir().unwrap();
    let cases = write_corpus(dir.path());
    let mut names: Vec<_> = cases.iter().map(|c| c.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), cases.len());
}
