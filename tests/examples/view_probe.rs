//! A command-line Foxglove WebSocket client for `up --view` (issue 16): connects, subscribes
//! to every advertised channel and counts what arrives until the server closes, then prints
//! messages and bytes per topic. It is how the live view's cost was measured with a
//! subscribed client (README, *Watching a run*).
//!
//! `cargo run --release -p seal-tests --example view_probe -- 127.0.0.1:8765 [WAIT_S]`
//! (WAIT_S: seconds to keep trying to connect, default 60).

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn main() {
    let mut args = std::env::args().skip(1);
    let addr: SocketAddr = match args.next().map(|a| a.parse()) {
        Some(Ok(a)) => a,
        _ => {
            eprintln!("usage: view_probe HOST:PORT [WAIT_S]");
            std::process::exit(2);
        }
    };
    let wait_s: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(60);
    match probe(addr, Duration::from_secs(wait_s)) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("view_probe: {e}");
            std::process::exit(1);
        }
    }
}

fn connect(addr: SocketAddr, wait: Duration) -> Result<TcpStream, String> {
    let deadline = Instant::now() + wait;
    loop {
        match TcpStream::connect_timeout(&addr, Duration::from_millis(200)) {
            Ok(s) => return Ok(s),
            Err(e) if Instant::now() >= deadline => {
                return Err(format!("cannot connect to {addr}: {e}"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(100)),
        }
    }
}

fn probe(addr: SocketAddr, wait: Duration) -> Result<(), String> {
    let stream = connect(addr, wait)?;
    stream
        .set_read_timeout(Some(Duration::from_millis(500)))
        .map_err(|e| e.to_string())?;
    let mut req = format!("ws://{addr}/")
        .into_client_request()
        .map_err(|e| e.to_string())?;
    let proto = "foxglove.sdk.v1".parse().map_err(|_| "header")?;
    req.headers_mut().insert("Sec-WebSocket-Protocol", proto);
    let (mut ws, _) = tungstenite::client(req, stream).map_err(|e| e.to_string())?;
    let start = Instant::now();
    // subscription id → topic; per topic (messages, bytes).
    let mut subs: BTreeMap<u32, String> = BTreeMap::new();
    let mut counts: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    loop {
        let m = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
            {
                continue
            }
            Err(_) => break, // the run ended and the server closed
        };
        match m {
            Message::Text(t) => {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str()) else {
                    continue;
                };
                if v["op"] != "advertise" {
                    continue;
                }
                let mut list = Vec::new();
                for c in v["channels"].as_array().into_iter().flatten() {
                    let (Some(id), Some(topic)) = (c["id"].as_u64(), c["topic"].as_str()) else {
                        continue;
                    };
                    let sid = subs.len() as u32 + 1;
                    subs.insert(sid, topic.to_string());
                    list.push(serde_json::json!({"id": sid, "channelId": id}));
                }
                let sub = serde_json::json!({"op": "subscribe", "subscriptions": list});
                if ws.send(Message::text(sub.to_string())).is_err() {
                    break;
                }
            }
            Message::Binary(b) if b.first() == Some(&1) && b.len() >= 13 => {
                let sid = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let topic = subs.get(&sid).cloned().unwrap_or_else(|| "?".into());
                let c = counts.entry(topic).or_default();
                c.0 += 1;
                c.1 += (b.len() - 13) as u64;
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    let (n, bytes) = counts.values().fold((0, 0), |(n, b), c| (n + c.0, b + c.1));
    for (t, (m, b)) in &counts {
        println!("{t}\t{m} messages\t{b} bytes");
    }
    println!(
        "total: {n} messages, {:.1} MB over {:.1} s, {} channels subscribed",
        bytes as f64 / 1e6,
        start.elapsed().as_secs_f64(),
        subs.len()
    );
    Ok(())
}
