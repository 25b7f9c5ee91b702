//! Integration tests of bip_capture: one binary, one module per area.
mod files;
mod serial;
mod synthetic;
