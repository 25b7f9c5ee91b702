//! # bip_dynamics: BIP2000's equations of motion
//!
//! Two engines over the same immutable [`bip_model::Model`]:
//! - inverse dynamics in the model's own coordinates (q1..q21): recursive Newton-Euler, the
//!   joint-space mass matrix, forward dynamics, the contact forces that best explain a motion and
//!   the residual wrench at the pelvis that no contact can supply;
//! - a rapier3d multibody of the same robot that tracks a posture series (feedforward + PD, an
//!   optional bounded assist at the pelvis), with a snapshot cache so any time can be restored;
//! - [`worker::SimWorker`]: that simulation on its own thread, ahead of a window's playhead,
//!   filling a [`track::SimTrack`] to scrub and plot.
//!
//! Algorithms never import Bevy; `plugin.rs` (feature `bevy`) is the only module that does.

pub mod contact;
pub mod filter;
pub mod floor;
pub mod ground;
pub mod inverse;
pub mod nnls;
#[cfg(feature = "bevy")]
pub mod plugin;
pub mod rnea;
pub mod series;
pub mod sim;
pub mod track;
pub mod worker;

pub use rnea::InverseDynamics;
