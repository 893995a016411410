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

    /// Starts `orchestrator up` with `robots` robots on the two-room map ([`two_rooms`])
    /// in a fresh temp dir, plus `args`.
    pub fn in_two_rooms(robots: usize, args: &[&str]) -> Run {
        let dir = tempfile::tempdir().expect("tempdir");
        let map = two_rooms(dir.path());
        let (n, map) = (robots.to_string(), map.display().to_string());
        let mut all = vec!["--robots", n.as_str(), "--map", map.as_str()];
        all.extend_from_slice(args);
        Self::start_in(dir, &all)
    }

    pub fn start_in(dir: tempfile::TempDir, args: &[&str]) -> Run {
        Self::start_in_env(dir, args, &[])
    }

    /// [`Run::start_in`] with extra environment variables for the orchestrator (its
    /// children inherit them).
    pub fn start_in_env(dir: tempfile::TempDir, args: &[&str], env: &[(&str, &str)]) -> Run {
        let state_dir = dir.path().join("state");
        Self::start_with_registry_env(dir, args, state_dir, env)
    }

    /// [`Run::start_in`] with the run registry at `state_dir` (runs that share one see
    /// each other, as runs on one machine do).
    pub fn start_with_registry(dir: tempfile::TempDir, args: &[&str], state_dir: PathBuf) -> Run {
        Self::start_with_registry_env(dir, args, state_dir, &[])
    }

    fn start_with_registry_env(
        dir: tempfile::TempDir,
        args: &[&str],
        state_dir: PathBuf,
        env: &[(&str, &str)],
    ) -> Run {
        let out = dir.path().join("run");
        let stdout_path = dir.path().join("up.stdout");
        let stderr_path = dir.path().join("up.stderr");
        let child = Command::new(orchestrator())
            .arg("up")
            .args(args)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .env("SEAL_STATE_DIR", &state_dir)
            .envs(env.iter().copied())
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
        self.run_value("iceoryx2_prefix", "prefix")
    }

    /// The run's iceoryx2 root folder, from the registry while running or config.json after.
    pub fn root_path(&self) -> Option<PathBuf> {
        self.run_value("iceoryx2_root", "root_path")
            .map(PathBuf::from)
    }

    /// `key` of config.json, else `registry_key` of the run's registry entry.
    fn run_value(&self, key: &str, registry_key: &str) -> Option<String> {
        let cfg = std::fs::read_to_string(self.out.join("config.json")).ok();
        if let Some(v) = cfg.and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()) {
            if let Some(p) = v[key].as_str() {
                return Some(p.to_string());
            }
        }
        // The registry may be shared with other runs: only this run's entry.
        let out = std::fs::canonicalize(&self.out).unwrap_or_else(|_| self.out.clone());
        let rd = std::fs::read_dir(&self.state_dir).ok()?;
        for e in rd.flatten() {
            let Ok(t) = std::fs::read_to_string(e.path()) else {
                continue;
            };
            let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) else {
                continue;
            };
            if v["run_dir"].as_str().map(PathBuf::from) != Some(out.clone()) {
                continue;
            }
            if let Some(p) = v[registry_key].as_str() {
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
        let root = self.root_path();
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
        if let Some(r) = root.filter(|r| r.starts_with("/tmp/seal-iox2")) {
            if let Err(e) = std::fs::remove_dir_all(&r) {
                if e.kind() != std::io::ErrorKind::NotFound {
                    eprintln!("could not remove {}: {e}", r.display());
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

// ---- Helpers of the fault tests (faults.rs, chaos.rs) ----

/// `SEAL_LONG_TESTS=1`: the long variants (built-in worlds, seeds 1–3) run too.
pub fn long_tests() -> bool {
    std::env::var_os("SEAL_LONG_TESTS").is_some_and(|v| v != "0")
}

/// Nothing of `run` is left: no process carrying its prefix, no `/dev/shm` file of its
/// prefix, no iceoryx2 root folder.
pub fn assert_left_nothing(run: &Run) {
    let procs = run.leftover_processes();
    assert!(procs.is_empty(), "processes of the run are left: {procs:?}");
    let shm = run.leftover_shm();
    assert!(
        shm.is_empty(),
        "/dev/shm files of the run are left: {shm:?}"
    );
    if let Some(root) = run.root_path() {
        assert!(!root.exists(), "iceoryx2 root {} is left", root.display());
    }
}

/// progress.csv's `column`, one value a sample.
pub fn progress_column(run: &Run, column: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(run.out.join("progress.csv")).expect("progress.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == column)
        .unwrap_or_else(|| panic!("no {column} column in progress.csv"));
    lines
        .map(|l| {
            l.split(',')
                .nth(col)
                .and_then(|v| v.parse().ok())
                .expect("number")
        })
        .collect()
}

/// The team's explored area never drops from one progress sample to the next.
pub fn assert_explored_never_drops(run: &Run) {
    let p = progress_column(run, "explored_fraction");
    assert!(!p.is_empty(), "no progress samples");
    if let Some(w) = p.windows(2).find(|w| w[1] < w[0] - 1e-12) {
        panic!("explored area dropped from {} to {}", w[0], w[1]);
    }
}

/// `up` with the fast stack (nearest-frontier, known-start, log-odds) on `map`.
pub fn fast_up_args<'a>(
    map: &'a str,
    robots: &'a str,
    seed: &'a str,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut a = vec![
        "--robots",
        robots,
        "--map",
        map,
        "--seed",
        seed,
        "--strategy",
        "nearest-frontier",
        "--localization",
        "known-start",
        "--mapping",
        "log-odds",
        "--max-sim-time",
        "900",
    ];
    a.extend_from_slice(extra);
    a
}

/// Runs `up` to its end in `dir`; panics with its stderr if it did not finish.
pub fn finished_run(dir: tempfile::TempDir, args: &[&str]) -> Run {
    let mut run = Run::start_in(dir, args);
    let code = run.wait(Duration::from_secs(600));
    assert_eq!(code, 0, "run did not finish; stderr:\n{}", run.stderr());
    assert_eq!(run.report()["run"]["finished"], true);
    run
}

/// The team results two runs must share to be "the same run".
pub fn outcome(r: &serde_json::Value) -> Vec<serde_json::Value> {
    let mut v: Vec<serde_json::Value> = [
        "explored_fraction",
        "total_distance_m",
        "mapping_time_s",
        "collisions",
        "restarts",
    ]
    .iter()
    .map(|k| r["team"][k].clone())
    .collect();
    v.push(r["run"]["sim_time_s"].clone());
    v.push(r["run"]["end_reason"].clone());
    v
}

/// The faults of a report as (tick, target, signal, injected).
pub fn fault_list(r: &serde_json::Value) -> Vec<serde_json::Value> {
    r["robustness"]["faults"]
        .as_array()
        .expect("robustness.faults")
        .iter()
        .map(|f| serde_json::json!([f["tick"], f["target"], f["signal"], f["injected"]]))
        .collect()
}
