//! Test fixtures shared by the evaluation modules' unit tests: small worlds, maps and a
//! sample run record.

use ipc_types::tiles::{Tile, TileStore, TILE_AREA, TILE_CELLS};
use ipc_types::Pose2;
use std::collections::VecDeque;
use world_server::world::World;

use crate::evaluation::record::{
    AgentRecord, ProcStats, ProgressSample, RelativeSample, RunInfo, RunRecord, Stamped,
};

/// 4-connected flood fill from the given points (stand-in for `World::reachable_free`).
pub(crate) fn flood(world: &World, from: &[(f64, f64)]) -> Vec<bool> {
    let mut seen = vec![false; world.width * world.height];
    let mut queue = VecDeque::new();
    for &(x, y) in from {
        let (cx, cy) = world.cell_of(x, y);
        if !world.is_occupied(cx, cy) {
            seen[cy as usize * world.width + cx as usize] = true;
            queue.push_back((cx, cy));
        }
    }
    while let Some((cx, cy)) = queue.pop_front() {
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (nx, ny) = (cx + dx, cy + dy);
            if !world.is_occupied(nx, ny) {
                let i = ny as usize * world.width + nx as usize;
                if !seen[i] {
                    seen[i] = true;
                    queue.push_back((nx, ny));
                }
            }
        }
    }
    seen
}

/// A `w × h` world of 0.05 m cells with a one-cell solid border, origin (ox, oy).
pub(crate) fn boxed_world(w: usize, h: usize, ox: f64, oy: f64) -> World {
    let mut occ = vec![false; w * h];
    for cy in 0..h {
        for cx in 0..w {
            if cx == 0 || cy == 0 || cx == w - 1 || cy == h - 1 {
                occ[cy * w + cx] = true;
            }
        }
    }
    World::from_grid("box", w, h, 0.05, ox, oy, occ)
}

/// A store with the given odom-frame cells set to `value`.
pub(crate) fn store_with(cells: &[(i64, i64)], value: i8) -> TileStore {
    let mut tiles: std::collections::BTreeMap<(i32, i32), Vec<u8>> = Default::default();
    for &(gx, gy) in cells {
        let (tx, cx) = ipc_types::tiles::split_cell(gx);
        let (ty, cy) = ipc_types::tiles::split_cell(gy);
        tiles.entry((tx, ty)).or_insert_with(|| vec![0; TILE_AREA])[cy * TILE_CELLS + cx] =
            value as u8;
    }
    let mut store = TileStore::default();
    for ((tx, ty), data) in tiles {
        assert!(store.insert(&Tile {
            tx,
            ty,
            version: 1,
            encoding: 1,
            data,
        }));
    }
    store
}

pub(crate) fn stamped(t: f64, x: f64, y: f64, yaw: f64) -> Stamped {
    Stamped {
        sim_time_s: t,
        pose: Pose2::new(x, y, yaw),
    }
}

/// Two agents in a small world with every record field filled.
pub(crate) fn sample_record(_world: &World) -> RunRecord {
    let starts = vec![Pose2::new(0.25, 0.25, 0.0), Pose2::new(0.35, 0.25, 1.0)];
    let agent = |id: usize| AgentRecord {
        id,
        proc: ProcStats {
            pids: vec![100 + id as u32, 200 + id as u32],
            peak_rss_mb: Some(12.5),
            peak_anon_rss_mb: Some(6.5),
            cpu_s: Some(3.0),
            lockstep: None,
        },
        restarts: 1,
        bytes_sent: 1000,
        bytes_received: 2000,
        max_envelope_bytes: 300,
        envelopes_rejected: 0,
        statuses_rejected: 0,
        share_messages_unparsed: 0,
        map_tiles_unapplied: 0,
        truth: vec![stamped(0.0, 0.25, 0.25, 0.0), stamped(1.0, 0.28, 0.26, 0.0)],
        estimate_odom: vec![stamped(0.0, 0.0, 0.0, 0.0), stamped(1.0, 0.03, 0.01, 0.0)],
        relative: if id == 0 {
            [0.2, 0.4]
                .iter()
                .map(|&e| RelativeSample {
                    sim_time_s: 1.0,
                    peer: 1,
                    error_m: e,
                    confidence: 0.9,
                })
                .collect()
        } else {
            Vec::new()
        },
        relative_slots: 4,
        distance_m: 0.025,
        collisions: id as u32,
        map: store_with(&[(0, 0), (1, 1), (-1, 0)], if id == 0 { -20 } else { 40 }),
        fused_map: None,
        final_state: "done".into(),
    };
    RunRecord {
        run: RunInfo {
            run_id: "test-run".into(),
            world: "box".into(),
            robots: 2,
            seed: 7,
            strategy: "seal".into(),
            localization: "seal".into(),
            mapping: "gp".into(),
            sim_time_s: 10.0,
            wall_time_s: 2.0,
            finished: true,
            end_reason: "exploration complete".into(),
        },
        starts,
        agents: vec![agent(0), agent(1)],
        world_server: ProcStats {
            pids: vec![42],
            peak_rss_mb: Some(30.0),
            peak_anon_rss_mb: None,
            cpu_s: None,
            lockstep: None,
        },
        progress: vec![ProgressSample {
            sim_time_s: 1.0,
            wall_time_s: 0.2,
            explored_fraction: 0.05,
            agent_explored_fraction: vec![0.03, 0.04],
            agent_pose_error_m: vec![Some(0.01), None],
            lidar_coverage_fraction: 0.1,
            agent_relative_error_m: vec![Some(0.3), None],
        }],
        mapping_time_s: Some(9.5),
        config: serde_json::json!({"robots": 2}),
        robustness: Default::default(),
        remote: None,
    }
}
