//! bip_capture: where marker frames come from.
//!
//! Every source (the NDI Combined API serial driver, the Qualisys QTM RT and OptiTrack NatNet
//! network clients, the emulators behind them, C3D/TRC/CSV recordings, the synthetic walking
//! subject) produces [`MarkerFrame`]s in model units (m, Y up).
//! The crate also writes files and records live capture without losing frames.
//!
//! ```
//! use bip_capture::MarkerFrame;
//! let labels: std::sync::Arc<[String]> = vec!["T05".to_string()].into();
//! let frame = MarkerFrame::empty(labels, 0.0, 0);
//! assert_eq!(frame.visible(), 0);
//! ```

pub mod files;
pub mod frame;
pub mod natnet;
pub mod ndi;
pub mod net;
#[cfg(feature = "bevy")]
pub mod plugin;
pub mod qtm;
pub mod recorder;
pub mod synthetic;

pub use frame::{FrameFlags, MarkerFrame};
