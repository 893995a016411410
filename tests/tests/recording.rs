//! Recording, live view and replay of a run (issue 16): `recording.mcap` read back with the
//! `mcap` crate, the Foxglove WebSocket protocol spoken by a plain client, and the same
//! lockstep results with and without either.

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, Grid};
use foxglove::Decode;
use ipc_types::tiles::{TileStore, CELL_M};
use seal_tests::{two_rooms, wait_for, Run};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

/// Control period of the default config (s).
const DT_S: f64 = 0.2;

/// Messages of a recording per topic: (log time ns, payload), plus each topic's schema
/// name and message encoding.
struct Recording {
    messages: BTreeMap<String, Vec<(u64, Vec<u8>)>>,
    schemas: BTreeMap<String, (String, String)>,
}

fn read_recording(path: &Path) -> Recording {
    let bytes = std::fs::read(path).expect("recording.mcap exists");
    // A finished recording has its summary (written at teardown).
    let summary = mcap::read::Summary::read(&bytes)
        .expect("summary parses")
        .expect("recording has a summary");
    assert!(summary.stats.is_some(), "summary has statistics");
    let mut rec = Recording {
        messages: BTreeMap::new(),
        schemas: BTreeMap::new(),
    };
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("every message reads");
        let topic = m.channel.topic.clone();
        let schema = m
            .channel
            .schema
            .as_ref()
            .map_or(String::new(), |s| s.name.clone());
        rec.schemas
            .entry(topic.clone())
            .or_insert((schema, m.channel.message_encoding.clone()));
        rec.messages
            .entry(topic)
            .or_default()
            .push((m.log_time, m.data.into_owned()));
    }
    rec
}

/// Cells of the occupancy field of a grid, by global cell index of its frame.
fn grid_cells(g: &Grid) -> BTreeMap<(i64, i64), i8> {
    let f = g
        .fields
        .iter()
        .find(|f| f.name == "occupancy")
        .expect("occupancy field");
    let pos = g
        .pose
        .as_ref()
        .and_then(|p| p.position.as_ref())
        .expect("pose");
    let cell = g.cell_size.as_ref().expect("cell size").x;
    assert!(
        (cell - CELL_M).abs() < 1e-9,
        "map grids are at the map resolution"
    );
    let (cx0, cy0) = ((pos.x / cell).round() as i64, (pos.y / cell).round() as i64);
    let (cols, stride, row) = (
        g.column_count as usize,
        g.cell_stride as usize,
        g.row_stride as usize,
    );
    let rows = g.data.len() / row;
    let mut out = BTreeMap::new();
    for r in 0..rows {
        for c in 0..cols {
            let v = g.data[r * row + c * stride + f.offset as usize] as i8;
            if v != 0 {
                out.insert((cx0 + c as i64, cy0 + r as i64), v);
            }
        }
    }
    out
}

fn fused_map(run: &Run, robot: usize) -> TileStore {
    let p = run.out.join(format!("checkpoints/agent-{robot}.fused"));
    let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let (_, _, tiles) = ipc_types::tilefile::decode(&bytes).expect("fused map decodes");
    let mut s = TileStore::default();
    for t in &tiles {
        s.insert(t);
    }
    s
}

fn two_robot_args(map: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "--robots",
        "2",
        "--map",
        map.to_str().unwrap(),
        "--seed",
        "3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn start(dir: tempfile::TempDir, args: &[String]) -> Run {
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    Run::start_in(dir, &refs)
}

#[test]
fn a_full_recording_reads_back_with_its_channels_counts_times_and_final_maps() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let args = two_robot_args(&map, &["--max-sim-time", "40", "--record", "full"]);
    let mut run = start(dir, &args);
    let code = run.wait(Duration::from_secs(300));
    assert!(code == 0 || code == 1, "up failed: {}", run.stderr());
    let report = run.report();
    let sim_time_s = report["run"]["sim_time_s"].as_f64().unwrap();
    let last_tick = (sim_time_s / DT_S).round() as u64;
    let ticks = last_tick + 1;
    let rec = read_recording(&run.out.join("recording.mcap"));

    // Channels and their well-known schemas.
    for (topic, schema) in [
        ("/tf", "foxglove.FrameTransforms"),
        ("/robots", "foxglove.SceneUpdate"),
        ("/radio/links", "foxglove.SceneUpdate"),
        ("/world/map", "foxglove.Grid"),
        ("/log", "foxglove.Log"),
        ("/robot_0/pose_truth", "foxglove.PoseInFrame"),
        ("/robot_1/pose_estimate", "foxglove.PoseInFrame"),
        ("/robot_0/map", "foxglove.Grid"),
        ("/robot_1/belief", "foxglove.Grid"),
        ("/robot_0/map_fused", "foxglove.Grid"),
        ("/robot_0/plan", "foxglove.SceneUpdate"),
        ("/robot_1/frontiers", "foxglove.SceneUpdate"),
        ("/robot_0/hull", "foxglove.SceneUpdate"),
        ("/robot_0/scan", "foxglove.LaserScan"),
        ("/robot_1/radio", "seal.RadioView"),
        ("/robot_0/metrics", "seal.AgentMetrics"),
        ("/team/progress", "seal.TeamProgress"),
    ] {
        let got = rec.schemas.get(topic);
        assert!(
            got.is_some_and(|(s, _)| s == schema),
            "{topic}: expected schema {schema}, got {got:?}"
        );
        let enc = &got.unwrap().1;
        let want = if schema.starts_with("seal.") {
            "json"
        } else {
            "protobuf"
        };
        assert_eq!(enc, want, "{topic} encoding");
    }

    // Counts follow the ticks and the sample rates; times are simulated time.
    let times = |t: &str| -> Vec<u64> { rec.messages[t].iter().map(|m| m.0).collect() };
    let tf = times("/tf");
    assert_eq!(
        tf.len() as u64,
        ticks,
        "/tf once per tick (0..={last_tick})"
    );
    for (k, &t) in tf.iter().enumerate() {
        assert_eq!(t, (k as f64 * DT_S * 1e9).round() as u64, "/tf {k} at k·dt");
    }
    for i in 0..2 {
        assert_eq!(times(&format!("/robot_{i}/pose_truth")).len() as u64, ticks);
        let metrics = times(&format!("/robot_{i}/metrics"));
        assert_eq!(metrics.len() as u64, last_tick / 5 + 1, "metrics at 1 Hz");
        assert!(metrics.iter().all(|t| t % 1_000_000_000 == 0));
        let scans = times(&format!("/robot_{i}/scan"));
        assert!(
            scans.len() as u64 + 2 >= ticks && scans.len() as u64 <= ticks,
            "{} scans for {ticks} ticks",
            scans.len()
        );
        let maps = times(&format!("/robot_{i}/map"));
        assert!(!maps.is_empty() && maps.len() as u64 <= last_tick / 5 + 2);
        // Full: every second (and once more at the end when the map changed since).
        let (last, rest) = maps.split_last().unwrap();
        assert!(rest.iter().all(|t| t % 1_000_000_000 == 0), "{maps:?}");
        assert!(*last <= (sim_time_s * 1e9).round() as u64);
        assert!(!rec.messages[&format!("/robot_{i}/plan")].is_empty());
    }
    let progress = std::fs::read_to_string(run.out.join("progress.csv")).unwrap();
    assert_eq!(
        rec.messages["/team/progress"].len(),
        progress.lines().count() - 1,
        "one progress message per progress.csv row"
    );
    assert_eq!(rec.messages["/world/map"].len() as u64, last_tick / 50 + 1);
    let end_ns = (sim_time_s * 1e9).round() as u64;
    for (topic, msgs) in &rec.messages {
        assert!(
            msgs.iter().all(|m| m.0 <= end_ns),
            "{topic} has a message after the end of the run"
        );
    }
    let tf0 = FrameTransforms::decode(&rec.messages["/tf"][0].1[..]).unwrap();
    assert!(tf0
        .transforms
        .iter()
        .any(|t| t.parent_frame_id == "world" && t.child_frame_id == "odom_1"));

    // The final fused-map grid holds exactly the agent's final fused map.
    for i in 0..2 {
        let msgs = &rec.messages[&format!("/robot_{i}/map_fused")];
        assert_eq!(msgs.len(), 1, "one final fused map per agent");
        let g = Grid::decode(&msgs[0].1[..]).unwrap();
        assert_eq!(g.frame_id, format!("odom_{i}"));
        let cells = grid_cells(&g);
        let fused = fused_map(&run, i);
        let mut expected = BTreeMap::new();
        for (&(tx, ty), (_, c)) in &fused.tiles {
            for (j, &v) in c.iter().enumerate() {
                if v != 0 {
                    let (cx, cy) = (j % 32, j / 32);
                    expected.insert((tx as i64 * 32 + cx as i64, ty as i64 * 32 + cy as i64), v);
                }
            }
        }
        assert!(!expected.is_empty(), "agent {i} mapped something");
        assert_eq!(
            cells, expected,
            "fused-map grid of agent {i} differs from its fused map"
        );
    }

    // The replay draws it without Foxglove.
    let out = std::process::Command::new(seal_tests::orchestrator())
        .arg("replay")
        .arg(&run.out)
        .args(["--every", "10"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replay = run.out.join("replay");
    let html = std::fs::read_to_string(replay.join("index.html")).unwrap();
    let frames = (last_tick as f64 * DT_S / 10.0).ceil() as usize + 1;
    for f in 0..frames {
        let name = format!("frame-{f:04}.png");
        assert!(replay.join(&name).exists(), "{name} missing");
        assert!(html.contains(&name));
    }
}

/// A port nobody listens on now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

fn next_message(ws: &mut tungstenite::WebSocket<TcpStream>, deadline: Instant) -> Option<Message> {
    while Instant::now() < deadline {
        match ws.read() {
            Ok(m) => return Some(m),
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => panic!("live view connection failed: {e}"),
        }
    }
    None
}

#[test]
fn the_live_view_speaks_the_foxglove_protocol_while_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let args = two_robot_args(
        &map,
        &[
            "--max-sim-time",
            "60",
            "--real-time",
            "3",
            "--record",
            "off",
            "--view",
            &addr,
        ],
    );
    let mut run = start(dir, &args);
    let stream = wait_for(Duration::from_secs(60), "the live view to listen", || {
        TcpStream::connect_timeout(&addr.parse().unwrap(), Duration::from_millis(200)).ok()
    });
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let mut req = format!("ws://{addr}/").into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::client(req, stream).expect("websocket handshake");
    assert_eq!(
        resp.headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.sdk.v1")
    );

    // serverInfo, then the channel advertisements.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut server_info = None;
    let mut channels: BTreeMap<String, u64> = BTreeMap::new();
    while server_info.is_none() || !channels.contains_key("/tf") {
        let Some(m) = next_message(&mut ws, deadline) else {
            panic!("no serverInfo/advertise: info {server_info:?}, channels {channels:?}");
        };
        if let Message::Text(t) = m {
            let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
            match v["op"].as_str() {
                Some("serverInfo") => server_info = Some(v),
                Some("advertise") => {
                    for c in v["channels"].as_array().unwrap() {
                        channels.insert(
                            c["topic"].as_str().unwrap().to_string(),
                            c["id"].as_u64().unwrap(),
                        );
                    }
                }
                _ => {}
            }
        }
    }
    let info = server_info.unwrap();
    assert_eq!(info["name"], "seal-swarm");
    assert!(info["capabilities"]
        .as_array()
        .unwrap()
        .iter()
        .any(|c| c == "time"));
    for t in [
        "/robot_0/map",
        "/robot_1/plan",
        "/radio/links",
        "/robot_0/metrics",
    ] {
        assert!(channels.contains_key(t), "{t} not advertised: {channels:?}");
    }

    // Subscribe to /tf and receive messages as the run goes on.
    let sub = serde_json::json!({"op": "subscribe",
        "subscriptions": [{"id": 7, "channelId": channels["/tf"]}]});
    ws.send(Message::text(sub.to_string())).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut stamps = Vec::new();
    while stamps.len() < 5 {
        let Some(m) = next_message(&mut ws, deadline) else {
            panic!("only {} /tf messages arrived", stamps.len());
        };
        if let Message::Binary(b) = m {
            if b.first() != Some(&1) {
                continue; // a time message (opcode 2), not message data
            }
            let sub_id = u32::from_le_bytes(b[1..5].try_into().unwrap());
            assert_eq!(sub_id, 7);
            let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
            let tf = FrameTransforms::decode(&b[13..]).expect("a FrameTransforms payload");
            assert!(tf.transforms.iter().any(|t| t.child_frame_id == "base_1"));
            stamps.push(log_time);
        }
    }
    assert!(
        stamps.windows(2).all(|w| w[1] > w[0]),
        "simulated time advances: {stamps:?}"
    );
    ws.close(None).ok(); // the server may already be closing as the run ends
    drop(ws);
    let code = run.wait(Duration::from_secs(120));
    assert!(code == 0 || code == 1, "up failed: {}", run.stderr());
    assert!(
        !run.out.join("recording.mcap").exists(),
        "--record off writes no file"
    );
}

/// A report without what is metered on the wall clock (pids, CPU, RSS, wall time, RTF)
/// or names the run (its id): everything else a lockstep run computes.
fn computed(mut r: serde_json::Value) -> serde_json::Value {
    for k in ["run_id", "wall_time_s", "real_time_factor"] {
        r["run"].as_object_mut().unwrap().remove(k);
    }
    let metered = [
        "pid",
        "pids",
        "peak_rss_mb",
        "peak_anon_rss_mb",
        "cpu_percent_realtime",
    ];
    for a in r["agents"].as_array_mut().unwrap() {
        for k in metered {
            a.as_object_mut().unwrap().remove(k);
        }
    }
    r.as_object_mut().unwrap().remove("world_server");
    r.as_object_mut().unwrap().remove("orchestrator");
    r
}

#[test]
fn recording_and_live_view_do_not_change_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let map = two_rooms(dir.path());
    let plain = two_robot_args(&map, &["--max-sim-time", "30", "--record", "off"]);
    let watched = two_robot_args(
        &map,
        &[
            "--max-sim-time",
            "30",
            "--record",
            "light",
            "--view",
            "127.0.0.1:0",
        ],
    );
    let mut a = start(tempfile::tempdir().unwrap(), &plain);
    assert!(
        matches!(a.wait(Duration::from_secs(300)), 0 | 1),
        "{}",
        a.stderr()
    );
    let mut b = start(tempfile::tempdir().unwrap(), &watched);
    assert!(
        matches!(b.wait(Duration::from_secs(300)), 0 | 1),
        "{}",
        b.stderr()
    );
    let (ra, rb) = (a.report(), b.report());
    assert!(ra["team"]["explored_fraction"].as_f64().unwrap() > 0.0);
    let (ca, cb) = (computed(ra), computed(rb));
    for part in ["run", "team", "agents"] {
        assert_eq!(
            ca[part], cb[part],
            "report.json {part} differs with --record/--view"
        );
    }
    assert_eq!(ca, cb, "report.json differs with --record/--view");
    assert!(
        !a.out.join("recording.mcap").exists(),
        "--record off writes no file"
    );

    // Light: maps every 5 s (when changed) plus the final one, no scans.
    let rec = read_recording(&b.out.join("recording.mcap"));
    assert!(
        !rec.messages.contains_key("/robot_0/scan"),
        "light has no scans"
    );
    assert!(!rec.schemas.contains_key("/robot_0/scan"));
    let sim_time_s = cb["run"]["sim_time_s"].as_f64().unwrap();
    let last_tick = (sim_time_s / DT_S).round() as u64;
    assert_eq!(rec.messages["/tf"].len() as u64, last_tick + 1);
    for i in 0..2 {
        let maps: Vec<u64> = rec.messages[&format!("/robot_{i}/map")]
            .iter()
            .map(|m| m.0)
            .collect();
        let (_, rest) = maps.split_last().unwrap();
        assert!(rest.iter().all(|t| t % 5_000_000_000 == 0), "{maps:?}");
        assert!(maps.len() as u64 <= last_tick / 25 + 2, "{maps:?}");
        let radio = &rec.messages[&format!("/robot_{i}/radio")];
        assert!(
            radio.iter().all(|m| m.0 % 1_000_000_000 == 0),
            "radio at 1 Hz"
        );
    }
    drop(dir);
}
