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
