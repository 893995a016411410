//! Delta tiles through the real codec: what a receiver stores is what the sender has,
//! whatever was lost or answered on the way.

use std::collections::BTreeMap;

use ipc_types::envelope;
use ipc_types::tiledelta::{self, Inserted};
use ipc_types::tiles::{Tile, TileEncoding, TileStore, GP_TILE_AREA, HIT_BITS_LEN};

use super::{Extras, Inbox, Outbox};

/// A GP tile (with hit bits) of varied content: mean byte `mean + k % 7` and variance byte
/// `var` in every GP cell `k`.
fn gp_data(mean: u8, var: u8) -> Vec<u8> {
    let mut d = vec![0u8; 2 * GP_TILE_AREA + HIT_BITS_LEN];
    for k in 0..GP_TILE_AREA {
        d[k] = mean.wrapping_add((k % 7) as u8);
        d[GP_TILE_AREA + k] = var;
    }
    d
}

fn tile_of(map: &BTreeMap<(i32, i32), Vec<u8>>) -> impl FnMut(i32, i32, u64) -> Option<Tile> + '_ {
    move |tx, ty, v| {
        map.get(&(tx, ty)).map(|d| Tile {
            tx,
            ty,
            version: v,
            encoding: TileEncoding::GpMeanVarHitsU8 as u8,
            data: d.clone(),
        })
    }
}

/// Accepts an envelope and stores its tiles as the agent does: a delta without its base
/// makes the inbox ask for a resync.
fn deliver(inbox: &mut Inbox, store: &mut TileStore, tick: u64, bytes: &[u8]) -> Vec<Inserted> {
    let (h, b) = envelope::decode(bytes).unwrap();
    let acc = inbox.accept(tick, &h, b).unwrap();
    let mut out = Vec::new();
    for t in &acc.tiles {
        let r = store.insert_checked(t);
        if r == Inserted::BaseMissing {
            inbox.base_missing(acc.sender, t.version & ipc_types::tiles::VERSION_SEQ_MASK);
        }
        out.push(r);
    }
    out
}

fn send(out: &mut Outbox, tick: u64, map: &BTreeMap<(i32, i32), Vec<u8>>) -> Vec<u8> {
    out.mark_dirty(map.keys().copied());
    out.build(tick, Extras::default(), false, tile_of(map))
        .unwrap()
        .unwrap()
}

fn stored(store: &TileStore) -> Option<&Vec<u8>> {
    store.gp.get(&(0, 0))
}

fn delta_count(bytes: &[u8]) -> usize {
    let (_, b) = envelope::decode(bytes).unwrap();
    b.tiles.iter().filter(|t| tiledelta::is_delta(t)).count()
}

#[test]
fn a_changed_tile_goes_out_as_a_smaller_delta_and_arrives_as_the_sender_has_it() {
    let mut map = BTreeMap::from([((0, 0), gp_data(40, 60))]);
    let mut out = Outbox::new(0, 1);
    let mut full_out = Outbox::new(0, 1);
    full_out.delta = false;
    let mut inbox = Inbox::new(1, 2);
    let mut store = TileStore::default();
    for k in 0..6u8 {
        // A class change in one cell each time (free → occupied), so every change is sent.
        map.get_mut(&(0, 0)).unwrap()[k as usize * 3] = 230;
        let e = send(&mut out, k as u64, &map);
        let f = send(&mut full_out, k as u64, &map);
        assert_eq!(delta_count(&e), usize::from(k > 0));
        assert_eq!(delta_count(&f), 0);
        if k > 0 {
            assert!(e.len() < f.len(), "delta {} vs full {}", e.len(), f.len());
        }
        deliver(&mut inbox, &mut store, k as u64 + 1, &e);
        assert_eq!(stored(&store), map.get(&(0, 0)));
    }
    assert_eq!((out.stats.delta_tiles, out.stats.full_tiles), (5, 1));
    assert_eq!(
        (full_out.stats.delta_tiles, full_out.stats.full_tiles),
        (0, 6)
    );
}

#[test]
fn a_delta_whose_base_was_lost_is_asked_for_and_comes_in_full() {
    let mut map = BTreeMap::from([((0, 0), gp_data(40, 60))]);
    let mut out = Outbox::new(0, 1);
    let mut inbox = Inbox::new(1, 2);
    let mut store = TileStore::default();
    let e1 = send(&mut out, 1, &map);
    deliver(&mut inbox, &mut store, 2, &e1);
    // First contact asks for everything; answer it so the receiver is in sync.
    let r = inbox.requests(2);
    out.request_from(1, r[0].since_epoch, r[0].since_seq);
    let e2 = send(&mut out, 3, &map);
    deliver(&mut inbox, &mut store, 4, &e2);
    assert!(inbox.requests(5).is_empty());

    map.get_mut(&(0, 0)).unwrap()[0] = 230;
    let _lost = send(&mut out, 6, &map);
    map.get_mut(&(0, 0)).unwrap()[1] = 230;
    let e4 = send(&mut out, 8, &map);
    assert_eq!(delta_count(&e4), 1);
    assert_eq!(
        deliver(&mut inbox, &mut store, 9, &e4),
        vec![Inserted::BaseMissing]
    );
    assert_ne!(stored(&store), map.get(&(0, 0)));
    let r = inbox.requests(10);
    assert_eq!(r.len(), 1);
    out.request_from(1, r[0].since_epoch, r[0].since_seq);
    let answer = out
        .build(11, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    assert_eq!(delta_count(&answer), 0);
    deliver(&mut inbox, &mut store, 12, &answer);
    assert_eq!(stored(&store), map.get(&(0, 0)));
    assert!(!inbox.peers[&0].needs_resync);
}

/// A resync answer carries the sender's current content under the tile's old version; if
/// that differs from what was broadcast under it (a change too small to send), receivers
/// hold two contents for one version, so the next change must go out in full.
#[test]
fn after_an_answer_with_newer_content_the_next_change_goes_out_in_full() {
    let mut map = BTreeMap::from([((0, 0), gp_data(40, 60))]);
    let mut out = Outbox::new(0, 1);
    let (mut in_a, mut store_a) = (Inbox::new(1, 3), TileStore::default());
    let (mut in_b, mut store_b) = (Inbox::new(2, 3), TileStore::default());
    let e1 = send(&mut out, 1, &map);
    deliver(&mut in_a, &mut store_a, 2, &e1);
    // A variance byte moves by one step: not worth sending, so not sent.
    map.get_mut(&(0, 0)).unwrap()[GP_TILE_AREA] = 61;
    out.mark_dirty([(0, 0)]);
    assert!(out
        .build(3, Extras::default(), false, tile_of(&map))
        .unwrap()
        .is_none());
    assert_eq!(out.unchanged_skipped(), 1);
    // Robot 2 comes into range and asks for everything: it gets the current content.
    out.request_from(2, 1, 0);
    let answer = out
        .build(5, Extras::default(), false, tile_of(&map))
        .unwrap()
        .unwrap();
    deliver(&mut in_b, &mut store_b, 6, &answer);
    assert_eq!(stored(&store_b), map.get(&(0, 0)));
    assert_ne!(stored(&store_a), stored(&store_b));

    map.get_mut(&(0, 0)).unwrap()[0] = 230;
    let e = send(&mut out, 7, &map);
    assert_eq!(delta_count(&e), 0);
    assert_eq!(
        deliver(&mut in_a, &mut store_a, 8, &e),
        vec![Inserted::Stored]
    );
    assert_eq!(
        deliver(&mut in_b, &mut store_b, 8, &e),
        vec![Inserted::Stored]
    );
    assert_eq!(stored(&store_a), map.get(&(0, 0)));
    assert_eq!(stored(&store_b), map.get(&(0, 0)));
    // From then on both hold one content per version: deltas again.
    map.get_mut(&(0, 0)).unwrap()[1] = 230;
    let e = send(&mut out, 9, &map);
    assert_eq!(delta_count(&e), 1);
    deliver(&mut in_a, &mut store_a, 10, &e);
    deliver(&mut in_b, &mut store_b, 10, &e);
    assert_eq!(stored(&store_a), map.get(&(0, 0)));
    assert_eq!(stored(&store_b), map.get(&(0, 0)));
}
