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

/// SEAL's own default stack (seal / seal / gp), seed 5, the rest as [`FAST`].
const SEAL_DEFAULT: [&str; 6] = ["--robots", "3", "--seed", "5", "--max-sim-time", "900"];

/// The numbers of report.json two runs of one seed must share beyond [`outcome`]: the
/// fused map's SSIM, localization error, the goals and the bytes the agents shared.
fn more_numbers(r: &serde_json::Value) -> Vec<serde_json::Value> {
    let mut v: Vec<serde_json::Value> = ["map_ssim", "ate_m", "ale_m", "goals_total"]
        .iter()
        .map(|k| r["team"][k].clone())
        .collect();
    for a in r["agents"].as_array().expect("agents") {
        v.push(a["distance_m"].clone());
        v.push(a["bytes_published"].clone());
    }
    v
}

/// Runs `args` with the robots `remote` on a joined host (second iceoryx2 domain, zenoh on
/// loopback) until both `up` and `join` have exited 0.
fn joined_run(args: &[&str], remote: &str) -> (Run, Joined) {
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut two = args.to_vec();
    two.extend(["--remote", remote, "--zenoh-listen", listen.as_str()]);
    let mut joined = Joined::start(port, dir.path(), &state_dir);
    let mut run = Run::start_with_registry(dir, &two, state_dir);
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
    (run, joined)
}

/// Runs `args` on one host, then again with agent 2 on a joined host (second iceoryx2
/// domain, zenoh on loopback), and checks that both give the same numbers and that both
/// domains are left clean.
fn same_numbers_with_agent_two_joined(args: &[&str]) {
    let single = finished_run(tempfile::tempdir().unwrap(), args);
    let (run, joined) = joined_run(args, "2");
    let (a, b) = (single.report(), run.report());
    assert_eq!(
        outcome(&a),
        outcome(&b),
        "exploration differs across domains"
    );
    // Its fused map came back, so map_ssim is computed as on one host.
    assert_eq!(
        more_numbers(&a),
        more_numbers(&b),
        "map, localization or sharing differs across domains"
    );
    // Agent 2 really ran in the second domain.
    let log = std::fs::read_to_string(joined.dir.join("logs/robot-agent-2.jsonl")).unwrap();
    assert!(
        log.contains("agent ready"),
        "agent 2 did not run on the joined host"
    );
    assert!(!b["agents"][2]["pids"].as_array().unwrap().is_empty());
    // Metered on its host like a local agent: its CPU came back with its `Stopped`.
    let cpu = b["agents"][2]["cpu_percent_realtime"]
        .as_f64()
        .unwrap_or(0.0);
    assert!(cpu > 0.0, "agent 2's CPU not metered: {:#}", b["agents"][2]);
    assert!(b["agents"][2]["peak_rss_mb"].as_f64().unwrap_or(0.0) > 0.0);
    assert!(
        b["remote"]["hosts"]["2"].is_string(),
        "agent 2's host unknown: {:#}",
        b["remote"]
    );
    // The hop was metered: the main bridge sent and received frames.
    let main = &b["remote"]["bridges"][0];
    assert_eq!(main["name"], "main", "{:#}", b["remote"]);
    assert!(main["sent"]["frames"].as_u64().unwrap() > 0);
    assert!(main["received"]["frames"].as_u64().unwrap() > 0);
    assert_left_nothing(&run);
    assert!(
        shm_with_prefix(&joined.prefix).is_empty(),
        "joined domain's /dev/shm left"
    );
    assert!(processes_mentioning(&joined.prefix).is_empty());
}

#[test]
fn agent_two_in_a_second_domain_gives_the_single_domain_numbers() {
    if !remote_tests_enabled("agent_two_in_a_second_domain_gives_the_single_domain_numbers") {
        return;
    }
    same_numbers_with_agent_two_joined(&FAST);
}

#[test]
fn seal_default_stack_across_domains_gives_the_single_domain_numbers() {
    if !remote_tests_enabled("seal_default_stack_across_domains_gives_the_single_domain_numbers") {
        return;
    }
    same_numbers_with_agent_two_joined(&SEAL_DEFAULT);
}

/// Five of six agents on the joined host: each one is seen running (its `Started` arrives
/// although the host announces all five at once), ends "done" and is metered. With a
/// 4-report buffer between bridge and orchestrator, one of six remote agents was never
/// seen, and the run could not end (12 robots, 6 + 6).
#[test]
fn every_agent_of_a_larger_joined_team_is_seen_done_and_metered() {
    if !remote_tests_enabled("every_agent_of_a_larger_joined_team_is_seen_done_and_metered") {
        return;
    }
    let mut args = FAST.to_vec();
    args[1] = "6";
    let (run, joined) = joined_run(&args, "1,2,3,4,5");
    let r = run.report();
    assert_eq!(r["run"]["finished"], true, "{:#}", r["run"]);
    for i in 1..6 {
        let a = &r["agents"][i];
        assert!(
            !a["pids"].as_array().unwrap().is_empty(),
            "agent {i} never seen: {a:#}"
        );
        assert_eq!(a["final_state"], "done", "agent {i}");
        assert!(
            a["cpu_percent_realtime"].as_f64().unwrap_or(0.0) > 0.0,
            "agent {i}: {a:#}"
        );
        assert!(
            r["remote"]["hosts"][i.to_string()].is_string(),
            "agent {i}'s host"
        );
    }
    assert_left_nothing(&run);
    assert!(
        shm_with_prefix(&joined.prefix).is_empty(),
        "joined domain's /dev/shm left"
    );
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

/// The pid of the run's `orchestrator bridge` (its command line names the run's prefix).
fn bridge_pid(prefix: &str) -> Option<u32> {
    processes_mentioning(prefix).into_iter().find(|pid| {
        std::fs::read(format!("/proc/{pid}/cmdline"))
            .is_ok_and(|c| c.split(|b| *b == 0).nth(1) == Some(b"bridge".as_slice()))
    })
}

/// Sim times of a TUM trajectory (`t x y z qx qy qz qw` a line).
fn tum_times(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect()
}

#[test]
fn killing_the_bridge_is_a_link_failure_and_the_run_recovers() {
    if !remote_tests_enabled("killing_the_bridge_is_a_link_failure_and_the_run_recovers") {
        return;
    }
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let listen = format!("tcp/127.0.0.1:{port}");
    let mut args = FAST.to_vec();
    // Paced at 2× real time so there is time to kill the bridge mid-run.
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
    wait_for(
        Duration::from_secs(120),
        "agent 2 exploring on the joined host",
        || {
            let rows = status(&run);
            (rows.len() == 3 && rows[2].2 == "exploring").then_some(())
        },
    );
    let prefix = run.prefix().expect("the run's prefix");
    let old = bridge_pid(&prefix).expect("the bridge process");
    // SAFETY: plain kill(2) of the bridge this run spawned (its command line names our prefix).
    unsafe { libc::kill(old as i32, libc::SIGKILL) };
    let new = wait_for(Duration::from_secs(30), "a new bridge", || {
        bridge_pid(&prefix).filter(|p| *p != old)
    });
    assert_ne!(new, old);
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
    assert_eq!(r["run"]["finished"], true, "{:#}", r["run"]);
    assert_eq!(r["remote"]["bridge_restarts"], 1, "{:#}", r["remote"]);
    let faults = r["robustness"]["faults"].as_array().unwrap();
    let link = faults
        .iter()
        .find(|f| f["target"] == "bridge")
        .unwrap_or_else(|| panic!("no link failure among the faults: {faults:?}"));
    assert!(
        link["signal"].as_str().unwrap().starts_with("link failure"),
        "{link}"
    );
    assert_eq!(link["pid"], old);
    assert_eq!(link["restarted"], true);
    // The agent kept its incarnation (the link failed, not the agent) ...
    assert_eq!(r["agents"][2]["restarts"], 0);
    // ... and its statuses crossed the new bridge: its estimate goes on after the failure.
    let failed_at = link["sim_time_s"].as_f64().unwrap();
    let times = tum_times(&run.out.join("trajectories/agent-2-estimate.tum"));
    let last = times.last().copied().unwrap_or(0.0);
    assert!(
        last > failed_at + 10.0,
        "agent 2's estimate ends at {last} s, the bridge failed at {failed_at} s"
    );
    assert_left_nothing(&run);
    assert!(
        shm_with_prefix(&joined.prefix).is_empty(),
        "joined domain's /dev/shm left"
    );
    assert!(processes_mentioning(&joined.prefix).is_empty());
}
