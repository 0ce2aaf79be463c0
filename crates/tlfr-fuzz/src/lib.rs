//! tlfr-fuzz: fuzz targets for every tlfr reader, with format-aware repairs, seed corpora made
//! from the built-in presets, a deterministic mutator and a smoke campaign.
//!
//! One [`Target`] per reader: v1.3 binary, v1.3 text, native `.tlfr` (with its shadow
//! section), EXR, PFM, PNG textures and scene files. An input becomes the files the reader
//! opens ([`framing`]: checksums and redundant lengths repaired, so mutations reach past
//! them); an accepted small input goes on to box integration, 5D and 7D reconstruction,
//! refocusing and a round trip ([`exercise`]), each stage under a time limit ([`watchdog`]),
//! with the heap limited and measured ([`budget`]). Engines: AFL++ for coverage-guided
//! campaigns (the `tlfr-fuzz-afl` binary), and [`campaign`] for the deterministic smoke run
//! that `make test` runs; `docs/FUZZING.md` gives the commands.

pub mod budget;
pub mod campaign;
pub mod exercise;
pub mod framing;
pub mod mutate;
pub mod seeds;
pub mod target;
pub mod watchdog;

pub use target::{Outcome, Target};

use std::path::{Path, PathBuf};

/// The heap limit of one input unless [`HEAP_LIMIT_ENV`] says otherwise: more is a finding.
pub const HEAP_LIMIT: usize = 1 << 30;

/// Environment variable overriding the heap limit of one input, in bytes.
pub const HEAP_LIMIT_ENV: &str = "TLFR_FUZZ_HEAP_LIMIT";

/// The heap limit of one input: [`HEAP_LIMIT_ENV`] bytes, else [`HEAP_LIMIT`].
pub fn heap_limit() -> usize {
    std::env::var(HEAP_LIMIT_ENV)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(HEAP_LIMIT)
}

/// A private directory for the files of one input at a time, removed after each input.
pub struct Workdir {
    path: PathBuf,
}

impl Workdir {
    /// A directory named for this process under `$TLFR_FUZZ_DIR`, else `/dev/shm` when it
    /// exists (no disk writes), else the system's temporary directory.
    pub fn for_process() -> Workdir {
        Workdir::named(format!("tlfr-fuzz-{}", std::process::id()))
    }

    /// `name` under `$TLFR_FUZZ_DIR`, `/dev/shm` or the temporary directory.
    fn named(name: String) -> Workdir {
        let base = std::env::var_os("TLFR_FUZZ_DIR")
            .map(PathBuf::from)
            .or_else(|| Some(PathBuf::from("/dev/shm")).filter(|p| p.is_dir()))
            .unwrap_or_else(std::env::temp_dir);
        Workdir {
            path: base.join(name),
        }
    }

    /// Runs `target` on `input` in a fresh, empty directory, removed afterwards.
    pub fn run(&self, target: Target, input: &[u8]) -> Outcome {
        let _ = std::fs::remove_dir_all(&self.path);
        std::fs::create_dir_all(&self.path)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", self.path.display()));
        let outcome = target.run(input, &self.path);
        let _ = std::fs::remove_dir_all(&self.path);
        outcome
    }

    /// A directory of its own for each call in this process (the campaigns of tests running
    /// side by side each need one): the process's, with a number after it.
    pub fn unique() -> Workdir {
        static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Workdir::named(format!("tlfr-fuzz-{}-{call}", std::process::id()))
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Limits the process to one worker thread (fuzzing runs one input at a time on one core,
/// and the results do not depend on the thread count) and the heap to [`heap_limit`].
/// Call in the process that runs inputs (under a fork server, in the forked child).
pub fn init_process() {
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global();
    budget::set_limit(heap_limit());
}
