//! A rogue process in a live run (issue 14, item 5): `seal-rogue` joins the run's iceoryx2
//! domain and publishes fuzzed envelopes on agent 1's share service and forged statuses on
//! its status service. The run must still finish, and what was refused must be counted.

use std::process::{Command, Stdio};
use std::time::Duration;

use seal_tests::{bin_dir, parse_status, wait_for, Run};

/// The run's iceoryx2 prefix and root folder, from its registry entry.
fn bus_of(run: &Run) -> (String, String) {
    wait_for(Duration::from_secs(60), "the run's registry entry", || {
        for e in std::fs::read_dir(&run.state_dir).ok()?.flatten() {
            let text = std::fs::read_to_string(e.path()).ok()?;
            let v: serde_json::Value = serde_json::from_str(&text).ok()?;
            if let (Some(p), Some(r)) = (v["prefix"].as_str(), v["root_path"].as_str()) {
                return Some((p.to_string(), r.to_string()));
            }
        }
        None
    })
}

#[test]
fn a_rogue_publisher_on_an_agents_services_is_refused_counted_and_the_run_finishes() {
    let mut run = Run::in_two_rooms(2, &["--real-time", "2", "--max-sim-time", "600"]);
    wait_for(Duration::from_secs(60), "a running team", || {
        let rows = parse_status(&String::from_utf8_lossy(&run.client(&["status"]).stdout));
        (rows.len() == 2 && rows.iter().all(|r| r.1.is_some())).then_some(())
    });
    let (prefix, root) = bus_of(&run);
    let rogue = Command::new(bin_dir().join("seal-rogue"))
        .args([
            "--prefix", &prefix, "--root", &root, "--robots", "2", "--target", "1",
        ])
        .args(["--seconds", "6", "--period-ms", "20"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&rogue.stdout);
    assert!(
        rogue.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&rogue.stderr)
    );
    assert!(said.contains("published"), "{said}");

    let code = run.wait(Duration::from_secs(600));
    assert_eq!(code, 0, "{}", run.stderr());
    let r = run.report();
    assert_eq!(r["run"]["finished"], true);
    assert_eq!(r["team"]["collisions"], 0);
    let a = &r["agents"];
    // The orchestrator refused every forged status (none carries a pid of agent 1).
    assert!(a[1]["statuses_rejected"].as_u64().unwrap() > 0, "{}", a[1]);
    assert_eq!(a[0]["statuses_rejected"], 0);
    // Agent 0 listens on agent 1's share service: it refused the broken envelopes, and
    // the orchestrator dropped those whose header did not parse.
    assert!(a[0]["envelopes_rejected"].as_u64().unwrap() > 0, "{}", a[0]);
    assert!(
        a[1]["share_messages_unparsed"].as_u64().unwrap() > 0,
        "{}",
        a[1]
    );
    assert!(run.leftover_processes().is_empty());
    assert!(run.leftover_shm().is_empty());
}
