//! The whole simulation as one pure struct the server drives (no IPC, no clocks).
//!
//! * Determinism: every random source is a ChaCha8 stream seeded from a hash of
//!   `(seed, robot, purpose, tick)`, so results are bit-identical for the same seed and
//!   commands whatever order (or how often) the sensor accessors are called. The shadowing
//!   field is drawn once from `(seed, purpose)`.
//! * Tick 0 (before any step) already has valid odometry (identity), scans and radio links.
//! * The lidar is computed every control tick on request ([`Sim::scan`]); `rate_hz` is not
//!   used beyond that (the default control period, 0.2 s, is the paper's 5 Hz).
//! * Radio links are computed at the end of each control step (and at construction) for
//!   every directed pair; [`Sim::radio`] only reads them.
//! * Checkpoints: [`Sim::snapshot`] is everything that is not a function of the run's
//!   inputs (world, starts, config, seed) and the tick — bodies, odometry integrators, seen
//!   cells, liveness, uncommanded ticks; [`Sim::restore`] puts it back into a `Sim` built
//!   from the same inputs, bit for bit (the random streams need nothing beyond the tick).
//! * Out-of-range robot indices never panic: accessors return a default message stamped
//!   with the requested `robot_id` and the current tick (a scan with `beams = 0` that leaves
//!   `out` untouched; [`Sim::true_pose`] returns the identity); setters ignore them.

use ipc_types::config::{SimConfig, MAX_BEAMS, MAX_ROBOTS};
use ipc_types::frames::Pose2;
use ipc_types::msg::{OdomMsg, RadioLink, RadioMsg, ScanHeader, TruthMsg, TruthRobot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::odometry::Odometry;
use crate::physics::{step_bodies, Body};
use crate::radio::{LinkSample, Radio};
use crate::starts::validate_starts;
use crate::world::{World, WorldError};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    World(#[from] WorldError),
    #[error("invalid simulation config: {0}")]
    Config(String),
    #[error("the checkpoint belongs to another run: {0}")]
    OtherRun(String),
}

const STREAM_LIDAR: u64 = 1;
const STREAM_ODOM: u64 = 2;
const STREAM_SHADOWING: u64 = 3;
const STREAM_LINKS: u64 = 4;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of one random stream.
pub fn stream_seed(seed: u64, robot: u64, stream: u64, tick: u64) -> u64 {
    let mut h = splitmix(seed);
    for v in [robot, stream, tick] {
        h = splitmix(h ^ v);
    }
    h
}

fn rng_for(seed: u64, robot: usize, stream: u64, tick: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(stream_seed(seed, robot as u64, stream, tick))
}

/// A set of grid cells with a running count.
#[derive(Debug, Clone)]
struct CellSet {
    bits: Vec<u64>,
    count: u64,
}

impl CellSet {
    fn new(cells: usize) -> CellSet {
        CellSet {
            bits: vec![0; cells.div_ceil(64)],
            count: 0,
        }
    }
    /// Adds every cell of `other` in its words `words` (where `other` may have changed).
    fn union_with(&mut self, other: &CellSet, words: std::ops::Range<usize>) {
        let end = words.end.min(self.bits.len()).min(other.bits.len());
        let start = words.start.min(end);
        for (a, b) in self.bits[start..end]
            .iter_mut()
            .zip(&other.bits[start..end])
        {
            let new = b & !*a;
            self.count += u64::from(new.count_ones());
            *a |= new;
        }
    }

    #[inline]
    fn insert(&mut self, i: usize) -> bool {
        let (w, b) = (i / 64, 1u64 << (i % 64));
        if self.bits[w] & b == 0 {
            self.bits[w] |= b;
            self.count += 1;
            true
        } else {
            false
        }
    }
}

/// The ground-truth simulation.
#[derive(Debug, Clone)]
pub struct Sim {
    world: World,
    cfg: SimConfig,
    seed: u64,
    bodies: Vec<Body>,
    odom: Vec<Odometry>,
    radio: Radio,
    /// `links[rx * n + tx]`, this tick.
    links: Vec<LinkSample>,
    /// Reachable free cells of the world (see `new`).
    reachable: Vec<bool>,
    seen: Vec<CellSet>,
    team_seen: CellSet,
    live: Vec<bool>,
    /// Per robot: control ticks stepped without a command from its agent.
    uncommanded: Vec<u64>,
    /// True start poses (part of the run's identity checked on restore).
    starts: Vec<Pose2>,
    tick: u64,
}

/// What identifies the run a snapshot belongs to: a snapshot restores only into a `Sim`
/// built from the same world, starts, config and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    pub seed: u64,
    pub world_name: String,
    pub world_cells: (u64, u64),
    /// Start poses as f64 bit patterns (x, y, yaw).
    pub starts_bits: Vec<[u64; 3]>,
    /// The config as JSON text.
    pub config_json: String,
}

/// One body's state in a snapshot (see [`Body`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    pub pose: Pose2,
    pub distance_m: f64,
    pub collisions: u32,
    pub in_contact: bool,
    pub v_mps: f64,
    pub omega_rps: f64,
}

/// One odometry integrator in a snapshot (see [`Odometry`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdomState {
    pub pose: Pose2,
    pub last_true: Pose2,
    pub v_mps: f64,
    pub omega_rps: f64,
}

/// The mutable state of a [`Sim`] at a tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    pub identity: RunIdentity,
    pub tick: u64,
    pub bodies: Vec<BodyState>,
    pub odom: Vec<OdomState>,
    pub live: Vec<bool>,
    pub uncommanded: Vec<u64>,
    /// Per robot, the bit words of its seen-cell set.
    pub seen: Vec<Vec<u64>>,
    pub team_seen: Vec<u64>,
}

fn check_config(cfg: &SimConfig, robots: usize) -> Result<(), SimError> {
    let bad = |s: String| Err(SimError::Config(s));
    let pos = |v: f64| v.is_finite() && v > 0.0;
    let nonneg = |v: f64| v.is_finite() && v >= 0.0;
    if robots == 0 || robots > MAX_ROBOTS {
        return bad(format!("{robots} robots; 1..={MAX_ROBOTS} supported"));
    }
    let r = &cfg.robot;
    if !pos(r.radius_m) || !nonneg(r.max_v_mps) || !nonneg(r.max_omega_rps) {
        return bad(format!("robot {r:?}: radius must be > 0, limits ≥ 0"));
    }
    let l = &cfg.lidar;
    if l.beams == 0 || l.beams > MAX_BEAMS {
        return bad(format!(
            "lidar beams {}; 1..={MAX_BEAMS} supported",
            l.beams
        ));
    }
    if !pos(l.range_max_m) || !nonneg(l.fov_rad) || !nonneg(l.sigma_m) {
        return bad(format!(
            "lidar {l:?}: range > 0, fov ≥ 0, sigma ≥ 0 required"
        ));
    }
    let c = &cfg.clock;
    if !pos(c.physics_dt_s) || !pos(c.control_period_s) {
        return bad(format!("clock {c:?}: periods must be > 0"));
    }
    if c.control_period_s / c.physics_dt_s > 1e6 {
        return bad(format!("clock {c:?}: too many substeps per control period"));
    }
    let o = &cfg.odom_noise;
    if [o.alpha1, o.alpha2, o.alpha3, o.alpha4]
        .iter()
        .any(|&a| !nonneg(a))
    {
        return bad(format!("odom noise {o:?}: alphas must be ≥ 0"));
    }
    let rc = &cfg.radio;
    if [
        rc.p0_dbm,
        rc.path_loss_exponent,
        rc.wall_loss_db,
        rc.shadowing_sigma_db,
        rc.shadowing_correlation_m,
        rc.fading_sigma_db,
        rc.sensitivity_dbm,
        rc.full_delivery_dbm,
    ]
    .iter()
    .any(|v| !v.is_finite())
    {
        return bad(format!("radio {rc:?}: all values must be finite"));
    }
    Ok(())
}

impl Sim {
    /// Validates config and starts (free, apart, mutually reachable) and sets up tick 0.
    pub fn new(
        world: World,
        starts: Vec<Pose2>,
        cfg: SimConfig,
        seed: u64,
    ) -> Result<Sim, SimError> {
        check_config(&cfg, starts.len())?;
        validate_starts(&world, &starts, cfg.robot.radius_m)?;
        let n = starts.len();
        let radio = Radio::new(
            &world,
            cfg.radio,
            &mut rng_for(seed, 0, STREAM_SHADOWING, 0),
        );
        let cells = world.occupied.len();
        // "Seen" counts only reachable free cells (DESIGN §7's denominator), so the truth's
        // seen counts divided by the reachable count is a ground-truth lidar coverage.
        let reachable =
            world.reachable_free(&starts.iter().map(|p| (p.x_m, p.y_m)).collect::<Vec<_>>());
        let mut sim = Sim {
            reachable,
            bodies: starts.iter().map(|&p| Body::new(p)).collect(),
            odom: starts.iter().map(|&p| Odometry::new(p)).collect(),
            radio,
            links: vec![LinkSample::default(); n * n],
            seen: (0..n).map(|_| CellSet::new(cells)).collect(),
            team_seen: CellSet::new(cells),
            live: vec![false; n],
            uncommanded: vec![0; n],
            starts,
            tick: 0,
            world,
            cfg,
            seed,
        };
        sim.compute_links();
        Ok(sim)
    }
    pub fn robots(&self) -> usize {
        self.bodies.len()
    }
    /// Control ticks completed.
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// `tick · control_period_s`.
    pub fn sim_time_s(&self) -> f64 {
        self.tick as f64 * self.cfg.clock.control_period_s
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// True pose in the world frame (identity for an unknown robot).
    pub fn true_pose(&self, robot: usize) -> Pose2 {
        self.bodies.get(robot).map(|b| b.pose).unwrap_or_default()
    }
    /// The full body state.
    pub fn body(&self, robot: usize) -> Option<&Body> {
        self.bodies.get(robot)
    }
    /// Odometry pose in the robot's odom frame.
    pub fn odom_pose(&self, robot: usize) -> Option<Pose2> {
        self.odom.get(robot).map(|o| o.pose)
    }
    /// This tick's directed link `tx → rx` (`None` for unknown robots or `rx == tx`).
    pub fn link(&self, rx: usize, tx: usize) -> Option<LinkSample> {
        let n = self.robots();
        (rx < n && tx < n && rx != tx).then(|| self.links[rx * n + tx])
    }
    /// The radio model (e.g. for mean link powers).
    pub fn radio_model(&self) -> &Radio {
        &self.radio
    }
    /// Cells seen by `robot`'s lidar so far (0 for unknown robots).
    pub fn seen_cells(&self, robot: usize) -> u64 {
        self.seen.get(robot).map(|s| s.count).unwrap_or(0)
    }
    /// Cells seen by any lidar so far.
    pub fn team_seen_cells(&self) -> u64 {
        self.team_seen.count
    }
    /// Is cell index `i` (into `World::occupied`) seen by any lidar?
    pub fn team_seen(&self, i: usize) -> bool {
        self.team_seen
            .bits
            .get(i / 64)
            .is_some_and(|w| w & (1 << (i % 64)) != 0)
    }

    /// One physics substep with (v, ω) per robot (None = stop; missing entries = stop).
    pub fn physics_step(&mut self, cmds: &[Option<(f64, f64)>]) {
        step_bodies(
            &self.world,
            &mut self.bodies,
            cmds,
            &self.cfg.robot,
            self.cfg.clock.physics_dt_s,
        );
    }

    /// One control period: `cfg.clock.substeps()` physics steps, then odometry and radio for
    /// the new tick are computed; tick += 1.
    pub fn step_control(&mut self, cmds: &[Option<(f64, f64)>]) {
        for (i, u) in self.uncommanded.iter_mut().enumerate() {
            if cmds.get(i).copied().flatten().is_none() {
                *u += 1;
            }
        }
        for _ in 0..self.cfg.clock.substeps() {
            self.physics_step(cmds);
        }
        self.tick += 1;
        let dt = self.cfg.clock.control_period_s;
        for (i, (o, b)) in self.odom.iter_mut().zip(&self.bodies).enumerate() {
            let mut rng = rng_for(self.seed, i, STREAM_ODOM, self.tick);
            o.update(b.pose, dt, &self.cfg.odom_noise, &mut rng);
        }
        self.compute_links();
    }

    fn compute_links(&mut self) {
        let n = self.robots();
        let mut mean = vec![0.0; n * n];
        for i in 0..n {
            for j in (i + 1)..n {
                let (a, b) = (self.bodies[i].pose, self.bodies[j].pose);
                let m = self
                    .radio
                    .mean_rssi(&self.world, (a.x_m, a.y_m), (b.x_m, b.y_m));
                mean[i * n + j] = m;
                mean[j * n + i] = m;
            }
        }
        for rx in 0..n {
            let mut rng = rng_for(self.seed, rx, STREAM_LINKS, self.tick);
            for tx in 0..n {
                self.links[rx * n + tx] = if tx == rx {
                    LinkSample::default()
                } else {
                    self.radio.sample(mean[rx * n + tx], &mut rng)
                };
            }
        }
    }

    /// The current tick's odometry of `robot`.
    pub fn odom(&self, robot: usize) -> OdomMsg {
        let mut m = OdomMsg {
            robot_id: robot as u32,
            tick: self.tick,
            sim_time_s: self.sim_time_s(),
            ..OdomMsg::default()
        };
        if let Some(o) = self.odom.get(robot) {
            m.x_m = o.pose.x_m;
            m.y_m = o.pose.y_m;
            m.yaw_rad = o.pose.yaw_rad;
            m.v_mps = o.v_mps;
            m.omega_rps = o.omega_rps;
        }
        m
    }

    /// Computes the current tick's scan of `robot` into `out` and marks the cells its beams
    /// traversed as seen. Fills `min(out.len(), lidar beams)` beams (the header's `beams`);
    /// any rest of `out` is left untouched. Calling it twice in a tick gives the same ranges.
    pub fn scan(&mut self, robot: usize, out: &mut [f32]) -> ScanHeader {
        let (caster, seen, team) = self.split_for_scans();
        let Some(seen) = seen.get_mut(robot) else {
            return caster.header(robot, 0);
        };
        let (h, words) = caster.cast(robot, out, seen);
        team.union_with(seen, words);
        h
    }

    /// The current tick's links of `robot` to every other robot, in peer order.
    pub fn radio(&self, robot: usize) -> RadioMsg {
        let mut m = RadioMsg {
            robot_id: robot as u32,
            tick: self.tick,
            ..RadioMsg::default()
        };
        let n = self.robots();
        if robot >= n {
            return m;
        }
        let mut k = 0;
        for tx in (0..n).filter(|&tx| tx != robot) {
            let s = self.links[robot * n + tx];
            m.link[k] = RadioLink {
                peer: tx as u32,
                in_range: s.in_range as u8,
                delivered: s.delivered as u8,
                _pad: [0; 2],
                rssi_dbm: s.rssi_dbm as f32,
            };
            k += 1;
        }
        m.links = k as u32;
        m
    }

    /// Poses, distances, collisions, liveness and seen cells at the current tick.
    pub fn truth(&self) -> TruthMsg {
        let mut t = TruthMsg {
            tick: self.tick,
            sim_time_s: self.sim_time_s(),
            robots: self.robots() as u32,
            team_seen_cells: self.team_seen.count,
            ..TruthMsg::default()
        };
        for (i, b) in self.bodies.iter().enumerate() {
            t.robot[i] = TruthRobot {
                x_m: b.pose.x_m,
                y_m: b.pose.y_m,
                yaw_rad: b.pose.yaw_rad,
                distance_m: b.distance_m,
                collisions: b.collisions,
                agent_live: self.live[i] as u8,
                _pad: [0; 3],
                seen_cells: self.seen[i].count,
                ticks_uncommanded: self.uncommanded[i],
            };
        }
        t
    }

    /// Reflected in `TruthRobot::agent_live` (false at start); unknown robots are ignored.
    pub fn set_agent_live(&mut self, robot: usize, live: bool) {
        if let Some(l) = self.live.get_mut(robot) {
            *l = live;
        }
    }

    /// Control ticks stepped without a command from `robot`'s agent (0 for unknown robots).
    pub fn ticks_uncommanded(&self, robot: usize) -> u64 {
        self.uncommanded.get(robot).copied().unwrap_or(0)
    }

    /// What identifies this run (world, starts, config, seed).
    pub fn identity(&self) -> RunIdentity {
        RunIdentity {
            seed: self.seed,
            world_name: self.world.name.clone(),
            world_cells: (self.world.width as u64, self.world.height as u64),
            starts_bits: self
                .starts
                .iter()
                .map(|p| [p.x_m.to_bits(), p.y_m.to_bits(), p.yaw_rad.to_bits()])
                .collect(),
            config_json: serde_json::to_string(&self.cfg).unwrap_or_default(),
        }
    }

    /// The state at the current tick (with the cells of whatever scans of this tick were
    /// computed so far).
    pub fn snapshot(&self) -> SimState {
        SimState {
            identity: self.identity(),
            tick: self.tick,
            bodies: self
                .bodies
                .iter()
                .map(|b| BodyState {
                    pose: b.pose,
                    distance_m: b.distance_m,
                    collisions: b.collisions,
                    in_contact: b.in_contact,
                    v_mps: b.v_mps,
                    omega_rps: b.omega_rps,
                })
                .collect(),
            odom: self
                .odom
                .iter()
                .map(|o| OdomState {
                    pose: o.pose,
                    last_true: o.last_true,
                    v_mps: o.v_mps,
                    omega_rps: o.omega_rps,
                })
                .collect(),
            live: self.live.clone(),
            uncommanded: self.uncommanded.clone(),
            seen: self.seen.iter().map(|s| s.bits.clone()).collect(),
            team_seen: self.team_seen.bits.clone(),
        }
    }

    /// Puts a [`Sim::snapshot`] of the same run back; afterwards this `Sim` behaves exactly
    /// as the one the snapshot was taken from. Refuses a snapshot of another run or of
    /// inconsistent shape (the `Sim` is unchanged then).
    pub fn restore(&mut self, s: &SimState) -> Result<(), SimError> {
        let mine = self.identity();
        if s.identity != mine {
            return Err(SimError::OtherRun(format!(
                "world {} seed {} with {} robots, this run: world {} seed {} with {} robots \
                 (or different starts / config)",
                s.identity.world_name,
                s.identity.seed,
                s.identity.starts_bits.len(),
                mine.world_name,
                mine.seed,
                mine.starts_bits.len()
            )));
        }
        let n = self.robots();
        let words = self.team_seen.bits.len();
        let shaped = s.bodies.len() == n
            && s.odom.len() == n
            && s.live.len() == n
            && s.uncommanded.len() == n
            && s.seen.len() == n
            && s.seen.iter().all(|b| b.len() == words)
            && s.team_seen.len() == words;
        if !shaped {
            return Err(SimError::OtherRun(
                "the snapshot's robot count or grid size does not match".into(),
            ));
        }
        for (b, st) in self.bodies.iter_mut().zip(&s.bodies) {
            *b = Body {
                pose: st.pose,
                distance_m: st.distance_m,
                collisions: st.collisions,
                in_contact: st.in_contact,
                v_mps: st.v_mps,
                omega_rps: st.omega_rps,
            };
        }
        for (o, st) in self.odom.iter_mut().zip(&s.odom) {
            *o = Odometry {
                pose: st.pose,
                last_true: st.last_true,
                v_mps: st.v_mps,
                omega_rps: st.omega_rps,
            };
        }
        let set = |bits: &[u64]| CellSet {
            bits: bits.to_vec(),
            count: bits.iter().map(|w| w.count_ones() as u64).sum(),
        };
        self.seen = s.seen.iter().map(|b| set(b)).collect();
        self.team_seen = set(&s.team_seen);
        self.live = s.live.clone();
        self.uncommanded = s.uncommanded.clone();
        self.tick = s.tick;
        self.compute_links();
        Ok(())
    }
}

mod scans;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
