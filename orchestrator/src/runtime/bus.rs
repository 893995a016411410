//! The orchestrator's iceoryx2 ports of one run: truth and every agent's status and share
//! envelopes in; the supervisor channel to the world (tick acknowledgements, agent down,
//! shutdown) out; the control service for `status`/`kill`/`restart`/`down`.

use std::time::Duration;

use anyhow::Result;
use ipc_types::envelope;
use ipc_types::msg::{
    StatusMsg, SupervisorMsg, TruthMsg, SUP_ACK, SUP_AGENT_ANSWERED, SUP_AGENT_DOWN,
    SUP_AGENT_RESTARTING, SUP_SHUTDOWN,
};
use ipc_types::names;
use ipc_types::transport::{self, BestEffort, BusSpec, BytesSub, ControlServer, Pub, Sub};

use crate::runtime::agents::AgentSlot;

/// The run's ports, dropped before the run's shared memory is removed.
pub struct Bus {
    truth: Sub<TruthMsg>,
    status: Vec<Sub<StatusMsg>>,
    share: Vec<BytesSub>,
    supervisor: Pub<SupervisorMsg>,
    observer_wake: iceoryx2::port::listener::Listener<transport::Ipc>,
    world_wake: iceoryx2::port::notifier::Notifier<transport::Ipc>,
    pub control: ControlServer,
    _node: transport::IpcNode,
    /// Messages to the world: a lost acknowledgement shows as a stalled clock, which the
    /// supervisor reports on its own.
    sends: BestEffort,
    /// Wake-ups of the world and waits for the truth: a lost one only delays.
    wakes: BestEffort,
    /// Answers to control clients: a lost one makes the client time out.
    pub replies: BestEffort,
}

impl Bus {
    pub fn open(spec: &BusSpec, robots: usize) -> Result<Bus> {
        let node = spec.node("orchestrator")?;
        Ok(Bus {
            truth: transport::subscriber(spec, &node, names::TRUTH, transport::point_to_point())?,
            status: (0..robots)
                .map(|i| {
                    transport::subscriber(
                        spec,
                        &node,
                        &names::status(i),
                        transport::point_to_point(),
                    )
                })
                .collect::<Result<_, _>>()?,
            share: (0..robots)
                .map(|i| transport::bytes_subscriber(spec, &node, &names::share(i)))
                .collect::<Result<_, _>>()?,
            supervisor: transport::publisher(
                spec,
                &node,
                names::SUPERVISOR,
                transport::point_to_point(),
            )?,
            observer_wake: transport::listener(spec, &node, names::OBSERVER_WAKE)?,
            world_wake: transport::notifier(spec, &node, names::WORLD_WAKE)?,
            control: transport::control_server(spec, &node)?,
            _node: node,
            sends: BestEffort::new("send to the world-server on `supervisor`"),
            wakes: BestEffort::new("wake the world-server or wait for its truth"),
            replies: BestEffort::new("answer a control request"),
        })
    }

    /// Blocks until the world announces a truth sample, or `timeout`.
    pub fn wait_for_truth(&mut self, timeout: Duration) {
        let r = self.observer_wake.timed_wait(|_| {}, timeout);
        self.wakes.check(r);
    }

    /// The next truth sample waiting, if any.
    pub fn next_truth(&self) -> Option<TruthMsg> {
        match self.truth.receive() {
            Ok(Some(sample)) => Some(*sample.payload()),
            _ => None,
        }
    }

    fn tell_world(&mut self, kind: u32, robot: u32, tick: u64) {
        let sent = self
            .supervisor
            .send_copy(SupervisorMsg { kind, robot, tick });
        self.sends.check(sent);
        let woken = self.world_wake.notify();
        self.wakes.check(woken);
    }

    /// Acknowledges tick `tick`: the world may step on.
    pub fn ack(&mut self, tick: u64) {
        self.tell_world(SUP_ACK, 0, tick);
    }

    /// Tells the world that `robot`'s agent is gone (its robot stops, the clock no longer
    /// waits for it).
    pub fn agent_down(&mut self, robot: usize) {
        self.tell_world(SUP_AGENT_DOWN, robot as u32, 0);
    }

    /// Tells the world that `robot`'s agent is being restarted: it does not wait for it this
    /// tick and holds the next one until the new incarnation said hello.
    pub fn agent_restarting(&mut self, robot: usize) {
        self.tell_world(SUP_AGENT_RESTARTING, robot as u32, 0);
    }

    /// Tells a restarted world that `robot`'s agent answered `tick` already (to the world
    /// that died) and will not again.
    pub fn agent_answered(&mut self, robot: usize, tick: u64) {
        self.tell_world(SUP_AGENT_ANSWERED, robot as u32, tick);
    }

    /// Asks the world to stop.
    pub fn shutdown(&mut self) {
        self.tell_world(SUP_SHUTDOWN, 0, 0);
    }

    /// Moves every status and share envelope waiting in the subscribers into the agents'
    /// pending queues (an envelope whose header does not even parse is dropped here, but
    /// its bytes are metered: `bytes_published` counts everything the agent published).
    pub fn drain_agents(&self, agents: &mut [AgentSlot]) {
        for (i, a) in agents.iter_mut().enumerate() {
            while let Ok(Some(s)) = self.status[i].receive() {
                a.admit_status(*s.payload());
            }
            while let Ok(Some(s)) = self.share[i].receive() {
                let bytes = s.payload();
                match envelope::decode_header(bytes) {
                    Ok(h) => {
                        // What the agent published: a rogue's garbage is counted apart.
                        a.bytes_published += bytes.len() as u64;
                        a.pending_shares.push((h.tick, bytes.to_vec()));
                    }
                    Err(_) => a.shares_unparsed += 1,
                }
            }
        }
    }

    /// Logs how often a best-effort operation failed, at the end of a run.
    pub fn report_failures(&self) {
        self.sends.report();
        self.wakes.report();
        self.replies.report();
    }
}
