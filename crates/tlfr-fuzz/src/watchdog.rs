//! Time limits on the stages of a fuzz input: a stage that runs past its limit aborts the
//! process with a line naming the stage, which every engine (AFL++, the smoke campaign)
//! records as a finding with that line.
//!
//! The watching thread starts with the first limited stage of the process, so that under a
//! fork server it is started in each forked child rather than lost in the parent.

use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The stage running now: its name, when it started and its limit.
struct Running {
    name: &'static str,
    started: Instant,
    limit: Duration,
}

static RUNNING: Mutex<Option<Running>> = Mutex::new(None);
static WATCHER: OnceLock<()> = OnceLock::new();
static ENABLED: OnceLock<bool> = OnceLock::new();

/// How often the watcher looks at the running stage.
const TICK: Duration = Duration::from_millis(20);

/// Turns the limits off (for replaying an input to time it); call before the first stage.
pub fn disable() {
    let _ = ENABLED.set(false);
}

static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Prints the time of every stage to stderr from now on.
pub fn trace() {
    TRACE.store(true, std::sync::atomic::Ordering::Relaxed);
}

fn enabled() -> bool {
    *ENABLED.get_or_init(|| true)
}

/// Environment variable overriding the time limit of a stage, in seconds.
pub const LIMIT_ENV: &str = "TLFR_FUZZ_STAGE_LIMIT";

/// Time limit of a stage unless [`LIMIT_ENV`] says otherwise.
pub const DEFAULT_LIMIT: Duration = Duration::from_secs(2);

static LIMIT: OnceLock<Duration> = OnceLock::new();

/// The time limit of every stage: [`LIMIT_ENV`] seconds, else [`DEFAULT_LIMIT`].
pub fn limit() -> Duration {
    *LIMIT.get_or_init(|| {
        std::env::var(LIMIT_ENV)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s > 0.0)
            .map_or(DEFAULT_LIMIT, Duration::from_secs_f64)
    })
}

/// Runs `work` as the stage `name`, aborting the process if it takes longer than [`limit`].
/// Of nested stages, the innermost is watched, then the enclosing one with its own start.
pub fn stage<T>(name: &'static str, work: impl FnOnce() -> T) -> T {
    let limit = limit();
    if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
        let start = Instant::now();
        let result = limited(name, limit, work);
        eprintln!(
            "stage `{name}`: {:.1} ms",
            start.elapsed().as_secs_f64() * 1e3
        );
        return result;
    }
    limited(name, limit, work)
}

fn limited<T>(name: &'static str, limit: Duration, work: impl FnOnce() -> T) -> T {
    if !enabled() {
        return work();
    }
    WATCHER.get_or_init(start_watcher);
    let _restore = Restore(set(Some(Running {
        name,
        started: Instant::now(),
        limit,
    })));
    work()
}

/// Puts the enclosing stage back when a stage ends, also when it ends by a panic.
struct Restore(Option<Running>);

impl Drop for Restore {
    fn drop(&mut self) {
        set(self.0.take());
    }
}

fn set(running: Option<Running>) -> Option<Running> {
    let mut slot = RUNNING.lock().unwrap_or_else(|e| e.into_inner());
    std::mem::replace(&mut *slot, running)
}

fn start_watcher() {
    std::thread::Builder::new()
        .name("tlfr-fuzz-watchdog".into())
        .spawn(|| loop {
            std::thread::sleep(TICK);
            let slot = RUNNING.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(running) = slot.as_ref() {
                let elapsed = running.started.elapsed();
                if elapsed > running.limit {
                    eprintln!(
                        "tlfr-fuzz: stage `{}` exceeded its time limit ({:.1} s > {:.1} s)",
                        running.name,
                        elapsed.as_secs_f64(),
                        running.limit.as_secs_f64()
                    );
                    std::process::abort();
                }
            }
        })
        .expect("cannot start the watchdog thread");
}
