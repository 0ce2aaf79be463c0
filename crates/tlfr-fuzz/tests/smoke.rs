//! The smoke campaign CI runs: every target's seeds and a fixed set of mutations of them
//! (the same on every machine), each in a worker process; no input may panic, abort, hang,
//! exceed its stages' time limits or the heap limit.

use std::path::Path;
use std::time::Duration;
use tlfr_fuzz::campaign::{self, SmokeOptions};
use tlfr_fuzz::Target;

/// Mutated inputs per target: about a minute for all seven targets on a 2-core machine.
const EXECS: usize = 5000;
/// Mutated inputs of the scene target, whose inputs each render and reconstruct (about 8
/// times slower than the others').
const SCENE_EXECS: usize = 1000;

#[test]
fn smoke_campaign_finds_nothing() {
    let findings = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-findings");
    let options = |execs: usize, targets: Vec<Target>| SmokeOptions {
        execs,
        targets,
        seed: 0,
        findings_dir: Some(findings.clone()),
        // Longer than a campaign's 2 s: CI machines are shared, and this guards against hangs
        // and blow-ups rather than timing small inputs.
        stage_limit: Duration::from_secs(10),
        heap_limit: tlfr_fuzz::HEAP_LIMIT,
        hang_limit: Duration::from_secs(60),
    };
    let readers: Vec<Target> = Target::ALL
        .into_iter()
        .filter(|&t| t != Target::Scene)
        .collect();
    let exe = Path::new(env!("CARGO_BIN_EXE_tlfr-fuzz"));
    let mut reports =
        campaign::smoke(exe, &options(EXECS, readers)).expect("cannot run the smoke campaign");
    reports.extend(
        campaign::smoke(exe, &options(SCENE_EXECS, vec![Target::Scene]))
            .expect("cannot run the smoke campaign"),
    );
    let summary = campaign::summary(&reports);
    println!("{summary}");
    for report in &reports {
        assert!(report.execs > SCENE_EXECS, "{summary}");
        assert!(
            report.accepted > 0,
            "{}: nothing accepted\n{summary}",
            report.target.name()
        );
    }
    let findings: Vec<_> = reports.iter().flat_map(|r| &r.findings).collect();
    assert!(findings.is_empty(), "{summary}");
}

/// Heap limit of the test below: some EXR inputs need more.
const SMALL_HEAP: usize = 256 << 10;

/// A worker that dies in a batch of inputs (here: past a heap limit small enough that some
/// inputs need more) takes its held replies with it; every input is still counted once, and
/// each death is reported on an input that dies again when run alone.
#[test]
fn a_worker_death_is_reported_on_the_input_that_caused_it() {
    let findings = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-deaths");
    let _ = std::fs::remove_dir_all(&findings);
    let execs = 300;
    let options = SmokeOptions {
        execs,
        targets: vec![Target::Exr],
        seed: 1,
        findings_dir: Some(findings.clone()),
        stage_limit: Duration::from_secs(10),
        heap_limit: SMALL_HEAP,
        hang_limit: Duration::from_secs(60),
    };
    let exe = Path::new(env!("CARGO_BIN_EXE_tlfr-fuzz"));
    let reports = campaign::smoke(exe, &options).expect("cannot run the smoke campaign");
    let summary = campaign::summary(&reports);
    println!("{summary}");
    let scratch = tlfr_fuzz::Workdir::unique();
    std::fs::create_dir_all(scratch.path()).unwrap();
    let seeds = tlfr_fuzz::seeds::seeds(Target::Exr, scratch.path()).len();
    let _ = std::fs::remove_dir_all(scratch.path());
    assert_eq!(reports[0].execs, seeds + execs, "{summary}");
    let deaths: Vec<_> = reports[0]
        .findings
        .iter()
        .filter(|f| f.problem.starts_with("died"))
        .collect();
    assert!(
        !deaths.is_empty(),
        "no input passed a 256 KiB heap\n{summary}"
    );
    for death in deaths {
        let input = death.saved.as_ref().expect("findings are saved");
        let status = std::process::Command::new(exe)
            .args(["run", "exr"])
            .arg(input)
            .env(tlfr_fuzz::HEAP_LIMIT_ENV, SMALL_HEAP.to_string())
            .output()
            .expect("cannot run tlfr-fuzz")
            .status;
        assert!(
            !status.success(),
            "{} did not die when run alone\n{summary}",
            input.display()
        );
    }
}
