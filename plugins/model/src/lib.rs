//! bip_model (placeholder lib.rs: the model helper owns this file; keep the plugin line).
#[cfg(feature = "bevy")]
pub mod plugin;
