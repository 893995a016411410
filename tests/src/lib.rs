//! Harness for process-level integration tests: every test runs the real binaries with its
//! own temp dir, its own run registry and its own iceoryx2 prefix (chosen by the
//! orchestrator), bounds every wait, and on drop kills whatever of its run is left and
//! removes the run's shared memory — also when the test fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Folder of the workspace binaries (`SEAL_BIN_DIR`, else the target folder of this test).
pub fn bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("SEAL_BIN_DIR") {
        return PathBuf::from(d);
    }
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target profile folder")
        .to_path_buf();
    for b in ["orchestrator", "world-server", "robot-agent"] {
        assert!(
            dir.join(b).exists(),
            "{} missing: build the workspace binaries first (cargo test --workspace builds them)",
            dir.join(b).display()
        );
    }
    dir
}

pub fn orchestrator() -> PathBuf {
    bin_dir().join("orchestrator")
}

/// Writes a ROS map_server map (P5 PGM + YAML) of `grid` rows (top row first; '#' wall,
/// '.' free, '?' unknown), each character one cell of `resolution_m`. Returns the YAML path.
pub fn write_map(dir: &Path, name: &str, rows: &[String], resolution_m: f64) -> PathBuf {
    let h = rows.len();
    let w = rows[0].len();
    let mut pgm = format!("P5\n# test map\n{w} {h}\n255\n").into_bytes();
    for r in rows {
        assert_eq!(r.len(), w);
        for c in r.chars() {
            pgm.push(match c {
                '#' => 0,
                '.' => 254,
                _ => 205,
            });
        }
    }
    std::fs::write(dir.join(format!("{name}.pgm")), pgm).expect("write pgm");
    let yaml = format!(
        "image: {name}.pgm\nresolution: {resolution_m}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    );
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, yaml).expect("write yaml");
    p
}

/// Two rooms (8 m × 5 m) joined by a 1 m door, with a box in the left room.
pub fn two_rooms(dir: &Path) -> PathBuf {
    let (w, h) = (160usize, 100usize);
    let mut rows = vec![vec!['.'; w]; h];
    for (y, row) in rows.iter_mut().enumerate() {
        for (x, c) in row.iter_mut().enumerate() {
            let border = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
            let wall = (80..82).contains(&x) && !(40..60).contains(&y);
            let boxed = (30..40).contains(&x) && (20..30).contains(&y);
            if border || wall || boxed {
                *c = '#';
            }
        }
    }
    let rows: Vec<String> = rows.into_iter().map(|r| r.into_iter().collect()).collect();
    write_map(dir, "two-rooms", &rows, 0.05)
}

/// One test run of `orchestrator up` in its own temp dir and registry.
pub struct Run {
    pub dir: tempfile::TempDir,
    pub out: PathBuf,
    pub state_dir: PathBuf,
    pub child: Option<Child>,
    pub stdout_path: PathBuf,
    pub stderr_path: PathBuf,
}

impl Run {
    /// Starts `orchestrator up` with `args` (plus `--out` and `--quiet`).
    pub fn start(args: &[&str]) -> Run {
        let dir = tempfile::tempdir().expect("tempdir");
        Self::start_in(dir, args)
    }

    pub fn start_in(dir: tempfile::TempDir, args: &[&str]) -> Run {
        let out = dir.path().join("run");
        let state_dir = dir.path().join("state");
        let stdout_path = dir.path().join("up.stdout");
        let stderr_path = dir.path().join("up.stderr");
        let child = Command::new(orchestrator())
            .arg("up")
            .args(args)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .env("SEAL_STATE_DIR", &state_dir)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout_path).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr_path).expect("stderr file"))
            .spawn()
            .expect("spawn orchestrator");
        Run {
            dir,
            out,
            state_dir,
            child: Some(child),
            stdout_path,
            stderr_path,
        }
    }

    /// Runs a client command (`status`, `kill`, …) against this run's registry.
    pub fn client(&self, args: &[&str]) -> std::process::Output {
        Command::new(orchestrator())
            .args(args)
            .env("SEAL_STATE_DIR", &self.state_dir)
            .stdin(Stdio::null())
            .output()
            .expect("run orchestrator client")
    }

    /// Waits for `up` to exit (bounded); returns its exit code.
    pub fn wait(&mut self, bound: Duration) -> i32 {
        let child = self.child.as_mut().expect("running");
        let deadline = Instant::now() + bound;
        loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                self.child = None;
                return st.code().unwrap_or(-1);
            }
            if Instant::now() > deadline {
                panic!(
                    "orchestrator up did not exit within {bound:?}; stderr:\n{}",
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    pub fn report(&self) -> serde_json::Value {
        let p = self.out.join("report.json");
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| {
            panic!(
                "{} unreadable: {e}; stderr:\n{}",
                p.display(),
                self.stderr()
            )
        });
        serde_json::from_str(&text).expect("report.json is JSON")
    }

    /// The run's iceoryx2 prefix, from the registry while running or config.json after.
    pub fn prefix(&self) -> Option<String> {
        let cfg = std::fs::read_to_string(self.out.join("config.json")).ok();
        if let Some(v) = cfg.and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()) {
            if let Some(p) = v["iceoryx2_prefix"].as_str() {
                return Some(p.to_string());
            }
        }
        let rd = std::fs::read_dir(&self.state_dir).ok()?;
        for e in rd.flatten() {
            let t = std::fs::read_to_string(e.path()).ok()?;
            let v: serde_json::Value = serde_json::from_str(&t).ok()?;
            if let Some(p) = v["prefix"].as_str() {
                return Some(p.to_string());
            }
        }
        None
    }

    /// Processes whose command line mentions this run's prefix.
    pub fn leftover_processes(&self) -> Vec<u32> {
        match self.prefix() {
            Some(p) => processes_mentioning(&p),
            None => Vec::new(),
        }
    }

    /// `/dev/shm` entries of this run's prefix.
    pub fn leftover_shm(&self) -> Vec<String> {
        match self.prefix() {
            Some(p) => shm_with_prefix(&p),
            None => Vec::new(),
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        let prefix = self.prefix();
        if let Some(mut c) = self.child.take() {
            // SAFETY: plain kill(2) on our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let deadline = Instant::now() + Duration::from_secs(15);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            // Already exited children refuse the kill; the wait reaps either way.
            c.kill().ok();
            c.wait().ok();
        }
        if let Some(p) = prefix {
            for pid in processes_mentioning(&p) {
                // SAFETY: plain kill(2); the pid mentions our private prefix.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }
            for f in shm_with_prefix(&p) {
                if let Err(e) = std::fs::remove_file(Path::new("/dev/shm").join(&f)) {
                    eprintln!("could not remove /dev/shm/{f}: {e}");
                }
            }
        }
    }
}

pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let me = std::process::id();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if pid == me {
                continue;
            }
            if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd);
                // Zombies have an empty cmdline; only live processes count.
                if cmd.contains(needle) {
                    out.push(pid);
                }
            }
        }
    }
    out
}

pub fn shm_with_prefix(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Polls `f` every 100 ms until it returns Some, or panics after `bound` with `what`.
pub fn wait_for<T>(bound: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + bound;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {bound:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Parses the `orchestrator status` table into (robot, pid, state, restarts).
pub fn parse_status(text: &str) -> Vec<(u32, Option<u32>, String, u32)> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.len() < 9 {
                return None;
            }
            let id = f[0].parse().ok()?;
            let pid = f[1].parse().ok();
            let restarts = f[3].parse().ok()?;
            Some((id, pid, f[2].to_string(), restarts))
        })
        .collect()
}
