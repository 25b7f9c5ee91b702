//! bip_posture (work in progress).
pub mod qp;
pub mod study;
#[cfg(feature = "bevy")]
pub mod plugin;
