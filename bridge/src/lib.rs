//! The hop between hosts (issue 17): a bridge per iceoryx2 domain forwards a run's
//! services over zenoh. Frames keep the samples' bytes; the radio stays the world's
//! decision (the receiving agent filters, as on one host).

pub mod control;
#[cfg(feature = "zenoh")]
pub mod forward;
pub mod frame;
#[cfg(feature = "zenoh")]
pub mod link;
pub mod meter;
pub mod wire;
