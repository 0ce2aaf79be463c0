//! `tlfr-fuzz-afl TARGET`: one target under AFL++'s fork server and persistent loop, built
//! with `cargo afl build --features afl` (docs/FUZZING.md). Panics abort, so AFL++ records
//! them, a stage past its time limit or the heap past its limit as crashes.

use std::sync::Once;
use tlfr_fuzz::budget::Budget;
use tlfr_fuzz::{init_process, Target, Workdir};

#[global_allocator]
static HEAP: Budget = Budget;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_default();
    let Some(target) = Target::from_name(&name) else {
        let names: Vec<&str> = Target::ALL.iter().map(Target::name).collect();
        eprintln!("usage: tlfr-fuzz-afl TARGET, one of {}", names.join(", "));
        std::process::exit(2);
    };
    let workdir = Workdir::for_process();
    let init = Once::new();
    afl::fuzz!(|data: &[u8]| {
        // After the fork server's fork: the worker thread and the watchdog live in the child.
        init.call_once(init_process);
        workdir.run(target, data);
    });
}
