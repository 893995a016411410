//! The progress display of `up` on stderr: a bar redrawn in place on a terminal, a line
//! every 10 s otherwise, nothing with `--quiet`. Display only: nothing here feeds the run.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// A period timer: due once `period` has passed since it last fired.
pub struct Every {
    period: Duration,
    last: Instant,
}

impl Every {
    /// Due at the first check.
    pub fn now(period: Duration) -> Every {
        let now = Instant::now();
        Every {
            period,
            last: now.checked_sub(period).unwrap_or(now),
        }
    }

    /// First due one `period` from now.
    pub fn after(period: Duration) -> Every {
        Every {
            period,
            last: Instant::now(),
        }
    }

    /// When due, restarts the period and returns the time since it last fired.
    pub fn due(&mut self) -> Option<Duration> {
        let elapsed = self.last.elapsed();
        (elapsed >= self.period).then(|| {
            self.last = Instant::now();
            elapsed
        })
    }
}

/// One reading of the run for the display.
pub struct Progress {
    pub explored: f64,
    pub sim_time_s: f64,
    pub real_time_factor: f64,
    pub live: usize,
    pub done: usize,
    pub robots: usize,
}

pub struct Display {
    /// A bar on a terminal (not with `--quiet`).
    tty: bool,
    quiet: bool,
    bar: Every,
    line: Every,
}

impl Display {
    pub fn new(quiet: bool) -> Display {
        Display {
            tty: std::io::stderr().is_terminal() && !quiet,
            quiet,
            bar: Every::now(Duration::from_millis(250)),
            line: Every::after(Duration::from_secs(10)),
        }
    }

    pub fn show(&mut self, p: &Progress) {
        if self.tty {
            if self.bar.due().is_some() {
                let width = 24usize;
                let filled = ((p.explored.clamp(0.0, 1.0)) * width as f64).round() as usize;
                eprint!(
                    "\r[{}{}] explored {:5.1}% | sim {:7.1} s | {:5.1}x real time | agents {}/{} live, {} done ",
                    "#".repeat(filled),
                    "-".repeat(width - filled),
                    p.explored * 100.0,
                    p.sim_time_s,
                    p.real_time_factor,
                    p.live,
                    p.robots,
                    p.done
                );
                // The display is best effort: a closed stderr is no reason to stop a run.
                std::io::stderr().flush().ok();
            }
        } else if !self.quiet && self.line.due().is_some() {
            eprintln!(
                "explored {:5.1}% | sim {:7.1} s | {:5.1}x real time",
                p.explored * 100.0,
                p.sim_time_s,
                p.real_time_factor
            );
        }
    }

    /// Ends the bar's line.
    pub fn finish(&self) {
        if self.tty {
            eprintln!();
        }
    }
}
