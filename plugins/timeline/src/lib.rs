//! bip_timeline: every captured frame kept for scrubbing, and the playhead that walks them.
//!
//! [`store::FrameStore`] keeps raw markers and solved postures compactly (≤ 400 bytes a frame);
//! [`playhead::Playhead`] is a pure state machine driven by [`playhead::PlayheadCommand`]s
//! (play, pause, follow live, step, seek, speed, loop); [`Timeline`] ties both together. With
//! the `bevy` feature, `ui` draws the egui timeline and plots and `plugin` puts the timeline in
//! the ECS.
//!
//! ```
//! use bip_timeline::{Timeline, playhead::PlayheadCommand};
//! use nalgebra::Point3;
//! let labels: std::sync::Arc<[String]> = vec!["T05".to_string()].into();
//! let mut t = Timeline::live(labels, 25, 600.0);
//! for i in 0..3 {
//!     t.store.push_frame(i as f64 / 600.0, i, 0, &[Some(Point3::origin())]).unwrap();
//! }
//! assert_eq!(t.current(), Some(2)); // live: the newest frame
//! t.apply(PlayheadCommand::StepBack);
//! assert_eq!(t.current(), Some(1)); // paused, while frames keep arriving
//! ```

pub mod playhead;
#[cfg(feature = "bevy")]
pub mod plugin;
pub mod store;
mod timeline;
#[cfg(feature = "bevy")]
pub mod ui;

pub use timeline::{Mark, Timeline};
