//! Faults (issue 14 items 3 and 4): world-server restarts (by chaos and from outside) and
//! cleanup after a crashed orchestrator (by `clean` and by the next invocation). Each test
//! has its own prefix, registry and temp dir and leaves /dev/shm as it found it.
//! `SEAL_LONG_TESTS=1` adds a built-in world with the world-server killed every 60 s.
//! Chaos runs of agents: chaos.rs.

use std::time::Duration;

use seal_tests::{
    assert_explored_never_drops, assert_left_nothing, fast_up_args, finished_run, long_tests,
    outcome, parse_status, processes_mentioning, shm_with_prefix, two_rooms, wait_for, Run,
};

#[test]
fn a_killed_world_server_resumes_from_its_checkpoint_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let plain = finished_run(
        tempfile::tempdir().unwrap(),
        &fast_up_args(&map, "2", "3", &[]),
    );
    let chaos_args = fast_up_args(&map, "2", "3", &["--chaos", "kill-world-every=15s"]);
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
    for i in 0..2 {
        let truth =
            |r: &Run| std::fs::read(r.out.join(format!("trajectories/agent-{i}-truth.tum")));
        assert_eq!(truth(&plain).unwrap(), truth(&chaos).unwrap(), "agent {i}");
    }
    assert_explored_never_drops(&chaos);
    assert_left_nothing(&plain);
    assert_left_nothing(&chaos);
}

#[test]
fn an_outside_kill_of_the_world_server_is_survived() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let mut run = Run::start_in(dir, &fast_up_args(&map, "2", "2", &["--real-time", "2"]));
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
    assert_explored_never_drops(&run);
    assert_left_nothing(&run);
}

#[test]
fn a_crashed_orchestrator_is_cleaned_up_and_a_live_run_is_not_touched() {
    let shared = tempfile::tempdir().unwrap();
    let registry = shared.path().join("registry");
    let map = two_rooms(shared.path());
    let map = map.to_str().unwrap().to_string();
    let paced = fast_up_args(&map, "2", "1", &["--real-time", "1"]);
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
    assert_left_nothing(&live);
    assert_eq!(registry.read_dir().map_or(0, |d| d.count()), 0);
}

#[test]
fn the_next_invocation_after_a_crashed_orchestrator_cleans_up() {
    let shared = tempfile::tempdir().unwrap();
    let registry = shared.path().join("registry");
    let map = two_rooms(shared.path());
    let map = map.to_str().unwrap().to_string();
    let paced = fast_up_args(&map, "2", "1", &["--real-time", "1"]);
    let mut doomed =
        Run::start_with_registry(tempfile::tempdir().unwrap(), &paced, registry.clone());
    wait_for(Duration::from_secs(90), "a running team", || {
        let out = doomed.client(&["status"]);
        let rows = parse_status(&String::from_utf8_lossy(&out.stdout));
        (rows.len() == 2 && rows.iter().all(|r| r.1.is_some())).then_some(())
    });
    let prefix = doomed.prefix().expect("prefix of the doomed run");
    let root = doomed.root_path().expect("root of the doomed run");
    assert!(!shm_with_prefix(&prefix).is_empty());
    let pid = doomed.child.as_ref().unwrap().id();
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    doomed.wait(Duration::from_secs(10));

    // The next `up` (sharing the registry) cleans up before it starts, says so on stderr,
    // and runs as usual.
    let short = ["--robots", "1", "--map", &map, "--max-sim-time", "5"];
    let mut next = Run::start_with_registry(tempfile::tempdir().unwrap(), &short, registry.clone());
    assert_eq!(next.wait(Duration::from_secs(120)), 1, "{}", next.stderr());
    let said = next.stderr();
    assert!(
        said.contains("cleaned up after run") && said.contains(&prefix),
        "the next up did not say it cleaned up: {said}"
    );
    assert!(processes_mentioning(&prefix).is_empty());
    assert!(
        shm_with_prefix(&prefix).is_empty(),
        "{:?}",
        shm_with_prefix(&prefix)
    );
    assert!(!root.exists(), "{} left", root.display());
    assert_eq!(
        next.report()["run"]["end_reason"],
        "max sim time 5 s reached"
    );
    assert_left_nothing(&next);
    assert_eq!(registry.read_dir().map_or(0, |d| d.count()), 0);
    // Its logs stay: the run folder is the user's.
    assert!(doomed.out.join("logs").exists());
}

/// The world-server of a built-in world killed every 60 simulated seconds: the run
/// finishes and is the run without the kills. `SEAL_LONG_TESTS=1`.
#[test]
fn long_world_kills_on_a_built_in_world_change_nothing() {
    if !long_tests() {
        eprintln!("skipped: set SEAL_LONG_TESTS=1");
        return;
    }
    let base = ["--world", "bookstore", "--robots", "3", "--seed", "2"];
    let plain = finished_run(tempfile::tempdir().unwrap(), &base);
    let mut args = base.to_vec();
    args.extend(["--chaos", "kill-world-every=60s"]);
    let chaos = finished_run(tempfile::tempdir().unwrap(), &args);
    let world = &chaos.report()["robustness"]["world_server"];
    assert!(world["restarts"].as_u64().unwrap() >= 1, "{world}");
    assert_eq!(outcome(&plain.report()), outcome(&chaos.report()));
    assert_explored_never_drops(&chaos);
    assert_left_nothing(&plain);
    assert_left_nothing(&chaos);
}
