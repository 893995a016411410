//! The world-server: ground truth of a SEAL swarm run (DESIGN §1, §3, §5).
//!
//! Pure simulation modules (no IPC) and the iceoryx2 server loop that drives them.

pub mod checkpoint;
pub mod generate;
pub mod lidar;
pub mod odometry;
pub mod physics;
pub mod radio;
pub mod server;
pub mod sim;
pub mod starts;
pub mod timing;
pub mod world;
