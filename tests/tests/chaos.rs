//! Chaos mode (issue 14 items 1 and 6): agents killed at seeded simulated times, the run
//! finishes, the report lists every fault and each agent's downtime, a chaos run replays,
//! an exhausted restart budget says so. Each test has its own prefix, registry and temp dir
//! and leaves /dev/shm as it found it. `SEAL_LONG_TESTS=1` adds the acceptance
//! runs (bookstore and small-house, seeds 1–3, with and without chaos).

use std::time::Duration;

use seal_tests::{
    assert_explored_never_drops, assert_left_nothing, fast_up_args, fault_list, finished_run,
    long_tests, outcome, progress_column, two_rooms, Run,
};

/// Asserts what every finished `kill-agent-every` chaos run must show, given the fault
/// period in ticks; returns the number of faults injected.
fn assert_chaos_report(run: &Run, period_ticks: u64) -> usize {
    let r = run.report();
    let rob = &r["robustness"];
    let faults = rob["faults"].as_array().unwrap();
    assert!(!faults.is_empty(), "no fault injected: {rob}");
    for (m, f) in faults.iter().enumerate() {
        // Every fault injected by chaos, at the period's ticks, where the world had
        // checkpointed the tick (the replayable point), and the victim came back.
        assert_eq!(f["injected"], true, "an unexpected fault: {f}");
        assert_eq!(f["tick"].as_u64().unwrap(), period_ticks * (m as u64 + 1));
        assert_eq!(f["signal"], "SIGKILL");
        assert!(f["target"].as_str().unwrap().starts_with("agent-"), "{f}");
        assert_eq!(f["at_checkpointed_tick"], true, "{f}");
        assert_eq!(f["restarted"], true, "{f}");
        assert!(f["recovery_wall_s"].as_f64().unwrap() > 0.0, "{f}");
    }
    assert_eq!(
        rob["faults_injected"].as_u64().unwrap(),
        faults.len() as u64
    );
    let agents = rob["agents"].as_array().unwrap();
    let restarts: u64 = agents.iter().map(|a| a["restarts"].as_u64().unwrap()).sum();
    assert_eq!(restarts, faults.len() as u64);
    assert_eq!(r["team"]["restarts"].as_u64().unwrap(), restarts);
    for a in agents {
        let killed = faults.iter().filter(|f| f["robot"] == a["id"]).count() as u64;
        assert_eq!(a["restarts"].as_u64().unwrap(), killed, "{a}");
        // Down for a while after each kill (wall time), never uncommanded (the world held
        // the clock until the new incarnation said hello).
        assert_eq!(
            a["downtime_wall_s"].as_f64().unwrap() > 0.0,
            killed > 0,
            "{a}"
        );
        assert_eq!(a["ticks_uncommanded"], 0, "{a}");
        assert_eq!(a["restart_budget_exhausted"], false, "{a}");
    }
    for a in r["agents"].as_array().unwrap() {
        // The orchestrator's own meter of the share service agrees with the agent's count
        // (the agent's count survives its restarts through the checkpoint).
        assert!(a["bytes_sent"].as_u64().unwrap() > 0, "{a}");
        assert_eq!(a["bytes_published"], a["bytes_sent"], "{a}");
    }
    assert_eq!(r["team"]["collisions"], 0);
    assert_explored_never_drops(run);
    assert_resumed_from_the_fault_tick(run);
    let md = std::fs::read_to_string(run.out.join("report.md")).unwrap();
    assert!(md.contains("## Faults and restarts"), "{md}");
    assert!(
        md.contains("| agent | restarts | downtime (wall s)"),
        "{md}"
    );
    faults.len()
}

/// The orchestrator's share period (`runtime/children.rs`): an agent checkpoints every
/// this many ticks.
const SHARE_PERIOD_TICKS: u64 = 5;

/// Every killed agent resumed from its newest checkpoint at or before the fault's tick: the
/// agent writes it before it answers the tick, so a fault injected once every answer of
/// tick `k` is in never finds only the one before (a run that resumed from the older one at
/// random did not replay).
fn assert_resumed_from_the_fault_tick(run: &Run) {
    let r = run.report();
    let faults = r["robustness"]["faults"].as_array().unwrap();
    for a in r["agents"].as_array().unwrap() {
        let id = a["id"].as_u64().unwrap();
        let killed: Vec<u64> = faults
            .iter()
            .filter(|f| f["robot"].as_u64() == Some(id))
            .map(|f| f["tick"].as_u64().unwrap())
            .collect();
        let log = run.out.join(format!("logs/robot-agent-{id}.jsonl"));
        let text = std::fs::read_to_string(&log).unwrap();
        let resumed: Vec<u64> = text
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|v| v["fields"]["message"] == "resumed from checkpoint")
            .map(|v| v["fields"]["tick"].as_u64().unwrap())
            .collect();
        assert_eq!(
            resumed.len(),
            killed.len(),
            "agent {id}: {resumed:?} {killed:?}"
        );
        for (k, t) in killed.iter().zip(&resumed) {
            assert!(
                t <= k && k - t < SHARE_PERIOD_TICKS,
                "agent {id} killed at tick {k} resumed from the checkpoint of tick {t}"
            );
        }
    }
}

/// The run's files that must be byte-identical on a replay: the true trajectories.
fn truth_trajectories(run: &Run, robots: usize) -> Vec<Vec<u8>> {
    (0..robots)
        .map(|i| {
            let p = run.out.join(format!("trajectories/agent-{i}-truth.tum"));
            std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        })
        .collect()
}

#[test]
fn a_chaos_run_on_a_built_in_world_finishes_and_lists_its_faults() {
    // small-house, the paper's stack, an agent killed every 20 simulated seconds.
    let args = [
        "--world",
        "small-house",
        "--robots",
        "2",
        "--seed",
        "1",
        "--max-sim-time",
        "900",
        "--chaos",
        "kill-agent-every=20s",
    ];
    let run = finished_run(tempfile::tempdir().unwrap(), &args);
    let r = run.report();
    assert_eq!(r["robustness"]["chaos"], "kill-agent-every=20s,signal=KILL");
    assert_eq!(r["robustness"]["max_restarts"], 100);
    // 20 s at the 0.2 s control period.
    let n = assert_chaos_report(&run, 100);
    assert!(n >= 3, "only {n} faults");
    assert!(r["team"]["explored_fraction"].as_f64().unwrap() > 0.95);
    assert_eq!(r["robustness"]["world_server"]["restarts"], 0);
    assert_left_nothing(&run);
}

#[test]
fn a_chaos_run_replays_to_the_same_run() {
    // Bounded in simulated time: what matters is that the two runs are one run.
    let args = [
        "--world",
        "small-house",
        "--robots",
        "2",
        "--seed",
        "2",
        "--max-sim-time",
        "80",
        "--chaos",
        "kill-agent-every=15s,seed=7",
    ];
    let mut runs = Vec::new();
    for _ in 0..2 {
        let mut run = Run::start_in(tempfile::tempdir().unwrap(), &args);
        let code = run.wait(Duration::from_secs(300));
        assert_eq!(code, 1, "ends at the time bound; stderr:\n{}", run.stderr());
        assert_eq!(
            run.report()["robustness"]["faults"]
                .as_array()
                .unwrap()
                .len(),
            5
        );
        assert_resumed_from_the_fault_tick(&run);
        runs.push(run);
    }
    let (a, b) = (runs[0].report(), runs[1].report());
    assert_eq!(
        a["robustness"]["chaos"],
        "kill-agent-every=15s,signal=KILL,seed=7"
    );
    assert_eq!(fault_list(&a), fault_list(&b));
    assert_eq!(outcome(&a), outcome(&b));
    for k in ["explored_fraction", "lidar_coverage_fraction"] {
        assert_eq!(
            progress_column(&runs[0], k),
            progress_column(&runs[1], k),
            "{k}"
        );
    }
    for (i, (x, y)) in a["agents"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["agents"].as_array().unwrap())
        .enumerate()
    {
        for k in [
            "explored_fraction",
            "distance_m",
            "ate_m",
            "bytes_sent",
            "bytes_received",
        ] {
            assert_eq!(x[k], y[k], "agent {i} {k}");
        }
    }
    assert_eq!(
        truth_trajectories(&runs[0], 2),
        truth_trajectories(&runs[1], 2)
    );
    for run in &runs {
        assert_left_nothing(run);
    }
}

/// A slow disk does not move a killed agent's resume point: the agent writes its
/// checkpoint before it answers the tick, so a fault injected once every answer of the tick
/// is in finds it (when the write came after the answer, this robot — which checkpoints on
/// the fault ticks — resumed from the checkpoint one share period older).
#[test]
fn a_slow_checkpoint_write_still_resumes_from_the_fault_tick() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    // The fast stack, one robot, a fault every 30 ticks (a multiple of the share period).
    let args = fast_up_args(&map, "1", "1", &["--chaos", "kill-agent-every=6s"]);
    let env = [("SEAL_CHECKPOINT_DELAY_MS", "300")];
    let mut run = Run::start_in_env(dir, &args, &env);
    let code = run.wait(Duration::from_secs(300));
    assert_eq!(code, 0, "stderr:\n{}", run.stderr());
    let faults = run.report()["robustness"]["faults"]
        .as_array()
        .unwrap()
        .len();
    assert!(faults >= 2, "only {faults} faults");
    assert_resumed_from_the_fault_tick(&run);
    assert_left_nothing(&run);
}

#[test]
fn chaos_on_a_small_map_finishes_with_the_fast_stack() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let args = fast_up_args(&map, "3", "1", &["--chaos", "kill-agent-every=10s"]);
    let run = finished_run(dir, &args);
    assert_chaos_report(&run, 50);
    assert_left_nothing(&run);
}

#[test]
fn an_exhausted_restart_budget_ends_the_run_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map = map.to_str().unwrap().to_string();
    let extra = ["--chaos", "kill-agent-every=2s", "--max-restarts", "1"];
    let mut run = Run::start_in(dir, &fast_up_args(&map, "1", "1", &extra));
    let code = run.wait(Duration::from_secs(120));
    assert_eq!(code, 1, "stderr:\n{}", run.stderr());
    assert!(
        run.stderr().contains("restart budget exhausted"),
        "{}",
        run.stderr()
    );
    let r = run.report();
    assert_eq!(r["run"]["finished"], false);
    let why = r["run"]["end_reason"].as_str().unwrap();
    assert!(
        why.starts_with("restart budget exhausted: agent 0"),
        "{why}"
    );
    assert!(why.contains("--max-restarts 1"), "{why}");
    let a = &r["robustness"]["agents"][0];
    assert_eq!(a["restarts"], 1, "{a}");
    assert_eq!(a["restart_budget_exhausted"], true, "{a}");
    let faults = r["robustness"]["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 2, "{faults:?}");
    assert_eq!(faults[0]["restarted"], true);
    assert_eq!(faults[1]["restarted"], false);
    // The world held the tick after the fatal fault (tick 20): the run ends there.
    assert_eq!(faults[1]["tick"], 20);
    assert_eq!(r["run"]["sim_time_s"].as_f64().unwrap(), 4.0);
    assert_left_nothing(&run);
}

/// The acceptance runs: with `kill-agent-every=20s` every run finishes, explored
/// never drops, 0 collisions, mapping time within 1.5× of the run without chaos, nothing
/// left. About 20 minutes on 2 cores; `SEAL_LONG_TESTS=1`.
#[test]
fn long_chaos_runs_finish_close_to_the_runs_without_chaos() {
    if !long_tests() {
        eprintln!("skipped: set SEAL_LONG_TESTS=1");
        return;
    }
    for world in ["bookstore", "small-house"] {
        for seed in ["1", "2", "3"] {
            let base = ["--world", world, "--seed", seed, "--max-sim-time", "1800"];
            let plain = finished_run(tempfile::tempdir().unwrap(), &base);
            let mut args = base.to_vec();
            args.extend(["--chaos", "kill-agent-every=20s"]);
            let chaos = finished_run(tempfile::tempdir().unwrap(), &args);
            assert_chaos_report(&chaos, 100);
            let t = |r: &Run| r.report()["team"]["mapping_time_s"].as_f64().unwrap();
            let (tp, tc) = (t(&plain), t(&chaos));
            eprintln!("{world} seed {seed}: mapping time {tp:.1} s without chaos, {tc:.1} s with");
            assert!(tc <= 1.5 * tp, "{world} seed {seed}: {tc} s vs {tp} s");
            assert_left_nothing(&plain);
            assert_left_nothing(&chaos);
        }
    }
}
