//! End-to-end runs of the real binaries over iceoryx2 (issue: swarm runtime).

use std::time::Duration;

use seal_tests::{parse_status, two_rooms, wait_for, Run};

fn assert_clean(run: &Run) {
    let procs = run.leftover_processes();
    assert!(procs.is_empty(), "processes of the run are left: {procs:?}");
    let shm = run.leftover_shm();
    assert!(
        shm.is_empty(),
        "/dev/shm files of the run are left: {shm:?}"
    );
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

#[test]
fn three_robots_explore_a_small_world_and_leave_nothing_behind() {
    let mut run = Run::in_two_rooms(3, &["--seed", "1", "--max-sim-time", "900"]);
    let code = run.wait(Duration::from_secs(600));
    let r = run.report();
    assert_eq!(code, 0, "up failed; stderr:\n{}", run.stderr());
    assert_eq!(r["run"]["finished"], true);
    let explored = r["team"]["explored_fraction"].as_f64().unwrap();
    assert!(explored >= 0.9, "explored only {explored}");
    assert_eq!(r["team"]["collisions"], 0);
    let agents = r["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 3);
    let mut pids: Vec<u64> = agents.iter().map(|a| a["pid"].as_u64().unwrap()).collect();
    pids.sort();
    pids.dedup();
    assert_eq!(pids.len(), 3, "agents must be separate processes");
    for a in agents {
        let peak = a["peak_rss_mb"].as_f64().unwrap();
        assert!(peak > 0.0);
        // The agent's own memory: sampled, positive, and part of its peak RSS.
        let own = a["peak_anon_rss_mb"].as_f64().unwrap();
        assert!(own > 0.0 && own <= peak, "own {own} MB, peak {peak} MB");
        assert!(a["cpu_percent_realtime"].as_f64().is_some());
        assert!(a["bytes_sent"].as_u64().unwrap() > 0);
        assert!(a["bytes_received"].as_u64().unwrap() > 0);
    }
    for f in [
        "report.md",
        "progress.csv",
        "config.json",
        "maps/ground_truth.png",
        "maps/team.png",
        "maps/team.pgm",
        "maps/team.yaml",
        "maps/agent-0.png",
        "trajectories/agent-0-truth.tum",
        "trajectories/agent-0-estimate.tum",
        "logs/world-server.jsonl",
        "logs/robot-agent-0.jsonl",
        "logs/orchestrator.jsonl",
        "plots/progress.png",
        "plots/localization.png",
        "plots/trajectories.png",
    ] {
        assert!(
            run.out.join(f).exists(),
            "{f} missing from the run directory"
        );
    }
    let p = progress_explored(&run);
    assert!(
        p.windows(2).all(|w| w[1] >= w[0] - 1e-12),
        "explored area dropped"
    );
    assert_clean(&run);
}

#[test]
fn same_seed_gives_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let map_s = map.to_str().unwrap().to_string();
    let mut a = Run::start(&[
        "--robots",
        "2",
        "--map",
        &map_s,
        "--seed",
        "7",
        "--max-sim-time",
        "900",
    ]);
    assert_eq!(a.wait(Duration::from_secs(600)), 0, "{}", a.stderr());
    let mut b = Run::start(&[
        "--robots",
        "2",
        "--map",
        &map_s,
        "--seed",
        "7",
        "--max-sim-time",
        "900",
    ]);
    assert_eq!(b.wait(Duration::from_secs(600)), 0, "{}", b.stderr());
    let (ra, rb) = (a.report(), b.report());
    for k in ["explored_fraction", "total_distance_m", "mapping_time_s"] {
        assert_eq!(
            ra["team"][k], rb["team"][k],
            "{k} differs between identical runs"
        );
    }
    assert_clean(&a);
    assert_clean(&b);
}

#[test]
fn a_killed_agent_comes_back_and_the_run_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    // Paced at 2× real time so there is time to kill agents mid-run.
    let mut run = Run::start_in(
        dir,
        &[
            "--robots",
            "3",
            "--map",
            map.to_str().unwrap(),
            "--seed",
            "2",
            "--real-time",
            "2",
            "--max-sim-time",
            "900",
        ],
    );
    // Wait until the team is exploring, then SIGKILL agent 1 through the orchestrator.
    let before = wait_for(Duration::from_secs(120), "a running team", || {
        let out = run.client(&["status"]);
        let rows = parse_status(&String::from_utf8_lossy(&out.stdout));
        (rows.len() == 3 && rows.iter().all(|r| r.2 == "exploring" && r.1.is_some()))
            .then_some(rows)
    });
    let old_pid = before[1].1.expect("agent 1 pid");
    let out = run.client(&["kill", "--robot", "1", "--signal", "KILL"]);
    assert!(
        out.status.success(),
        "kill failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let new_pid = wait_for(
        Duration::from_secs(60),
        "agent 1 back with a new pid",
        || {
            let out = run.client(&["status"]);
            let rows = parse_status(&String::from_utf8_lossy(&out.stdout));
            rows.get(1)
                .and_then(|r| r.1.filter(|p| *p != old_pid && r.3 == 1))
        },
    );
    // An outside kill -9 of agent 2 is handled the same way.
    let rows = parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
    let pid2 = rows[2].1.expect("agent 2 pid");
    // SAFETY: plain kill(2) of an agent of our own run.
    unsafe { libc::kill(pid2 as i32, libc::SIGKILL) };
    wait_for(Duration::from_secs(60), "agent 2 back", || {
        let rows = parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
        rows.get(2)
            .and_then(|r| r.1.filter(|p| *p != pid2 && r.3 == 1))
    });

    // A graceful restart through the orchestrator.
    let out = run.client(&["restart", "--robot", "0"]);
    assert!(
        out.status.success(),
        "restart failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_for(Duration::from_secs(60), "agent 0 restarted", || {
        let rows = parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
        rows.first()
            .and_then(|r| (r.3 == 1 && r.1.is_some()).then_some(()))
    });

    let code = run.wait(Duration::from_secs(900));
    assert_eq!(code, 0, "run did not finish; stderr:\n{}", run.stderr());
    let r = run.report();
    assert_eq!(r["agents"][0]["restarts"], 1);
    assert_eq!(r["agents"][1]["restarts"], 1);
    assert_eq!(r["agents"][1]["pid"].as_u64().unwrap(), new_pid as u64);
    assert_eq!(r["agents"][2]["restarts"], 1);
    assert_eq!(r["team"]["restarts"], 3);
    assert_eq!(r["team"]["collisions"], 0);
    let p = progress_explored(&run);
    assert!(
        p.windows(2).all(|w| w[1] >= w[0] - 1e-12),
        "explored area dropped after a kill"
    );
    assert_clean(&run);
}

/// Two robots in the two-room world at 2× real time, both agents up.
fn running_pair() -> Run {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let run = Run::start_in(
        dir,
        &[
            "--robots",
            "2",
            "--map",
            map.to_str().unwrap(),
            "--real-time",
            "2",
        ],
    );
    wait_for(Duration::from_secs(60), "a running team", || {
        let rows = parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
        (rows.len() == 2 && rows.iter().all(|r| r.1.is_some())).then_some(())
    });
    run
}

#[test]
fn down_tears_the_team_down_and_still_reports() {
    let mut run = running_pair();
    let out = run.client(&["down"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let code = run.wait(Duration::from_secs(60));
    assert_ne!(code, 0, "an interrupted run is not a finished run");
    let r = run.report();
    assert_eq!(r["run"]["finished"], false);
    assert_clean(&run);
}

#[test]
fn ctrl_c_on_up_tears_the_team_down() {
    let mut run = running_pair();
    let pid = run.child.as_ref().unwrap().id();
    // SAFETY: plain kill(2) of our own child, as a terminal's Ctrl-C would send it.
    unsafe { libc::kill(pid as i32, libc::SIGINT) };
    let code = run.wait(Duration::from_secs(60));
    assert_ne!(code, 0);
    assert_eq!(run.report()["run"]["finished"], false);
    assert_clean(&run);
}

#[test]
fn bad_maps_fail_with_a_message_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.yaml");
    let run = Run::start(&["--map", missing.to_str().unwrap()]);
    let mut run = run;
    let code = run.wait(Duration::from_secs(30));
    assert_ne!(code, 0);
    assert!(
        run.stderr().contains("nope.yaml"),
        "stderr: {}",
        run.stderr()
    );

    let yaml = dir.path().join("bad.yaml");
    std::fs::write(dir.path().join("bad.pgm"), b"P5\n10 10\n255\n\x00\x01").unwrap();
    std::fs::write(
        &yaml,
        "image: bad.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let mut run = Run::start(&["--map", yaml.to_str().unwrap()]);
    assert_ne!(run.wait(Duration::from_secs(30)), 0);
    assert!(run.stderr().contains("bad.pgm"), "stderr: {}", run.stderr());
}

#[test]
fn client_commands_without_a_run_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(seal_tests::orchestrator())
        .arg("status")
        .env("SEAL_STATE_DIR", dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no `orchestrator up` is running"));
}

#[test]
fn seal_rrt_and_voronoi_strategies_finish_the_bookstore() {
    for strategy in ["seal", "rrt", "voronoi"] {
        let mut run = Run::start(&[
            "--robots",
            "3",
            "--strategy",
            strategy,
            "--mapping",
            "log-odds",
            "--max-sim-time",
            "1500",
        ]);
        let code = run.wait(Duration::from_secs(600));
        assert_eq!(code, 0, "{strategy}: {}", run.stderr());
        let r = run.report();
        assert_eq!(r["run"]["strategy"], strategy);
        assert!(
            r["team"]["explored_fraction"].as_f64().unwrap() >= 0.9,
            "{strategy}"
        );
        assert_eq!(r["team"]["collisions"], 0, "{strategy}");
        if strategy == "seal" {
            // Algorithm 2's state at the end of the run, drawn by every agent.
            for i in 0..3 {
                let f = format!("maps/hull-{i}.png");
                assert!(run.out.join(&f).exists(), "{f} missing");
            }
        }
        assert_clean(&run);
    }
}

/// Issue: localization without global positions. Every `--localization` mode runs the
/// bookstore with three robots, finishes, and reports its mode's fields: the own-pose ATE
/// always, the neighbour-position ALE where the mode estimates neighbours (null in
/// `odometry`, which places none).
#[test]
fn every_localization_mode_runs_the_bookstore_and_reports_its_fields() {
    for mode in ["seal", "dgorl", "odometry", "known-start"] {
        // The localization comparison of the issue: frontier goals on the log-odds map, so
        // only the localization differs between the modes.
        let mut run = Run::start(&[
            "--robots",
            "3",
            "--localization",
            mode,
            "--strategy",
            "nearest-frontier",
            "--mapping",
            "log-odds",
            "--max-sim-time",
            "1500",
        ]);
        let code = run.wait(Duration::from_secs(900));
        assert_eq!(code, 0, "{mode}: {}", run.stderr());
        let r = run.report();
        assert_eq!(r["run"]["localization"], mode);
        assert_eq!(r["run"]["finished"], true, "{mode}");
        assert_eq!(r["team"]["collisions"], 0, "{mode}");
        assert!(r["team"]["ate_m"].as_f64().is_some(), "{mode}: ate_m");
        let ale = &r["team"]["ale_m"];
        if mode == "odometry" {
            assert!(ale.is_null(), "odometry places no neighbour, ale {ale}");
        } else {
            assert!(ale.as_f64().is_some(), "{mode}: ale_m");
            assert!(r["team"]["ale_coverage"].as_f64().unwrap() > 0.0, "{mode}");
        }
        for a in r["agents"].as_array().unwrap() {
            assert!(a.get("ale_m").is_some(), "{mode}: agents[].ale_m");
        }
        assert!(run.out.join("plots/relative-localization.png").exists());
        let csv = std::fs::read_to_string(run.out.join("progress.csv")).unwrap();
        assert!(csv
            .lines()
            .next()
            .unwrap()
            .contains("agent_0_relative_error_m"));
        if mode == "seal" {
            // SEAL corrects its own pose against its map: better than dead reckoning on
            // the same seed, which drifts by decimetres over a bookstore run.
            let ate = r["team"]["ate_m"].as_f64().unwrap();
            assert!(ate < 0.2, "seal ate {ate}");
            assert!(r["team"]["explored_fraction"].as_f64().unwrap() >= 0.95);
        }
        assert_clean(&run);
    }
}

/// Issue: SEAL GP mapping. Three robots with `--mapping gp` (and the default SEAL
/// localization) finish the bookstore, and each sends at most the paper's 1.2 MB.
#[test]
fn gp_mapping_finishes_the_bookstore_within_the_paper_byte_budget() {
    let mut run = Run::start(&["--robots", "3", "--mapping", "gp", "--max-sim-time", "1200"]);
    let code = run.wait(Duration::from_secs(900));
    assert_eq!(code, 0, "{}", run.stderr());
    let r = run.report();
    assert_eq!(r["run"]["mapping"], "gp");
    assert_eq!(r["run"]["finished"], true);
    assert!(r["team"]["explored_fraction"].as_f64().unwrap() >= 0.95);
    assert_eq!(r["team"]["collisions"], 0);
    for a in r["agents"].as_array().unwrap() {
        let sent = a["bytes_sent"].as_u64().unwrap();
        assert!(sent <= 1_200_000, "agent {} sent {sent} B", a["id"]);
        assert!(sent > 0);
    }
    for i in 0..3 {
        for kind in ["mean", "variance", "belief"] {
            let f = format!("maps/gp-{kind}-{i}.png");
            assert!(run.out.join(&f).exists(), "{f} missing");
        }
    }
    assert_clean(&run);
}
