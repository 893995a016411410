//! The share protocol's own tests (resync, restarts, limits, drift, heartbeats, frames).

use super::*;
use ipc_types::tiles::{TileStore, TILE_AREA};
use std::collections::BTreeMap;

/// A sender map: tile → fill value.
fn tile_of(map: &BTreeMap<(i32, i32), i8>) -> impl FnMut(i32, i32, u64) -> Option<Tile> + '_ {
    move |tx, ty, v| {
        map.get(&(tx, ty)).map(|&val| Tile {
            tx,
            ty,
            version: v,
            encoding: 1,
            data: vec![val as u8; TILE_AREA],
        })
    }
}

fn deliver(inbox: &mut Inbox, store: &mut TileStore, tick: u64, bytes: &[u8]) -> Accepted {
    let (h, b) = envelope::decode(bytes).unwrap();
    let acc = inbox.accept(tick, &h, b).unwrap();
    for t in &acc.tiles {
        store.insert(t);
    }
    acc
}

#[test]
fn lost_envelope_is_recovered_by_resync() {
    let mut map = BTreeMap::new();
    let mut out = Outbox::new(0, 1);
    let mut inbox = Inbox::new(1, 3);
    let mut store = TileStore::default();

    map.insert((0, 0), 5i8);
    out.mark_dirty([(0, 0)]);
    let e1 = out
        .build(1, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    deliver(&mut inbox, &mut store, 2, &e1);
    // First contact: the receiver asks for a full resync.
    assert_eq!(inbox.requests(2).len(), 1);

    map.insert((1, 0), 7);
    out.mark_dirty([(1, 0)]);
    let _lost = out
        .build(3, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();

    map.insert((2, 0), 9);
    out.mark_dirty([(2, 0)]);
    let e3 = out
        .build(5, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    deliver(&mut inbox, &mut store, 6, &e3);
    assert_eq!(store.tiles.len(), 2, "tile (1,0) was lost");
    let reqs = inbox.requests(30);
    assert_eq!(reqs.len(), 1);
    out.request_from(1, reqs[0].since_epoch, reqs[0].since_seq);
    let e4 = out
        .build(31, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    deliver(&mut inbox, &mut store, 32, &e4);
    assert_eq!(store.tiles.len(), 3);
    assert!(!inbox.peers[&0].needs_resync);
    assert!(inbox.requests(100).is_empty());
}

#[test]
fn restarted_sender_replaces_old_tiles() {
    let mut map = BTreeMap::new();
    map.insert((0, 0), 5i8);
    let mut inbox = Inbox::new(1, 2);
    let mut store = TileStore::default();
    let mut out = Outbox::new(0, 1);
    for k in 0..10 {
        // Changed content each time (an unchanged tile is not resent).
        map.insert((0, 0), 5 + k);
        out.mark_dirty([(0, 0)]);
        let e = out
            .build(1, Extras::default(), false, tile_of(&map))
            .unwrap()
            .unwrap();
        deliver(&mut inbox, &mut store, 2, &e);
    }
    // New incarnation with a lower sequence number: its tiles still win.
    map.insert((0, 0), 11);
    let mut out2 = Outbox::new(0, 2);
    out2.mark_dirty([(0, 0)]);
    let e = out2
        .build(50, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    let acc = deliver(&mut inbox, &mut store, 51, &e);
    assert!(acc.new_epoch);
    assert_eq!(store.cell(0, 0), 11);
}

#[test]
fn out_of_team_and_own_envelopes_are_refused() {
    let mut inbox = Inbox::new(1, 2);
    let h = EnvelopeHeader {
        sender: 7,
        epoch: 1,
        seq: 1,
        tick: 0,
    };
    assert!(inbox.accept(0, &h, ShareBody::default()).is_err());
    let h = EnvelopeHeader { sender: 1, ..h };
    assert!(inbox.accept(0, &h, ShareBody::default()).is_err());
}

/// Issue 14 fuzzing (`seal-fuzz` resync generator, overflow-checked build): a cover
/// in an envelope claiming sequence u64::MAX set `synced_upto` to u64::MAX, and the
/// next envelope of that epoch overflowed `synced_upto + 1` (a panic with overflow
/// checks, a wrap to 0 without).
#[test]
fn a_sequence_at_u64_max_does_not_overflow() {
    let mut inbox = Inbox::new(1, 2);
    let h = EnvelopeHeader {
        sender: 0,
        epoch: 1,
        seq: u64::MAX,
        tick: 0,
    };
    let body = ShareBody {
        covers: vec![ResyncCover {
            for_robot: 1,
            since_seq: 0,
        }],
        ..ShareBody::default()
    };
    inbox.accept(0, &h, body).unwrap();
    assert_eq!(inbox.peers[&0].synced_upto, u64::MAX);
    for seq in [0, 1, u64::MAX] {
        let h = EnvelopeHeader { seq, ..h };
        inbox.accept(1, &h, ShareBody::default()).unwrap();
        assert_eq!(inbox.peers[&0].synced_upto, u64::MAX);
        assert!(!inbox.peers[&0].needs_resync);
    }
}

/// Issue 14 fuzzing (`seal-fuzz` checkpoint generator, overflow-checked build): an
/// agent restored from a checkpoint whose sequence number is u64::MAX overflowed
/// `seq += 1` at its first share.
#[test]
fn an_exhausted_sequence_is_an_error() {
    let map = BTreeMap::new();
    let mut out = Outbox::new(0, 1);
    out.restore(u64::MAX, &[], &[]);
    let e = out
        .build(1, Extras::default(), true, tile_of(&map))
        .unwrap_err();
    assert!(e.to_string().contains("exhausted"), "{e}");
    assert_eq!(out.seq, u64::MAX);
}

fn gp_tile_of(
    map: &BTreeMap<(i32, i32), (u8, u8)>,
) -> impl FnMut(i32, i32, u64) -> Option<Tile> + '_ {
    use ipc_types::tiles::{TileEncoding, GP_TILE_AREA, HIT_BITS_LEN};
    move |tx, ty, v| {
        map.get(&(tx, ty)).map(|&(m, var)| {
            let mut data = vec![m; GP_TILE_AREA];
            data.extend(std::iter::repeat_n(var, GP_TILE_AREA));
            data.extend(std::iter::repeat_n(0u8, HIT_BITS_LEN));
            Tile {
                tx,
                ty,
                version: v,
                encoding: TileEncoding::GpMeanVarHitsU8 as u8,
                data,
            }
        })
    }
}

fn tiles_in(bytes: &[u8]) -> Vec<(i32, i32)> {
    let (_, b) = envelope::decode(bytes).unwrap();
    b.tiles.iter().map(|t| (t.tx, t.ty)).collect()
}

/// Issue 15: a tile is resent when a cell changes class at once, after a small drift
/// only every `drift_min_envelopes` envelopes, and not at all when nothing moved.
#[test]
fn unchanged_and_drifting_tiles_wait() {
    let mut map = BTreeMap::new();
    map.insert((0, 0), (13u8, 25u8));
    let mut out = Outbox::new(0, 1);
    let hb = Extras::default();
    out.mark_dirty([(0, 0)]);
    let e = out.build(1, hb.clone(), false, gp_tile_of(&map)).unwrap();
    assert_eq!(tiles_in(&e.unwrap()), vec![(0, 0)]);
    // Dirty but the same content: nothing to send.
    out.mark_dirty([(0, 0)]);
    assert!(out
        .build(2, hb.clone(), false, gp_tile_of(&map))
        .unwrap()
        .is_none());
    assert_eq!(out.unchanged_skipped(), 1);
    // A drift past a step waits until the tile's last send is old enough.
    map.insert((0, 0), (13, 25 - change::VAR_STEP_Q));
    let mut sent_at = None;
    for k in 0..out.drift_min_envelopes + 1 {
        out.mark_dirty([(0, 0)]);
        let e = out
            .build(3 + k, hb.clone(), true, gp_tile_of(&map))
            .unwrap();
        if !tiles_in(&e.unwrap()).is_empty() {
            sent_at = Some(k);
            break;
        }
    }
    assert_eq!(sent_at, Some(out.drift_min_envelopes - 1));
    // A class change (free → unknown: variance back above 1 − θ) goes out at once.
    map.insert((0, 0), (13, 250));
    out.mark_dirty([(0, 0)]);
    let e = out.build(20, hb, false, gp_tile_of(&map)).unwrap();
    assert_eq!(tiles_in(&e.unwrap()), vec![(0, 0)]);
}

/// Issue 15: a robot alone sends a heartbeat without tiles; its changes wait and go out
/// with the next share.
#[test]
fn a_heartbeat_holds_the_changes() {
    let mut map = BTreeMap::new();
    map.insert((0, 0), 5i8);
    let mut out = Outbox::new(0, 1);
    out.mark_dirty([(0, 0)]);
    let extras = Extras {
        trajectory: vec![
            TrajPoint {
                tick: 1,
                x_m: 0.0,
                y_m: 0.0,
                yaw_rad: 0.0,
            };
            3
        ],
        ..Extras::default()
    };
    let hb = out.heartbeat(1, &extras).unwrap();
    let (h, b) = envelope::decode(&hb).unwrap();
    assert_eq!(h.seq, 1);
    assert!(b.tiles.is_empty() && b.trajectory.is_empty());
    assert_eq!(out.unsent(), vec![(0, 0)]);
    let e = out.build(2, extras, false, tile_of(&map)).unwrap().unwrap();
    assert_eq!(tiles_in(&e), vec![(0, 0)]);
    assert!(e.len() > hb.len());
}

/// Issue 15: frame estimates go out when they change, on heartbeats and with resync
/// answers; an envelope whose frames are the last ones sent leaves them out (`None`).
#[test]
fn unchanged_frames_are_left_out_until_a_heartbeat_or_an_answer() {
    let map = BTreeMap::new();
    let mut out = Outbox::new(0, 1);
    let frame = |x: f64| FrameEstimate {
        robot: 1,
        transform: Pose2::new(x, 0.5, 0.1),
        confidence: 0.8,
        map_supported: true,
    };
    let extras = |x: f64| Extras {
        trajectory: vec![TrajPoint {
            tick: 1,
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        }],
        frames: vec![frame(x)],
        ..Extras::default()
    };
    let frames_of = |tick: u64, x: f64, heartbeat: bool, out: &mut Outbox| {
        let e = out
            .build(tick, extras(x), heartbeat, tile_of(&map))
            .unwrap();
        envelope::decode(&e.unwrap()).unwrap().1.frames
    };
    assert_eq!(frames_of(1, 1.0, false, &mut out), Some(vec![frame(1.0)]));
    assert_eq!(frames_of(2, 1.0, false, &mut out), None);
    assert_eq!(frames_of(3, 1.0, true, &mut out), Some(vec![frame(1.0)]));
    assert_eq!(frames_of(4, 1.5, false, &mut out), Some(vec![frame(1.5)]));
    assert_eq!(frames_of(5, 1.5, false, &mut out), None);
    out.request_from(2, 1, 0);
    assert_eq!(frames_of(6, 1.5, false, &mut out), Some(vec![frame(1.5)]));
    assert_eq!(out.frames_skipped, 2);
    // The receiver sees `None` as "unchanged".
    let mut inbox = Inbox::new(2, 3);
    let e = out
        .build(7, extras(1.5), false, tile_of(&map))
        .unwrap()
        .unwrap();
    let (h, b) = envelope::decode(&e).unwrap();
    assert_eq!(inbox.accept(7, &h, b).unwrap().frames, None);
}

#[test]
fn nothing_to_send_sends_nothing() {
    let map = BTreeMap::new();
    let mut out = Outbox::new(0, 1);
    assert!(out
        .build(1, Extras::default(), false, tile_of(&map))
        .unwrap()
        .is_none());
    assert!(out
        .build(1, Extras::default(), true, tile_of(&map))
        .unwrap()
        .is_some());
}
