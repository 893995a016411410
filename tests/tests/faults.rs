//! Faults (issue 14): chaos runs, world-server restarts, cleanup after a crashed
//! orchestrator. Each test has its own prefix, registry and temp dir and leaves /dev/shm as
//! it found it. `SEAL_LONG_TESTS=1` adds the longer variants (a chaos replay, bookstore).

use std::time::Duration;

use seal_tests::{parse_status, processes_mentioning, shm_with_prefix, two_rooms, wait_for, Run};

fn long_tests() -> bool {
    std::env::var_os("SEAL_LONG_TESTS").is_some_and(|v| v != "0")
}

fn assert_clean(run: &Run) {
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

fn progress_explored(run: &Run) -> Vec<f64> {
    let text = std::fs::read_to_string(run.out.join("progress.csv")).expect("progress.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "explored_fraction")
        .expect("explored_fraction column");
    lines
        .map(|l| {
            l.split(',')
                .nth(col)
                .and_then(|v| v.parse().ok())
                .expect("number")
        })
        .collect()
}

fn up_args<'a>(map: &'a str, robots: &'a str, seed: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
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
fn finished_run(dir: tempfile::TempDir, args: &[&str]) -> Run {
    let mut run = Run::start_in(dir, args);
    let code = run.wait(Duration::from_secs(600));
    assert_eq!(code, 0, "run did not finish; stderr:\n{}", run.stderr());
    assert_eq!(run.report()["run"]["finished"], true);
    run
}

/// The team results two runs must share to be "the same run".
fn outcome(r: &serde_json::Value) -> Vec<serde_json::Value> {
    let mut v: Vec<serde_json::Value> = [
        "explored_fraction",
        "total_distance_m",
        "mapping_time_s",
        "collisions",
    ]
    .iter()
    .map(|k| r["team"][k].clone())
    .collect();
    v.push(r["run"]["sim_time_s"].clone());
    v
}

#[test]
fn chaos_kills_agents_at_fixed_ticks_and_the_run_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let args = up_args(&map, "3", "1", &["--chaos", "kill-agent-every=10s"]);
    let run = finished_run(dir, &args);
    let r = run.report();
    let rob = &r["robustness"];
    assert_eq!(rob["chaos"], "kill-agent-every=10s,signal=KILL");
    let faults = rob["faults"].as_array().unwrap();
    let injected: Vec<&serde_json::Value> =
        faults.iter().filter(|f| f["injected"] == true).collect();
    assert!(!injected.is_empty(), "no fault injected: {rob}");
    assert_eq!(injected.len(), faults.len(), "unexpected faults: {rob}");
    for (m, f) in injected.iter().enumerate() {
        // Every 10 s = 50 ticks, delivered at a tick the world had checkpointed.
        assert_eq!(f["tick"].as_u64().unwrap(), 50 * (m as u64 + 1), "{f}");
        assert_eq!(f["signal"], "SIGKILL");
        assert_eq!(f["at_checkpointed_tick"], true, "{f}");
        assert_eq!(f["restarted"], true, "{f}");
        assert!(f["recovery_wall_s"].as_f64().is_some(), "{f}");
    }
    let restarts: u64 = rob["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["restarts"].as_u64().unwrap())
        .sum();
    assert_eq!(restarts, injected.len() as u64);
    assert_eq!(r["team"]["restarts"].as_u64().unwrap(), restarts);
    for a in rob["agents"].as_array().unwrap() {
        // The world held the clock for every restart: no tick went without a command.
        assert_eq!(a["ticks_uncommanded"], 0, "{a}");
        assert_eq!(a["restart_budget_exhausted"], false);
    }
    for a in r["agents"].as_array().unwrap() {
        // The orchestrator's own meter agrees with the agent's count.
        assert_eq!(a["bytes_published"], a["bytes_sent"], "{a}");
        assert!(a["bytes_sent"].as_u64().unwrap() > 0);
    }
    assert_eq!(r["team"]["collisions"], 0);
    let p = progress_explored(&run);
    assert!(
        p.windows(2).all(|w| w[1] >= w[0] - 1e-12),
        "explored area dropped"
    );
    let md = std::fs::read_to_string(run.out.join("report.md")).unwrap();
    assert!(md.contains("## Faults and restarts"), "{md}");
    assert_clean(&run);

    if long_tests() {
        // A lockstep chaos run replays: the same seed and spec give the same run.
        let dir = tempfile::tempdir().unwrap();
        let again = finished_run(dir, &args);
        let r2 = again.report();
        assert_eq!(outcome(&r), outcome(&r2));
        let ticks = |r: &serde_json::Value| -> Vec<serde_json::Value> {
            r["robustness"]["faults"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| serde_json::json!([f["tick"], f["target"]]))
                .collect()
        };
        assert_eq!(ticks(&r), ticks(&r2));
        assert_clean(&again);
    }
}

#[test]
fn a_killed_world_server_resumes_from_its_checkpoint_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let plain = finished_run(tempfile::tempdir().unwrap(), &up_args(&map, "2", "3", &[]));
    let chaos_args = up_args(&map, "2", "3", &["--chaos", "kill-world-every=15s"]);
    let chaos = finished_run(dir, &chaos_args);
    let (rp, rc) = (plain.report(), chaos.report());
    let world = &rc["robustness"]["world_server"];
    let restarts = world["restarts"].as_u64().unwrap();
    assert!(restarts >= 1, "the world was never killed: {world}");
    let resumed: Vec<u64> = world["resumed_at_ticks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert_eq!(resumed, (1..=restarts).map(|m| 75 * m).collect::<Vec<_>>());
    assert_eq!(
        rc["world_server"]["pids"].as_array().unwrap().len() as u64,
        restarts + 1
    );
    // Resumed exactly where it was killed: the run is the run without the kills.
    assert_eq!(outcome(&rp), outcome(&rc));
    assert_eq!(rc["team"]["restarts"], 0);
    let p = progress_explored(&chaos);
    assert!(p.windows(2).all(|w| w[1] >= w[0] - 1e-12));
    assert_clean(&plain);
    assert_clean(&chaos);
}

#[test]
fn an_outside_kill_of_the_world_server_is_survived() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let mut run = Run::start_in(dir, &up_args(&map, "2", "2", &["--real-time", "2"]));
    let world_pid = wait_for(Duration::from_secs(60), "a running team", || {
        let out = String::from_utf8_lossy(&run.client(&["status"]).stdout).into_owned();
        let rows = parse_status(&out);
        let exploring = rows.len() == 2 && rows.iter().all(|r| r.2 == "exploring");
        let pid = out
            .split("world-server pid ")
            .nth(1)
            .and_then(|t| t.split_whitespace().next())
            .and_then(|t| t.parse::<i32>().ok());
        pid.filter(|_| exploring)
    });
    // SAFETY: plain kill(2) of the world-server of our own run.
    unsafe { libc::kill(world_pid, libc::SIGKILL) };
    let code = run.wait(Duration::from_secs(600));
    assert_eq!(code, 0, "run did not finish; stderr:\n{}", run.stderr());
    let r = run.report();
    let world = &r["robustness"]["world_server"];
    assert_eq!(world["restarts"], 1, "{world}");
    let f = &r["robustness"]["faults"][0];
    assert_eq!(f["target"], "world-server");
    assert_eq!(f["injected"], false);
    assert_eq!(f["restarted"], true);
    assert_eq!(r["team"]["collisions"], 0);
    let p = progress_explored(&run);
    assert!(p.windows(2).all(|w| w[1] >= w[0] - 1e-12));
    assert_clean(&run);
}

#[test]
fn a_crashed_orchestrator_is_cleaned_up_and_a_live_run_is_not_touched() {
    let shared = tempfile::tempdir().unwrap();
    let registry = shared.path().join("registry");
    let map = two_rooms(shared.path());
    let map = map.to_str().unwrap().to_string();
    let paced = up_args(&map, "2", "1", &["--real-time", "1"]);
    let mut doomed =
        Run::start_with_registry(tempfile::tempdir().unwrap(), &paced, registry.clone());
    let mut live = Run::start_with_registry(tempfile::tempdir().unwrap(), &paced, registry.clone());
    for run in [&doomed, &live] {
        wait_for(Duration::from_secs(90), "a running team", || {
            let out = run.client(&["status", "--run", run.out.to_str().unwrap()]);
            let rows = parse_status(&String::from_utf8_lossy(&out.stdout));
            (rows.len() == 2 && rows.iter().all(|r| r.1.is_some())).then_some(())
        });
    }
    let prefix = doomed.prefix().expect("prefix of the doomed run");
    let root = doomed.root_path().expect("root of the doomed run");
    let live_prefix = live.prefix().expect("prefix of the live run");
    assert_ne!(prefix, live_prefix);

    // kill -9 of the orchestrator: its children die with it (parent-death signal).
    let pid = doomed.child.as_ref().unwrap().id();
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    doomed.wait(Duration::from_secs(10));
    wait_for(
        Duration::from_secs(30),
        "the dead run's children gone",
        || processes_mentioning(&prefix).is_empty().then_some(()),
    );

    // `clean` (any invocation would do it quietly) removes what is left of that run only.
    let out = doomed.client(&["clean"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&prefix),
        "clean did not name the dead run: {text}"
    );
    assert!(
        !text.contains(&live_prefix),
        "clean touched the live run: {text}"
    );
    assert!(
        shm_with_prefix(&prefix).is_empty(),
        "{:?}",
        shm_with_prefix(&prefix)
    );
    assert!(!root.exists(), "{} left", root.display());
    assert!(
        doomed.prefix().is_none(),
        "registry entry of the dead run left"
    );
    let again = doomed.client(&["clean"]);
    assert!(String::from_utf8_lossy(&again.stdout).contains("nothing to clean"));

    // The live run is intact and comes down normally.
    assert!(!shm_with_prefix(&live_prefix).is_empty());
    let out = live.client(&["status", "--run", live.out.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = live.client(&["down", "--run", live.out.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_ne!(live.wait(Duration::from_secs(60)), 0);
    assert_clean(&live);
    assert_eq!(registry.read_dir().map_or(0, |d| d.count()), 0);
}
