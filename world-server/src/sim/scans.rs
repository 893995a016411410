//! The lidar stage of a tick: every robot's scan, cast on two threads.
//!
//! A scan reads only the world, the bodies' poses and the robot's own noise stream
//! (`rng_for(seed, robot, STREAM_LIDAR, tick)`), and marks the cells its beams cross in the
//! robot's own seen set; the team's set is the union of the robots' sets. So the scans of
//! a tick are independent: [`Sim::scan_all`] casts the robots of even index on the calling
//! thread and those of odd index on a second one, and hands each scan over in robot order
//! as soon as it and those before it are cast — the same ranges and the same seen cells as
//! [`Sim::scan`] robot after robot (`scan_all_is_scan_robot_after_robot`). In lockstep the
//! agents wait for their scans, and the last robot's scan waited for all the others'.

use std::ops::Range;
use std::sync::mpsc;

use ipc_types::config::SimConfig;
use ipc_types::msg::ScanHeader;

use super::{rng_for, Body, CellSet, Sim, STREAM_LIDAR};
use crate::lidar;
use crate::world::World;

/// What a scan reads of the simulation (shared by the casting threads).
pub(super) struct Caster<'a> {
    world: &'a World,
    cfg: &'a SimConfig,
    bodies: &'a [Body],
    reachable: &'a [bool],
    seed: u64,
    tick: u64,
    sim_time_s: f64,
}

/// A scan cast on the second thread: robot, header, ranges, words of its seen set changed.
type Cast = (usize, ScanHeader, Vec<f32>, Range<usize>);

impl Caster<'_> {
    /// The header of `robot`'s scan of `beams` ranges.
    pub(super) fn header(&self, robot: usize, beams: usize) -> ScanHeader {
        ScanHeader {
            robot_id: robot as u32,
            beams: beams as u32,
            tick: self.tick,
            sim_time_s: self.sim_time_s,
            ..self.cfg.lidar.scan_header()
        }
    }

    /// Casts `robot`'s scan into `out` (at most the lidar's beams) and marks the reachable
    /// cells its beams cross in `seen`; also returns the range of `seen`'s words that got
    /// new cells (empty when none did).
    pub(super) fn cast(
        &self,
        robot: usize,
        out: &mut [f32],
        seen: &mut CellSet,
    ) -> (ScanHeader, Range<usize>) {
        let l = &self.cfg.lidar;
        let Some(body) = self.bodies.get(robot) else {
            return (self.header(robot, 0), 0..0);
        };
        let beams = out.len().min(l.beams);
        let others: Vec<(f64, f64)> = self
            .bodies
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != robot)
            .map(|(_, b)| (b.pose.x_m, b.pose.y_m))
            .collect();
        let mut rng = rng_for(self.seed, robot, STREAM_LIDAR, self.tick);
        let reachable = self.reachable;
        let (w, hgt) = (self.world.width as u64, self.world.height as u64);
        let (mut lo, mut hi) = (usize::MAX, 0usize);
        lidar::scan(
            self.world,
            body.pose,
            l,
            &others,
            self.cfg.robot.radius_m,
            &mut rng,
            &mut out[..beams],
            |cx, cy| {
                if (cx as u64) < w && (cy as u64) < hgt {
                    let i = cy as usize * w as usize + cx as usize;
                    if reachable[i] && seen.insert(i) {
                        lo = lo.min(i / 64);
                        hi = hi.max(i / 64 + 1);
                    }
                }
            },
        );
        (self.header(robot, beams), lo.min(hi)..hi)
    }
}

impl Sim {
    /// The scan inputs beside the robots' seen sets and the team's (borrowed apart).
    pub(super) fn split_for_scans(&mut self) -> (Caster<'_>, &mut [CellSet], &mut CellSet) {
        let sim_time_s = self.sim_time_s();
        (
            Caster {
                world: &self.world,
                cfg: &self.cfg,
                bodies: &self.bodies,
                reachable: &self.reachable,
                seed: self.seed,
                tick: self.tick,
                sim_time_s,
            },
            &mut self.seen,
            &mut self.team_seen,
        )
    }

    /// Every robot's scan of the current tick, exactly as [`Sim::scan`] robot after robot
    /// gives them into buffers of `beams` ranges: `publish(robot, header, buffer)` is called
    /// in robot order, each as soon as that scan is cast (the header says how many of the
    /// buffer's ranges the scan filled, as [`Sim::scan`]'s does). After the first error of
    /// `publish` it is not called again and the error is returned (every scan is cast and
    /// its cells marked either way). Without a second thread the scans are cast here, one
    /// after the other.
    pub fn scan_all<E>(
        &mut self,
        beams: usize,
        mut publish: impl FnMut(usize, ScanHeader, &[f32]) -> Result<(), E>,
    ) -> Result<(), E> {
        let n = self.seen.len();
        let mut touched: Vec<Range<usize>> = vec![0..0; n];
        let mut result = Ok(());
        let mut give = |i: usize, h: ScanHeader, r: &[f32]| {
            if result.is_ok() {
                result = publish(i, h, r);
            }
        };
        let parallel = {
            let (caster, seen, _) = self.split_for_scans();
            let (even, odd): (Vec<_>, Vec<_>) =
                seen.iter_mut().enumerate().partition(|(i, _)| i % 2 == 0);
            std::thread::scope(|s| {
                let caster = &caster;
                let (tx, rx) = mpsc::channel::<Cast>();
                let worker = move || {
                    for (i, seen) in odd {
                        let mut out = vec![0f32; beams];
                        let (h, words) = caster.cast(i, &mut out, seen);
                        if tx.send((i, h, out, words)).is_err() {
                            return;
                        }
                    }
                };
                if std::thread::Builder::new().spawn_scoped(s, worker).is_err() {
                    return false;
                }
                let mut out = vec![0f32; beams];
                for (i, seen) in even {
                    let (h, words) = caster.cast(i, &mut out, seen);
                    touched[i] = words;
                    give(i, h, &out);
                    // The odd robot after this one, from the second thread.
                    if i + 1 < n {
                        if let Ok((j, h, r, words)) = rx.recv() {
                            touched[j] = words;
                            give(j, h, &r);
                        }
                    }
                }
                true
            })
        };
        if !parallel {
            let mut out = vec![0f32; beams];
            for i in 0..n {
                let h = self.scan(i, &mut out);
                give(i, h, &out);
            }
            return result;
        }
        for (i, words) in touched.into_iter().enumerate() {
            if let Some(seen) = self.seen.get(i) {
                self.team_seen.union_with(seen, words);
            }
        }
        result
    }
}
