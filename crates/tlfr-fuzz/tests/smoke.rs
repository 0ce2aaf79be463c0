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
    let new: Vec<_> = reports
        .iter()
        .flat_map(|r| &r.findings)
        .filter(|f| known_defect(&f.problem).is_none())
        .collect();
    assert!(new.is_empty(), "{summary}");
    for f in reports.iter().flat_map(|r| &r.findings) {
        if let Some(defect) = known_defect(&f.problem) {
            println!("known defect, {}: {defect}", f.target.name());
        }
    }
}

/// Radiance this close to the largest f32 is still accepted by the readers.
const OVERFLOWING_RADIANCE: f32 = 1e37;

/// The known defect a finding shows, if it is one: the campaign still finds it, and passes
/// so that it guards against new ones.
fn known_defect(problem: &str) -> Option<&'static str> {
    let brightest = problem
        .split("brightest sample radiance ")
        .nth(1)
        .and_then(|rest| rest.split(')').next())
        .and_then(|value| value.parse::<f32>().ok());
    let overflow = problem.contains("not finite, from an accepted input")
        && brightest.is_some_and(|b| b >= OVERFLOWING_RADIANCE);
    overflow.then_some(
        "samples with radiance near the f32 range overflow the sums of box integration and \
         reconstruction",
    )
}
