//! Progress of long work: a bar on a terminal; elsewhere (a log file, CI) a line on stderr
//! every 5 seconds, from a ticker thread, so a stage that takes minutes per step still
//! says it is alive.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a line is printed when stderr is not a terminal.
const LINE_EVERY: Duration = Duration::from_secs(5);

/// What the ticker reads.
#[derive(Debug)]
struct Shared {
    what: Mutex<String>,
    position: AtomicU64,
    /// Steps in all (0: unknown, only the time is shown).
    total: u64,
    unit: &'static str,
    started: Instant,
    finished: Mutex<bool>,
    wake: Condvar,
}

impl Shared {
    fn line(&self) -> String {
        let what = self.what.lock().map(|w| w.clone()).unwrap_or_default();
        let elapsed = self.started.elapsed().as_secs_f64();
        let position = self.position.load(Ordering::Relaxed);
        if self.total == 0 {
            return format!("{what}: {elapsed:.0} s");
        }
        let left = if position > 0 {
            format!(", about {:.0} s left", elapsed * (self.total - position.min(self.total)) as f64 / position as f64)
        } else {
            String::new()
        };
        format!("{what}: {position}/{} {}, {elapsed:.0} s{left}", self.total, self.unit)
    }
}

/// A progress report: [`Progress::inc`] after each step; dropped or [`Progress::finish`]ed
/// when done.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    shared: Arc<Shared>,
    ticker: Option<JoinHandle<()>>,
}

impl Progress {
    /// Progress over `total` steps of `unit` (0 steps: a stage of unknown length).
    pub fn new(total: u64, unit: &'static str, what: &str) -> Progress {
        let shared = Arc::new(Shared {
            what: Mutex::new(what.to_owned()),
            position: AtomicU64::new(0),
            total,
            unit,
            started: Instant::now(),
            finished: Mutex::new(false),
            wake: Condvar::new(),
        });
        if std::io::stderr().is_terminal() {
            let bar = if total > 0 {
                let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
                let template = format!("{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} (eta {{eta}})");
                if let Ok(style) = ProgressStyle::with_template(&template) {
                    bar.set_style(style.progress_chars("=> "));
                }
                bar
            } else {
                let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
                if let Ok(style) = ProgressStyle::with_template("{spinner} {msg}, {elapsed}") {
                    bar.set_style(style);
                }
                bar
            };
            bar.set_message(what.to_owned());
            bar.enable_steady_tick(Duration::from_millis(500));
            return Progress { bar: Some(bar), shared, ticker: None };
        }
        let ticking = shared.clone();
        let ticker = std::thread::spawn(move || {
            let Ok(mut finished) = ticking.finished.lock() else { return };
            loop {
                let Ok((guard, timeout)) = ticking.wake.wait_timeout(finished, LINE_EVERY) else { return };
                finished = guard;
                if *finished {
                    return;
                }
                if timeout.timed_out() {
                    eprintln!("{}", ticking.line());
                }
            }
        });
        Progress { bar: None, shared, ticker: Some(ticker) }
    }

    /// One more step done.
    pub fn inc(&self, steps: u64) {
        self.shared.position.fetch_add(steps, Ordering::Relaxed);
        if let Some(bar) = &self.bar {
            bar.inc(steps);
        }
    }

    /// What is being done now (the start of each line).
    pub fn set_message(&self, what: &str) {
        if let Ok(mut current) = self.shared.what.lock() {
            *current = what.to_owned();
        }
        if let Some(bar) = &self.bar {
            bar.set_message(what.to_owned());
        }
    }

    /// Done: the bar is cleared, the ticker stopped.
    pub fn finish(self) {}
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        if let Ok(mut finished) = self.shared.finished.lock() {
            *finished = true;
        }
        self.shared.wake.notify_all();
        if let Some(ticker) = self.ticker.take() {
            let _ = ticker.join();
        }
    }
}
