//! The bipmirror application as a library: the live pipeline (source → solver thread →
//! statistics) and, with the `gui` feature, the Bevy window. The binary's commands (`src/cli/`)
//! and the end-to-end tests (`tests/app/`) both use it.

#[cfg(feature = "gui")]
pub mod app;
pub mod pipeline;
