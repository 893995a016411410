//! Child processes: spawning, reaping with resource usage, /proc metering, signals.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

/// Where the sibling binaries live: `SEAL_BIN_DIR`, else next to this executable.
pub fn bin_dir() -> Result<PathBuf> {
    if let Some(d) = std::env::var_os("SEAL_BIN_DIR") {
        return Ok(PathBuf::from(d));
    }
    let exe = std::env::current_exe().context("cannot locate the orchestrator executable")?;
    exe.parent()
        .map(Path::to_path_buf)
        .context("the orchestrator executable has no parent folder")
}

pub fn binary(name: &str) -> Result<PathBuf> {
    let p = bin_dir()?.join(name);
    anyhow::ensure!(
        p.exists(),
        "cannot find the {name} binary at {} (build the workspace with `cargo build --release`, or set SEAL_BIN_DIR)",
        p.display()
    );
    Ok(p)
}

/// Spawns a child in its own process group (so a Ctrl-C on the terminal reaches only the
/// orchestrator, which then tears the team down in order) that dies with the orchestrator.
pub fn spawn(bin: &Path, args: &[OsString], stderr_file: &Path) -> Result<u32> {
    use std::os::unix::process::CommandExt;
    let stderr = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(stderr_file)
        .with_context(|| format!("cannot open {}", stderr_file.display()))?;
    let mut cmd = Command::new(bin);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(stderr))
        .process_group(0);
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start {}", bin.display()))?;
    // The Child handle is dropped on purpose: we reap with wait4 to get rusage.
    Ok(child.id())
}

/// How a reaped child ended, with its resource usage.
#[derive(Debug, Clone, Copy)]
pub struct Exit {
    pub pid: u32,
    pub code: Option<i32>,
    pub signal: Option<i32>,
    pub cpu_s: f64,
    pub peak_rss_mb: f64,
}

impl Exit {
    pub fn success(&self) -> bool {
        self.code == Some(0)
    }
    pub fn describe(&self) -> String {
        match (self.code, self.signal) {
            (Some(c), _) => format!("exited with code {c}"),
            (_, Some(s)) => format!("killed by signal {s} ({})", signal_name(s)),
            _ => "ended".into(),
        }
    }
}

pub fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        _ => "signal",
    }
}

/// Reaps `pid` if it has ended (non-blocking).
pub fn try_reap(pid: u32) -> Option<Exit> {
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain data, zero-initialised; wait4 writes into our locals only.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid as libc::pid_t, &mut status, libc::WNOHANG, &mut ru) };
    if r != pid as libc::pid_t {
        return None;
    }
    let code = if libc::WIFEXITED(status) {
        Some(libc::WEXITSTATUS(status))
    } else {
        None
    };
    let signal = if libc::WIFSIGNALED(status) {
        Some(libc::WTERMSIG(status))
    } else {
        None
    };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Some(Exit {
        pid,
        code,
        signal,
        cpu_s: tv(ru.ru_utime) + tv(ru.ru_stime),
        // ru_maxrss is in kilobytes on Linux.
        peak_rss_mb: ru.ru_maxrss as f64 / 1024.0,
    })
}

pub fn send_signal(pid: u32, sig: i32) -> bool {
    // SAFETY: plain syscall on a pid we spawned (and have not reaped yet).
    unsafe { libc::kill(pid as libc::pid_t, sig) == 0 }
}

/// SIGTERM, then SIGKILL after `grace`; returns the exits of everything that ended.
pub fn stop_all(pids: &[u32], grace: Duration) -> Vec<Exit> {
    let mut exits = Vec::new();
    let mut left: Vec<u32> = pids.to_vec();
    for &p in &left {
        send_signal(p, libc::SIGTERM);
    }
    reap_until(&mut left, &mut exits, grace);
    for &p in &left {
        send_signal(p, libc::SIGKILL);
    }
    reap_until(&mut left, &mut exits, Duration::from_secs(5));
    exits
}

/// Reaps from `left` into `exits` until `left` is empty or `bound` has passed.
fn reap_until(left: &mut Vec<u32>, exits: &mut Vec<Exit>, bound: Duration) {
    let deadline = Instant::now() + bound;
    while !left.is_empty() && Instant::now() < deadline {
        left.retain(|&p| match try_reap(p) {
            Some(e) => {
                exits.push(e);
                false
            }
            None => true,
        });
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A /proc reading of a live process.
#[derive(Debug, Clone, Copy, Default)]
pub struct ProcSample {
    pub cpu_s: f64,
    pub rss_mb: f64,
    pub peak_rss_mb: f64,
    /// `RssAnon`: the process's own resident memory, without the pages of the binary and
    /// the libraries it shares with every other process running them.
    pub anon_rss_mb: f64,
}

fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// Reads CPU time from `/proc/<pid>/stat` and RSS / peak RSS from `/proc/<pid>/status`.
pub fn sample(pid: u32) -> Option<ProcSample> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| -> Option<f64> {
        status
            .lines()
            .find(|l| l.starts_with(key))?
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()
    };
    Some(ProcSample {
        cpu_s: (utime + stime) / clock_ticks_per_s(),
        rss_mb: kb("VmRSS:").unwrap_or(0.0) / 1024.0,
        peak_rss_mb: kb("VmHWM:").unwrap_or(0.0) / 1024.0,
        anon_rss_mb: kb("RssAnon:").unwrap_or(0.0) / 1024.0,
    })
}

/// Name of the executable of a live pid (for `ps`-style checks).
pub fn comm(pid: u32) -> Option<String> {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .ok()
        .map(|s| s.trim().to_string())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn reaps_with_rusage_and_stop_ladder_kills_a_term_ignorer() {
        let dir = tempfile::tempdir().unwrap();
        let err = dir.path().join("err.log");
        // A child that ignores SIGTERM: the ladder must escalate to SIGKILL.
        let pid = spawn(
            Path::new("/bin/sh"),
            &["-c".into(), "trap '' TERM; sleep 30".into()],
            &err,
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(200));
        assert!(sample(pid).is_some());
        let exits = stop_all(&[pid], Duration::from_millis(300));
        assert_eq!(exits.len(), 1);
        assert_eq!(exits[0].signal, Some(libc::SIGKILL));
        assert!(sample(pid).is_none());
    }

    #[test]
    fn exit_code_is_reported() {
        let dir = tempfile::tempdir().unwrap();
        let pid = spawn(
            Path::new("/bin/sh"),
            &["-c".into(), "exit 3".into()],
            &dir.path().join("e"),
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        let exit = loop {
            if let Some(e) = try_reap(pid) {
                break e;
            }
            assert!(Instant::now() < deadline, "child not reaped");
            std::thread::sleep(Duration::from_millis(5));
        };
        assert_eq!(exit.code, Some(3));
        assert!(!exit.success());
    }
}
