//! The deterministic smoke campaign: every target's seeds, then a fixed number of mutations
//! of them ([`crate::mutate`], the same on every machine), each run in a worker process that
//! a panic, an abort (a stage past its time limit, the heap past its limit) or a hang cannot
//! take down with the campaign. Findings are reported with their input, saved for replay.

use crate::mutate::{self, Material, Rng};
use crate::seeds;
use crate::target::{Outcome, Target};
use crate::{budget, init_process, watchdog, Workdir, HEAP_LIMIT_ENV};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------
// Worker: runs inputs read from stdin, one reply line each on stdout.

/// The message of the last panic in this process.
static LAST_PANIC: Mutex<String> = Mutex::new(String::new());

/// Length word that asks a worker to send the replies it holds.
const FLUSH: u32 = u32::MAX;

/// Serves `target` to a supervisor: reads inputs framed as a little-endian u32 length and
/// the bytes from stdin until it closes, and answers each with one line:
/// `accepted|refused|panic PEAK_BYTES MICROSECONDS [MESSAGE]`. Replies are held until a
/// [`FLUSH`] word, so that a batch of inputs costs one round trip.
pub fn serve(target: Target) -> std::io::Result<()> {
    init_process();
    std::panic::set_hook(Box::new(|info| {
        let mut last = LAST_PANIC.lock().unwrap_or_else(|e| e.into_inner());
        *last = info.to_string();
    }));
    // Serving from the pool's one thread keeps the reconstructions' parallel loops on it,
    // with no hand-off between threads for each of them.
    rayon::scope(|_| serve_inputs(target))
}

fn serve_inputs(target: Target) -> std::io::Result<()> {
    let workdir = Workdir::for_process();
    let mut stdin = std::io::stdin().lock();
    let mut stdout = std::io::BufWriter::new(std::io::stdout().lock());
    loop {
        let mut len = [0u8; 4];
        if stdin.read_exact(&mut len).is_err() {
            return Ok(());
        }
        let len = u32::from_le_bytes(len);
        if len == FLUSH {
            stdout.flush()?;
            continue;
        }
        let mut input = vec![0u8; len as usize];
        stdin.read_exact(&mut input)?;
        writeln!(stdout, "{}", serve_one(&workdir, target, &input))?;
    }
}

/// Runs one input and gives its reply line.
fn serve_one(workdir: &Workdir, target: Target, input: &[u8]) -> String {
    budget::reset_peak();
    let start = Instant::now();
    let result = std::panic::catch_unwind(|| workdir.run(target, input));
    let micros = start.elapsed().as_micros();
    let peak = budget::peak();
    match result {
        Ok(Outcome::Accepted) => format!("accepted {peak} {micros}"),
        Ok(Outcome::Refused(_)) => format!("refused {peak} {micros}"),
        Err(_) => {
            let message = LAST_PANIC.lock().unwrap_or_else(|e| e.into_inner()).clone();
            format!("panic {peak} {micros} {}", message.replace('\n', " | "))
        }
    }
}

// ---------------------------------------------------------------------------------------
// Supervisor: a worker process per target, restarted after each death.

/// How an input ended in a worker.
#[derive(Clone, Debug, PartialEq)]
enum Reply {
    /// Finished: accepted or refused, peak heap in bytes, time.
    Finished {
        accepted: bool,
        peak: usize,
        time: Duration,
    },
    /// The target panicked with this message.
    Panicked(String),
    /// The worker died (abort, signal) with this exit status and the end of its stderr.
    Died(String),
    /// No reply within the supervisor's limit; the worker was killed.
    Hung,
}

/// Bytes of a worker's stderr kept for a finding's report.
const STDERR_TAIL: usize = 2000;

struct Worker {
    child: Child,
    stdin: ChildStdin,
    replies: Receiver<String>,
    stderr: Arc<Mutex<String>>,
}

impl Worker {
    fn spawn(exe: &Path, target: Target, options: &SmokeOptions) -> std::io::Result<Worker> {
        let mut child = Command::new(exe)
            .args(["worker", target.name()])
            .env(
                watchdog::LIMIT_ENV,
                options.stage_limit.as_secs_f64().to_string(),
            )
            .env(HEAP_LIMIT_ENV, options.heap_limit.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let stdin = child.stdin.take().expect("worker stdin is piped");
        let stdout = child.stdout.take().expect("worker stdout is piped");
        let mut stderr_pipe = child.stderr.take().expect("worker stderr is piped");
        let (send, replies) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if send.send(line).is_err() {
                    return;
                }
            }
        });
        let stderr = Arc::new(Mutex::new(String::new()));
        let tail = Arc::clone(&stderr);
        std::thread::spawn(move || {
            let mut chunk = [0u8; 4096];
            while let Ok(n) = stderr_pipe.read(&mut chunk) {
                if n == 0 {
                    return;
                }
                let mut kept = tail.lock().unwrap_or_else(|e| e.into_inner());
                kept.push_str(&String::from_utf8_lossy(&chunk[..n]));
                if kept.len() > STDERR_TAIL {
                    let cut = kept.len() - STDERR_TAIL;
                    let cut = (cut..kept.len())
                        .find(|&i| kept.is_char_boundary(i))
                        .unwrap_or(0);
                    kept.drain(..cut);
                }
            }
        });
        Ok(Worker {
            child,
            stdin,
            replies,
            stderr,
        })
    }

    /// Runs a batch of inputs, waiting at most `limit` for each. The replies come back in
    /// order; when the worker dies or hangs, the batch's replies stop there with that
    /// death as the last (the replies it held are lost with it).
    fn run(&mut self, inputs: &[Vec<u8>], limit: Duration) -> Vec<Reply> {
        let mut sent = Ok(());
        for input in inputs {
            sent = sent
                .and_then(|()| self.stdin.write_all(&(input.len() as u32).to_le_bytes()))
                .and_then(|()| self.stdin.write_all(input));
        }
        let sent = sent
            .and_then(|()| self.stdin.write_all(&FLUSH.to_le_bytes()))
            .and_then(|()| self.stdin.flush());
        let mut replies = Vec::with_capacity(inputs.len());
        for waiting in (1..=inputs.len() as u32).rev() {
            let reply = match sent {
                Ok(()) => self.replies.recv_timeout(limit * waiting),
                Err(_) => Err(RecvTimeoutError::Disconnected),
            };
            match reply {
                Ok(line) => replies.push(parse_reply(&line)),
                Err(RecvTimeoutError::Timeout) => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    replies.push(Reply::Hung);
                    break;
                }
                Err(RecvTimeoutError::Disconnected) => {
                    replies.push(Reply::Died(self.death()));
                    break;
                }
            }
        }
        replies
    }

    /// The exit status and the end of the stderr of a worker that died.
    fn death(&mut self) -> String {
        let status = self
            .child
            .wait()
            .map_or_else(|e| e.to_string(), |s| s.to_string());
        // Let the stderr reader drain what the dying worker printed.
        std::thread::sleep(Duration::from_millis(50));
        let stderr = self
            .stderr
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        format!("{status}: {}", stderr.trim())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn parse_reply(line: &str) -> Reply {
    let mut parts = line.splitn(4, ' ');
    let kind = parts.next().unwrap_or("");
    let peak = parts.next().and_then(|p| p.parse().ok()).unwrap_or(0);
    let micros = parts.next().and_then(|p| p.parse().ok()).unwrap_or(0);
    let time = Duration::from_micros(micros);
    match kind {
        "accepted" | "refused" => Reply::Finished {
            accepted: kind == "accepted",
            peak,
            time,
        },
        "panic" => Reply::Panicked(parts.next().unwrap_or("").to_string()),
        _ => Reply::Died(format!("unexpected reply `{line}`")),
    }
}

// ---------------------------------------------------------------------------------------
// The campaign.

/// What the smoke campaign runs.
#[derive(Clone, Debug)]
pub struct SmokeOptions {
    /// Mutated inputs per target (after its seeds).
    pub execs: usize,
    /// Targets to run.
    pub targets: Vec<Target>,
    /// Seed of the mutations.
    pub seed: u64,
    /// Where to save each finding's input (none: not saved).
    pub findings_dir: Option<PathBuf>,
    /// Time limit of each stage of an input ([`watchdog::limit`]).
    pub stage_limit: Duration,
    /// Heap limit of each input in bytes ([`crate::heap_limit`]).
    pub heap_limit: usize,
    /// Longest wait for one input before its worker is killed as hung (the stages' own
    /// limits abort sooner).
    pub hang_limit: Duration,
}

/// One distinct problem: what happened and the first input that showed it.
#[derive(Clone, Debug)]
pub struct Finding {
    /// The target.
    pub target: Target,
    /// What happened: `panic: ...`, `died: ...`, `hung`, `seed refused`.
    pub problem: String,
    /// The first input that showed it.
    pub input: Vec<u8>,
    /// How many inputs showed it.
    pub count: usize,
    /// Where the input was saved, if it was.
    pub saved: Option<PathBuf>,
}

/// One target's campaign.
#[derive(Clone, Debug)]
pub struct TargetReport {
    /// The target.
    pub target: Target,
    /// Inputs run (seeds and mutations).
    pub execs: usize,
    /// Inputs the reader accepted.
    pub accepted: usize,
    /// Wall time of the campaign.
    pub seconds: f64,
    /// Longest time of one input, and that input.
    pub slowest: (Duration, Vec<u8>),
    /// Largest peak heap of one input in bytes, and that input.
    pub peak: (usize, Vec<u8>),
    /// Distinct findings.
    pub findings: Vec<Finding>,
}

impl TargetReport {
    /// Inputs per second.
    pub fn execs_per_second(&self) -> f64 {
        self.execs as f64 / self.seconds.max(1e-9)
    }
}

/// Runs the smoke campaign with worker processes started from `exe` (`tlfr-fuzz`).
pub fn smoke(exe: &Path, options: &SmokeOptions) -> std::io::Result<Vec<TargetReport>> {
    let scratch = Workdir::unique();
    std::fs::create_dir_all(scratch.path())?;
    let reports = options
        .targets
        .iter()
        .map(|&target| run_target(exe, target, options, scratch.path()))
        .collect();
    let _ = std::fs::remove_dir_all(scratch.path());
    reports
}

/// Tallies one target's replies.
struct Tally {
    report: TargetReport,
    by_problem: BTreeMap<String, usize>,
}

impl Tally {
    fn record(&mut self, input: &[u8], reply: Reply, seed: bool, findings_dir: Option<&Path>) {
        self.report.execs += 1;
        let problem = match reply {
            Reply::Finished {
                accepted,
                peak,
                time,
            } => {
                if time > self.report.slowest.0 {
                    self.report.slowest = (time, input.to_vec());
                }
                if peak > self.report.peak.0 {
                    self.report.peak = (peak, input.to_vec());
                }
                if accepted {
                    self.report.accepted += 1;
                    return;
                }
                if !seed {
                    return;
                }
                "seed refused".to_string()
            }
            Reply::Panicked(message) => format!("panic: {message}"),
            Reply::Died(message) => format!("died: {message}"),
            Reply::Hung => "hung".to_string(),
        };
        let key = problem_key(&problem);
        if let Some(&index) = self.by_problem.get(&key) {
            self.report.findings[index].count += 1;
            return;
        }
        let saved = findings_dir.and_then(|dir| save_input(dir, self.report.target, input));
        self.by_problem.insert(key, self.report.findings.len());
        self.report.findings.push(Finding {
            target: self.report.target,
            problem,
            input: input.to_vec(),
            count: 1,
            saved,
        });
    }
}

fn run_target(
    exe: &Path,
    target: Target,
    options: &SmokeOptions,
    scratch: &Path,
) -> std::io::Result<TargetReport> {
    let seeds = seeds::seeds(target, scratch);
    let tokens = seeds::tokens(target);
    let others: Vec<&[u8]> = seeds.iter().map(|s| s.input.as_slice()).collect();
    let material = Material {
        others: &others,
        tokens: &tokens,
        preamble: preamble(target),
    };
    let mut tally = Tally {
        report: TargetReport {
            target,
            execs: 0,
            accepted: 0,
            seconds: 0.0,
            slowest: (Duration::ZERO, Vec::new()),
            peak: (0, Vec::new()),
            findings: Vec::new(),
        },
        by_problem: BTreeMap::new(),
    };
    let start = Instant::now();
    let mut worker = Worker::spawn(exe, target, options)?;
    let findings_dir = options.findings_dir.as_deref();
    let mut run = |inputs: &[Vec<u8>], seed: bool, worker: &mut Worker| -> std::io::Result<()> {
        for (input, reply) in run_batch(exe, target, options, worker, inputs)? {
            tally.record(input, reply, seed, findings_dir);
        }
        Ok(())
    };
    for seed in &seeds {
        run(std::slice::from_ref(&seed.input), true, &mut worker)?;
    }
    let stream = target_stream(options.seed, target);
    let mut batch = Vec::with_capacity(BATCH);
    for i in 0..options.execs {
        let mut rng = Rng::new(stream ^ (i as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
        let base = &seeds[i % seeds.len()].input;
        batch.push(mutate::mutate(base, &material, &mut rng));
        if batch.len() == BATCH || i + 1 == options.execs {
            run(&batch, false, &mut worker)?;
            batch.clear();
        }
    }
    drop(worker);
    tally.report.seconds = start.elapsed().as_secs_f64();
    Ok(tally.report)
}

/// Inputs sent to a worker at a time.
const BATCH: usize = 64;

/// Runs `inputs` on `worker`, pairing each with its reply. When the worker dies or hangs in
/// a batch, its held replies are lost, so the inputs without a reply are run again one at a
/// time in fresh workers: the input that kills a worker is found, and a death that does not
/// come again is reported on the first of them.
fn run_batch<'a>(
    exe: &Path,
    target: Target,
    options: &SmokeOptions,
    worker: &mut Worker,
    inputs: &'a [Vec<u8>],
) -> std::io::Result<Vec<(&'a [u8], Reply)>> {
    let mut replies = worker.run(inputs, options.hang_limit);
    let death = match replies.last() {
        Some(Reply::Died(_) | Reply::Hung) => replies.pop(),
        _ => None,
    };
    let mut paired: Vec<(&[u8], Reply)> = inputs.iter().map(Vec::as_slice).zip(replies).collect();
    let Some(death) = death else {
        return Ok(paired);
    };
    *worker = Worker::spawn(exe, target, options)?;
    let unanswered = &inputs[paired.len()..];
    if let [input] = unanswered {
        paired.push((input.as_slice(), death));
        return Ok(paired);
    }
    let mut reproduced = false;
    let mut again = Vec::with_capacity(unanswered.len());
    for input in unanswered {
        let reply = worker.run(std::slice::from_ref(input), options.hang_limit);
        let reply = reply.into_iter().next().unwrap_or(Reply::Hung);
        if matches!(reply, Reply::Died(_) | Reply::Hung) {
            reproduced = true;
            *worker = Worker::spawn(exe, target, options)?;
        }
        again.push((input.as_slice(), reply));
    }
    if !reproduced {
        again[0].1 = death;
    }
    paired.extend(again);
    Ok(paired)
}

/// What makes two problems the same: their message with every number (infinities and NaN
/// included) left out, since the pixel, sample index or value differs from input to input.
fn problem_key(problem: &str) -> String {
    let mut key = String::with_capacity(problem.len());
    let words = problem
        .replace("-inf", "0")
        .replace("inf", "0")
        .replace("NaN", "0");
    for c in words.chars() {
        let numeric = c.is_ascii_digit() || c == '.';
        if !numeric {
            key.push(c);
        } else if !key.ends_with('#') {
            key.push('#');
        }
    }
    key
}

/// Bytes before the data in `target`'s inputs: the flags byte of [`crate::framing`].
fn preamble(target: Target) -> usize {
    match target {
        Target::V13Binary | Target::V13Text | Target::Native | Target::Png => 1,
        Target::Exr | Target::Pfm | Target::Scene => 0,
    }
}

/// The mutation stream of `target` under campaign seed `seed`.
fn target_stream(seed: u64, target: Target) -> u64 {
    let index = Target::ALL.iter().position(|&t| t == target).unwrap_or(0) as u64;
    Rng::new(seed ^ (index << 32)).next_u64()
}

/// Saves `input` as `dir/TARGET-CRC32` (the name stays the same for the same input).
pub fn save_input(dir: &Path, target: Target, input: &[u8]) -> Option<PathBuf> {
    let path = dir.join(format!("{}-{:08x}", target.name(), crc32fast::hash(input)));
    std::fs::create_dir_all(dir).ok()?;
    std::fs::write(&path, input).ok()?;
    Some(path)
}

/// The report of a campaign: one line per target, then each finding.
pub fn summary(reports: &[TargetReport]) -> String {
    let mut out = String::new();
    for r in reports {
        out.push_str(&format!(
            "{:<10} {:>7} execs in {:>6.1} s ({:>6.0}/s), {:>6} accepted, slowest {:>6.0} ms, \
             peak heap {:>6.1} MiB, {} finding(s)\n",
            r.target.name(),
            r.execs,
            r.seconds,
            r.execs_per_second(),
            r.accepted,
            r.slowest.0.as_secs_f64() * 1e3,
            r.peak.0 as f64 / (1u64 << 20) as f64,
            r.findings.len()
        ));
    }
    for f in reports.iter().flat_map(|r| &r.findings) {
        let saved = f
            .saved
            .as_ref()
            .map_or(String::new(), |p| format!(" [input: {}]", p.display()));
        out.push_str(&format!(
            "FINDING {} (x{}): {}{saved}\n",
            f.target.name(),
            f.count,
            f.problem
        ));
    }
    out
}
