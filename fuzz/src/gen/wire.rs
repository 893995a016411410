//! Envelopes on the wire: framing (header, length, CRC) done here independently of
//! `ipc_types::envelope::encode`, and the byte-level generators that start from a valid
//! encode — header edits, compressed-body mutations, bincode mutations recompressed into a
//! valid zstd frame, and zstd frame tricks.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::Write;

use ipc_types::config::MAX_ENVELOPE_BYTES;
use ipc_types::envelope::{
    self, EnvelopeHeader, ShareBody, HEADER_LEN, MAGIC, MAX_BODY_DECOMPRESSED, PROTOCOL_VERSION,
};
use rand::Rng;

use super::{body, hostile_u32, hostile_u64, pick, Ctx};
use crate::oracle::{self, ErrKind};

/// What decoding a generated envelope must give.
#[derive(Debug, Clone)]
pub enum Expect {
    /// Exactly this header and body.
    Exact(EnvelopeHeader, Box<ShareBody>),
    /// An error of this kind.
    Err(ErrKind),
    /// Some error.
    AnyErr,
    /// Anything; an accepted body must still keep the contract ([`oracle::body_violation`]).
    Any,
}

/// One generated envelope and the share service it arrives on.
#[derive(Debug, Clone)]
pub struct EnvCase {
    pub bytes: Vec<u8>,
    pub expect: Expect,
    pub service: u32,
}

/// The bincode-2 standard encoding of a body, without the decoder's size limit (so
/// oversized bodies can be built).
pub fn bincode_raw(body: &ShareBody) -> Vec<u8> {
    bincode::serde::encode_to_vec(body, bincode::config::standard())
        .expect("a ShareBody always encodes without a limit")
}

thread_local! {
    /// One compression context per level: creating one per call costs more than
    /// compressing a typical body. The output is the same as `zstd::bulk::compress`'s
    /// (the valid-body generator checks it against `envelope::encode`).
    static COMPRESSORS: RefCell<BTreeMap<(i32, bool), zstd::bulk::Compressor<'static>>> =
        const { RefCell::new(BTreeMap::new()) };
}

/// One zstd frame of `raw` as an envelope body: with the share dictionary
/// ([`ipc_types::sharedict`]), like `envelope::encode`.
pub fn compress_body(raw: &[u8], level: i32) -> Vec<u8> {
    compress_with(raw, level, true)
}

/// One zstd frame of `raw` without a dictionary (files).
pub fn compress(raw: &[u8], level: i32) -> Vec<u8> {
    compress_with(raw, level, false)
}

fn compress_with(raw: &[u8], level: i32, dict: bool) -> Vec<u8> {
    COMPRESSORS.with(|c| {
        let mut c = c.borrow_mut();
        let compressor = match c.entry((level, dict)) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(v) => v.insert(if dict {
                zstd::bulk::Compressor::with_dictionary(level, ipc_types::sharedict::SHARE_DICT)
                    .expect("a valid zstd level and dictionary")
            } else {
                zstd::bulk::Compressor::new(level).expect("a valid zstd level")
            }),
        };
        compressor
            .compress(raw)
            .expect("zstd compresses any input at a valid level")
    })
}

fn level(rng: &mut impl Rng) -> i32 {
    pick(rng, &[1, 1, 3, 3, 2, -1, -5, 6])
}

/// Header fields as they go on the wire, before any edit.
#[derive(Debug, Clone, Copy)]
pub struct Fields {
    pub magic: [u8; 4],
    pub version: u16,
    pub flags: u16,
    pub header: EnvelopeHeader,
}

impl Fields {
    pub fn new(header: EnvelopeHeader) -> Fields {
        Fields {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            flags: 0,
            header,
        }
    }
}

/// A whole envelope around `body_bytes` with the right length and CRC.
pub fn frame(f: &Fields, body_bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + body_bytes.len());
    out.extend_from_slice(&f.magic);
    out.extend_from_slice(&f.version.to_le_bytes());
    out.extend_from_slice(&f.flags.to_le_bytes());
    out.extend_from_slice(&f.header.sender.to_le_bytes());
    out.extend_from_slice(&f.header.epoch.to_le_bytes());
    out.extend_from_slice(&f.header.seq.to_le_bytes());
    out.extend_from_slice(&f.header.tick.to_le_bytes());
    out.extend_from_slice(&(body_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(body_bytes).to_le_bytes());
    out.extend_from_slice(body_bytes);
    out
}

/// The verdict the header checks must give (in the decoder's documented order), or `None`
/// when the header is fine and the body decides.
fn header_verdict(bytes: &[u8]) -> Option<ErrKind> {
    if bytes.len() < HEADER_LEN {
        return Some(ErrKind::TooShort);
    }
    if bytes.len() > MAX_ENVELOPE_BYTES {
        return Some(ErrKind::TooLarge);
    }
    if bytes[0..4] != MAGIC {
        return Some(ErrKind::BadMagic);
    }
    if u16::from_le_bytes([bytes[4], bytes[5]]) != PROTOCOL_VERSION {
        return Some(ErrKind::UnsupportedVersion);
    }
    if bytes[6..8] != [0, 0] {
        return Some(ErrKind::Invalid);
    }
    let declared = u32::from_le_bytes([bytes[32], bytes[33], bytes[34], bytes[35]]) as usize;
    if declared != bytes.len() - HEADER_LEN {
        return Some(ErrKind::BodyLength);
    }
    let crc = u32::from_le_bytes([bytes[36], bytes[37], bytes[38], bytes[39]]);
    if crc != crc32fast::hash(&bytes[HEADER_LEN..]) {
        return Some(ErrKind::Checksum);
    }
    None
}

fn read_header(bytes: &[u8]) -> EnvelopeHeader {
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&bytes[i..i + 8]);
        u64::from_le_bytes(a)
    };
    EnvelopeHeader {
        sender: u32_at(8),
        epoch: u32_at(12),
        seq: u64_at(16),
        tick: u64_at(24),
    }
}

/// Frames a structured body and states what decoding it must give; on some cases also
/// checks that `envelope::encode` produces the same bytes (returned as a violation).
pub fn structured(
    rng: &mut impl Rng,
    header: EnvelopeHeader,
    body: ShareBody,
    check_encoder: bool,
) -> (EnvCase, Option<String>) {
    let raw = bincode_raw(&body);
    let lvl = level(rng);
    let bytes = frame(&Fields::new(header), &compress_body(&raw, lvl));
    let mut violation = None;
    if check_encoder {
        let fits = bytes.len() <= MAX_ENVELOPE_BYTES && raw.len() <= MAX_BODY_DECOMPRESSED;
        match envelope::encode(&header, &body, lvl) {
            Ok(enc) if fits && enc == bytes => {}
            Err(_) if !fits => {}
            Ok(_) => violation = Some("envelope::encode disagrees with the documented layout"),
            Err(_) => violation = Some("envelope::encode refused a body that fits"),
        }
    }
    let expect = match oracle::expected_error(&body, raw.len(), bytes.len()) {
        Some(k) => Expect::Err(k),
        None => Expect::Exact(header, Box::new(body)),
    };
    let service = header.sender;
    (
        EnvCase {
            bytes,
            expect,
            service,
        },
        violation.map(String::from),
    )
}

/// A valid envelope (mostly plausible, sometimes with hostile but valid content) as the
/// start of the byte-level generators: (header, body, bincode bytes).
fn base(rng: &mut impl Rng, ctx: &Ctx) -> (EnvelopeHeader, ShareBody, Vec<u8>) {
    let (h, b) = match rng.gen_range(0..8) {
        0 => body::hostile_tiles(rng, ctx),
        1 => body::hostile_trajectory(rng, ctx),
        2 => body::hostile_frames(rng, ctx),
        _ => {
            let h = body::plausible_header(rng, ctx);
            let b = body::valid_body(rng, ctx, &h);
            (h, b)
        }
    };
    let raw = bincode_raw(&b);
    (h, b, raw)
}

/// The expectation of an envelope built from a known body with known framing.
fn expect_of(bytes: &[u8], body: &ShareBody, raw_len: usize) -> Expect {
    if let Some(k) = header_verdict(bytes) {
        return Expect::Err(k);
    }
    match oracle::expected_error(body, raw_len, bytes.len()) {
        Some(k) => Expect::Err(k),
        None => Expect::Exact(read_header(bytes), Box::new(body.clone())),
    }
}

/// Header edits on a valid envelope: one or several of magic, version, flags, declared
/// length, CRC, sender/epoch/seq/tick, truncation into the header, extension.
pub fn header_edits(rng: &mut impl Rng, ctx: &Ctx) -> EnvCase {
    let (h, b, raw) = base(rng, ctx);
    let mut bytes = frame(&Fields::new(h), &compress_body(&raw, level(rng)));
    let mut body_altered = false;
    let edits = pick(rng, &[1, 1, 1, 2, 3]);
    for _ in 0..edits {
        let len = bytes.len();
        match rng.gen_range(0..12) {
            0 if len >= 4 => bytes[rng.gen_range(0..4)] ^= 1 << rng.gen_range(0..8),
            1 if len >= 6 => {
                let v = pick(rng, &[0u16, 1, 2, 255, 256, u16::MAX, PROTOCOL_VERSION + 1]);
                bytes[4..6].copy_from_slice(&v.to_le_bytes());
            }
            2 if len >= 8 => {
                let any = rng.gen();
                let f: u16 = pick(rng, &[1, 0x8000, u16::MAX, any]);
                bytes[6..8].copy_from_slice(&f.to_le_bytes());
            }
            3 if len >= 36 => {
                let actual = (len - HEADER_LEN.min(len)) as u32;
                let d = pick(
                    rng,
                    &[
                        0,
                        actual.wrapping_add(1),
                        actual.wrapping_sub(1),
                        u32::MAX,
                        MAX_ENVELOPE_BYTES as u32,
                    ],
                );
                bytes[32..36].copy_from_slice(&d.to_le_bytes());
            }
            4 if len >= 40 => bytes[36 + rng.gen_range(0..4)] ^= 1 << rng.gen_range(0..8),
            5 if len >= 12 => {
                // Anybody but the teammates whose epochs must stay genuine.
                let any = hostile_u32(rng).max(ctx.robots);
                let s = pick(rng, &[ctx.me, ctx.robots, u32::MAX, ctx.sacrificial(), any]);
                bytes[8..12].copy_from_slice(&s.to_le_bytes());
            }
            6 if len >= 16 => {
                bytes[8..12].copy_from_slice(&ctx.sacrificial().to_le_bytes());
                bytes[12..16].copy_from_slice(&hostile_u32(rng).to_le_bytes());
            }
            7 if len >= 24 => bytes[16..24].copy_from_slice(&hostile_u64(rng).to_le_bytes()),
            8 if len >= 32 => bytes[24..32].copy_from_slice(&hostile_u64(rng).to_le_bytes()),
            9 => {
                let n = rng.gen_range(0..HEADER_LEN.min(len) + 1);
                bytes.truncate(n);
            }
            10 => {
                // Extension without updating the header.
                let n = pick(rng, &[1usize, 3, 100]);
                bytes.extend((0..n).map(|_| rng.gen::<u8>()));
                body_altered = true;
            }
            11 if len >= HEADER_LEN => {
                // Padded to (just past) the envelope limit, length and CRC correct.
                let target = pick(rng, &[MAX_ENVELOPE_BYTES, MAX_ENVELOPE_BYTES + 1]);
                if target > len {
                    let mut body_bytes = bytes[HEADER_LEN..].to_vec();
                    body_bytes.resize(target - HEADER_LEN, 0);
                    let mut f = Fields::new(read_header(&bytes));
                    f.magic.copy_from_slice(&bytes[0..4]);
                    f.version = u16::from_le_bytes([bytes[4], bytes[5]]);
                    f.flags = u16::from_le_bytes([bytes[6], bytes[7]]);
                    bytes = frame(&f, &body_bytes);
                    body_altered = true;
                }
            }
            _ => {}
        }
    }
    let expect = match header_verdict(&bytes) {
        Some(k) => Expect::Err(k),
        None if !body_altered => expect_of(&bytes, &b, raw.len()),
        None => Expect::Any,
    };
    let claimed = if bytes.len() >= HEADER_LEN {
        read_header(&bytes).sender
    } else {
        h.sender
    };
    let service = pick(rng, &[h.sender, claimed]);
    EnvCase {
        bytes,
        expect,
        service,
    }
}

/// Generic byte mutations: bit flips, byte sets, insertions, deletions, truncation,
/// extension, chunk duplication, and hostile varints (bincode's 251–254 length markers
/// followed by huge values) spliced in.
pub fn mutate_bytes(rng: &mut impl Rng, data: &mut Vec<u8>) {
    let n = pick(rng, &[1, 1, 1, 2, 4, 8]);
    for _ in 0..n {
        let len = data.len();
        let at = if len == 0 { 0 } else { rng.gen_range(0..len) };
        match rng.gen_range(0..10) {
            0 | 1 => {
                if len > 0 {
                    data[at] ^= 1 << rng.gen_range(0..8);
                }
            }
            2 => {
                if len > 0 {
                    data[at] = pick(rng, &[0, 1, 0x7f, 0x80, 0xfb, 0xfc, 0xfd, 0xfe, 0xff]);
                }
            }
            3 => {
                let k = rng.gen_range(1..=8);
                for _ in 0..k {
                    data.insert(at.min(data.len()), rng.gen());
                }
            }
            4 => {
                let k = rng.gen_range(1..=16).min(len - at.min(len));
                data.drain(at..at + k);
            }
            5 => data.truncate(rng.gen_range(0..=len)),
            6 => {
                let k = pick(rng, &[1usize, 4, 64, 1024]);
                data.extend((0..k).map(|_| rng.gen::<u8>()));
            }
            7 => {
                if len > 0 {
                    let end = rng.gen_range(at..=len.min(at + 64));
                    let chunk = data[at..end].to_vec();
                    let to = rng.gen_range(0..=data.len());
                    data.splice(to..to, chunk);
                }
            }
            _ => {
                let marker = pick(rng, &[0xfbu8, 0xfc, 0xfd, 0xfe]);
                let width = match marker {
                    0xfb => 2,
                    0xfc => 4,
                    0xfd => 8,
                    _ => 16,
                };
                let mut v = vec![marker];
                v.extend((0..width).map(|_| pick(rng, &[0xffu8, 0x7f, 0x00, 0x01])));
                let replace = rng.gen_range(0..=(width + 1).min(len - at.min(len)));
                data.splice(at..at + replace, v);
            }
        }
    }
}

/// Mutations of the compressed body; length and (mostly) CRC recomputed so the bytes reach
/// zstd and bincode.
pub fn body_bytes(rng: &mut impl Rng, ctx: &Ctx) -> EnvCase {
    let (h, b, raw) = base(rng, ctx);
    let comp = compress_body(&raw, level(rng));
    let mut mutated = comp.clone();
    mutate_bytes(rng, &mut mutated);
    let mut bytes = frame(&Fields::new(h), &mutated);
    let stale_crc = rng.gen_bool(0.05);
    if stale_crc {
        bytes[36..40].copy_from_slice(&crc32fast::hash(&comp).to_le_bytes());
    }
    let expect = if mutated == comp {
        expect_of(&bytes, &b, raw.len())
    } else {
        match header_verdict(&bytes) {
            Some(k) => Expect::Err(k),
            None => Expect::Any,
        }
    };
    EnvCase {
        bytes,
        expect,
        service: h.sender,
    }
}

/// Mutations of the bincode body, recompressed: a valid zstd frame and CRC around
/// arbitrary bincode.
pub fn bincode_bytes(rng: &mut impl Rng, ctx: &Ctx) -> EnvCase {
    let (h, b, raw) = base(rng, ctx);
    let mut mutated = raw.clone();
    mutate_bytes(rng, &mut mutated);
    let bytes = frame(&Fields::new(h), &compress_body(&mutated, level(rng)));
    let expect = if mutated == raw {
        expect_of(&bytes, &b, raw.len())
    } else {
        match header_verdict(&bytes) {
            Some(k) => Expect::Err(k),
            None => Expect::Any,
        }
    };
    EnvCase {
        bytes,
        expect,
        service: h.sender,
    }
}

/// A zstd skippable frame.
fn skippable(rng: &mut impl Rng, len: usize, declared: u32) -> Vec<u8> {
    let magic = 0x184D_2A50u32 + rng.gen_range(0..16);
    let mut v = magic.to_le_bytes().to_vec();
    v.extend_from_slice(&declared.to_le_bytes());
    v.extend((0..len).map(|_| rng.gen::<u8>()));
    v
}

/// One frame with the streaming encoder's options (checksum, no content size).
fn stream_frame(raw: &[u8], level: i32, checksum: bool, content_size: bool) -> Vec<u8> {
    let mut enc =
        zstd::stream::Encoder::with_dictionary(Vec::new(), level, ipc_types::sharedict::SHARE_DICT)
            .expect("zstd encoder");
    enc.include_checksum(checksum).expect("checksum flag");
    enc.include_contentsize(content_size)
        .expect("content size flag");
    enc.write_all(raw).expect("in-memory write");
    enc.finish().expect("in-memory finish")
}

/// zstd frame tricks around a body.
pub fn zstd_frames(rng: &mut impl Rng, ctx: &Ctx) -> EnvCase {
    let (h, b, raw) = base(rng, ctx);
    let exact = |body_bytes: &[u8]| {
        let bytes = frame(&Fields::new(h), body_bytes);
        let expect = expect_of(&bytes, &b, raw.len());
        (bytes, expect)
    };
    let (bytes, expect) = match rng.gen_range(0..13) {
        // The raw body split across several concatenated frames: one body again.
        0 | 1 => {
            let k = rng.gen_range(2..=4);
            let mut cuts: Vec<usize> = (0..k - 1).map(|_| rng.gen_range(0..=raw.len())).collect();
            cuts.sort_unstable();
            let mut body_bytes = Vec::new();
            let mut from = 0;
            for c in cuts.into_iter().chain([raw.len()]) {
                body_bytes.extend(compress_body(&raw[from..c], level(rng)));
                from = c;
            }
            exact(&body_bytes)
        }
        // Skippable frames before, between or after: ignored.
        2 => {
            let mut body_bytes = Vec::new();
            let n = rng.gen_range(0..64);
            if rng.gen_bool(0.5) {
                body_bytes.extend(skippable(rng, n, n as u32));
                body_bytes.extend(compress_body(&raw, level(rng)));
            } else {
                body_bytes.extend(compress_body(&raw, level(rng)));
                body_bytes.extend(skippable(rng, n, n as u32));
            }
            exact(&body_bytes)
        }
        // A skippable frame that claims more than there is.
        3 => {
            let mut body_bytes = compress_body(&raw, level(rng));
            let n = rng.gen_range(0..16);
            let declared = pick(rng, &[n as u32 + 1, u32::MAX, 1 << 20]);
            body_bytes.extend(skippable(rng, n, declared));
            (frame(&Fields::new(h), &body_bytes), Expect::AnyErr)
        }
        // Checksummed or content-size-less frames: the same body. Without a content size
        // the frame carries a window descriptor; some are patched to claim a window of
        // 2^27..2^31 bytes (past the decoder's default limit).
        4 | 5 => {
            let checksum = rng.gen_bool(0.5);
            let content_size = rng.gen_bool(0.5);
            let mut body_bytes = stream_frame(&raw, level(rng), checksum, content_size);
            let single_segment = body_bytes[4] & 0x20 != 0;
            if !single_segment && rng.gen_bool(0.5) {
                body_bytes[5] = (rng.gen_range(17u8..=21) << 3) | rng.gen_range(0..8);
                (frame(&Fields::new(h), &body_bytes), Expect::Any)
            } else {
                exact(&body_bytes)
            }
        }
        // A checksummed frame with a corrupted checksum.
        6 => {
            let mut body_bytes = stream_frame(&raw, level(rng), true, true);
            let last = body_bytes.len() - 1 - rng.gen_range(0..4);
            body_bytes[last] ^= 1 << rng.gen_range(0..8);
            (
                frame(&Fields::new(h), &body_bytes),
                Expect::Err(ErrKind::Decompress),
            )
        }
        // Trailing garbage after the frame.
        7 => {
            let mut body_bytes = compress_body(&raw, level(rng));
            let n = rng.gen_range(1..32);
            body_bytes.extend((0..n).map(|_| rng.gen::<u8>()));
            (frame(&Fields::new(h), &body_bytes), Expect::Any)
        }
        // Trailing bincode bytes inside the frame.
        8 => {
            let mut r = raw.clone();
            let n = rng.gen_range(1..32);
            r.extend((0..n).map(|_| rng.gen::<u8>()));
            let bytes = frame(&Fields::new(h), &compress_body(&r, level(rng)));
            let expect = match oracle::expected_error(&b, r.len(), bytes.len()) {
                Some(ErrKind::Invalid) | None => Expect::Err(ErrKind::Decode),
                Some(k) => Expect::Err(k),
            };
            (bytes, expect)
        }
        // Not zstd at all / empty.
        9 => {
            let n = pick(rng, &[0usize, 1, 4, 13, 200]);
            let junk: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            (frame(&Fields::new(h), &junk), Expect::AnyErr)
        }
        // Bombs around the decompression limit (rare: each costs milliseconds).
        10 if rng.gen_range(0..40) == 0 => {
            let size = pick(
                rng,
                &[
                    MAX_BODY_DECOMPRESSED - 1,
                    MAX_BODY_DECOMPRESSED,
                    MAX_BODY_DECOMPRESSED + 1,
                    MAX_BODY_DECOMPRESSED + 4096,
                ],
            );
            let mut r = raw.clone();
            r.resize(size.max(r.len()), 0);
            let bytes = frame(&Fields::new(h), &compress_body(&r, 3));
            let expect = if r.len() > MAX_BODY_DECOMPRESSED {
                Expect::Err(ErrKind::Decompress)
            } else if r.len() > raw.len() {
                Expect::Err(ErrKind::Decode)
            } else {
                expect_of(&bytes, &b, raw.len())
            };
            (bytes, expect)
        }
        // A frame header whose fields (descriptor, window, content size) are mutated.
        _ => {
            let mut body_bytes = compress_body(&raw, level(rng));
            let k = rng.gen_range(4..body_bytes.len().clamp(5, 18));
            body_bytes[k] ^= 1 << rng.gen_range(0..8);
            (frame(&Fields::new(h), &body_bytes), Expect::Any)
        }
    };
    EnvCase {
        bytes,
        expect,
        service: h.sender,
    }
}
