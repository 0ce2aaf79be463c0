//! Progress reporting and thread-pool control shared by the subcommands.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Whether progress may be drawn: not asked to be quiet and stderr is a terminal.
pub fn should_draw(quiet: bool) -> bool {
    !quiet && std::io::stderr().is_terminal()
}

/// A spinner for a step of unknown length, drawn only when [`should_draw`] allows it.
pub fn spinner(message: &str, quiet: bool) -> ProgressBar {
    let spinner = ProgressBar::with_draw_target(None, target(quiet));
    let style = ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
        .unwrap_or_else(|_| ProgressStyle::default_spinner());
    spinner.set_style(style);
    spinner.set_message(message.to_string());
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner
}

fn target(quiet: bool) -> ProgressDrawTarget {
    if should_draw(quiet) {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    }
}

/// Runs `work` on a rayon pool of `threads` threads (all cores when `None`) and returns its
/// result. Everything `work` does through rayon stays on that pool.
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    work: impl FnOnce() -> T + Send,
) -> anyhow::Result<T> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(threads) = threads {
        anyhow::ensure!(threads > 0, "--threads must be at least 1");
        builder = builder.num_threads(threads);
    }
    let pool = builder
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start {threads:?} threads: {e}"))?;
    Ok(pool.install(work))
}

/// Measures a step and reports its duration on stderr unless quiet.
pub struct Timer {
    what: String,
    start: Instant,
    quiet: bool,
}

impl Timer {
    /// Starts timing the step described by `what` (e.g. "reconstruction").
    pub fn start(what: &str, quiet: bool) -> Self {
        Timer {
            what: what.to_string(),
            start: Instant::now(),
            quiet,
        }
    }

    /// Prints `<what> took <seconds> s` on stderr unless quiet, and returns the seconds.
    pub fn report(&self) -> f64 {
        let seconds = self.start.elapsed().as_secs_f64();
        if !self.quiet {
            eprintln!("{} took {seconds:.3} s", self.what);
        }
        seconds
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_threads_uses_the_requested_pool_size() {
        let threads = with_threads(Some(3), rayon::current_num_threads).unwrap();
        assert_eq!(threads, 3);
    }

    #[test]
    fn with_threads_rejects_zero() {
        assert!(with_threads(Some(0), || ()).is_err());
    }
}
