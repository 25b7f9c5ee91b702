//! Integration tests of bip_dynamics (one binary: one module per subject).

mod alloc;
mod contact;
mod mjcf;
mod motion;
#[cfg(feature = "bevy")]
mod plugin;
mod rnea;
mod sim;
mod worker;
