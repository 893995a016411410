//! `up --view`: the recording's channels served live over the Foxglove WebSocket protocol
//! (the `foxglove` crate's server, subprotocol `foxglove.sdk.v1`), so the Foxglove app
//! connects to a running swarm ("Open connection" → Foxglove WebSocket → `ws://ADDR`).
//!
//! The server runs on its own one-thread tokio runtime. It only sends: what a client
//! subscribes to is queued per client (bounded; a slow client loses messages, the run never
//! waits), and it advertises the `time` capability with the simulated time of every tick,
//! so the app's clock is the simulation's.

use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::websocket::Capability;
use foxglove::{Context, WebSocketServerHandle};
use thiserror::Error;

/// Messages queued per client before the oldest are dropped.
const CLIENT_BACKLOG: usize = 2048;

#[derive(Debug, Error)]
pub enum LiveError {
    #[error("cannot start the live-view runtime: {0}")]
    Runtime(std::io::Error),
    #[error("cannot serve the live view on {addr} (is the port in use? pass --view HOST:PORT): {reason}")]
    Bind { addr: SocketAddr, reason: String },
}

/// A running live-view server.
pub struct LiveServer {
    handle: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    pub addr: SocketAddr,
}

impl LiveServer {
    /// Serves `ctx`'s channels on `addr` (port 0 picks a free port; [`Self::addr`] says
    /// which).
    pub fn start(
        ctx: &Arc<Context>,
        addr: SocketAddr,
        info: std::collections::HashMap<String, String>,
    ) -> Result<LiveServer, LiveError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view")
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let handle = ctx
            .websocket_server()
            .name("seal-swarm")
            .bind(addr.ip().to_string(), addr.port())
            .capabilities([Capability::Time])
            .server_info(info)
            .message_backlog_size(CLIENT_BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| LiveError::Bind {
                addr,
                reason: e.to_string(),
            })?;
        let bound = SocketAddr::new(addr.ip(), handle.port());
        Ok(LiveServer {
            handle: Some(handle),
            runtime: Some(runtime),
            addr: bound,
        })
    }

    /// Tells the clients the simulated time (ns).
    pub fn broadcast_time(&self, sim_ns: u64) {
        if let Some(h) = &self.handle {
            h.broadcast_time(sim_ns);
        }
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.handle.as_ref().map_or(0, |h| h.client_count())
    }

    /// Closes the connections and stops the server.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(h) = self.handle.take() {
            h.stop().wait_blocking();
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(2));
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}
