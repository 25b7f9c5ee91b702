//! bip_posture (placeholder lib.rs: the solver helper owns this file; keep `pub mod study;`
//! and the plugin line).
pub mod study;
#[cfg(feature = "bevy")]
pub mod plugin;
