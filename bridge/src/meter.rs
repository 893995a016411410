//! What one bridge carried: frames and bytes per direction and kind, frames lost (gaps in
//! the sender's sequence numbers), undecodable frames, and the one-way latency of received
//! frames (receiver's clock minus sender's stamp: exact on one host, offset by the clock
//! difference between two hosts).

use serde::Serialize;

use crate::frame::{Header, Kind};

/// At most this many latency samples are kept (one per received frame; the first ones).
const MAX_SAMPLES: usize = 2_000_000;

#[derive(Debug, Clone, Default, Serialize)]
pub struct Counts {
    pub frames: u64,
    pub bytes: u64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Latency {
    pub samples: u64,
    pub p50_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub max_us: Option<f64>,
}

/// A snapshot, as written to `bridge-<name>.json` and into report.json.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Snapshot {
    pub name: String,
    pub wall_s: f64,
    pub sent: Counts,
    pub received: Counts,
    pub sent_by_kind: std::collections::BTreeMap<String, Counts>,
    pub received_by_kind: std::collections::BTreeMap<String, Counts>,
    /// Frames missing from the senders' sequences.
    pub lost_frames: u64,
    /// Frames refused by the decoder (or of a kind/size the receiver does not take).
    pub refused_frames: u64,
    pub latency: Latency,
    /// Seconds from the first frame this bridge sent or received to the last (null: none
    /// yet); the rates below are over this span, so the wait for a joining host and the
    /// teardown do not dilute them.
    pub active_s: Option<f64>,
    /// Frames per second, sent and received together, over `active_s`.
    pub frames_per_s: Option<f64>,
    /// Bytes per second, sent and received together, over `active_s`.
    pub bytes_per_s: Option<f64>,
}

#[derive(Debug)]
pub struct Meter {
    name: String,
    start: std::time::Instant,
    sent: [Counts; 9],
    received: [Counts; 9],
    /// Next expected sequence number per sender key.
    next_seq: std::collections::HashMap<String, u64>,
    lost: u64,
    refused: u64,
    latency_us: Vec<f32>,
    last_received: Option<std::time::Instant>,
    /// First and last frame in either direction.
    span: Option<(std::time::Instant, std::time::Instant)>,
}

impl Meter {
    pub fn new(name: &str) -> Meter {
        Meter {
            name: name.to_string(),
            start: std::time::Instant::now(),
            sent: Default::default(),
            received: Default::default(),
            next_seq: Default::default(),
            lost: 0,
            refused: 0,
            latency_us: Vec::new(),
            last_received: None,
            span: None,
        }
    }

    fn touch(&mut self, now: std::time::Instant) {
        let first = self.span.map_or(now, |(f, _)| f);
        self.span = Some((first, now));
    }

    pub fn sent(&mut self, kind: Kind, bytes: usize) {
        self.touch(std::time::Instant::now());
        let c = &mut self.sent[kind.index()];
        c.frames += 1;
        c.bytes += bytes as u64;
    }

    /// A frame of `bytes` from the sender `from`, received at `now_ns`.
    pub fn received(&mut self, from: &str, h: &Header, bytes: usize, now_ns: u64) {
        let at = std::time::Instant::now();
        self.last_received = Some(at);
        self.touch(at);
        let c = &mut self.received[h.kind.index()];
        c.frames += 1;
        c.bytes += bytes as u64;
        let next = self.next_seq.entry(from.to_string()).or_insert(h.seq);
        if h.seq > *next {
            self.lost += h.seq - *next;
        } else if h.seq < *next {
            // A restarted sender counts from 0 again.
            *next = h.seq;
        }
        *next = h.seq + 1;
        if self.latency_us.len() < MAX_SAMPLES && h.sent_unix_ns > 0 {
            let us = now_ns.saturating_sub(h.sent_unix_ns) as f64 / 1e3;
            self.latency_us.push(us as f32);
        }
    }

    /// When the last frame arrived (None: none yet).
    pub fn last_received(&self) -> Option<std::time::Instant> {
        self.last_received
    }

    pub fn refused(&mut self) {
        self.refused += 1;
    }

    pub fn snapshot(&self) -> Snapshot {
        let sum = |a: &[Counts; 9]| Counts {
            frames: a.iter().map(|c| c.frames).sum(),
            bytes: a.iter().map(|c| c.bytes).sum(),
        };
        let by_kind = |a: &[Counts; 9]| {
            Kind::ALL
                .iter()
                .filter(|k| a[k.index()].frames > 0)
                .map(|k| (k.name().to_string(), a[k.index()].clone()))
                .collect()
        };
        let (sent, received) = (sum(&self.sent), sum(&self.received));
        let active_s = self
            .span
            .map(|(first, last)| last.duration_since(first).as_secs_f64());
        // A span of one instant has no rate.
        let rate = |n: u64| active_s.filter(|s| *s > 0.0).map(|s| n as f64 / s);
        Snapshot {
            name: self.name.clone(),
            wall_s: self.start.elapsed().as_secs_f64(),
            frames_per_s: rate(sent.frames + received.frames),
            bytes_per_s: rate(sent.bytes + received.bytes),
            active_s,
            sent,
            received,
            sent_by_kind: by_kind(&self.sent),
            received_by_kind: by_kind(&self.received),
            lost_frames: self.lost,
            refused_frames: self.refused,
            latency: latency(&self.latency_us),
        }
    }
}

fn latency(samples: &[f32]) -> Latency {
    if samples.is_empty() {
        return Latency::default();
    }
    let mut v = samples.to_vec();
    v.sort_by(f32::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64;
    Latency {
        samples: v.len() as u64,
        p50_us: Some(q(0.5)),
        p99_us: Some(q(0.99)),
        max_us: v.last().map(|&x| x as f64),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_lost_frames_and_percentiles_come_from_samples() {
        let mut m = Meter::new("t");
        for (seq, lat_us) in [(0u64, 10u64), (1, 20), (4, 30), (5, 1000)] {
            let h = Header {
                kind: Kind::Share,
                robot: 0,
                seq,
                sent_unix_ns: 1_000_000,
            };
            m.received("a", &h, 100, 1_000_000 + lat_us * 1000);
        }
        m.sent(Kind::Cmd, 50);
        let s = m.snapshot();
        assert_eq!(s.lost_frames, 2);
        assert_eq!((s.received.frames, s.received.bytes), (4, 400));
        assert_eq!((s.sent.frames, s.sent.bytes), (1, 50));
        assert_eq!(s.latency.samples, 4);
        assert_eq!(s.latency.max_us, Some(1000.0));
        assert_eq!(s.latency.p50_us, Some(30.0));
        let active = s.active_s.unwrap();
        assert!(active >= 0.0);
        if active > 0.0 {
            assert_eq!(s.frames_per_s, Some(5.0 / active));
            assert_eq!(s.bytes_per_s, Some(450.0 / active));
        }
    }

    #[test]
    fn a_meter_that_carried_nothing_has_no_rate() {
        let s = Meter::new("idle").snapshot();
        assert_eq!(
            (s.active_s, s.frames_per_s, s.bytes_per_s),
            (None, None, None)
        );
        assert_eq!(s.latency.p50_us, None);
    }
}
