//! One message on the zenoh hop: a 24-byte header (magic, version, kind, robot, sequence
//! number, sender's wall clock) and the sample's bytes exactly as iceoryx2 carried them
//! (a share envelope keeps its own version and CRC; fixed messages are their `#[repr(C)]`
//! bytes). Decoding never panics: a short, foreign or unknown frame is a typed error the
//! receiver counts and drops.

/// "SB": a SEAL bridge frame.
pub const MAGIC: u16 = 0x5342;
/// Frame layout version; a receiver refuses any other.
pub const VERSION: u8 = 1;
pub const HEADER_LEN: usize = 24;

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// World → agent: `OdomMsg`.
    Odom = 1,
    /// World → agent: `ScanHeader` bytes followed by the ranges (f32, native order).
    Scan = 2,
    /// World → agent: `RadioMsg`.
    Radio = 3,
    /// World → agent: "tick data is published" (no payload).
    Wake = 4,
    /// Agent → world: `CmdMsg` (hello or command); the world is woken after it.
    Cmd = 5,
    /// Agent → everyone: a share envelope.
    Share = 6,
    /// Agent → orchestrator: `StatusMsg`.
    Status = 7,
    /// Agent → orchestrator: a viz frame.
    Viz = 8,
    /// Between the orchestrators (placement, agent reports, stop, files): JSON.
    Control = 9,
}

impl Kind {
    pub fn from_u8(v: u8) -> Option<Kind> {
        Some(match v {
            1 => Kind::Odom,
            2 => Kind::Scan,
            3 => Kind::Radio,
            4 => Kind::Wake,
            5 => Kind::Cmd,
            6 => Kind::Share,
            7 => Kind::Status,
            8 => Kind::Viz,
            9 => Kind::Control,
            _ => return None,
        })
    }

    /// Index into per-kind meters.
    pub fn index(self) -> usize {
        self as usize - 1
    }

    pub const ALL: [Kind; 9] = [
        Kind::Odom,
        Kind::Scan,
        Kind::Radio,
        Kind::Wake,
        Kind::Cmd,
        Kind::Share,
        Kind::Status,
        Kind::Viz,
        Kind::Control,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Odom => "odom",
            Kind::Scan => "scan",
            Kind::Radio => "radio",
            Kind::Wake => "wake",
            Kind::Cmd => "cmd",
            Kind::Share => "share",
            Kind::Status => "status",
            Kind::Viz => "viz",
            Kind::Control => "control",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub kind: Kind,
    pub robot: u16,
    /// Per sending bridge, from 0: a gap is a lost frame.
    pub seq: u64,
    /// Sender's wall clock (ns since the Unix epoch): one-way latency on one host, or on
    /// hosts whose clocks agree.
    pub sent_unix_ns: u64,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FrameError {
    #[error("frame of {len} bytes is shorter than its {HEADER_LEN}-byte header")]
    Short { len: usize },
    #[error("frame magic {found:#06x} is not {MAGIC:#06x}")]
    Magic { found: u16 },
    #[error("frame version {found} (this bridge speaks {VERSION})")]
    Version { found: u8 },
    #[error("unknown frame kind {found}")]
    Kind { found: u8 },
}

/// The frame of `header` and `payload`.
pub fn encode(header: &Header, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC.to_le_bytes());
    out.push(VERSION);
    out.push(header.kind as u8);
    out.extend_from_slice(&header.robot.to_le_bytes());
    out.extend_from_slice(&[0, 0]);
    out.extend_from_slice(&header.seq.to_le_bytes());
    out.extend_from_slice(&header.sent_unix_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// The header and payload of `bytes`.
pub fn decode(bytes: &[u8]) -> Result<(Header, &[u8]), FrameError> {
    if bytes.len() < HEADER_LEN {
        return Err(FrameError::Short { len: bytes.len() });
    }
    let magic = u16::from_le_bytes([bytes[0], bytes[1]]);
    if magic != MAGIC {
        return Err(FrameError::Magic { found: magic });
    }
    if bytes[2] != VERSION {
        return Err(FrameError::Version { found: bytes[2] });
    }
    let kind = Kind::from_u8(bytes[3]).ok_or(FrameError::Kind { found: bytes[3] })?;
    let header = Header {
        kind,
        robot: u16::from_le_bytes([bytes[4], bytes[5]]),
        seq: le_u64(&bytes[8..16]),
        sent_unix_ns: le_u64(&bytes[16..24]),
    };
    Ok((header, &bytes[HEADER_LEN..]))
}

/// Wall clock now, ns since the Unix epoch (0 if the clock is before it).
pub fn now_unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let h = Header {
            kind: Kind::Share,
            robot: 7,
            seq: 42,
            sent_unix_ns: 123456789,
        };
        let f = encode(&h, b"envelope bytes");
        let (h2, p) = decode(&f).unwrap();
        assert_eq!(h2, h);
        assert_eq!(p, b"envelope bytes");
        assert_eq!(decode(&f[..10]), Err(FrameError::Short { len: 10 }));
        let mut bad = f.clone();
        bad[0] ^= 1;
        assert!(matches!(decode(&bad), Err(FrameError::Magic { .. })));
        let mut bad = f.clone();
        bad[2] = 9;
        assert_eq!(decode(&bad), Err(FrameError::Version { found: 9 }));
        let mut bad = f;
        bad[3] = 200;
        assert_eq!(decode(&bad), Err(FrameError::Kind { found: 200 }));
    }

    #[test]
    fn every_prefix_of_a_frame_decodes_or_errs_without_panicking() {
        let f = encode(
            &Header {
                kind: Kind::Scan,
                robot: 1,
                seq: 0,
                sent_unix_ns: 0,
            },
            &[1, 2, 3, 4],
        );
        for n in 0..=f.len() {
            assert_eq!(decode(&f[..n]).is_ok(), n >= HEADER_LEN);
        }
    }
}
