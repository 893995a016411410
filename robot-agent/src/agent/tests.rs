//! Whole agents driven by a `world-server` `Sim` in one process: the same step the node
//! runs, with the envelopes handed from agent to agent as the bus would.

use super::*;
use ipc_types::config::SimConfig;
use world_server::sim::Sim;
use world_server::world::World;

/// Two rooms (8 m × 5 m) joined by a 1 m door, a box in the left room (0.05 m cells).
fn two_rooms() -> World {
    let (w, h) = (160usize, 100usize);
    let mut occ = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let border = x < 2 || y < 2 || x >= w - 2 || y >= h - 2;
            let wall = (80..82).contains(&x) && !(40..60).contains(&y);
            let boxed = (30..40).contains(&x) && (20..30).contains(&y);
            occ[y * w + x] = border || wall || boxed;
        }
    }
    World::from_grid("two-rooms", w, h, 0.05, 0.0, 0.0, occ)
}

struct Team {
    sim: Sim,
    agents: Vec<Agent>,
    starts: Vec<Pose2>,
    ranges: Vec<f32>,
    /// Finish each tick right after its output, as the node does (otherwise the next
    /// `step` finishes it).
    finish_after_output: bool,
    /// Pairs (either order) whose envelopes never reach each other.
    blocked: Vec<(usize, usize)>,
}

impl Team {
    fn new(world: World, starts: Vec<Pose2>, strategy: Strategy, mapping: Mapping) -> Team {
        let cfg = SimConfig::default();
        let n = starts.len();
        let mut sim = Sim::new(world, starts.clone(), cfg, 7).expect("valid sim");
        let agents = (0..n)
            .map(|i| {
                sim.set_agent_live(i, true);
                Agent::new(AgentConfig {
                    strategy,
                    mapping,
                    checkpoints: false,
                    extent_m: 24.0,
                    ..AgentConfig::new(i, n)
                })
            })
            .collect();
        Team {
            sim,
            agents,
            starts,
            ranges: vec![0.0; cfg.lidar.beams],
            finish_after_output: false,
            blocked: Vec::new(),
        }
    }

    /// One lockstep tick: every agent steps on its sensors, envelopes go to every other
    /// agent (the radio of the next tick decides what is delivered), the world steps.
    /// Returns whether every agent reported done.
    fn tick(&mut self) -> bool {
        self.tick_commands().1
    }

    /// One lockstep tick ([`Self::tick`]): every agent's command, and whether all are done.
    fn tick_commands(&mut self) -> (Vec<Option<(f64, f64)>>, bool) {
        let n = self.agents.len();
        let mut cmds = Vec::with_capacity(n);
        let mut envelopes = Vec::new();
        let mut all_done = true;
        for i in 0..n {
            let o = self.sim.odom(i);
            let header = self.sim.scan(i, &mut self.ranges);
            let input = TickInput {
                tick: o.tick,
                odom: Pose2::new(o.x_m, o.y_m, o.yaw_rad),
                scan_header: header,
                ranges: &self.ranges,
                radio: Some(self.sim.radio(i)),
            };
            let out = self.agents[i].step(&input).expect("a new tick");
            if self.finish_after_output {
                self.agents[i].finish_tick(o.tick);
                // Finishing again, or a tick that is not the last, does nothing.
                self.agents[i].finish_tick(o.tick);
                self.agents[i].finish_tick(o.tick + 1);
            }
            all_done &= out.status.state == AgentState::Done as u32;
            cmds.push(Some((out.cmd.v_mps, out.cmd.omega_rps)));
            if let Some(bytes) = out.envelope {
                envelopes.push((i, bytes));
            }
        }
        for (from, bytes) in &envelopes {
            for (j, a) in self.agents.iter_mut().enumerate() {
                let blocked = self
                    .blocked
                    .iter()
                    .any(|&p| p == (*from, j) || p == (j, *from));
                if j != *from && !blocked {
                    a.receive(*from as u32, bytes);
                }
            }
        }
        self.sim.step_control(&cmds);
        (cmds, all_done)
    }

    /// Share of the world's free cells that some agent's fused map knows, placed by the
    /// true start poses.
    fn coverage(&mut self) -> f64 {
        let world = self.sim.world().clone();
        let (mut free, mut seen) = (0usize, 0usize);
        for a in &mut self.agents {
            a.brain.map_mut().refresh();
        }
        for cy in 0..world.height as i64 {
            for cx in 0..world.width as i64 {
                if world.is_occupied(cx, cy) {
                    continue;
                }
                free += 1;
                let (x, y) = world.cell_center(cx, cy);
                let known = self.agents.iter().zip(&self.starts).any(|(a, s)| {
                    let (ox, oy) = s.inverse().transform_point(x, y);
                    crate::mapping::cell_of(ox, oy)
                        .is_some_and(|(gx, gy)| a.brain().map().fused_cell(gx, gy) != 0)
                });
                seen += known as usize;
            }
        }
        seen as f64 / free as f64
    }
}

/// Runs a team until every agent is done or `max_ticks`; (done tick, coverage, collisions).
fn explore(strategy: Strategy, mapping: Mapping, max_ticks: u64) -> (Option<u64>, f64, u32) {
    let starts = vec![Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 4.0, 0.0)];
    let mut team = Team::new(two_rooms(), starts, strategy, mapping);
    let mut done = None;
    for k in 0..max_ticks {
        if team.tick() {
            done = Some(k);
            break;
        }
    }
    let collisions = team.sim.truth().robots().iter().map(|r| r.collisions).sum();
    (done, team.coverage(), collisions)
}

#[test]
fn two_seal_agents_explore_two_rooms_from_a_sim() {
    let (done, coverage, collisions) = explore(Strategy::Seal, Mapping::Gp, 3000);
    eprintln!("seal: done at {done:?}, coverage {coverage:.3}, collisions {collisions}");
    assert!(done.is_some(), "never finished");
    assert!(coverage >= 0.9, "coverage {coverage}");
    assert_eq!(collisions, 0);
}

#[test]
fn agents_share_maps_and_localize_each_other() {
    let starts = vec![Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 4.0, 0.0)];
    let mut team = Team::new(two_rooms(), starts, Strategy::NearestFrontier, Mapping::Gp);
    for _ in 0..400 {
        team.tick();
    }
    for a in &team.agents {
        let c = a.counters();
        assert!(c.envelopes_sent > 0 && c.envelopes_received > 0, "{c:?}");
        assert_eq!(c.envelopes_rejected, 0, "{c:?}");
    }
    // Each has placed the other (RSSI frames, confirmed by map matching) and fuses its map.
    let placed = team
        .agents
        .iter()
        .filter(|a| !a.brain().map().neighbour_ids().is_empty())
        .count();
    assert!(placed >= 1, "no agent placed its neighbour");
}

/// Three known-start agents; 0 and 2 never hear each other. Returns the team after
/// `ticks`, with `tuning` applied to every agent.
fn relay_team(ticks: u64, tuning: Vec<(String, f64)>) -> Team {
    // 0 and 1 in the left room looking west, 2 in the right room looking east.
    let starts = vec![
        Pose2::new(3.0, 1.0, 3.1),
        Pose2::new(3.0, 4.0, 3.1),
        Pose2::new(5.0, 2.5, 0.0),
    ];
    let mut team = Team::new(
        two_rooms(),
        starts.clone(),
        Strategy::NearestFrontier,
        Mapping::Gp,
    );
    team.agents = (0..3)
        .map(|i| {
            Agent::new(AgentConfig {
                strategy: Strategy::NearestFrontier,
                localization: Localization::KnownStart,
                known_starts: Some(starts.clone()),
                checkpoints: false,
                extent_m: 24.0,
                tuning: tuning.clone(),
                ..AgentConfig::new(i, 3)
            })
        })
        .collect();
    team.blocked = vec![(0, 2)];
    for _ in 0..ticks {
        team.tick();
    }
    team
}

/// Issue 15: robot 0 never hears robot 2, so it asks for summaries and robot 1 (which hears
/// both) relays what it knows; the cells robot 0 marks from it are cells robot 2's map
/// knows or robot 1's does. Robot 1 hears everyone and places none. With the relay off
/// nothing is sent or placed.
#[test]
fn knowledge_reaches_a_robot_out_of_range_through_a_teammate() {
    // Summaries every 4 s, so the first ones come before robot 0 could see the right room.
    let team = relay_team(60, vec![("known_period_s".into(), 4.0)]);
    let (r0, r1) = (team.agents[0].relay_stats(), team.agents[1].relay_stats());
    assert!(
        r1.sent >= 1 && r0.applied >= 1 && r0.cells_marked > 0,
        "{r0:?} {r1:?}"
    );
    assert_eq!(r1.applied, 0, "robot 1 hears everyone: {r1:?}");
    let starts = team.starts.clone();
    let to = |from: usize, to: usize, gx: i64, gy: i64| {
        let (x, y) = crate::mapping::cell_center(gx, gy);
        let w = starts[from].transform_point(x, y);
        let (ox, oy) = starts[to].inverse().transform_point(w.0, w.1);
        crate::mapping::cell_of(ox, oy)
    };
    let a0 = &team.agents[0];
    let (mut only_relayed, mut backed) = (0, 0);
    for gx in -40..200 {
        for gy in -100..100 {
            if !a0.brain().told_only(gx, gy) {
                continue;
            }
            only_relayed += 1;
            let seen_by = |j: usize| {
                to(0, j, gx, gy)
                    .is_some_and(|(x, y)| team.agents[j].brain().map().own().cell(x, y) != 0)
            };
            backed += (seen_by(1) || seen_by(2)) as usize;
        }
    }
    eprintln!("{r0:?}: {only_relayed} cells known only by the summary, {backed} of them seen");
    assert!(
        only_relayed > 0 && backed * 10 >= only_relayed * 9,
        "{backed} of {only_relayed}"
    );
    let off = relay_team(60, vec![("known_relay".into(), 0.0)]);
    for a in &off.agents {
        assert_eq!(a.relay_stats(), RelayStats::default());
    }
}

#[test]
fn the_same_inputs_give_the_same_run() {
    let a = explore(Strategy::Seal, Mapping::Gp, 300);
    let b = explore(Strategy::Seal, Mapping::Gp, 300);
    assert_eq!(a.1.to_bits(), b.1.to_bits());
}

#[test]
fn old_ticks_and_bad_envelopes_are_ignored_and_counted() {
    let mut team = Team::new(
        two_rooms(),
        vec![Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 4.0, 0.0)],
        Strategy::NearestFrontier,
        Mapping::LogOdds,
    );
    team.tick();
    let a = &mut team.agents[0];
    let stale = TickInput {
        tick: 0,
        odom: Pose2::IDENTITY,
        scan_header: ScanHeader::default(),
        ranges: &[],
        radio: None,
    };
    assert!(a.step(&stale).is_none(), "tick 0 again");
    a.receive(1, b"not an envelope");
    a.receive(1, &[]);
    assert_eq!(a.counters().envelopes_rejected, 2);
    // A scan whose header is garbage: the tick still runs, the robot does not drive.
    let mut bad = ScanHeader {
        tick: 1,
        ..ScanHeader::default()
    };
    bad.range_max_m = f32::NAN;
    let out = a
        .step(&TickInput {
            tick: 1,
            odom: Pose2::IDENTITY,
            scan_header: bad,
            ranges: &[1.0; 10],
            radio: None,
        })
        .expect("a new tick");
    assert_eq!(out.cmd.v_mps, 0.0);
    assert_eq!(a.scans_rejected, 1);
}

#[test]
fn every_baseline_strategy_explores_two_rooms() {
    for s in [
        Strategy::NearestFrontier,
        Strategy::Rrt,
        Strategy::Voronoi,
        Strategy::Mmpf,
        Strategy::Utility,
    ] {
        let (done, coverage, collisions) = explore(s, Mapping::LogOdds, 3000);
        eprintln!("{s}: done at {done:?}, coverage {coverage:.3}, collisions {collisions}");
        assert!(done.is_some(), "{s} never finished");
        assert!(coverage >= 0.9, "{s}: coverage {coverage}");
        assert_eq!(collisions, 0, "{s}");
    }
}

#[test]
fn a_restarted_agent_resumes_from_its_checkpoint_and_is_done_at_once() {
    let starts = vec![Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 4.0, 0.0)];
    let mut team = Team::new(two_rooms(), starts, Strategy::NearestFrontier, Mapping::Gp);
    let mut done_at = None;
    for k in 0..3000 {
        if team.tick() {
            done_at = Some(k);
            break;
        }
    }
    assert!(done_at.is_some(), "the team never finished");
    let tick = team.agents[0].last_tick().unwrap_or(0);
    let ck = team.agents[0].checkpoint(tick);
    assert!(!ck.blacklist.is_empty(), "reached goals are blacklisted");
    // A new incarnation of robot 0 takes over from the checkpoint.
    let mut fresh = Agent::new(AgentConfig {
        strategy: Strategy::NearestFrontier,
        mapping: Mapping::Gp,
        incarnation: 2,
        checkpoints: false,
        extent_m: 24.0,
        ..AgentConfig::new(0, 2)
    });
    assert!(fresh.restore(&ck).is_ok());
    team.agents[0] = fresh;
    // Without the restore it would first turn a full circle (8 s = 40 ticks); restored, it
    // is done (or exploring what little its lost neighbour map hid) within a few seconds.
    // The neighbour re-syncs with the new incarnation and may find (and finish) a few small
    // frontiers in its re-fused map; the restarted agent itself must be done at once.
    let (mut done_again, mut restarted_done) = (None, None);
    for k in 0..400 {
        let all = team.tick();
        if restarted_done.is_none() && team.agents[0].brain().is_done() {
            restarted_done = Some(k);
        }
        if all {
            done_again = Some(k);
            break;
        }
    }
    assert!(done_again.is_some(), "the restarted team never finished");
    let k = restarted_done.expect("the restarted agent never finished");
    assert!(k < 40, "restarted agent took {k} ticks");
    // A checkpoint of another robot is refused.
    let other = team.agents[1].checkpoint(0);
    assert!(team.agents[0].restore(&other).is_err());
}

#[test]
fn finishing_a_tick_after_its_output_changes_no_command() {
    let starts = vec![Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 4.0, 0.0)];
    let mut lazy = Team::new(two_rooms(), starts.clone(), Strategy::Seal, Mapping::Gp);
    let mut eager = Team::new(two_rooms(), starts, Strategy::Seal, Mapping::Gp);
    eager.finish_after_output = true;
    let mut moving = 0;
    for k in 0..200 {
        let (a, _) = lazy.tick_commands();
        let (b, _) = eager.tick_commands();
        assert_eq!(a, b, "tick {k}");
        moving += a.iter().flatten().filter(|c| c.0 != 0.0).count();
    }
    assert!(
        moving > 100,
        "the robots hardly moved ({moving} moving commands)"
    );
    for (a, b) in lazy.agents.iter().zip(&eager.agents) {
        assert!(a.counters().envelopes_received > 0, "no sharing happened");
        assert_eq!(a.counters().bytes_sent, b.counters().bytes_sent);
        assert_eq!(a.counters().bytes_received, b.counters().bytes_received);
    }
}
