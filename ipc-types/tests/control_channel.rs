//! The orchestrator ↔ bridge control channel keeps a whole burst of reports: a joined host
//! announces every agent at once (a `Started` and a meter each), and the orchestrator reads
//! them only between ticks. Real iceoryx2 services in a private prefix and root.

use ipc_types::limits::MAX_CONTROL_BYTES;
use ipc_types::transport::{self, BusSpec};

/// Removes the test's shared memory and root folder, also when the test fails.
struct Cleanup(BusSpec);

impl Drop for Cleanup {
    fn drop(&mut self) {
        if let Ok(dir) = std::fs::read_dir("/dev/shm") {
            for e in dir.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.0.prefix) {
                    std::fs::remove_file(e.path()).ok();
                }
            }
        }
        std::fs::remove_dir_all(&self.0.root_path).ok();
    }
}

fn bus(robots: usize, test: u32) -> Cleanup {
    let tag = format!("{:08x}{test}", std::process::id());
    Cleanup(BusSpec {
        prefix: format!("sealctl_{tag}_"),
        root_path: format!("/tmp/seal-iox2-ctltest-{tag}"),
        robots,
    })
}

#[test]
fn a_burst_of_two_reports_per_robot_arrives_whole() {
    let robots = 12;
    let guard = bus(robots, 1);
    let spec = &guard.0;
    let node = spec.node("ctl-test").unwrap();
    let sub = transport::control_subscriber(spec, &node, "seal/test/report").unwrap();
    let publ = transport::control_publisher(spec, &node, "seal/test/report").unwrap();
    // Everything a joined host may send at once for its agents, and the bridge meter.
    let burst = 2 * robots + 1;
    for i in 0..burst {
        let payload = format!("{{\"started\":{i}}}");
        let s = publ.loan_slice_uninit(payload.len()).unwrap();
        s.write_from_slice(payload.as_bytes()).send().unwrap();
    }
    let mut got = Vec::new();
    while let Some(s) = sub.receive().unwrap() {
        got.push(String::from_utf8(s.payload().to_vec()).unwrap());
    }
    let want: Vec<String> = (0..burst).map(|i| format!("{{\"started\":{i}}}")).collect();
    assert_eq!(got, want, "every report of the burst, in order");
}

#[test]
fn a_control_message_up_to_the_bound_fits_and_a_larger_one_is_refused() {
    let guard = bus(3, 2);
    let spec = &guard.0;
    let node = spec.node("ctl-test-size").unwrap();
    let _sub = transport::control_subscriber(spec, &node, "seal/test/size").unwrap();
    let publ = transport::control_publisher(spec, &node, "seal/test/size").unwrap();
    assert!(publ.loan_slice_uninit(MAX_CONTROL_BYTES).is_ok());
    assert!(publ.loan_slice_uninit(MAX_CONTROL_BYTES + 1).is_err());
}
