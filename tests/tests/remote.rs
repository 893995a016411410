//! Issue 17: agents on another host over zenoh, tested on one machine with two iceoryx2
//! domains (separate prefixes and roots) and the zenoh hop on loopback.
//!
//! The binaries must be built with zenoh (`cargo build --release --features remote`), which
//! the default build leaves out; so these tests run only with `SEAL_REMOTE_TESTS=1`:
//!
//! ```text
//! cargo build --release --features remote
//! SEAL_REMOTE_TESTS=1 cargo test --release -p seal-tests --test remote
//! ```

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use seal_tests::*;

/// False (and says so) unless `SEAL_REMOTE_TESTS=1`.
fn remote_tests_enabled(test: &str) -> bool {
    if std::env::var("SEAL_REMOTE_TESTS").is_ok_and(|v| v == "1") {
        return true;
    }
    eprintln!(
        "skipped {test}: set SEAL_REMOTE_TESTS=1 and build with \
         `cargo build --release --features remote` to run it"
    );
    false
}

/// A TCP port on 127.0.0.1 that nobody listens on right now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// A prefix of our own for the joined domain.
fn join_prefix(port: u16) -> String {
    format!(
        "seal_{:08x}_",
        (std::process::id() << 16) ^ port as u32 ^ 0x5a5a_0000
    )
}

/// `orchestrator join` as a child; on drop, killed with its agents and its shared memory
/// removed (also when the test fails).
struct Joined {
    child: Option<Child>,
    prefix: String,
    dir: PathBuf,
    stderr: PathBuf,
}

impl Joined {
    fn start(port: u16, dir: &Path, state_dir: &Path) -> Joined {
        let prefix = join_prefix(port);
        let jdir = dir.join("joined");
        let stderr = dir.join("join.stderr");
        let child = Command::new(orchestrator())
            .args(["join", "--zenoh-connect"])
            .arg(format!("tcp/127.0.0.1:{port}"))
            .arg("--dir")
            .arg(&jdir)
            .arg(format!("--prefix={prefix}"))
            .args(["--domain", "second", "--placement-timeout", "120"])
            .env("SEAL_STATE_DIR", state_dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("spawn join");
        Joined {
            child: Some(child),
            prefix,
            dir: jdir,
            stderr,
        }
    }

    /// Waits (bounded) for the join to end; its exit code.
    fn wait(&mut self, bound: Duration) -> i32 {
        let deadline = Instant::now() + bound;
        let c = self.child.as_mut().unwrap();
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                return s.code().unwrap_or(-1);
            }
            assert!(
                Instant::now() < deadline,
                "join did not end within {bound:?}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }
}

impl Drop for Joined {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            c.kill().ok();
            c.wait().ok();
        }
        for pid in processes_mentioning(&self.prefix) {
            // SAFETY: plain kill(2); the pid mentions our private prefix.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
        for f in shm_with_prefix(&self.prefix) {
            std::fs::remove_file(Path::new("/dev/shm").join(&f)).ok();
        }
    }
}

const FAST: [&str; 12] = [
    "--robots",
    "3",
    "--seed",
    "5",
    "--strategy",
    "nearest-frontier",
    "--localization",
    "known-start",
    "--mapping",
    "log-odds",
    "--max-sim-time",
    "900",
];

#[test]
fn agent_two_in_a_second_domain_gives_the_single_domain_numbers() {
    if !remote_tests_enabled("agent_two_in_a_second_domain_gives_the_single_domain_numbers") {
        return;
    }
    let single = finished_run(tempfile::tempdir().unwrap(), &FAST);
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut args = FAST.to_vec();
    args.extend(["--remote", "2", "--zenoh-listen", listen.as_str()]);
    let mut joined = Joined::start(port, dir.path(), &state_dir);
    let mut run = Run::start_with_registry(dir, &args, state_dir);
    let code = run.wait(Duration::from_secs(600));
    assert_eq!(
        code,
        0,
        "two-domain run failed:\n{}\njoin:\n{}",
        run.stderr(),
        joined.stderr()
    );
    assert_eq!(
        joined.wait(Duration::from_secs(60)),
        0,
        "join:\n{}",
        joined.stderr()
    );
    let (a, b) = (single.report(), run.report());
    assert_eq!(
        outcome(&a),
        outcome(&b),
        "exploration differs across domains"
    );
    // Agent 2 really ran in the second domain: its pid is one the join started.
    let log = std::fs::read_to_string(joined.dir.join("logs/robot-agent-2.jsonl")).unwrap();
    assert!(
        log.contains("agent ready"),
        "agent 2 did not run on the joined host"
    );
    assert!(!b["agents"][2]["pids"].as_array().unwrap().is_empty());
    // Its fused map came back, so map_ssim is computed as on one host.
    assert_eq!(a["team"]["map_ssim"], b["team"]["map_ssim"]);
    assert_left_nothing(&run);
    assert!(
        shm_with_prefix(&joined.prefix).is_empty(),
        "joined domain's /dev/shm left"
    );
    assert!(processes_mentioning(&joined.prefix).is_empty());
}

#[test]
fn killing_the_remote_agent_restarts_it_through_join() {
    if !remote_tests_enabled("killing_the_remote_agent_restarts_it_through_join") {
        return;
    }
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut args = FAST.to_vec();
    // Paced at 2× real time so there is time to kill the agent mid-run.
    args.extend([
        "--real-time",
        "2",
        "--remote",
        "2",
        "--zenoh-listen",
        &listen,
    ]);
    let mut joined = Joined::start(port, dir.path(), &state_dir);
    let mut run = Run::start_with_registry(dir, &args, state_dir);
    let status =
        |run: &Run| parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
    let before = wait_for(
        Duration::from_secs(120),
        "agent 2 exploring on the joined host",
        || {
            let rows = status(&run);
            (rows.len() == 3 && rows[2].2 == "exploring" && rows[2].1.is_some()).then_some(rows)
        },
    );
    let old_pid = before[2].1.unwrap();
    assert!(
        processes_mentioning(&joined.prefix).contains(&old_pid),
        "agent 2 (pid {old_pid}) is not in the joined domain"
    );
    let out = run.client(&["kill", "--robot", "2", "--signal", "KILL"]);
    assert!(
        out.status.success(),
        "kill failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let new_pid = wait_for(
        Duration::from_secs(60),
        "agent 2 back with a new pid",
        || {
            status(&run)
                .get(2)
                .and_then(|r| r.1.filter(|p| *p != old_pid && r.3 == 1))
        },
    );
    assert!(processes_mentioning(&joined.prefix).contains(&new_pid));
    let code = run.wait(Duration::from_secs(900));
    assert_eq!(
        code,
        0,
        "run failed:\n{}\njoin:\n{}",
        run.stderr(),
        joined.stderr()
    );
    assert_eq!(
        joined.wait(Duration::from_secs(60)),
        0,
        "join:\n{}",
        joined.stderr()
    );
    let r = run.report();
    assert_eq!(r["agents"][2]["restarts"], 1);
    let pids: Vec<u64> = r["agents"][2]["pids"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p.as_u64())
        .collect();
    assert_eq!(pids, vec![old_pid as u64, new_pid as u64]);
    assert!(
        fault_list(&r)
            .iter()
            .any(|f| f.to_string().contains("agent-2")),
        "the kill is not among the faults: {:?}",
        fault_list(&r)
    );
    assert_left_nothing(&run);
    assert!(
        shm_with_prefix(&joined.prefix).is_empty(),
        "joined domain's /dev/shm left"
    );
    assert!(processes_mentioning(&joined.prefix).is_empty());
}
